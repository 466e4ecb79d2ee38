"""The two-degree-of-freedom quarter car."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._base import ParameterCheck
from ._linear import (
    AccelerationOutput,
    DisplacementOutput,
    ElementForceOutput,
    LinearRideModel,
    _as_float_array,
    _error_if_traced,
    _negative,
    _not_positive,
    _raise_if_concrete,
    _suspension_row,
)
from ._vehicle import AbstractLinearVehicle

__all__ = ["QuarterCar"]


def _scalar(x) -> Array:
    x = _as_float_array(x)
    if x.shape != ():
        raise ValueError(f"quarter-car parameters must be scalars, got shape {x.shape}")
    return x


class QuarterCar(AbstractLinearVehicle):
    """The quarter car: one corner's sprung mass on a spring and damper, on a wheel on a tyre.

    Coordinates `q = [z_s, z_u]`, vertical positions of the sprung and unsprung masses from
    static equilibrium, positive up. Two compliant elements, both with deflections positive
    in compression:

    - `suspension`: `δ̇ = ż_u − ż_s` (the junction-structure row `[−1, 1]` over the chassis
      and wheel velocities);
    - `tyre`: `δ̇ = ż0 − ż_u`, with `z0` the road height under the tyre.

    Inputs `u = [F_s, F_u, z0, ż0]`: one vertical force on each mass (`E = I`), then the road
    displacement and velocity. Output channels, in order:

    - `sprung_acceleration`: `z̈_s`;
    - `suspension_deflection`: `z_u − z_s`, compression positive;
    - `tyre_load`: the dynamic tyre load `k_t (z0 − z_u) + b_t (ż0 − ż_u)`, positive when the
      wheel load rises above its static value;
    - `unsprung_acceleration`: `z̈_u`, the wheel's vertical acceleration, up positive.

    **Arguments:**

    - `m_s`: sprung mass [kg], positive.
    - `m_u`: unsprung (wheel) mass [kg], positive.
    - `k_s`: suspension stiffness [N/m], positive.
    - `b_s`: suspension damping [N s/m], non-negative.
    - `k_t`: tyre vertical stiffness [N/m], positive.
    - `b_t`: tyre vertical damping [N s/m], non-negative.
    """

    m_s: Float[Array, ""] = eqx.field(converter=_scalar)
    m_u: Float[Array, ""] = eqx.field(converter=_scalar)
    k_s: Float[Array, ""] = eqx.field(converter=_scalar)
    b_s: Float[Array, ""] = eqx.field(converter=_scalar)
    k_t: Float[Array, ""] = eqx.field(converter=_scalar)
    b_t: Float[Array, ""] = eqx.field(converter=_scalar)

    def __check_init__(self):
        for _, bad, message in self.parameter_checks():
            _raise_if_concrete(bad, message)

    def parameter_checks(self) -> list[ParameterCheck]:
        """Masses and stiffnesses positive, damping non-negative."""
        checks = [
            (name, _not_positive(getattr(self, name)), f"{name} must be positive")
            for name in ("m_s", "m_u", "k_s", "k_t")
        ]
        checks += [
            (name, _negative(getattr(self, name)), f"{name} must be non-negative")
            for name in ("b_s", "b_t")
        ]
        return [ParameterCheck(*check) for check in checks]

    def gravity_force(self, g: float = 9.80665) -> Float[Array, " 2"]:
        """Generalised gravity force on `q = [z_s, z_u]` [N]."""
        return -g * jnp.stack([self.m_s, self.m_u])

    @eqx.filter_jit
    def linear_model(self) -> LinearRideModel:
        """The quarter car as a [`bgjax.LinearRideModel`][].

        **Returns:** the linear model with coordinates `("sprung_heave", "unsprung_heave")`,
        elements `("suspension", "tyre")`, force inputs `("sprung_force", "unsprung_force")`,
        road input `("road",)` and the outputs listed in the class docstring.
        """
        p = {
            name: _error_if_traced(getattr(self, name), bad, message)
            for name, bad, message in self.parameter_checks()
        }
        sprung, unsprung = jnp.eye(2, dtype=p["m_s"].dtype)
        suspension = _suspension_row(sprung, unsprung)
        transformer = jnp.stack([suspension, -unsprung])
        return LinearRideModel(
            mass=jnp.diag(jnp.stack([p["m_s"], p["m_u"]])),
            transformer=transformer,
            road_transformer=jnp.array([[0.0], [-1.0]]),
            stiffness=jnp.stack([p["k_s"], p["k_t"]]),
            damping=jnp.stack([p["b_s"], p["b_t"]]),
            force_input=jnp.eye(2),
            coordinates=("sprung_heave", "unsprung_heave"),
            elements=("suspension", "tyre"),
            road_inputs=("road",),
            force_inputs=("sprung_force", "unsprung_force"),
            outputs=(
                AccelerationOutput("sprung_acceleration", sprung),
                DisplacementOutput("suspension_deflection", unsprung - sprung),
                ElementForceOutput("tyre_load", "tyre"),
                AccelerationOutput("unsprung_acceleration", unsprung),
            ),
        )
