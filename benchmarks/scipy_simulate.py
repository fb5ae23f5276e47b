"""The SciPy baseline of `benchmarks/cold.py`: the scene of `imrax simulate --preset
agarose-0.3-qlkv --t-end 40e-6` (0.3 % agarose, QLKV gel of Table I, energy-equation gas with
25 nodes, Keller-Miksis wall, histotripsy pulse), written by hand with NumPy and
`scipy.integrate.solve_ivp` (Radau) in `tests/scipy_reference.py`, which does not import
imrax. Prints R_max, its time and the first collapse, as `imrax simulate` does.

    python benchmarks/scipy_simulate.py [--rtol 1e-6]
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))

from scipy_reference import solve_reference  # noqa: E402

p = argparse.ArgumentParser()
p.add_argument("--rtol", type=float, default=1e-6)
p.add_argument("--method", default="Radau")
a = p.parse_args()
# Table I, 0.3 % agarose, QLKV (G, alpha, mu, R0); the other defaults are imrax's.
sol = solve_reference(
    40e-6,
    gas="energy",
    n_points=25,
    method=a.method,
    rtol=a.rtol,
    atol=a.rtol,
    G=0.44e3,
    alpha=0.015,
    mu=0.079,
    R0=0.21e-6,
)
print(f"R_max           {sol['R_max'] * 1e6:.4f} um")
print(f"t(R_max)        {sol['t_Rmax'] * 1e6:.4f} us")
print(f"first collapse  {sol['t_collapse'] * 1e6:.4f} us")
print(f"steps           {sol['nsteps']}")
