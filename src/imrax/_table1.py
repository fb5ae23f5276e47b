"""Table I of Mancia et al. (2021) as plain data (no jax import: the CLI lists it)."""

#: (gel, model) -> (G [Pa], alpha, mu [Pa s], R0 [m]).
TABLE_I = {
    ("agarose-0.3", "nh"): (9.1e3, 0.0, 0.077, 0.25e-6),
    ("agarose-0.3", "qlkv"): (0.44e3, 0.015, 0.079, 0.21e-6),
    ("agarose-1.0", "nh"): (31e3, 0.0, 0.15, 1.3e-6),
    ("agarose-1.0", "qlkv"): (7.5e3, 0.028, 0.15, 1.3e-6),
}

PRESETS = tuple(f"{g}-{m}" for g, m in TABLE_I)
