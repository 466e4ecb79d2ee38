"""Velocity constraints of single bodies: `M0 · outputs = M1 · inputs` (seed 4.1–4.11).

A constraint is a set of linear equations `D · v = 0` over named velocity variables. Choosing
which unknowns are outputs splits it into `M0 = D[:, outputs]` and `M1 = −D[:, inputs]`, and
the body's Kinematic Constraint Matrix is `A = M0⁻¹ M1` (4.9). `det M0 = 0` marks the poses at
which that causality is singular (4.10).
"""

from collections.abc import Sequence

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._types import Array, ArrayLike, Float, as_float

__all__ = ["VelocityConstraint", "rigid_body_constraint", "telescopic_constraint"]

# |det M0| below this fraction of its Hadamard bound (product of column norms) is singular.
_SINGULAR_RATIO = 1e-10


class VelocityConstraint(eqx.Module):
    """`M0 · outputs = M1 · inputs` for one body, with the variables named.

    Build it with [`rigid_body_constraint`][] or [`telescopic_constraint`][].
    """

    m0: Float[Array, "n_out n_out"]
    m1: Float[Array, "n_out n_in"]
    outputs: tuple[str, ...] = eqx.field(static=True)
    inputs: tuple[str, ...] = eqx.field(static=True)

    def determinant(self) -> Float[Array, ""]:
        """`det M0`: zero exactly at the poses where the chosen causality is singular."""
        m0 = self.m0
        if m0.shape == (2, 2):  # every planar body: in closed form, as in kinematic_matrix
            return m0[0, 0] * m0[1, 1] - m0[0, 1] * m0[1, 0]
        return jnp.linalg.det(m0)

    def singularity_ratio(self) -> Float[Array, ""]:
        """`|det M0|` over its Hadamard bound, in [0, 1]: 0 singular, 1 orthogonal columns."""
        bound = jnp.prod(jnp.linalg.norm(self.m0, axis=0))
        return jnp.abs(self.determinant()) / bound

    def kinematic_matrix(self, *, check: bool = True) -> Float[Array, "n_out n_in"]:
        """`A = M0⁻¹ M1` (4.9). With `check`, a singular `M0` raises instead of returning inf."""
        a = _solve(self.m0, self.m1)
        if check:
            a = eqx.error_if(
                a,
                ~(self.singularity_ratio() > _SINGULAR_RATIO),
                f"M0 is singular at this pose: the outputs {self.outputs} cannot be solved "
                f"from the inputs {self.inputs} (the chosen causality is singular here)",
            )
        return a


def _solve(m0: Float[Array, "n n"], m1: Float[Array, "n k"]) -> Float[Array, "n k"]:
    """`M0⁻¹ M1`; a 2×2 `M0` (every planar body) by its adjugate. Batched (vmap over poses),
    LAPACK's LU costs a call per matrix, several times the arithmetic of a 2×2."""
    if m0.shape == (2, 2):
        det = m0[0, 0] * m0[1, 1] - m0[0, 1] * m0[1, 0]
        adjugate = jnp.stack([jnp.stack([m0[1, 1], -m0[0, 1]]), jnp.stack([-m0[1, 0], m0[0, 0]])])
        return (adjugate @ m1) / det
    return jnp.linalg.solve(m0, m1)


def _split(
    coefficients: Float[Array, "n_eq n_var"],
    variables: tuple[str, ...],
    outputs: Sequence[str],
    inputs: Sequence[str] | None,
) -> VelocityConstraint:
    outputs = tuple(outputs)
    n_eq = coefficients.shape[0]
    unknown = [o for o in outputs if o not in variables]
    if unknown:
        raise ValueError(f"unknown output variable(s) {unknown}; the variables are {variables}")
    if len(set(outputs)) != len(outputs):
        raise ValueError(f"output variables repeated: {outputs}")
    if len(outputs) != n_eq:
        raise ValueError(
            f"this body gives {n_eq} scalar equations, so exactly {n_eq} outputs must be chosen; "
            f"got {len(outputs)}: {outputs}"
        )
    rest = tuple(v for v in variables if v not in outputs)
    if inputs is None:
        inputs = rest
    else:
        inputs = tuple(inputs)
        if sorted(inputs) != sorted(rest):
            raise ValueError(
                f"inputs {inputs} must be an ordering of the non-output variables {rest}"
            )
    out_idx = np.array([variables.index(v) for v in outputs])
    in_idx = np.array([variables.index(v) for v in inputs])
    return VelocityConstraint(
        m0=coefficients[:, out_idx],
        m1=-coefficients[:, in_idx],
        outputs=outputs,
        inputs=inputs,
    )


def rigid_body_constraint(
    offsets: ArrayLike,
    outputs: Sequence[str],
    *,
    points: Sequence[str] = ("E", "S"),
    planar: bool = False,
    angular_velocity: str = "w",
    inputs: Sequence[str] | None = None,
) -> VelocityConstraint:
    """The rigid-body velocity constraint `v_P = v_E + ω × r_EP` (4.2–4.4) in M0/M1 form.

    **Arguments:**

    - `offsets`: `r_ES`, the position of the output point relative to the input point, shape
      `(3,)` (spatial: x, y, z) or `(2,)` (planar: y, z); or shape `(n, 3)`/`(n, 2)` for a body
      with `n` further points, all relative to the first point.
    - `outputs`: names of the unknowns to solve for, one per scalar equation (3 per point
      spatially, 2 in the plane). Variables are named `v_<point><axis>` (e.g. `v_Sy`) and
      `<angular_velocity>_<axis>` (spatial, e.g. `w_x`) or `<angular_velocity>` (planar, the
      rotation about x in the y–z plane).
    - `points`: the point names, input (reference) point first.
    - `planar`: the planar (y–z plane) form, as used by both suspensions.
    - `angular_velocity`: the name of the body's angular velocity.
    - `inputs`: optional order of the input variables (default: canonical order).

    **Returns:** a [`VelocityConstraint`][]; `.kinematic_matrix()` is `A = M0⁻¹ M1`.
    """
    r = as_float(offsets)
    dim = 2 if planar else 3
    if r.ndim == 1:
        r = r[None, :]
    if r.ndim != 2 or r.shape[-1] != dim:
        raise ValueError(
            f"offsets must have shape ({dim},) or (n, {dim}) for a "
            f"{'planar' if planar else 'spatial'} body, got {r.shape}"
        )
    points = tuple(points)
    n_points = r.shape[0]
    if len(points) != n_points + 1 or len(set(points)) != len(points):
        raise ValueError(
            f"need {n_points + 1} distinct point names (reference first), got {points}"
        )
    axes = ("y", "z") if planar else ("x", "y", "z")
    velocity_names = tuple(f"v_{p}{a}" for p in points for a in axes)
    omega_names = (angular_velocity,) if planar else tuple(f"{angular_velocity}_{a}" for a in axes)
    variables = velocity_names + omega_names

    rows = []
    for k in range(n_points):
        # Equation rows of v_P − v_E − ω × r = 0, one per axis.
        block = jnp.zeros((dim, len(variables)))
        ref, pt = 0, (k + 1) * dim
        block = block.at[:, ref : ref + dim].set(-jnp.eye(dim))
        block = block.at[:, pt : pt + dim].set(jnp.eye(dim))
        w0 = len(velocity_names)
        if planar:
            ry, rz = r[k, 0], r[k, 1]
            # ω × r for ω = w·e_x: (−w r_z, w r_y)
            block = block.at[:, w0].set(jnp.stack([rz, -ry]))
        else:
            rx, ry, rz = r[k, 0], r[k, 1], r[k, 2]
            # −[r]ᵀ-like: coefficients of (w_x, w_y, w_z) in −(ω × r)
            cross = jnp.stack(
                [
                    jnp.stack([jnp.zeros_like(rx), -rz, ry]),
                    jnp.stack([rz, jnp.zeros_like(rx), -rx]),
                    jnp.stack([-ry, rx, jnp.zeros_like(rx)]),
                ]
            )
            block = block.at[:, w0 : w0 + 3].set(cross)
        rows.append(block)
    return _split(jnp.concatenate(rows, axis=0), variables, outputs, inputs)


def telescopic_constraint(
    length: ArrayLike,
    angle: ArrayLike,
    *,
    points: Sequence[str] = ("L", "D"),
    extension_rate: str = "beta1_dot",
    angular_velocity: str = "w_s",
    outputs: Sequence[str] | None = None,
    inputs: Sequence[str] | None = None,
) -> VelocityConstraint:
    """A planar telescopic column (prismatic joint) `D − L = ρ·u(β)`, `u(β) = (cos β, sin β)`.

    Differentiating: `v_D − v_L = ρ̇·u(β) + ρ·β̇·u(β + π/2)`, so by default
    `ρ̇ = (v_D − v_L)·u(β)` and `β̇ = (v_D − v_L)·u(β + π/2) / ρ` (METHOD.md §3; the seed's
    printed Φ_CT (4.18) has the wrong shape and signs).

    **Arguments:**

    - `length`: ρ, the current length L→D (the seed's `β1 + r2`).
    - `angle`: β, the column's absolute angle (the seed's `β6`).
    - `points`: names of the two end points.
    - `extension_rate`, `angular_velocity`: names of ρ̇ and β̇.
    - `outputs`: default `(extension_rate, angular_velocity)`.

    **Returns:** a [`VelocityConstraint`][].
    """
    rho = as_float(length)
    beta = as_float(angle)
    if rho.shape != () or beta.shape != ():
        raise ValueError("length and angle of a telescopic column must be scalars")
    p, q = points
    variables = (f"v_{p}y", f"v_{p}z", f"v_{q}y", f"v_{q}z", extension_rate, angular_velocity)
    u = jnp.stack([jnp.cos(beta), jnp.sin(beta)])
    u_perp = jnp.stack([-jnp.sin(beta), jnp.cos(beta)])
    coefficients = jnp.concatenate(
        [-jnp.eye(2), jnp.eye(2), -u[:, None], -rho * u_perp[:, None]], axis=1
    )
    if outputs is None:
        outputs = (extension_rate, angular_velocity)
    return _split(coefficients, variables, outputs, inputs)
