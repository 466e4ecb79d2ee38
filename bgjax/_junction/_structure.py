"""Junction structures as pure data (seed 4.13–4.14) and the vehicle's global structure.

A junction structure relates, port by port, one power variable that enters it (`x`) to the
conjugate one that it returns (`y = S x`), with the sign chosen so that `x_i · y_i` is the
power delivered *into* the structure at port `i`. Power conservation is then exactly the
skew-symmetry of `S`: `xᵀ S x = 0` for every `x`.

For a ride model with the storages in integral causality the ports are, in order:

| kind | x (enters) | y (returned) |
|---|---|---|
| `I` inertias | velocities `q̇` | `−ṗ = Tᵀ(e_C + e_R) − E F` |
| `Se` force sources | forces `F` | `Eᵀ q̇` |
| `C` springs | spring forces `e_C` | `−δ̇ = −T q̇ + T_road ż0` |
| `R` dampers | damper forces `e_R` | `−δ̇` (a damper sits in parallel with its spring) |
| `Sf` road velocity sources | `ż0` | `−T_roadᵀ (e_C + e_R)` |

so the whole structure is fixed by the transformer moduli `T`, `T_road` and `E`, which come
from the mechanisms' `A_m` and the 0/1 junctions of the vehicle (see
[`bgjax.couple_modules`][]).
"""

from collections.abc import Sequence

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._types import Array, ArrayLike, Float, as_float
from ._mechanism import power_residual

__all__ = ["JunctionStructure", "PORT_KINDS"]

PORT_KINDS = ("I", "Se", "C", "R", "Sf")
"""Port kinds, in the order a ride model's structure lists them."""


class JunctionStructure(eqx.Module):
    """A power-conserving junction structure with named ports.

    - `matrix`: the skew-symmetric structure matrix `S`, `y = S x`.
    - `port_names`, `port_kinds` (static): one entry per row of `S`; kinds from
      [`PORT_KINDS`][] or `"port"` for an inter-module power port.

    Build a ride model's structure with [`JunctionStructure.from_transformers`][]; a single
    mechanism's with [`bgjax.mechanism_junction_structure`][].
    """

    matrix: Float[Array, "n n"] = eqx.field(converter=as_float)
    port_names: tuple[str, ...] = eqx.field(static=True, converter=tuple)
    port_kinds: tuple[str, ...] = eqx.field(static=True, converter=tuple)

    def __check_init__(self):
        n = len(self.port_names)
        if self.matrix.shape != (n, n):
            raise ValueError(
                f"structure matrix must be {n}x{n} for {n} ports, got {self.matrix.shape}"
            )
        if len(self.port_kinds) != n:
            raise ValueError("one kind per port is needed")
        if len(set(self.port_names)) != n:
            raise ValueError(f"port names must be unique: {self.port_names}")
        bad = [k for k in self.port_kinds if k not in PORT_KINDS + ("port",)]
        if bad:
            raise ValueError(f"unknown port kinds {bad}; known: {PORT_KINDS + ('port',)}")

    @classmethod
    def from_transformers(
        cls,
        transformer: ArrayLike,
        road_transformer: ArrayLike,
        force_input: ArrayLike,
        *,
        coordinates: Sequence[str],
        elements: Sequence[str],
        road_inputs: Sequence[str],
        force_inputs: Sequence[str],
    ) -> "JunctionStructure":
        """The ride-model structure of the table above from `T (n_e, n_q)`,
        `T_road (n_e, n_r)` and `E (n_q, n_f)`. Each element is a spring (C port) and a
        damper (R port) sharing one deflection rate."""
        t = as_float(transformer)
        tr = as_float(road_transformer)
        e = as_float(force_input)
        n_e, n_q = t.shape
        n_r, n_f = tr.shape[1], e.shape[1]
        if tr.shape[0] != n_e or e.shape[0] != n_q:
            raise ValueError(
                f"inconsistent transformer shapes: T {t.shape}, T_road {tr.shape}, E {e.shape}"
            )
        sizes = dict(coordinates=n_q, elements=n_e, road_inputs=n_r, force_inputs=n_f)
        names = dict(
            coordinates=coordinates,
            elements=elements,
            road_inputs=road_inputs,
            force_inputs=force_inputs,
        )
        for key, n in sizes.items():
            if len(names[key]) != n:
                raise ValueError(f"{key}: {len(names[key])} names for {n} entries")
        z = jnp.zeros
        rows = [
            # x = [q̇, F, e_C, e_R, ż0]
            [z((n_q, n_q)), -e, t.T, t.T, z((n_q, n_r))],  # I
            [e.T, z((n_f, n_f)), z((n_f, n_e)), z((n_f, n_e)), z((n_f, n_r))],  # Se
            [-t, z((n_e, n_f)), z((n_e, n_e)), z((n_e, n_e)), tr],  # C
            [-t, z((n_e, n_f)), z((n_e, n_e)), z((n_e, n_e)), tr],  # R
            [z((n_r, n_q)), z((n_r, n_f)), -tr.T, -tr.T, z((n_r, n_r))],  # Sf
        ]
        port_names = (
            [f"I:{c}" for c in coordinates]
            + [f"Se:{f}" for f in force_inputs]
            + [f"C:{el}" for el in elements]
            + [f"R:{el}" for el in elements]
            + [f"Sf:{r}" for r in road_inputs]
        )
        kinds = ["I"] * n_q + ["Se"] * n_f + ["C"] * n_e + ["R"] * n_e + ["Sf"] * n_r
        return cls(jnp.block(rows), port_names, kinds)

    def ports(self, kind: str) -> np.ndarray:
        """Static indices of the ports of one kind."""
        if kind not in PORT_KINDS + ("port",):
            raise ValueError(f"unknown port kind {kind!r}")
        return np.array([i for i, k in enumerate(self.port_kinds) if k == kind], dtype=int)

    def block(self, row_kind: str, col_kind: str) -> Float[Array, "a b"]:
        """The sub-matrix of `S` from the `col_kind` ports' x to the `row_kind` ports' y."""
        return self.matrix[np.ix_(self.ports(row_kind), self.ports(col_kind))]

    def transformers(self) -> tuple[Array, Array, Array]:
        """Read `(T, T_road, E)` back off the structure (the inverse of `from_transformers`)."""
        return -self.block("C", "I"), self.block("C", "Sf"), -self.block("I", "Se")

    def power_residual(self, port_vector: ArrayLike) -> Float[Array, "..."]:
        """Net power `xᵀ S x` delivered into the structure: zero for a valid structure."""
        return power_residual(self.matrix, port_vector)

    def skew_defect(self) -> Float[Array, ""]:
        """`max |S + Sᵀ|`: zero exactly when the structure conserves power."""
        return jnp.max(jnp.abs(self.matrix + self.matrix.T))
