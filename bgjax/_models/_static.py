"""Static equilibrium under gravity: the element forces about which the linear models move."""

import jax.numpy as jnp

from .._types import Array, Float
from ._linear import LinearRideModel

__all__ = ["STANDARD_GRAVITY", "static_element_forces", "static_tyre_loads"]

STANDARD_GRAVITY = 9.80665  # m/s²
"""Standard gravity `g_n` [m/s²] (9.80665 by definition)."""


def static_element_forces(
    model: LinearRideModel, gravity_force: Float[Array, " n_q"]
) -> Float[Array, " n_e"]:
    """Element forces (compression positive) at static equilibrium under the generalised
    gravity force: `q_s = K⁻¹ G`, `f = diag(k) T q_s`. This also settles the statically
    indeterminate share of the full car's four tyres by the springs' stiffness."""
    _, _, k = model.mbk()
    q_static = jnp.linalg.solve(k, gravity_force)
    return model.stiffness * (model.transformer @ q_static)


def static_tyre_loads(vehicle, g: float = STANDARD_GRAVITY) -> Float[Array, " n_tyres"]:
    """Static vertical tyre loads [N] of a vehicle (one per tyre element, in model order)."""
    model = vehicle.linear_model()
    forces = static_element_forces(model, vehicle.gravity_force(g))
    tyres = [i for i, name in enumerate(model.elements) if name.startswith("tyre")]
    return forces[jnp.array(tyres)]
