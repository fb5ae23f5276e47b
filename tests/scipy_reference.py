r"""Independent NumPy/SciPy reference solver for the imrax bubble model.

This module re-implements the equations of `docs/model.md` (Keller-Miksis,
Rayleigh-Plesset, Keller-Miksis in a Tait liquid's enthalpy or Gilmore bubble wall;
quadratic-law Kelvin-Voigt gel, or a memory gel: the same spring beside a Maxwell arm
(`gel="maxwell-arm"`, `lam`; the arm's stress integral S is one more state variable,
scaled by P0, last in the state vector), the IMR codes' standard linear solid
(`gel="sls"`) or Oldroyd-B liquid (`gel="oldroyd-b"`), whose R^3-weighted integrals Z
(scaled by P0 R0^3) are integrated as IMRv2 writes them; homobaric gas with
heat conduction or a polytropic gas, histotripsy pulse) with plain NumPy and
`scipy.integrate.solve_ivp`. It deliberately does **not** import `imrax`: it is
the cross-check that the JAX implementation is tested against, and the SciPy
baseline used by the benchmarks.

The single entry point is [`solve_reference`][]. Everything is in SI units at the
boundary. Internally (`scaled=True`, the default) the ODE is integrated in the
well-conditioned variables

$$
\hat t = t / t_c,\quad
x = \ln(R/R_0),\quad
u = \dot R / U,\quad
q = \ln(p_b / P_0),\quad
\theta_j = \tau_j / (K(T_\infty) T_\infty),
$$

with $t_c = 1\,\mu\mathrm{s}$ and $U = \sqrt{P_0/\rho}$, so that `rtol`/`atol`
act on quantities of order one even though $R$ spans five decades and $p_b$
twelve. With `scaled=False` the state is raw SI, `[R, Rdot, p_b, tau_0..]`.

The gas-temperature discretisation is exactly the one imrax uses (see
`_energy_rhs`), so that the two codes can be compared node by node.
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.integrate import solve_ivp

__all__ = [
    "DEFAULTS",
    "vapor_rest_radius",
    "solve_reference",
    "pulse",
    "pulse_rate",
    "elastic_stress_integral",
    "temperature_from_kirchhoff",
]

DEFAULTS = dict(
    P0=101325.0,  # ambient pressure [Pa]
    T_inf=298.15,  # far-field / initial gas temperature [K]
    rho=998.2,  # medium density [kg/m^3]
    c=1484.0,  # medium sound speed [m/s]
    S=0.056,  # surface tension [N/m]
    kappa=1.4,  # ratio of specific heats of the gas
    A=5.28e-5,  # K(T) = A T + B, [W/(m K^2)]
    B=1.165e-2,  # [W/(m K)]
    G=0.0,  # gel shear modulus [Pa]
    alpha=0.0,  # quadratic-law strain-stiffening parameter
    mu=0.0,  # gel viscosity [Pa s]
    R0=1e-6,  # stress-free (and initial equilibrium) radius [m]
    p_A=-24e6,  # pulse amplitude [Pa]
    f=1e6,  # pulse frequency [Hz]
    n=3.7,  # pulse shape exponent
    delay=None,  # pulse centre [s]; None -> pi/omega
    # vapour diffusion gas (gas="vapor-diffusion"; docs/mass_transfer.md):
    Av=3.30e-5,  # vapour conductivity K_v = Av T + Bv [W/(m K^2)]
    Bv=1.742e-2,  # [W/(m K)]
    D=24.2e-6,  # binary diffusion coefficient [m^2/s]
    Rv=8.3144598 / 18.01528e-3,  # gas constants [J/(kg K)] of vapour and air
    Ra=8.3144598 / 28.966e-3,
    pv=0.0,  # saturated vapour pressure at the (cold) wall [Pa]; added to the initial p_b
    beta=0.0,  # grid stretching, y_j = tanh(beta j/N)/tanh(beta) (0: uniform)
    lam=0.0,  # relaxation time of a memory gel [s]; 0 -> Kelvin-Voigt. gel="maxwell-arm"
    #           (the default with lam > 0): mu is the arm's viscosity, (G, alpha) the
    #           spring's, and the arm's stress integral S obeys lam dS/dt = -S - 4 mu Rdot/R.
    #           gel="sls": lam dZ/dt = -(Z - R^3 J_E) - 4 mu (1 - LAM) R^2 Rdot,
    #           J = Z/R^3 - 4 LAM mu Rdot/R. gel="oldroyd-b" (G = 0):
    #           dZ1/dt = -(1/lam - 2 Rdot/R) Z1 - 2 (1 - LAM) (mu/lam) R^2 Rdot,
    #           dZ2/dt = -(1/lam + Rdot/R) Z2 - 2 (1 - LAM) (mu/lam) R^2 Rdot,
    #           J = (Z1 + Z2)/R^3 - 4 LAM mu Rdot/R (IMRv2's f_stress, models 3-5).
    LAM=0.0,  # solvent fraction of the SLS and Oldroyd-B gels (IMRv2's lambda2/lambda1)
    n_tait=7.15,  # Tait exponent (walls "km-enthalpy", "gilmore")
    B_tait=None,  # Tait pressure [Pa]; None -> rho c^2/n_tait - P0
)

_GASES = ("energy", "polytropic", "isothermal", "vapor-diffusion")
_PRESSURE_RATES = ("air-mass", "wall-flux")
_WALLS = ("km", "rp", "km-enthalpy", "gilmore")
_GELS = ("kv", "maxwell-arm", "sls", "oldroyd-b")
_N_ARM = {"kv": 0, "maxwell-arm": 1, "sls": 1, "oldroyd-b": 2}
_CONVENTIONS = ("advanced", "imr")
_FORCINGS = ("histotripsy", "none")

_T_UNIT = 1e-6  # time unit of the scaled integration [s]
_PULSE_MAX_STEP = 0.05e-6  # largest step allowed while the pulse is on [s]


# --------------------------------------------------------------------------------------
# Model pieces (pure functions of SI quantities)
# --------------------------------------------------------------------------------------


def pulse(t, p_A, omega, delay, n):
    r"""Histotripsy far-field pressure $p_f(t)$ [Pa] (model.md sec. 2); `t` may be an array.

    $p_f = p_A\,((1 + \cos\omega(t-d))/2)^n$ for $|t - d| \le \pi/\omega$, else 0.
    The base is clipped at zero so that round-off at the lobe edges cannot produce
    a negative number raised to a fractional power.
    """
    phase = omega * (np.asarray(t, dtype=float) - delay)
    inside = np.abs(phase) <= np.pi
    base = np.where(inside, np.maximum(0.5 * (1.0 + np.cos(phase)), 0.0), 0.0)
    return p_A * base**n


def pulse_rate(t, p_A, omega, delay, n):
    r"""Time derivative $\mathrm{d}p_f/\mathrm{d}t$ [Pa/s] of [`pulse`][]; `t` may be an array."""
    phase = omega * (np.asarray(t, dtype=float) - delay)
    inside = np.abs(phase) <= np.pi
    base = np.where(inside, np.maximum(0.5 * (1.0 + np.cos(phase)), 0.0), 0.0)
    safe = np.where(base > 0.0, base, 1.0)
    rate = p_A * n * safe ** (n - 1.0) * (-0.5 * omega * np.sin(phase))
    return np.where(base > 0.0, rate, 0.0)


def elastic_stress_integral(R, R0, G, alpha):
    r"""Elastic part $J_E(R)$ [Pa] of the stress integral and $\mathrm{d}J_E/\mathrm{d}R$.

    Quadratic-law Kelvin-Voigt (model.md sec. 4), with $x = R_0/R$:

    $$
    J_E = \tfrac{G(3\alpha-1)}{2}\,(5 - 4x - x^4)
          + 2G\alpha\,\big(\tfrac{27}{40} + \tfrac{x^8}{8} + \tfrac{x^5}{5} + x^2 - \tfrac{2}{x}\big).
    $$

    $\alpha = 0$ is neo-Hookean, $G = 0$ Newtonian. $J_E(R_0) = 0$.

    **Returns:** `(J_E, dJ_E/dR)`.
    """
    x = R0 / R
    x2 = x * x
    x4 = x2 * x2
    a = 0.5 * G * (3.0 * alpha - 1.0)
    b = 2.0 * G * alpha
    J = a * (5.0 - 4.0 * x - x4) + b * (27.0 / 40.0 + x4 * x4 / 8.0 + x4 * x / 5.0 + x2 - 2.0 / x)
    dJdx = a * (-4.0 - 4.0 * x2 * x) + b * (x4 * x2 * x + x4 + 2.0 * x + 2.0 / x2)
    return J, dJdx * (-x / R)


def vapor_rest_radius(R_eq, pv, P0=101325.0, S=0.056):
    r"""Rest radius $R_f$ of a bubble of isothermal gas plus vapour at a constant partial
    pressure $p_v$ in a Newtonian liquid: the root in $[R_{eq}, 1.1 R_{eq}]$ of
    $p_{g,eq}(R_{eq}/R_f)^3 + p_v = P_0 + 2S/R_f$ with $p_{g,eq} = P_0 + 2S/R_{eq}$
    (bisection)."""
    peq = P0 + 2 * S / R_eq
    lo, hi = R_eq, 1.1 * R_eq
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if peq * (R_eq / mid) ** 3 + pv - P0 - 2 * S / mid > 0:
            lo = mid
        else:
            hi = mid
    return lo


def temperature_from_kirchhoff(tau, A, B, T_inf):
    r"""Invert the Kirchhoff transform $\tau = \tfrac{A}{2}(T^2-T_\infty^2) + B(T-T_\infty)$.

    $T = (-B + \sqrt{(A T_\infty + B)^2 + 2A\tau})/A$; the radicand is clipped at
    zero (it only goes negative for unphysical $T < -B/A$). $A = 0$ gives
    $T = T_\infty + \tau/B$.
    """
    if A == 0.0:
        return T_inf + tau / B
    k_inf = A * T_inf + B
    return (np.sqrt(np.maximum(k_inf * k_inf + 2.0 * A * tau, 0.0)) - B) / A


# --------------------------------------------------------------------------------------
# Right-hand side
# --------------------------------------------------------------------------------------


class _Model:
    """Parameters and option flags, with the SI right-hand side.

    Every method accepts scalars or arrays: `R`, `Rd`, `p` of shape `(m,)` and `tau`
    of shape `(N, m)` evaluate `m` states at once (used by the finite-difference
    Jacobian). Not part of the public API: build it through [`solve_reference`][].
    """

    def __init__(
        self, gas, n_points, wall, convention, forcing, p, pressure_rate="air-mass", gel="kv"
    ):
        self.gas = gas
        self.gel = gel
        self.n_arm = _N_ARM[gel]
        self.pressure_rate = pressure_rate
        self.N = int(n_points)
        self.wall = wall
        self.convention = convention
        self.forcing = forcing
        for key, val in p.items():
            if key not in ("delay", "B_tait"):
                setattr(self, key, float(val))
        self.B_tait = (
            self.rho * self.c**2 / self.n_tait - self.P0 if p["B_tait"] is None else p["B_tait"]
        )
        self.omega = 2.0 * math.pi * self.f
        self.delay = math.pi / self.omega if p["delay"] is None else float(p["delay"])
        self.pulse_end = self.delay + math.pi / self.omega if forcing == "histotripsy" else 0.0
        self.p_b0 = self.P0 + 2.0 * self.S / self.R0
        self.k_poly = {"polytropic": self.kappa, "isothermal": 1.0}.get(gas)
        self.K_inf = self.A * self.T_inf + self.B
        self.h = 1.0 / self.N
        self.y = np.arange(self.N) * self.h
        if gas == "vapor-diffusion":
            self._vapor_grid()

    # -- forcing ------------------------------------------------------------------------
    def far_field(self, t, R):
        r"""Return `(p_f, dp_f/dt)` entering the wall equation for this wall/convention.

        Keller-Miksis "advanced": $p_f(t + R/c)$ and no rate term. Keller-Miksis "imr":
        $p_f(t)$ and its rate. Rayleigh-Plesset: $p_f(t)$ (no rate term, $c \to \infty$).
        """
        if self.forcing == "none":
            return 0.0, 0.0
        args = (self.p_A, self.omega, self.delay, self.n)
        km = self.wall in ("km", "km-enthalpy")
        if km and self.convention == "advanced":
            return pulse(t + R / self.c, *args), 0.0
        if km or self.wall == "gilmore":
            return pulse(t, *args), pulse_rate(t, *args)
        return pulse(t, *args), 0.0

    # -- gas ----------------------------------------------------------------------------
    def energy_rhs(self, R, Rd, p, tau):
        r"""Gas pressure rate and Kirchhoff-variable rates for the resolved gas.

        Grid $y_j = j h$, $j = 0..N-1$, $h = 1/N$, $\tau_N = 0$ at the wall.
        Interior nodes use central differences; the centre uses $\tau_y = 0$ and
        Laplacian $3\tau_{yy}$ with $\tau_{yy} = 2(\tau_1-\tau_0)/h^2$; the wall
        gradient is the one-sided $(3\tau_N - 4\tau_{N-1} + \tau_{N-2})/(2h)$.
        Then, with $K\,\partial T/\partial r = \tau_y/R$,

        $$
        \dot p = \tfrac{3}{R}\big[(\kappa-1)\tau_y(1)/R - \kappa p \dot R\big],\quad
        v = \frac{(\kappa-1)\tau_y/R - (yR/3)\dot p}{\kappa p},
        $$
        $$
        \dot\tau_j\big|_y = \tfrac{\kappa-1}{\kappa}\,\tfrac{T_j K(T_j)}{p}
            \big[\dot p + (\tau_{yy} + 2\tau_y/y)/R^2\big] + \tfrac{y\dot R - v}{R}\,\tau_y .
        $$

        **Returns:** `(dp/dt, dtau/dt)`.
        """
        N, h, kap = self.N, self.h, self.kappa
        y = self.y.reshape((N,) + (1,) * (np.ndim(tau) - 1))
        ext = np.concatenate([tau, np.zeros_like(tau[:1])], axis=0)  # tau_N = 0
        tau_y = np.empty_like(tau)
        lap = np.empty_like(tau)
        tau_y[0] = 0.0
        lap[0] = 6.0 * (ext[1] - ext[0]) / (h * h)
        tau_y[1:] = (ext[2:] - ext[:-2]) / (2.0 * h)
        lap[1:] = (ext[2:] - 2.0 * ext[1:-1] + ext[:-2]) / (h * h) + 2.0 * tau_y[1:] / y[1:]
        grad_wall = (3.0 * ext[N] - 4.0 * ext[N - 1] + ext[N - 2]) / (2.0 * h)

        pdot = 3.0 / R * ((kap - 1.0) * grad_wall / R - kap * p * Rd)
        T = temperature_from_kirchhoff(tau, self.A, self.B, self.T_inf)
        K = self.A * T + self.B
        v = ((kap - 1.0) * tau_y / R - y * R * pdot / 3.0) / (kap * p)
        dtau = (kap - 1.0) / kap * (T * K / p) * (pdot + lap / (R * R)) + (y * Rd - v) / R * tau_y
        return pdot, dtau

    # -- vapour diffusion gas (docs/mass_transfer.md) ----------------------------------------
    def _vapor_grid(self):
        """Nodes y(xi_j), xi_j = j/N (j = 0..N), of the stretched map and y', y''; the
        quadrature weights of int_0^1 f dy (Simpson in xi for even N, else trapezoid)."""
        N, b = self.N, self.beta
        xi = np.arange(N + 1) / N
        if b == 0.0:
            self.yv, self.dy, self.d2y = xi, np.ones(N + 1), np.zeros(N + 1)
        else:
            th = np.tanh(b)
            sech2 = 1.0 / np.cosh(b * xi) ** 2
            self.yv = np.tanh(b * xi) / th
            self.dy = b * sech2 / th
            self.d2y = -2.0 * b * b * np.tanh(b * xi) * sech2 / th
        if N % 2 == 0:
            w = np.array([1.0] + [4.0, 2.0] * (N // 2 - 1) + [4.0, 1.0]) / (3.0 * N)
        else:
            w = np.concatenate([[0.5], np.ones(N - 1), [0.5]]) / N
        self.wq = w * self.dy

    def _grads(self, f_ext):
        """(f_y, laplacian, f_y at the wall) of nodal values f_ext (N+1, ...) on the map."""
        N, h = self.N, self.h
        shape = (N,) + (1,) * (np.ndim(f_ext) - 1)
        dy, d2y, y = (a[:N].reshape(shape) for a in (self.dy, self.d2y, self.yv))
        ghost = np.concatenate([f_ext[1:2], f_ext[: N - 1]], axis=0)  # f_{j-1}, f_{-1} = f_1
        f_xi = (f_ext[1:] - ghost) / (2.0 * h)
        f_xi[0] = 0.0
        f_xixi = (f_ext[1:] - 2.0 * f_ext[:N] + ghost) / (h * h)
        f_y = f_xi / dy
        f_yy = (f_xixi - d2y * f_y) / dy**2
        lap = np.empty_like(f_y)
        lap[0] = 3.0 * f_yy[0]
        lap[1:] = f_yy[1:] + 2.0 * f_y[1:] / y[1:]
        wall = (3.0 * f_ext[N] - 4.0 * f_ext[N - 1] + f_ext[N - 2]) / (2.0 * h) / self.dy[N]
        return f_y, lap, wall

    def wall_fraction(self, p):
        """Saturated vapour mass fraction at the wall, 1/(1 + (Rv/Ra)(p/pv - 1))."""
        if self.pv == 0.0:
            return 0.0 * p
        return 1.0 / (1.0 + self.Rv / self.Ra * (p / self.pv - 1.0))

    def _air_integrand(self, T, k, p):
        """(1 - k) y^2 / (R_m T) at the N+1 nodes (wall: T_inf, k_w(p))."""
        shape = (self.N + 1,) + (1,) * (np.ndim(T) - 1)
        T_all = np.concatenate([T, np.ones_like(T[:1]) * self.T_inf], axis=0)
        k_all = np.concatenate([k, (np.ones_like(T[:1]) * self.wall_fraction(p))], axis=0)
        R_m = k_all * self.Rv + (1.0 - k_all) * self.Ra
        return (1.0 - k_all) * self.yv.reshape(shape) ** 2 / (R_m * T_all)

    def _vapor_field_rates(self, R, Rd, p, tau, k, pdot):
        """(dtau/dt, dk/dt) at fixed y for a given pressure rate (the physical equations of
        docs/mass_transfer.md written in T and divided by rho c_p and rho)."""
        N, kap, D = self.N, self.kappa, self.D
        shape = (N,) + (1,) * (np.ndim(tau) - 1)
        y = self.yv[:N].reshape(shape)
        dR = self.Rv - self.Ra
        k_w = self.wall_fraction(p)
        T = temperature_from_kirchhoff(tau, self.A, self.B, self.T_inf)
        K_a = self.A * T + self.B
        K_v = self.Av * T + self.Bv
        phi = (k * K_v + (1.0 - k) * K_a) / K_a
        K_a_inf = self.A * self.T_inf + self.B
        K_v_inf = self.Av * self.T_inf + self.Bv
        phi_w = (k_w * K_v_inf + (1.0 - k_w) * K_a_inf) / K_a_inf
        zero = np.zeros_like(tau[:1])
        tau_y, lap_tau, _ = self._grads(np.concatenate([tau, zero], axis=0))
        k_y, lap_k, _ = self._grads(np.concatenate([k, zero + k_w], axis=0))
        phi_y, _, _ = self._grads(np.concatenate([phi, zero + phi_w], axis=0))
        R_m = k * self.Rv + (1.0 - k) * self.Ra
        T_r, k_r = tau_y / (K_a * R), k_y / R
        # mass-average velocity and the conduction term, in r
        u = ((kap - 1.0) * phi * K_a * T_r - y * R * pdot / 3.0) / (kap * p) + D * dR / R_m * k_r
        conduction = (phi * lap_tau + phi_y * tau_y) / R**2
        Tdot = (
            (kap - 1.0) / kap * T / p * (pdot + conduction)
            + D * dR / R_m * k_r * T_r
            + (y * Rd - u) * T_r
        )
        kdot = D * (lap_k / R**2 - k_r * (T_r / T + dR / R_m * k_r)) + (y * Rd - u) * k_r
        return K_a * Tdot, kdot, T

    def vapor_rhs(self, R, Rd, p, extra):
        """Pressure rate and the rates of [tau | k] for the vapour diffusion gas.

        `pressure_rate="wall-flux"`: pdot from the heat and vapour fluxes at the wall;
        `"air-mass"`: the pdot that keeps the discrete air mass 4 pi R^3 p sum_j w_j g_j
        constant, found from two evaluations of the (affine in pdot) field rates and a
        complex-step derivative of the air integral along them.
        """
        N, kap = self.N, self.kappa
        tau, k = extra[:N], extra[N:]
        if self.pressure_rate == "wall-flux":
            k_w = self.wall_fraction(p)
            tau_ext = np.concatenate([tau, np.zeros_like(tau[:1])], axis=0)
            k_ext = np.concatenate([k, np.zeros_like(k[:1]) + k_w], axis=0)
            tau_wall = self._grads(tau_ext)[2]
            k_wall = self._grads(k_ext)[2]
            K_a_inf = self.A * self.T_inf + self.B
            K_v_inf = self.Av * self.T_inf + self.Bv
            phi_w = (k_w * K_v_inf + (1.0 - k_w) * K_a_inf) / K_a_inf
            R_m_w = k_w * self.Rv + (1.0 - k_w) * self.Ra
            pdot = (
                3.0
                / R
                * (
                    (kap - 1.0) * phi_w * tau_wall / R
                    - kap * p * Rd
                    + kap * p * self.Rv * self.D * k_wall / (R * R_m_w * (1.0 - k_w))
                )
            )
        else:
            h = 1e-20

            def air_rate(pdot):
                # d/dt of ln(R^3 p I), I = sum_j w_j g_j, for a trial pdot (complex step)
                taudot, kdot, T = self._vapor_field_rates(R, Rd, p, tau, k, pdot)
                K_a = self.A * T + self.B
                g = self._air_integrand(
                    T + 1j * h * taudot / K_a, k + 1j * h * kdot, p + 1j * h * pdot
                )
                wq = self.wq.reshape((N + 1,) + (1,) * (np.ndim(tau) - 1))
                air = np.sum(wq * g, axis=0)
                return 3.0 * Rd / R + pdot / p + air.imag / h / air.real

            r0 = air_rate(0.0 * p)
            r1 = air_rate(0.0 * p + p)  # trial pdot = p (a scale-free unit)
            pdot = -r0 / ((r1 - r0) / p)
        taudot, kdot, _ = self._vapor_field_rates(R, Rd, p, tau, k, pdot)
        return pdot, np.concatenate([taudot, kdot], axis=0)

    def polytropic_pressure(self, R):
        r"""Polytropic bubble pressure $p_{b0}(R_0/R)^{3k}$ ($k = \kappa$ or 1)."""
        return self.p_b0 * (self.R0 / R) ** (3.0 * self.k_poly)

    # -- wall ---------------------------------------------------------------------------
    def arm_rates(self, R, Rd, arm):
        r"""Rates of the memory gel's state `arm` (`(n_arm, ...)`, SI): the Maxwell arm's
        $\dot S = -(S + 4\mu\dot R/R)/\lambda$, or IMRv2's $\dot Z$ of the SLS and
        Oldroyd-B gels (see `DEFAULTS`)."""
        lam, mu, LAM = self.lam, self.mu, self.LAM
        if self.gel == "maxwell-arm":
            return -(arm + 4.0 * mu * Rd / R) / lam
        load = (1.0 - LAM) * mu / lam * R * R * Rd
        if self.gel == "sls":
            J_E = elastic_stress_integral(R, self.R0, self.G, self.alpha)[0]
            return (-(arm[0] - R**3 * J_E) / lam - 4.0 * load)[None]
        Z1, Z2 = arm
        return np.stack(
            [-(1.0 / lam - 2.0 * Rd / R) * Z1 - 2.0 * load, -(1.0 / lam + Rd / R) * Z2 - 2.0 * load]
        )

    def stress_terms(self, R, Rd, arm):
        r"""`(J, dJ/dt at Rddot = 0, eta)`: the gel's stress integral [Pa], its rate and
        $\eta = -R\,\partial\dot J/\partial\ddot R$ [Pa s]."""
        J_E, dJ_dR = elastic_stress_integral(R, self.R0, self.G, self.alpha)
        R2 = R * R
        mu = self.mu
        if self.gel == "kv":
            return J_E - 4.0 * mu * Rd / R, dJ_dR * Rd + 4.0 * mu * Rd * Rd / R2, 4.0 * mu
        if self.gel == "maxwell-arm":
            return J_E + arm[0], dJ_dR * Rd + self.arm_rates(R, Rd, arm)[0], 0.0
        Z, Zdot = np.sum(arm, axis=0), np.sum(self.arm_rates(R, Rd, arm), axis=0)
        s = self.LAM * mu
        J = Z / R**3 - 4.0 * s * Rd / R
        return J, Zdot / R**3 - 3.0 * Rd * Z / R**4 + 4.0 * s * Rd * Rd / R2, 4.0 * s

    def tait(self, p):
        r"""Tait liquid at pressure `p`: `(h, rho, C)`, the enthalpy $\int_{P_0}^p dp/\rho$,
        the density and the sound speed."""
        n, B, P0 = self.n_tait, self.B_tait, self.P0
        ratio = (p + B) / (P0 + B)
        h = n / (n - 1.0) * (P0 + B) / self.rho * (ratio ** ((n - 1.0) / n) - 1.0)
        rho = self.rho * ratio ** (1.0 / n)
        return h, rho, np.sqrt(n * (p + B) / rho)

    def wall_acceleration(self, t, R, Rd, p, pdot, arm=None):
        r"""Wall acceleration $\ddot R$ from Keller-Miksis (explicit form, sec. 3),
        Rayleigh-Plesset, Keller-Miksis in the Tait enthalpy, or Gilmore (1952); the gel's
        $J$, its rate and instantaneous viscosity from `stress_terms`."""
        J, J_rate, eta = self.stress_terms(R, Rd, arm)
        R2 = R * R
        p_w = p - 2.0 * self.S / R + J
        p_w_rate = pdot + 2.0 * self.S * Rd / R2 + J_rate  # at Rddot = 0
        p_f, dp_f = self.far_field(t, R)
        p_inf = self.P0 + p_f
        rho = self.rho
        if self.wall == "rp":
            return ((p_w - p_inf) / rho - 1.5 * Rd * Rd) / R
        c = self.c
        if self.wall == "km":
            num = (
                (1.0 + Rd / c) * (p_w - p_inf) / rho
                + R / (rho * c) * (p_w_rate - dp_f)
                - 1.5 * (1.0 - Rd / (3.0 * c)) * Rd * Rd
            )
            return num / ((1.0 - Rd / c) * R + eta / (rho * c))
        h_w, rho_w, C_w = self.tait(p_w)
        imr = self.convention == "imr"
        if imr:  # IMRv2: the far field's enthalpy linearised
            H, H_far_rate = h_w - p_f / rho, dp_f / rho
        else:
            h_inf, rho_inf, _ = self.tait(p_inf)
            H, H_far_rate = h_w - h_inf, dp_f / rho_inf
        if self.wall == "km-enthalpy":
            num = (
                (1.0 + Rd / c) * H
                + R / c * (p_w_rate / rho_w - H_far_rate)
                - 1.5 * (1.0 - Rd / (3.0 * c)) * Rd * Rd
            )
            return num / ((1.0 - Rd / c) * R + eta / (rho_w * c))
        # Gilmore: (1 - Rd/C) R Rdd + 1.5 (1 - Rd/3C) Rd^2 = (1 + Rd/C) H + (1 - Rd/C) R/C dH/dt
        g = 1.0 if imr else (1.0 - Rd / C_w)  # IMRv2 drops the (1 - Rd/C) on R/C dH/dt
        num = (
            (1.0 + Rd / C_w) * H
            + g * R / C_w * (p_w_rate / rho_w - H_far_rate)
            - 1.5 * (1.0 - Rd / (3.0 * C_w)) * Rd * Rd
        )
        return num / ((1.0 - Rd / C_w) * R + g * eta / (rho_w * C_w))

    # -- full SI right-hand side ----------------------------------------------------------
    def rhs_si(self, t, R, Rd, p, tau, S_arm=None):
        """SI rates `(Rdot, Rddot, pdot, taudot)` (and the memory gel's state rates, with its
        state `S_arm`, `(n_arm, ...)`).

        For the polytropic gases `p`/`tau` are ignored and `taudot` is `None`.
        """
        if self.gas == "energy":
            pdot, dtau = self.energy_rhs(R, Rd, p, tau)
        elif self.gas == "vapor-diffusion":
            pdot, dtau = self.vapor_rhs(R, Rd, p, tau)
        else:
            p = self.polytropic_pressure(R)
            pdot = -3.0 * self.k_poly * p * Rd / R
            dtau = None
        Rdd = self.wall_acceleration(t, R, Rd, p, pdot, S_arm)
        if S_arm is None:
            return Rd, Rdd, pdot, dtau
        return Rd, Rdd, pdot, dtau, self.arm_rates(R, Rd, S_arm)


class _Scaling:
    """Map between SI quantities and the integration state (raw SI when `scaled=False`).

    Scaled state: `[ln(R/R0), Rd/U, ln(p/P0), tau/(K_inf T_inf)]` with `U = sqrt(P0/rho)`
    and time in microseconds; the polytropic gases carry only the first two.
    """

    def __init__(self, model: _Model, scaled: bool):
        self.m = model
        self.scaled = scaled
        self.energy = model.gas in ("energy", "vapor-diffusion")
        n_fields = 2 if model.gas == "vapor-diffusion" else 1
        self.t_unit = _T_UNIT if scaled else 1.0
        self.U = math.sqrt(model.P0 / model.rho)
        self.tau_unit = model.K_inf * model.T_inf
        # scale of the gas unknowns: tau by K(T_inf) T_inf; the vapour mass fraction by 1
        self.extra_unit = np.concatenate([np.full(model.N, self.tau_unit), np.ones(model.N)])[
            : n_fields * model.N
        ]
        self.n_arm = model.n_arm
        self.zener = self.n_arm > 0
        # the Maxwell arm's S [Pa] in units of P0; IMRv2's Z [Pa m^3] in units of P0 R0^3
        self.arm_unit = model.P0 * (1.0 if model.gel == "maxwell-arm" else model.R0**3)
        n = (3 + n_fields * model.N if self.energy else 2) + self.n_arm
        # Typical magnitude of each integration variable (sets finite-difference increments).
        if scaled:
            self.typical = np.ones(n)
        else:
            typical = [model.R0, self.U, model.P0] + list(self.extra_unit)
            typical = typical if self.energy else typical[:2]
            self.typical = np.array(typical + [self.arm_unit] * self.n_arm)

    def to_state(self, R, Rd, p, tau, S_arm=0.0):
        """SI quantities -> integration state vector (the memory gel's state `S_arm` last)."""
        s = self._to_state(R, Rd, p, tau)
        if self.zener:
            unit = self.arm_unit if self.scaled else 1.0
            s = np.concatenate([s, np.broadcast_to(S_arm, (self.n_arm,)) / unit])
        return s

    def _to_state(self, R, Rd, p, tau):
        m = self.m
        if self.scaled:
            head = [math.log(R / m.R0), Rd / self.U]
            if self.energy:
                return np.concatenate(
                    [head, [math.log(p / m.P0)], np.asarray(tau) / self.extra_unit]
                )
            return np.array(head)
        if self.energy:
            return np.concatenate([[R, Rd, p], tau])
        return np.array([R, Rd])

    def arm(self, s):
        """The memory gel's state `(n_arm, ...)` in SI of an integration state (None:
        Kelvin-Voigt): the Maxwell arm's S [Pa], or IMRv2's Z [Pa m^3]."""
        if not self.zener:
            return None
        return s[-self.n_arm :] * (self.arm_unit if self.scaled else 1.0)

    def from_state(self, s):
        """Integration state (`(n,)` or `(n, m)`) -> `(R, Rd, p, tau)` in SI (`p, tau` None if
        polytropic; the memory gel's state: `arm`)."""
        if self.zener:
            s = s[: -self.n_arm]
        m = self.m
        if self.scaled:
            R, Rd = m.R0 * np.exp(s[0]), self.U * s[1]
            if self.energy:
                unit = self.extra_unit.reshape((-1,) + (1,) * (np.ndim(s) - 1))
                return R, Rd, m.P0 * np.exp(s[2]), s[3:] * unit
            return R, Rd, None, None
        if self.energy:
            return s[0], s[1], s[2], s[3:]
        return s[0], s[1], None, None

    def rhs(self, t_hat, s):
        """Right-hand side in integration variables (time in units of `t_unit`)."""
        R, Rd, p, tau = self.from_state(s)
        out = self.m.rhs_si(t_hat * self.t_unit, R, Rd, p, tau, self.arm(s))
        Rd, Rdd, pdot, dtau = out[:4]
        tu = self.t_unit
        if self.scaled:
            rates = [tu * Rd / R, tu * Rdd / self.U]
            if self.energy:
                unit = self.extra_unit.reshape((-1,) + (1,) * (np.ndim(dtau) - 1))
                rates += [tu * pdot / p, tu * dtau / unit]
        else:
            rates = [Rd, Rdd] + ([pdot, dtau] if self.energy else [])
        if self.zener:
            rates.append(out[4] * (tu / self.arm_unit if self.scaled else 1.0))
        return np.concatenate([np.reshape(r, (-1,) + np.shape(s)[1:]) for r in rates], axis=0)

    def jac(self, t_hat, s):
        """Forward-difference Jacobian of [`rhs`][], all columns in one vectorised call.

        The increment of column j is `sqrt(eps) * max(|s_j|, typical_j)`: with scaled
        variables the typical size is 1, so states that sit near zero (Rdot and tau at
        equilibrium) still get increments well above round-off. (scipy's own
        finite differences key the increment on `atol`, which for such states gives
        noisy columns and, with some rtol/atol pairs, Newton failures and tiny steps.)
        """
        n = s.size
        d = np.sqrt(np.finfo(float).eps) * np.maximum(np.abs(s), self.typical)
        d = (s + d) - s  # exactly representable increments
        S = np.empty((n, n + 1))
        S[:] = s[:, None]
        S[np.arange(n), np.arange(1, n + 1)] += d
        F = self.rhs(t_hat, S)
        return (F[:, 1:] - F[:, :1]) / d


# --------------------------------------------------------------------------------------
# Public entry point
# --------------------------------------------------------------------------------------


def solve_reference(
    t_end,
    *,
    gas="energy",
    n_points=25,
    wall="km",
    convention="advanced",
    forcing="histotripsy",
    method="Radau",
    rtol=1e-10,
    atol=1e-12,
    t_eval=None,
    scaled=True,
    R_init=None,
    jac="internal",
    pressure_rate="air-mass",
    gel=None,
    **params,
):
    r"""Integrate the single-bubble model of `docs/model.md` with `scipy.integrate.solve_ivp`.

    The bubble starts at rest in equilibrium: $R = R_0$, $\dot R = 0$,
    $p_b = P_0 + 2S/R_0$, $T = T_\infty$. The run is split at the end of the pulse;
    on the first segment the step is capped at 0.05 us so the pulse cannot be skipped.

    **Arguments:**

    - `t_end`: final time [s].
    - `gas`: `"energy"` (homobaric gas with resolved heat conduction), `"polytropic"`
      ($p_b = p_{b0}(R_0/R)^{3\kappa}$), `"isothermal"` (exponent 3), or
      `"vapor-diffusion"` (air and water vapour with heat conduction and vapour diffusion,
      saturated vapour `pv` at the wall; `docs/mass_transfer.md`; its state holds
      $\tau_j$ then $k_j$, and the result's `k` the vapour mass fractions).
    - `n_points`: number of unknown gas-temperature nodes $N$ (energy gas only, $\ge 3$).
    - `wall`: `"km"` (Keller-Miksis), `"rp"` (Rayleigh-Plesset, forcing at time $t$),
      `"km-enthalpy"` (Keller-Miksis in the Tait liquid's enthalpy $H$, constant $c$) or
      `"gilmore"` (Gilmore 1952: $C$ the Tait sound speed at the wall, forcing at $t$);
      the Tait constants `n_tait`, `B_tait`.
    - `convention`: Keller-Miksis forcing convention, `"advanced"` ($p_f(t + R/c)$) or
      `"imr"` ($p_f(t)$ plus the $-(R/\rho c)\,\dot p_f$ term). Ignored for `"rp"`. For
      the enthalpy walls `"imr"` is IMRv2's form: the far field's enthalpy $p_f/\rho$, and
      Gilmore without the $(1 - \dot R/C)$ on $(R/C)\dot H$.
    - `gel`: `None` (default: `"maxwell-arm"` when `lam > 0`, else `"kv"`), `"kv"`,
      `"maxwell-arm"`, `"sls"` or `"oldroyd-b"` (the laws in `DEFAULTS`; their state
      starts at zero).
    - `forcing`: `"histotripsy"` or `"none"`.
    - `method`: any implicit `solve_ivp` method (`"Radau"`, `"BDF"`, `"LSODA"`).
    - `rtol`, `atol`: tolerances, applied to the integration variables (scaled
      variables are O(1); see the module docstring).
    - `t_eval`: output times [s]; default 2001 equispaced points on `[0, t_end]`.
    - `scaled`: integrate in the log/dimensionless variables (default) or in raw SI.
    - `R_init`: optional initial radius [m] (default `R0`). `R0` stays the stress-free
      radius and $p_{b0}$ the equilibrium pressure at `R0`; the polytropic law is
      unchanged and the energy gas starts at $p_{b0}(R_0/R_\mathrm{init})^3$ (isothermal
      compression at $T_\infty$).
    - `jac`: `"internal"` (default: vectorised forward differences with increments set
      by the variables' typical size, see `_Scaling.jac`) or `"scipy"` (solve_ivp's own
      finite differences; kept for comparison, it is fragile near equilibrium).
    - `pressure_rate`: vapour diffusion gas only: `"air-mass"` (default) or `"wall-flux"`,
      how the bubble pressure rate is found (`docs/mass_transfer.md`).
    - `**params`: physical parameters overriding [`DEFAULTS`][].

    **Returns:** a dict with arrays `t, R, Rdot, p_b` (at `t_eval`), `T`
    (`(n_t, n_points)` node temperatures, or `None` for the polytropic gases), `S_arm` (the
    Maxwell arm's stress integral [Pa]; for the SLS its $Z$ [Pa m^3]; `None` otherwise),
    `arm` (`(n_t, n_arm)`: the memory gel's state in SI, or `None`), the
    scalars `R_max, t_Rmax, t_collapse` (first local minimum of R after `R_max`, NaN if
    none), and the solver statistics `nfev, njev, nsteps, wall_time, success, message`
    (plus `cpu_time`, the process time of the integration, less sensitive to machine
    load than `wall_time`). `nfev` excludes the Jacobian evaluations when `jac="internal"`
    (each of those is one vectorised call on `n + 1` states).
    Output past a failure point is NaN and `success` is `False`.
    """
    unknown = set(params) - set(DEFAULTS)
    if unknown:
        raise TypeError(f"unknown parameter(s): {sorted(unknown)}")
    for name, val, allowed in (
        ("gas", gas, _GASES),
        ("wall", wall, _WALLS),
        ("convention", convention, _CONVENTIONS),
        ("forcing", forcing, _FORCINGS),
        ("pressure_rate", pressure_rate, _PRESSURE_RATES),
        ("gel", gel, _GELS + (None,)),
    ):
        if val not in allowed:
            raise ValueError(f"{name} must be one of {allowed}, got {val!r}")
    if gas in ("energy", "vapor-diffusion") and n_points < 3:
        raise ValueError("n_points must be >= 3")
    if t_end <= 0:
        raise ValueError("t_end must be positive")

    p = dict(DEFAULTS)
    p.update(params)
    if gel is None:
        gel = "maxwell-arm" if p["lam"] > 0 else "kv"
    if gel != "kv" and not p["lam"] > 0:
        raise ValueError(f"gel={gel!r} needs a relaxation time lam > 0")
    model = _Model(gas, n_points, wall, convention, forcing, p, pressure_rate, gel)
    sc = _Scaling(model, scaled)

    R_start = model.R0 if R_init is None else float(R_init)
    p_start = model.p_b0 * (model.R0 / R_start) ** 3
    extra0 = np.zeros(model.N)
    if gas == "vapor-diffusion":
        # gas expanded isothermally from R0, plus the vapour; vapour in equilibrium with the wall
        p_start += model.pv
        extra0 = np.concatenate([extra0, np.full(model.N, model.wall_fraction(p_start))])
    s0 = sc.to_state(R_start, 0.0, p_start, extra0)

    t_eval = np.linspace(0.0, t_end, 2001) if t_eval is None else np.asarray(t_eval, dtype=float)
    tu = sc.t_unit
    t_end_hat = t_end / tu
    t_split = min(model.pulse_end, t_end) / tu
    segments = []
    if t_split > 0.0:
        segments.append((0.0, t_split, _PULSE_MAX_STEP / tu))
    if t_split < t_end_hat:
        segments.append((t_split, t_end_hat, np.inf))

    def event_max(_t, s):
        return s[1]

    event_max.direction = -1.0

    def event_min(_t, s):
        return s[1]

    event_min.direction = 1.0

    if jac not in ("internal", "scipy"):
        raise ValueError(f"jac must be 'internal' or 'scipy', got {jac!r}")
    options = {"jac": sc.jac} if jac == "internal" and method in ("Radau", "BDF", "LSODA") else {}

    sols = []
    nfev = njev = nsteps = 0
    success, message = True, "The solver successfully reached the end of the integration interval."
    tic, cpu_tic = time.perf_counter(), time.process_time()
    s = s0
    for t_a, t_b, max_step in segments:
        sol = solve_ivp(
            sc.rhs,
            (t_a, t_b),
            s,
            method=method,
            rtol=rtol,
            atol=atol,
            max_step=max_step,
            dense_output=True,
            events=(event_max, event_min),
            **options,
        )
        sols.append(sol)
        nfev += sol.nfev
        njev += sol.njev
        nsteps += len(sol.t) - 1
        if not sol.success or not np.all(np.isfinite(sol.y[:, -1])):
            success = False
            message = f"solve_ivp failed at t = {sol.t[-1] * tu:.6e} s: {sol.message}"
            break
        s = sol.y[:, -1]
    wall_time = time.perf_counter() - tic
    cpu_time = time.process_time() - cpu_tic

    # ---- dense output at t_eval ----
    n_state = len(s0)
    S_eval = np.full((n_state, len(t_eval)), np.nan)
    t_eval_hat = t_eval / tu
    for k, sol in enumerate(sols):
        t_a, t_b = sol.t[0], sol.t[-1]
        last = k == len(sols) - 1
        mask = (t_eval_hat >= t_a) & ((t_eval_hat <= t_b) if last else (t_eval_hat < t_b))
        if np.any(mask) and sol.sol is not None:
            S_eval[:, mask] = sol.sol(t_eval_hat[mask])
    R, Rd, p_b, tau = sc.from_state(S_eval)
    k = None
    if gas == "energy":
        T = temperature_from_kirchhoff(tau, model.A, model.B, model.T_inf).T
    elif gas == "vapor-diffusion":
        T = temperature_from_kirchhoff(tau[: model.N], model.A, model.B, model.T_inf).T
        k = tau[model.N :].T
    else:
        p_b = model.polytropic_pressure(R)
        T = None
    S_arm = sc.arm(S_eval)

    # ---- extrema from events (exact roots of Rdot on the dense output) ----
    cand_t = [sol.t for sol in sols] + [sol.t_events[0] for sol in sols]
    cand_s = [sol.y for sol in sols] + [
        sol.y_events[0].T if len(sol.t_events[0]) else np.empty((n_state, 0)) for sol in sols
    ]
    all_t = np.concatenate(cand_t)
    all_R = sc.from_state(np.concatenate(cand_s, axis=1))[0]
    i_max = int(np.nanargmax(all_R))
    R_max, t_Rmax = float(all_R[i_max]), float(all_t[i_max] * tu)
    t_min = np.concatenate([sol.t_events[1] for sol in sols]) * tu
    later = t_min[t_min > t_Rmax]
    t_collapse = float(later[0]) if later.size else math.nan

    return dict(
        t=t_eval,
        R=np.asarray(R),
        Rdot=np.asarray(Rd),
        p_b=np.asarray(p_b),
        T=T,
        k=k,
        S_arm=None if S_arm is None or sc.n_arm != 1 else np.asarray(S_arm[0]),
        arm=None if S_arm is None else np.asarray(S_arm).T,
        R_max=R_max,
        t_Rmax=t_Rmax,
        t_collapse=t_collapse,
        nfev=int(nfev),
        njev=int(njev),
        nsteps=int(nsteps),
        wall_time=wall_time,
        cpu_time=cpu_time,
        success=bool(success),
        message=message,
    )
