"""The seven-degree-of-freedom full car (seed §4.4.1.2)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._junction import (
    AbstractCornerSuspension,
    Corner,
    DirectSuspension,
    vehicle_transformers,
)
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
)
from ._vehicle import AbstractLinearVehicle

__all__ = ["CORNERS", "FullCar"]

CORNERS = ("FL", "FR", "RL", "RR")
"""The corner order of every per-corner array: front left, front right, rear left, rear right."""


def _scalar(name: str):
    def convert(x: ArrayLike) -> Array:
        x = _as_float_array(x)
        if x.shape != ():
            raise ValueError(f"{name} must be a scalar, got shape {x.shape}")
        return x

    return convert


def _per_corner(name: str):
    def convert(x: ArrayLike) -> Array:
        x = _as_float_array(x)
        if x.shape not in ((), (4,)):
            raise ValueError(
                f"{name} must be a scalar or have one value per corner {CORNERS}, shape (4,); "
                f"got shape {x.shape}"
            )
        return jnp.broadcast_to(x, (4,))

    return convert


def _suspensions(x) -> tuple[AbstractCornerSuspension, ...]:
    if x is None:
        return (DirectSuspension(),) * 4
    x = tuple(x)
    if len(x) != 4 or not all(isinstance(s, AbstractCornerSuspension) for s in x):
        raise ValueError(
            "suspensions must be four corner suspension modules (bgjax.DirectSuspension, "
            f"SwingAxleSuspension, DoubleWishboneSuspension), in the order {CORNERS}"
        )
    return x


class FullCar(AbstractLinearVehicle):
    """The seven-degree-of-freedom full car (seed §4.4.1.2): a rigid body on four corners.

    Coordinates, from static equilibrium:
    `q = [z, φ, θ, z_FL, z_FR, z_RL, z_RR]`: body heave at the centre of mass (up
    positive), roll `φ`, pitch `θ`, and the four wheels' vertical positions (up positive).
    Sign conventions: x forward, y to the right, z up; the body's vertical position above
    corner `c` is

        z_c = z + y_c φ − x_c θ,   x_c = a (front), −b (rear),   y_c = ±t/2 (+ on the right),

    so positive roll lifts the right side and positive pitch lowers the nose.

    Elements, all with deflection positive in compression, in the order `suspension_FL ...
    suspension_RR, tyre_FL ... tyre_RR`:

    - suspension at corner `c`: the rate row of its module (see `suspensions`) over the
      velocities of its anchors and its wheel: `δ̇ = ż_wheel,c − ż_c` without geometry;
    - tyre at corner `c`: `δ̇ = ż0,c − ż_wheel,c`.

    Inputs (15, seed's `B_u` of shape 14×15): `u = [F, z0, ż0]` with `F` one generalised
    force per coordinate (`E = I_7`: heave force, roll moment, pitch moment, four wheel
    forces), `z0` the four road heights under the tyres and `ż0` their rates.

    Output channels, in order: `heave_acceleration`, `roll_acceleration`,
    `pitch_acceleration`; then per corner `sprung_acceleration_c` (`z̈_c`),
    `suspension_deflection_c` (wheel travel relative to the body, `z_wheel,c − z_c`,
    compression positive, whatever the suspension modules) and `tyre_load_c` (dynamic tyre
    load, positive when the wheel load rises); last, per corner `unsprung_acceleration_c`
    (the wheel's vertical acceleration `z̈_wheel,c`, up positive). Corners run in the order
    of `CORNERS`: `FL, FR, RL, RR`.

    The body's inertia is taken about principal axes through the centre of mass (no
    product of inertia).

    **Arguments:**

    - `m_s`: sprung mass [kg].
    - `I_xx`, `I_yy`: roll and pitch moments of inertia of the sprung mass [kg m²].
    - `m_u`: unsprung masses [kg], per corner.
    - `k_s`, `b_s`: suspension stiffness [N/m] and damping [N s/m], per corner.
    - `k_t`, `b_t`: tyre vertical stiffness [N/m] and damping [N s/m], per corner.
    - `a`, `b`: distances from the centre of mass to the front and rear axles [m].
    - `t_f`, `t_r`: front and rear track widths [m] (full widths).
    - `suspensions`: optional, one corner suspension module per corner (computational
      coupling, seed 4.4.2): [`bgjax.DirectSuspension`][] (no geometry, the default),
      [`bgjax.SwingAxleSuspension`][] or [`bgjax.DoubleWishboneSuspension`][], each linearised
      at its static pose. Anchor points are given in the corner's outboard frame (y outboard
      from the centre plane, z from the CM height); `k_s`, `b_s` then act along the module's
      spring-damper axis. Swapping a module changes nothing else.

    Per-corner arguments take a scalar (the same at every corner) or shape `(4,)` in the
    order `FL, FR, RL, RR`. Masses, inertias, stiffnesses and lengths must be positive,
    damping non-negative.
    """

    m_s: Float[Array, ""] = eqx.field(converter=_scalar("m_s"))
    I_xx: Float[Array, ""] = eqx.field(converter=_scalar("I_xx"))
    I_yy: Float[Array, ""] = eqx.field(converter=_scalar("I_yy"))
    m_u: Float[Array, " 4"] = eqx.field(converter=_per_corner("m_u"))
    k_s: Float[Array, " 4"] = eqx.field(converter=_per_corner("k_s"))
    b_s: Float[Array, " 4"] = eqx.field(converter=_per_corner("b_s"))
    k_t: Float[Array, " 4"] = eqx.field(converter=_per_corner("k_t"))
    b_t: Float[Array, " 4"] = eqx.field(converter=_per_corner("b_t"))
    a: Float[Array, ""] = eqx.field(converter=_scalar("a"))
    b: Float[Array, ""] = eqx.field(converter=_scalar("b"))
    t_f: Float[Array, ""] = eqx.field(converter=_scalar("t_f"))
    t_r: Float[Array, ""] = eqx.field(converter=_scalar("t_r"))
    suspensions: tuple[AbstractCornerSuspension, ...] = eqx.field(
        default=None, converter=_suspensions
    )

    def __check_init__(self):
        for _, bad, message in self.parameter_checks():
            _raise_if_concrete(bad, message)

    def parameter_checks(self) -> list[ParameterCheck]:
        """Masses, inertias, stiffnesses and lengths positive, damping non-negative."""
        positive = ("m_s", "I_xx", "I_yy", "m_u", "k_s", "k_t", "a", "b", "t_f", "t_r")
        checks = [
            (name, _not_positive(getattr(self, name)), f"{name} must be positive")
            for name in positive
        ]
        checks += [
            (name, _negative(getattr(self, name)), f"{name} must be non-negative")
            for name in ("b_s", "b_t")
        ]
        return [ParameterCheck(*check) for check in checks]

    def corner_positions(self) -> tuple[Float[Array, " 4"], Float[Array, " 4"]]:
        """Longitudinal and lateral positions `(x_c, y_c)` of the corners from the centre of
        mass, in the order `FL, FR, RL, RR` (x forward, y to the right)."""
        x = jnp.stack([self.a, self.a, -self.b, -self.b])
        y = 0.5 * jnp.stack([-self.t_f, self.t_f, -self.t_r, self.t_r])
        return x, y

    def transformers(self) -> tuple[Float[Array, "8 7"], Float[Array, "8 4"]]:
        """`(T, T_road)` by analytic coupling of the chassis, the four corner modules and the
        tyres ([`bgjax.vehicle_transformers`][])."""
        x, y = self.corner_positions()
        corners = [
            Corner(
                c,
                self.suspensions[i],
                x[i],
                jnp.abs(y[i]),
                1 if i % 2 else -1,
                f"wheel_{c}_dot",
                f"road_{c}_dot",
            )
            for i, c in enumerate(CORNERS)
        ]
        independent = tuple(f"{q}_dot" for q in self.coordinates) + tuple(
            f"road_{c}_dot" for c in CORNERS
        )
        return vehicle_transformers(
            corners, body=("heave", "roll", "pitch"), independent=independent
        )

    coordinates = ("heave", "roll", "pitch") + tuple(f"wheel_{c}" for c in CORNERS)

    def gravity_force(self, g: float = 9.80665) -> Float[Array, " 7"]:
        """Generalised gravity force on `q` [N, N m]: weight on heave and the wheels."""
        zero = jnp.zeros_like(self.m_s)
        return -g * jnp.concatenate([jnp.stack([self.m_s, zero, zero]), self.m_u])

    @eqx.filter_jit
    def linear_model(self) -> LinearRideModel:
        """The full car as a [`bgjax.LinearRideModel`][].

        **Returns:** the linear model with coordinates `("heave", "roll", "pitch",
        "wheel_FL", "wheel_FR", "wheel_RL", "wheel_RR")`, elements `suspension_c` then
        `tyre_c`, force inputs `("heave_force", "roll_moment", "pitch_moment",
        "wheel_force_FL", ...)`, road inputs `road_FL ... road_RR` and the outputs listed in
        the class docstring.
        """
        car = self
        for name, bad, message in self.parameter_checks():
            checked = _error_if_traced(getattr(car, name), bad, message)
            car = eqx.tree_at(lambda c, n=name: getattr(c, n), car, checked)
        dtype = car.m_s.dtype
        x, y = car.corner_positions()
        # Body vertical velocity above each corner in terms of q̇, shape (4, 7).
        body_rows = jnp.concatenate(
            [jnp.ones((4, 1), dtype), y[:, None], -x[:, None], jnp.zeros((4, 4), dtype)], axis=1
        )
        wheel_rows = jnp.concatenate([jnp.zeros((4, 3), dtype), jnp.eye(4, dtype=dtype)], axis=1)
        transformer, road_transformer = car.transformers()
        mass = jnp.diag(jnp.concatenate([jnp.stack([car.m_s, car.I_xx, car.I_yy]), car.m_u]))
        body_axes = jnp.eye(7, dtype=dtype)
        outputs = [
            AccelerationOutput("heave_acceleration", body_axes[0]),
            AccelerationOutput("roll_acceleration", body_axes[1]),
            AccelerationOutput("pitch_acceleration", body_axes[2]),
        ]
        outputs += [
            AccelerationOutput(f"sprung_acceleration_{c}", body_rows[i])
            for i, c in enumerate(CORNERS)
        ]
        outputs += [
            DisplacementOutput(f"suspension_deflection_{c}", wheel_rows[i] - body_rows[i])
            for i, c in enumerate(CORNERS)
        ]
        outputs += [ElementForceOutput(f"tyre_load_{c}", f"tyre_{c}") for c in CORNERS]
        outputs += [
            AccelerationOutput(f"unsprung_acceleration_{c}", wheel_rows[i])
            for i, c in enumerate(CORNERS)
        ]
        return LinearRideModel(
            mass=mass,
            transformer=transformer,
            road_transformer=road_transformer,
            stiffness=jnp.concatenate([car.k_s, car.k_t]),
            damping=jnp.concatenate([car.b_s, car.b_t]),
            force_input=jnp.eye(7, dtype=dtype),
            coordinates=("heave", "roll", "pitch") + tuple(f"wheel_{c}" for c in CORNERS),
            elements=tuple(f"suspension_{c}" for c in CORNERS)
            + tuple(f"tyre_{c}" for c in CORNERS),
            road_inputs=tuple(f"road_{c}" for c in CORNERS),
            force_inputs=("heave_force", "roll_moment", "pitch_moment")
            + tuple(f"wheel_force_{c}" for c in CORNERS),
            outputs=tuple(outputs),
        )
