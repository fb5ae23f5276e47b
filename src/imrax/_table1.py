"""Table I of Mancia et al. (2021) and the named laser scenes, as plain data (no jax import:
the CLI lists them)."""

#: (gel, model) -> (G [Pa], alpha, mu [Pa s], R0 [m]).
TABLE_I = {
    ("agarose-0.3", "nh"): (9.1e3, 0.0, 0.077, 0.25e-6),
    ("agarose-0.3", "qlkv"): (0.44e3, 0.015, 0.079, 0.21e-6),
    ("agarose-1.0", "nh"): (31e3, 0.0, 0.15, 1.3e-6),
    ("agarose-1.0", "qlkv"): (7.5e3, 0.028, 0.15, 1.3e-6),
}

PRESETS = tuple(f"{g}-{m}" for g, m in TABLE_I)

#: Named laser scenes: gel model and `(G [Pa], alpha, mu [Pa s], R_max [m], R_eq [m])`.
#: The values are the NH fit of `inference/real_estrada_stiffpa.py` to the stiff-PA record
#: `PAstiff_xy002` of Estrada et al. (2018) (energy-equation gas with 10 points, no
#: vapour), rounded: a representative polyacrylamide LIC experiment, not a material
#: standard (G is poorly determined by that record: 1.8 +- 1.8 kPa). The QLKV scene uses
#: the same values with a small alpha = 0.01 (the record does not determine alpha; its
#: QLKV fit prefers alpha slightly below 0).
LASER_PRESETS = {
    "laser-pa": ("nh", 1.8e3, 0.0, 0.12, 390e-6, 68e-6),
    "laser-pa-nh": ("nh", 1.8e3, 0.0, 0.12, 390e-6, 68e-6),
    "laser-pa-qlkv": ("qlkv", 1.8e3, 0.01, 0.12, 390e-6, 68e-6),
}
