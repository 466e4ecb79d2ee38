"""The roll-plane half car with swing-arm suspension geometry (seed 4.4.1.1).

`q = [z, φ, z_1, z_2]` (coordinates `heave`, `roll`, `wheel_1`, `wheel_2`): body heave and
roll about the CM, and the two wheels' heights; side 1
is the right (+y), side 2 the left; roll φ > 0 raises the right side. Each side's spring-damper
row is the `β̇1` row of the swing axle's Kinematic Constraint Matrix evaluated at a horizontal
arm (`β5 = 0`) with `β6 = alpha`, `r4 = l`, `r1 = l_m` (METHOD.md §4), assembled with the
chassis and tyre modules by the analytic coupling ([`bgjax.couple_modules`][]). Gradients
therefore reach the geometry through `A_m`.
"""

import equinox as eqx
import jax.numpy as jnp

from .._junction import Corner, SwingArmSuspension, vehicle_transformers
from .._kinematics import SwingAxle
from .._types import Array, ArrayLike, Float, as_float, is_concrete
from ._base import ParameterCheck
from ._linear import (
    AccelerationOutput,
    ElementDeflectionOutput,
    ElementForceOutput,
    LinearRideModel,
)
from ._vehicle import AbstractLinearVehicle

__all__ = ["HalfCar"]

_POSITIVE = ("m", "J", "m_1", "m_2", "k_1", "k_2", "k_p1", "k_p2", "l", "l_m")
_NON_NEGATIVE = ("b_1", "b_2", "b_p1", "b_p2", "l_s", "l_i")
# |sin alpha| below this: the spring-damper axis is (nearly) horizontal and cannot carry the
# body, the transformer T loses rank and the model's K becomes singular.
_MIN_SIN_ALPHA = 1e-6


def _scalar(x):
    x = as_float(x)
    if x.shape != ():
        raise ValueError(f"half-car parameters must be scalars, got shape {x.shape}")
    return x


class HalfCar(AbstractLinearVehicle):
    """Roll-plane half car with swing-arm geometry (seed Figure 40; METHOD.md §4 names).

    **Arguments** (SI units):

    - `m`, `J`: sprung mass and its roll inertia about the CM.
    - `m_1`, `m_2`: wheel (unsprung) masses, right and left.
    - `k_1`, `k_2`, `b_1`, `b_2`: spring stiffness and damping along the spring-damper axis.
    - `k_p1`, `k_p2`, `b_p1`, `b_p2`: tyre vertical stiffness and damping.
    - `alpha`: angle of the spring-damper axis to the horizontal [rad].
    - `l`: swing-arm length, pivot to wheel; `l_m`: pivot to the spring's lower mount.
    - `l_s`: lateral distance CM to the spring's upper anchor; `l_i`: CM to the arm pivot.

    Elements (deflections from static equilibrium): `suspension_1`, `suspension_2` (the
    column's `β̇1`, positive in bump for `0 < alpha < π`) and `tyre_1`, `tyre_2`
    (`ż0 − ż_j`, compression positive). Inputs `u = [F (4: heave force, roll moment, wheel
    forces), z0 (2), ż0 (2)]`.

    Outputs: `heave_acceleration`, `roll_acceleration`, and per side `j` the sprung-mass
    vertical acceleration above the wheel (at `y = ±(l_i + l)`), `sprung_acceleration_j`, the
    spring-damper deflection `suspension_deflection_j` and the dynamic tyre load `tyre_load_j`;
    last, per side the wheel's vertical acceleration `unsprung_acceleration_j` (`z̈_j`, up
    positive). In order: `heave_acceleration`, `roll_acceleration`, `sprung_acceleration_1`,
    `sprung_acceleration_2`, `suspension_deflection_1`, `suspension_deflection_2`,
    `tyre_load_1`, `tyre_load_2`, `unsprung_acceleration_1`, `unsprung_acceleration_2`.
    """

    m: Float[Array, ""] = eqx.field(converter=_scalar)
    J: Float[Array, ""] = eqx.field(converter=_scalar)
    m_1: Float[Array, ""] = eqx.field(converter=_scalar)
    m_2: Float[Array, ""] = eqx.field(converter=_scalar)
    k_1: Float[Array, ""] = eqx.field(converter=_scalar)
    k_2: Float[Array, ""] = eqx.field(converter=_scalar)
    b_1: Float[Array, ""] = eqx.field(converter=_scalar)
    b_2: Float[Array, ""] = eqx.field(converter=_scalar)
    k_p1: Float[Array, ""] = eqx.field(converter=_scalar)
    k_p2: Float[Array, ""] = eqx.field(converter=_scalar)
    b_p1: Float[Array, ""] = eqx.field(converter=_scalar)
    b_p2: Float[Array, ""] = eqx.field(converter=_scalar)
    alpha: Float[Array, ""] = eqx.field(converter=_scalar)
    l: Float[Array, ""] = eqx.field(converter=_scalar)
    l_m: Float[Array, ""] = eqx.field(converter=_scalar)
    l_s: Float[Array, ""] = eqx.field(converter=_scalar)
    l_i: Float[Array, ""] = eqx.field(converter=_scalar)

    coordinates = ("heave", "roll", "wheel_1", "wheel_2")
    elements = ("suspension_1", "suspension_2", "tyre_1", "tyre_2")

    def __check_init__(self):
        for name, bad, message in self.parameter_checks():
            if is_concrete(bad) and bool(bad):
                raise ValueError(f"{message}, got {name} = {getattr(self, name)}")

    def parameter_checks(self) -> list[ParameterCheck]:
        """Masses, inertia, stiffnesses and lengths positive, damping non-negative, and a
        spring-damper axis that is not horizontal."""
        checks = [(n, ~(getattr(self, n) > 0), f"{n} must be positive") for n in _POSITIVE]
        checks += [
            (n, ~(getattr(self, n) >= 0), f"{n} must be non-negative") for n in _NON_NEGATIVE
        ]
        checks.append(
            (
                "alpha",
                ~(jnp.abs(jnp.sin(self.alpha)) > _MIN_SIN_ALPHA),
                "alpha makes the spring-damper axis horizontal (sin(alpha) = 0): the suspension "
                "transformer is singular and cannot carry the body",
            )
        )
        return [ParameterCheck(*check) for check in checks]

    @classmethod
    def from_swing_axle(
        cls,
        axle: SwingAxle,
        L: ArrayLike,
        E: ArrayLike,
        **parameters: ArrayLike,
    ) -> "HalfCar":
        """The half car whose suspensions are `axle`, mounted at the right side's chassis points
        `L` (damper top) and `E` (arm pivot), given as `(y, z)` relative to the CM and mirrored
        for the left side, at its static pose with the arm horizontal (`G_z = E_z`).

        Maps `alpha = β6`, `l = r4`, `l_m = r1`, `l_s = L_y`, `l_i = E_y` (METHOD.md §4); only
        the lateral positions and the damper angle enter, since the roll-plane model restricts
        lateral motion (seed 4.4.1.1). `parameters` are the remaining fields (`m`, `J`, `m_1`,
        ..., `b_p2`). Differentiable with respect to the geometry and the anchor points.
        """
        L, E = as_float(L), as_float(E)
        geometric = {"alpha", "l", "l_m", "l_s", "l_i"} & set(parameters)
        if geometric:
            raise ValueError(f"{sorted(geometric)} come from the swing axle; do not pass them")
        state = axle.solve_position(L, E, E[1])
        return cls(alpha=state.beta6, l=axle.r4, l_m=axle.r1, l_s=L[0], l_i=E[0], **parameters)

    def _checked(self) -> "HalfCar":
        model = self
        for name, bad, message in self.parameter_checks():
            value = eqx.error_if(getattr(model, name), bad, message)
            model = eqx.tree_at(lambda m, n=name: getattr(m, n), model, value)
        return model

    def suspension(self) -> SwingArmSuspension:
        """The swing-arm module both sides share (mirrored for the left)."""
        return SwingArmSuspension(self.alpha, self.l, self.l_m, self.l_s, self.l_i)

    def transformers(self) -> tuple[Float[Array, "4 4"], Float[Array, "4 2"]]:
        """`(T, T_road)`: element deflection rates `δ̇ = T q̇ − T_road ż0`, by coupling the
        chassis, the two swing-arm modules and the tyres and eliminating the anchor
        velocities ([`bgjax.vehicle_transformers`][])."""
        arm = self.suspension()
        corners = [
            Corner("1", arm, 0.0, self.l_i + self.l, +1, "wheel_1_dot", "road_1_dot"),
            Corner("2", arm, 0.0, self.l_i + self.l, -1, "wheel_2_dot", "road_2_dot"),
        ]
        independent = tuple(f"{q}_dot" for q in self.coordinates) + ("road_1_dot", "road_2_dot")
        return vehicle_transformers(corners, body=("heave", "roll"), independent=independent)

    def gravity_force(self, g: float = 9.80665) -> Float[Array, " 4"]:
        """Generalised gravity force on `q = [z, φ, z_1, z_2]` [N, N m]."""
        return -g * jnp.stack([self.m, jnp.zeros_like(self.m), self.m_1, self.m_2])

    @eqx.filter_jit
    def linear_model(self) -> LinearRideModel:
        """The half car as a [`bgjax.LinearRideModel`][]."""
        car = self._checked()
        t, t_road = car.transformers()
        wheel_y = car.l_i + car.l
        outputs = [
            AccelerationOutput("heave_acceleration", jnp.array([1.0, 0.0, 0.0, 0.0])),
            AccelerationOutput("roll_acceleration", jnp.array([0.0, 1.0, 0.0, 0.0])),
        ]
        for j, side in ((1, 1.0), (2, -1.0)):
            outputs.append(
                AccelerationOutput(
                    f"sprung_acceleration_{j}",
                    jnp.stack(
                        [jnp.ones_like(wheel_y), side * wheel_y, 0.0 * wheel_y, 0.0 * wheel_y]
                    ),
                )
            )
        outputs += [
            ElementDeflectionOutput(f"suspension_deflection_{j}", f"suspension_{j}") for j in (1, 2)
        ]
        outputs += [ElementForceOutput(f"tyre_load_{j}", f"tyre_{j}") for j in (1, 2)]
        wheel_axes = jnp.eye(4, dtype=wheel_y.dtype)
        outputs += [
            AccelerationOutput(f"unsprung_acceleration_{j}", wheel_axes[1 + j]) for j in (1, 2)
        ]
        return LinearRideModel(
            mass=jnp.diag(jnp.stack([car.m, car.J, car.m_1, car.m_2])),
            transformer=t,
            road_transformer=t_road,
            stiffness=jnp.stack([car.k_1, car.k_2, car.k_p1, car.k_p2]),
            damping=jnp.stack([car.b_1, car.b_2, car.b_p1, car.b_p2]),
            force_input=jnp.eye(4),
            coordinates=self.coordinates,
            elements=self.elements,
            road_inputs=("road_1", "road_2"),
            force_inputs=("heave_force", "roll_moment", "wheel_force_1", "wheel_force_2"),
            outputs=tuple(outputs),
        )
