"""Make docs/figs/table1_radius.png: R(t) of the four Table I cases (used by the README).

Run: python docs/make_readme_figure.py [--out docs/figs/table1_radius.png]
"""

import argparse

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import imrax


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="docs/figs/table1_radius.png")
    args = ap.parse_args()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    styles = {"nh": "--", "qlkv": "-"}
    colors = {"agarose-0.3": "tab:blue", "agarose-1.0": "tab:red"}
    for name in imrax.presets.PRESETS:
        gel, model = name.rsplit("-", 1)
        tr = imrax.simulate(imrax.preset(name), 40e-6, throw=True)
        t, R = np.asarray(tr.t) * 1e6, np.asarray(tr.R) * 1e6
        label = f"{gel.replace('agarose-', '')} % agarose, {model.upper()}"
        for ax in (ax1, ax2):
            ax.plot(t, R, styles[model], color=colors[gel], label=label, lw=1.5)
    ax1.set(xlabel="t (us)", ylabel="R (um)", title="Bubble radius, Table I cases")
    ax2.set(xlabel="t (us)", ylabel="R (um)", yscale="log", title="Same, log scale")
    ax1.legend(frameon=False)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    fig.savefig(args.out, dpi=150)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
