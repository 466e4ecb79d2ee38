"""Systematic elimination of kinematic algebraic loops by variable names (seed 4.21–4.36).

Each body relates its output velocities to its input velocities, `outputs_b = Φ_b · inputs_b`.
When a body's input is another body's output the bodies form an algebraic loop. Ordering the
global vector as [independent | intermediate | output] variables, with selection matrices
`X_E` (body inputs from the global vector) and `X_S` (non-independent variables from the body
outputs), `Y = X_S Φ_m X_E = [Y_I  Y_D]` and `(I − Y_D) w = Y_I v_ind`, so

    Ψ = (I − Y_D)⁻¹ Y_I = [Ψ_Int ; A_m].

The names are resolved once, when a `LoopElimination` is built; evaluating it at a pose is a
pure function of arrays (jit, vmap and grad all apply).
"""

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._types import Array, Float

__all__ = ["Body", "LoopElimination", "LoopSolution"]


class Body(NamedTuple):
    """One body of a mechanism: `outputs = matrix(pose) @ inputs`.

    - `name`: used in error messages.
    - `inputs`, `outputs`: the velocity variables' names, in the order of `matrix`'s columns/rows.
    - `matrix`: `pose -> Φ_b`, shape `(len(outputs), len(inputs))`.
    """

    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    matrix: Callable[[Any], Float[Array, "n_out n_in"]]


class LoopSolution(eqx.Module):
    """The result of a loop elimination at one pose.

    - `psi`: `Ψ = (I − Y_D)⁻¹ Y_I`, all non-independent variables from the independent ones.
    - `psi_intermediate`: `Ψ_Int` (4.35), the intermediate rows of `Ψ`.
    - `kinematic_matrix`: `A_m` (4.36), the output rows of `Ψ`.
    - `y_independent`, `y_dependent`: `Y_I` and `Y_D` (4.30).
    - `reciprocal_condition`: smallest over largest singular value of `I − Y_D`.
    """

    psi: Float[Array, "n_dep n_ind"]
    psi_intermediate: Float[Array, "n_int n_ind"]
    kinematic_matrix: Float[Array, "n_out n_ind"]
    y_independent: Float[Array, "n_dep n_ind"]
    y_dependent: Float[Array, "n_dep n_dep"]
    reciprocal_condition: Float[Array, ""]


def _unique(names: Sequence[str], what: str) -> tuple[str, ...]:
    if isinstance(names, str):
        raise ValueError(f"{what} must be a sequence of names, not the single string {names!r}")
    names = tuple(names)
    seen = set()
    for n in names:
        if n in seen:
            raise ValueError(f"{what}: variable {n!r} is listed twice")
        seen.add(n)
    return names


def _nilpotent_order(bodies: tuple[Body, ...], dependent: tuple[str, ...]) -> int | None:
    """The least `k` with `Y_D^k = 0` for every pose, from the names alone, or `None` where the
    bodies form an algebraic loop (a dependent variable that reaches itself).

    `Y_D[j, i]` can be non-zero only where the body producing dependent variable `j` takes
    dependent variable `i` as an input; that pattern is nilpotent exactly when the bodies'
    data flow is acyclic, and then `(I − Y_D) w = Y_I v` is solved by substitution."""
    producer = {o: b for b in bodies for o in b.outputs}
    index = {d: i for i, d in enumerate(dependent)}
    pattern = np.zeros((len(dependent), len(dependent)), dtype=np.int64)
    for j, d in enumerate(dependent):
        for name in producer[d].inputs:
            if name in index:
                pattern[j, index[name]] = 1
    power, order = pattern, 1
    while power.any():
        if order > len(dependent):
            return None
        power, order = np.minimum(power @ pattern, 1), order + 1
    return order


class LoopElimination(eqx.Module):
    """A mechanism's topology, resolved once: bodies and the global variable ordering.

    **Arguments:**

    - `bodies`: the [`Body`][] list.
    - `independent`: the independent input velocities (the mechanism's inputs, `v_E,m`).
    - `intermediate`: variables that are both a body's output and another body's input and
      are not wanted as mechanism outputs.
    - `outputs`: the mechanism's output velocities (`v_S,m`), the rows of `A_m`.

    Inconsistent names are `ValueError`s here, at build time: a body input that no body produces
    and that is not independent, a variable produced twice, a produced variable that is declared
    independent or is neither intermediate nor output, a listed variable that nothing produces.

    Where no body's output feeds back into its own inputs (the swing axle), `Y_D` is nilpotent,
    which the names tell at build time, and `(I − Y_D)⁻¹ Y_I` is summed exactly as
    `Σ Y_D^m Y_I` instead of factorised (the same matrix, without LAPACK calls per pose).

    Calling it with a pose evaluates every `Φ_b(pose)` and returns a [`LoopSolution`][]. With
    `check=True` (default) a singular or badly conditioned `I − Y_D` (reciprocal condition below
    `rcond_min`) raises an error at run time instead of returning inf/NaN.
    """

    bodies: tuple[Body, ...] = eqx.field(static=True)
    independent: tuple[str, ...] = eqx.field(static=True)
    intermediate: tuple[str, ...] = eqx.field(static=True)
    outputs: tuple[str, ...] = eqx.field(static=True)
    # Index arrays standing for the 0/1 selection matrices X_E and X_S (kept as tuples so the
    # module stays hashable as static data).
    _input_index: tuple[int, ...] = eqx.field(static=True)
    _output_index: tuple[int, ...] = eqx.field(static=True)
    # k with Y_D^k = 0 where no body's output feeds back into its own inputs, else None.
    _nilpotent_order: int | None = eqx.field(static=True)

    def __init__(
        self,
        bodies: Sequence[Body],
        independent: Sequence[str],
        intermediate: Sequence[str],
        outputs: Sequence[str],
    ):
        bodies = tuple(Body(b.name, tuple(b.inputs), tuple(b.outputs), b.matrix) for b in bodies)
        if not bodies:
            raise ValueError("a mechanism needs at least one body")
        independent = _unique(independent, "independent")
        intermediate = _unique(intermediate, "intermediate")
        outputs = _unique(outputs, "outputs")
        global_names = independent + intermediate + outputs
        _unique(global_names, "independent + intermediate + outputs (the global vector)")
        if not outputs:
            raise ValueError("a mechanism needs at least one output")
        if not independent:
            raise ValueError("a mechanism needs at least one independent input")

        producer: dict[str, str] = {}
        stacked_outputs: list[str] = []
        for b in bodies:
            _unique(b.inputs, f"inputs of body {b.name!r}")
            _unique(b.outputs, f"outputs of body {b.name!r}")
            for o in b.outputs:
                if o in producer:
                    raise ValueError(
                        f"variable {o!r} is produced twice, by bodies {producer[o]!r} and "
                        f"{b.name!r}"
                    )
                if o in independent:
                    raise ValueError(
                        f"variable {o!r} is produced by body {b.name!r} but is declared independent"
                    )
                if o not in global_names:
                    raise ValueError(
                        f"variable {o!r} produced by body {b.name!r} is neither intermediate nor "
                        "output; list it in one of them"
                    )
                producer[o] = b.name
                stacked_outputs.append(o)
        for b in bodies:
            for i in b.inputs:
                if i not in global_names:
                    raise ValueError(
                        f"input {i!r} of body {b.name!r} is produced by no body and is not "
                        "independent"
                    )
        dependent = intermediate + outputs
        missing = [d for d in dependent if d not in producer]
        if missing:
            raise ValueError(f"variables {missing} are listed but no body produces them")
        assert len(stacked_outputs) == len(dependent)

        self.bodies = bodies
        self.independent = independent
        self.intermediate = intermediate
        self.outputs = outputs
        # X_E: row k picks global variable _input_index[k] for the k-th stacked body input.
        self._input_index = tuple(global_names.index(i) for b in bodies for i in b.inputs)
        # X_S: dependent variable j is the _output_index[j]-th stacked body output.
        self._output_index = tuple(stacked_outputs.index(d) for d in dependent)
        self._nilpotent_order = _nilpotent_order(bodies, dependent)

    @property
    def selection_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """`(X_E, X_S)` (4.25, 4.27) as explicit 0/1 matrices, for inspection."""
        n_global = len(self.independent) + len(self.intermediate) + len(self.outputs)
        x_e = np.zeros((len(self._input_index), n_global))
        x_e[np.arange(len(self._input_index)), self._input_index] = 1.0
        x_s = np.zeros((len(self._output_index), len(self._output_index)))
        x_s[np.arange(len(self._output_index)), self._output_index] = 1.0
        return x_e, x_s

    def body_matrix(self, pose) -> Float[Array, "n_body_out n_body_in"]:
        """`Φ_m`: the block-diagonal stack of the body matrices at `pose` (4.23)."""
        blocks = []
        for b in self.bodies:
            phi = jnp.asarray(b.matrix(pose))
            if phi.shape != (len(b.outputs), len(b.inputs)):
                raise ValueError(
                    f"body {b.name!r}: matrix has shape {phi.shape}, expected "
                    f"{(len(b.outputs), len(b.inputs))} (outputs x inputs)"
                )
            blocks.append(phi)
        return jax.scipy.linalg.block_diag(*blocks)

    def __call__(
        self,
        pose,
        *,
        check: bool = True,
        rcond_min: float = 1e-9,
        inputs: Sequence[str] | None = None,
    ) -> LoopSolution:
        """**Arguments:** `pose` for the bodies' matrices; `check` and `rcond_min` as above;
        `inputs`: independent variables whose columns of `Ψ` (and `A_m`, `Y_I`) to compute,
        in that order (default all). Columns are independent of each other,
        `Ψ e_j = (I − Y_D)⁻¹ Y_I e_j`, so fewer of them is the same numbers for less work."""
        phi = self.body_matrix(pose)
        # Y = X_S Φ_m X_E, written with the index arrays instead of 0/1 products.
        y = phi[np.asarray(self._output_index)]
        y_global = jnp.zeros((y.shape[0], len(self.independent) + y.shape[0]), y.dtype)
        y_global = y_global.at[:, np.asarray(self._input_index)].add(y)
        n_ind = len(self.independent)
        y_i, y_d = y_global[:, :n_ind], y_global[:, n_ind:]
        if inputs is not None:
            unknown = [name for name in inputs if name not in self.independent]
            if unknown or isinstance(inputs, str) or not inputs:
                raise ValueError(
                    f"inputs must be a non-empty sequence of independent variables "
                    f"{self.independent}, got {inputs!r}"
                )
            y_i = y_i[:, np.asarray([self.independent.index(name) for name in inputs])]
        lhs = jnp.eye(y_d.shape[0], dtype=y_d.dtype) - y_d
        s = jnp.linalg.svd(jax.lax.stop_gradient(lhs), compute_uv=False)
        rcond = s[-1] / s[0]
        if self._nilpotent_order is None:  # a true algebraic loop
            psi = jnp.linalg.solve(lhs, y_i)
        else:  # no loop: (I − Y_D)⁻¹ = Σ_{m<k} Y_D^m exactly, by Horner (no factorisation)
            psi = y_i
            for _ in range(self._nilpotent_order - 1):
                psi = y_i + y_d @ psi
        if check:
            psi = eqx.error_if(
                psi,
                ~(rcond > rcond_min),
                "I - Y_D is singular or badly conditioned at this pose: the chosen causality "
                f"cannot resolve the loop of bodies {[b.name for b in self.bodies]}",
            )
        n_int = len(self.intermediate)
        return LoopSolution(
            psi=psi,
            psi_intermediate=psi[:n_int],
            kinematic_matrix=psi[n_int:],
            y_independent=y_i,
            y_dependent=y_d,
            reciprocal_condition=rcond,
        )
