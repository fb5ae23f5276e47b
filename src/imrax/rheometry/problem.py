"""The problem type of the inversion engine: several records, one model
([`imrax.rheometry.joint.JointMisfit`][]; a single record is the case $K = 1$)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .losses import Misfit

__all__ = ["JointMisfit"]


class JointMisfit(eqx.Module):
    """Several records, one model: the stacked per-record misfits and the parameter split.

    Build one with [`imrax.rheometry.joint.make_joint_misfit`][].

    **Fields:**

    - `stacked`: the per-record [`imrax.rheometry.Misfit`][]s stacked along a leading axis
      of length `n_records` (each fits `shared + local`, in that order).
    - `shared`: names of the parameters common to all records.
    - `local`: names of the per-record parameters.
    - `names`: the records' names (static).
    - `n_records`: $K$.
    """

    stacked: Misfit
    shared: tuple[str, ...] = eqx.field(static=True)
    local: tuple[str, ...] = eqx.field(static=True)
    names: tuple[str, ...] = eqx.field(static=True)
    n_records: int = eqx.field(static=True)

    @property
    def n_params(self) -> int:
        """$P = s + K l$."""
        return len(self.shared) + self.n_records * len(self.local)

    @property
    def n_frames(self) -> int:
        """Frames with a positive weight, all records together."""
        return int(np.count_nonzero(np.asarray(self.stacked.weights) > 0))

    def record(self, k: int) -> Misfit:
        """The misfit of record `k` alone (fits `shared + local`)."""
        return jax.tree_util.tree_map(lambda x: x[k], self.stacked)

    def split(self, z):
        """`(z_shared (s,), z_local (K, l))` of a full vector `z` of shape `(P,)`."""
        s = len(self.shared)
        return z[:s], jnp.reshape(z[s:], (self.n_records, len(self.local)))

    def per_record(self, z):
        """The per-record unconstrained vectors, shape `(K, s + l)`."""
        zs, zl = self.split(z)
        return jnp.concatenate([jnp.broadcast_to(zs, (self.n_records, zs.shape[0])), zl], axis=1)

    def full_names(self) -> list[tuple[str, int | None]]:
        """`(name, record index or None)` for each entry of the full vector `z`."""
        out: list[tuple[str, int | None]] = [(n, None) for n in self.shared]
        for k in range(self.n_records):
            out += [(n, k) for n in self.local]
        return out

    def transform(self, name: str, k: int | None):
        """The transform of parameter `name` (of record `k`; for a shared one any)."""
        m = self.record(0 if k is None else k)
        return m.space.transforms[m.space.index(name)]
