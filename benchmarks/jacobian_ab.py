"""A/B of Rodas5P's step Jacobian: coloured (sparse, the default in `imrax.simulate`) against
dense, and the frozen step Jacobian, on the gradient scene of `run.py` (0.3 % QLKV gel,
energy gas N = 25, 0..40 us, rtol = atol = 1e-7, 201 save times).

For each variant, in alternating rounds: warm solve, reverse-mode gradient of a least-squares
loss in (G, alpha, mu, R0) with every step stored, and the forward-mode Jacobian of R(t),
as best-of-`--repeats` CPU times; prints one JSON object. The variants' gradients are also
compared (sparse and dense agree to within the solver tolerance: roundoff in J moves
the accepted steps).

Run: `python benchmarks/jacobian_ab.py [--rounds 3] [--repeats 6] [--json OUT]`. For stable
numbers on a small machine pin it to one idle core with XLA's threads off:
`XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" taskset -c 1 ...`.
"""

import argparse
import json
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import imrax  # noqa: E402

VARIANTS = {
    "sparse": dict(),
    "dense": dict(sparsity="dense"),
    "frozen-sparse": dict(differentiate_jacobian=False),
}


def build(kw):
    solver = imrax.Rodas5P(**kw)
    b = imrax.preset("agarose-0.3-qlkv")
    th0 = jnp.array(
        [float(b.gel.shear_modulus), float(b.gel.stiffening), float(b.gel.viscosity), float(b.R0)]
    )

    def R_of(u, adjoint=None):
        th = u * th0
        bb = imrax.with_parameters(
            b, shear_modulus=th[0], stiffening=th[1], viscosity=th[2], R0=th[3]
        )
        return (
            imrax.simulate(
                bb,
                40e-6,
                n_save=201,
                solver=solver,
                rtol=1e-7,
                atol=1e-7,
                adjoint=adjoint,
                max_steps=16_384,
            ).R
            / th0[3]
        )

    target = jax.lax.stop_gradient(R_of(jnp.ones(4) * 1.05))
    ck = diffrax.RecursiveCheckpointAdjoint(checkpoints=16_384)
    return dict(
        solve=jax.jit(R_of),
        grad=jax.jit(jax.grad(lambda u: jnp.mean((R_of(u, adjoint=ck) - target) ** 2))),
        jacfwd=jax.jit(jax.jacfwd(lambda u: R_of(u, adjoint=diffrax.ForwardMode()))),
    )


def best_cpu(fn, repeats):
    out = jax.block_until_ready(fn())
    best = np.inf
    for _ in range(repeats):
        c = time.process_time()
        out = jax.block_until_ready(fn())
        best = min(best, time.process_time() - c)
    return out, best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=6)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    u0 = jnp.ones(4)
    fns = {k: build(kw) for k, kw in VARIANTS.items()}
    rows = {k: {"solve": [], "grad": [], "jacfwd": []} for k in VARIANTS}
    grads = {}
    for _ in range(args.rounds):
        for k, f in fns.items():
            for what in ("solve", "grad", "jacfwd"):
                out, t = best_cpu(lambda: f[what](u0), args.repeats)
                rows[k][what].append(t)
                if what == "grad":
                    grads[k] = np.asarray(out)
    summary = {}
    for k, r in rows.items():
        s, g, j = (float(np.min(r[w])) for w in ("solve", "grad", "jacfwd"))
        summary[k] = dict(
            solve_cpu=s,
            grad_cpu=g,
            jacfwd_cpu=j,
            grad_ratio=g / s,
            jacfwd_ratio=j / s,
            all_rounds=r,
        )
    report = dict(
        variants={k: str(imrax.Rodas5P(**kw)) for k, kw in VARIANTS.items()},
        xla_flags=os.environ.get("XLA_FLAGS", ""),
        cpu_affinity=sorted(os.sched_getaffinity(0)),
        load_average=os.getloadavg(),
        timing=f"best CPU time over {args.rounds} rounds x {args.repeats} repeats",
        results=summary,
        sparse_vs_dense_gradient_rel_diff=float(
            np.max(np.abs(grads["sparse"] - grads["dense"])) / np.max(np.abs(grads["dense"]))
        ),
        grad_sparse_over_dense=summary["sparse"]["grad_cpu"] / summary["dense"]["grad_cpu"],
        jacfwd_sparse_over_dense=summary["sparse"]["jacfwd_cpu"] / summary["dense"]["jacfwd_cpu"],
        solve_sparse_over_dense=summary["sparse"]["solve_cpu"] / summary["dense"]["solve_cpu"],
    )
    text = json.dumps(report, indent=1)
    if args.json:
        with open(args.json, "w") as fh:
            fh.write(text)
    print(text)


if __name__ == "__main__":
    main()
