"""The roll-plane half car with nonlinear swing-axle geometry (large strokes).

The linear [`bgjax.HalfCar`][] freezes the swing axle's Kinematic Constraint Matrix at the
static pose. Here the poses of both swing axles (`β5`, `β6`, `β1`) follow the motion: at every
instant the mechanism is re-assembled from the current positions of its chassis points and
wheel ([`bgjax.SwingAxle.solve_position`][]) and `A_m(β)` is evaluated there, so kerb strikes
and potholes that swing the arms through large angles are modelled with their geometry.

Only the `β̇1` row of `A_m` enters the dynamics. In the integrator's inner loop it is taken as
what it is by definition, the Jacobian of the position kinematics `β1(L, E, G_z)` composed with
the chassis Jacobian, written out in closed form for both sides at once, rather than by the
loop elimination's small linear solves at every evaluation: the same numbers
([`bgjax.SwingAxle.kinematic_matrix`][]'s `β̇1` row times the chassis Jacobian equals it, which
the tests check at large strokes) at a fraction of the cost.

Conventions (those of the linear model, METHOD.md §3–4):

- `q = [z, φ, z_1, z_2]`: body heave and roll of the CM, measured from the static pose, and
  the wheel heights measured from their static heights; side 1 is the right (+y), side 2 the
  left; roll φ > 0 raises the right side. State `x = [q, q̇]`.
- Chassis points: `L` (the spring-damper's upper anchor) and `E` (the arm pivot) are given
  for the right side as `(y, z)` relative to the CM at the static pose and mirrored for the
  left. They move rigidly with the body. In each side's outboard frame (y outboard, z up) a
  point `p` is at `R(s·φ) p + (0, z)`, with `s = +1` right and `−1` left and `R` the planar
  rotation: mirroring the left side turns its roll into `−φ`.
- The static pose has the arms horizontal (wheel point `G` at the pivot's height, `G_z = E_z`),
  as [`bgjax.HalfCar.from_swing_axle`][] assumes; the wheel point is at `G_z = E_z + z_j`.
- The spring-damper force along the column, extension positive:
  `f_j = F0_j + k_j (β1_j − β1_j,static) + b_j β̇1_j`, with `β̇1_j` the `β̇1` row of `A_m` times
  the current port velocities. The preload `F0_j` (negative: the spring is compressed) and
  the tyre preload (the static wheel load) hold the body and wheels in equilibrium under
  gravity at `q = 0`; so `q = 0` is the rest state on a flat road, exactly.
- Efforts go back through the same rows (power conservation, METHOD.md §1): the generalised
  force of side `j`'s spring-damper is `−Jᵀ A_m[β̇1]ᵀ f_j`, where `J = ∂ports/∂q` maps `q̇` to
  the port velocities `[v_Ly, v_Lz, v_Ey, v_Ez, v_Gz]` at the current pose.
- Tyres are linear vertical springs and dampers between the wheel and the road, with the
  static load as preload: tyre load `F_t,j + k_pj (z0_j − z_j) + b_pj (ż0_j − ż_j)`. They do
  not lift off (the load may go negative); read `tyre_load_j` to see when a real tyre would.
- Mass matrix `diag(m, J, m_1, m_2)`: the body is a rigid body rotating about its CM whose
  lateral motion is restrained, as in the seed's roll-plane model (seed 4.4.1.1); the wheel
  point's lateral travel `G_y` (scrub) carries no inertia and no tyre side force.

Inputs `u = [F (4: heave force, roll moment, wheel forces), z0 (2), ż0 (2)]`, as the linear
model's.
"""

from typing import ClassVar, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .._kinematics import SwingAxle, SwingAxleState
from .._types import Array, ArrayLike, Bool, Float, as_float, is_concrete
from ._base import AbstractVehicle, ParameterCheck
from ._half_car import HalfCar
from ._static import STANDARD_GRAVITY

__all__ = ["REACH_LIMIT", "NonlinearHalfCar", "NonlinearHalfCarStatics"]

_POSITIVE = ("m", "J", "m_1", "m_2", "k_1", "k_2", "k_p1", "k_p2")
_NON_NEGATIVE = ("b_1", "b_2", "b_p1", "b_p2", "g")
_LENGTHS = ("r1", "r2", "r4")
#: A wheel this close to the arm's reach, `|G_z − E_z| ≥ REACH_LIMIT · r4` (the arm within
#: 2.6° of vertical), counts as out of reach: there `A_m` blows up like `1/cos β5` and the
#: motion cannot be followed; `bgjax.simulate_nonlinear` stops and reports it.
REACH_LIMIT = 0.999
# Past the limit the vector field holds the wheel height at this fraction of the reach, which
# keeps the values finite at the trial states an adaptive solver may visit before it stops.
_REACH_CLAMP = 0.9999
# |∂β1/∂z| below this at the static pose: the spring-damper axis is horizontal and the
# springs cannot carry the body.
_MIN_HEAVE_RATIO = 1e-9


def _scalar(x):
    x = as_float(x)
    if x.shape != ():
        raise ValueError(f"nonlinear half-car parameters must be scalars, got shape {x.shape}")
    return x


def _point(x):
    x = as_float(x)
    if x.shape != (2,):
        raise ValueError(f"chassis points L and E must have shape (2,) as (y, z), got {x.shape}")
    return x


class NonlinearHalfCarStatics(NamedTuple):
    """The static pose and preloads of a [`NonlinearHalfCar`][], per side (right, left).

    - `beta1`: the columns' static extension `β1` [m].
    - `spring_force`: the spring-damper preload `F0` along the column, extension positive
      (negative: compressed) [N].
    - `tyre_force`: the static tyre loads, compression positive [N].
    """

    beta1: Float[Array, " 2"]
    spring_force: Float[Array, " 2"]
    tyre_force: Float[Array, " 2"]


class NonlinearHalfCar(AbstractVehicle):
    """Roll-plane half car whose swing axles move through their nonlinear kinematics.

    The conventions (coordinates, frames, signs, preloads) are in this module's docstring;
    in short `q = [z, φ, z_1, z_2]` from the static pose, side 1 right, roll φ > 0 raises the
    right side, arms horizontal at rest, spring-damper force along the column extension
    positive, linear tyres that do not lift off.

    **Arguments** (SI units):

    - `geometry`: the [`bgjax.SwingAxle`][] both sides share (`r1`, `r2`, `r4`).
    - `L`, `E`: the right side's damper top and arm pivot, `(y, z)` relative to the CM at the
      static pose (mirrored for the left).
    - `m`, `J`: sprung mass and its roll inertia about the CM.
    - `m_1`, `m_2`: wheel (unsprung) masses, right and left.
    - `k_1`, `k_2`, `b_1`, `b_2`: spring stiffness and damping along the spring-damper axis.
    - `k_p1`, `k_p2`, `b_p1`, `b_p2`: tyre vertical stiffness and damping.
    - `g`: gravitational acceleration (default standard gravity).

    Outputs (`output_names`, the linear model's): `heave_acceleration`,
    `roll_acceleration`, `sprung_acceleration_j` (vertical acceleration of the body point
    that sits above the wheel at rest, `y = ±(E_y + r4)`), `suspension_deflection_j` (the
    column's extension change `β1 − β1_static`, the linear model's sign), `tyre_load_j`
    (the dynamic tyre load, the change from the static load, compression positive) and last
    `unsprung_acceleration_j` (the wheel's vertical acceleration `z̈_j`, up positive).
    """

    geometry: SwingAxle
    L: Float[Array, "2"] = eqx.field(converter=_point)
    E: Float[Array, "2"] = eqx.field(converter=_point)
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
    g: Float[Array, ""] = eqx.field(default=STANDARD_GRAVITY, converter=_scalar)

    coordinates: ClassVar[tuple[str, ...]] = ("heave", "roll", "wheel_1", "wheel_2")
    road_inputs: ClassVar[tuple[str, ...]] = ("road_1", "road_2")
    output_names: ClassVar[tuple[str, ...]] = (
        "heave_acceleration",
        "roll_acceleration",
        "sprung_acceleration_1",
        "sprung_acceleration_2",
        "suspension_deflection_1",
        "suspension_deflection_2",
        "tyre_load_1",
        "tyre_load_2",
        "unsprung_acceleration_1",
        "unsprung_acceleration_2",
    )

    def __check_init__(self):
        if not isinstance(self.geometry, SwingAxle):
            raise ValueError(
                f"geometry must be a bgjax.SwingAxle, got {type(self.geometry).__name__}"
            )
        for name, value, bad, message in self._value_checks():
            if is_concrete(bad) and bool(bad):
                raise ValueError(f"{message}, got {name} = {value}")
        if is_concrete(self.L, self.E, self.geometry):
            # The static pose must assemble (raises through SwingAxle's own checks) with a
            # spring-damper axis that can carry the body.
            state = self.geometry.solve_position(self.L, self.E, self.E[1])
            if not abs(float(jnp.sin(state.beta6))) > 1e-6:
                raise ValueError(
                    "the spring-damper axis is horizontal at the static pose "
                    f"(beta6 = {float(state.beta6)}): the springs cannot carry the body"
                )

    def _value_checks(self):
        """`(path, value, bad, message)` of each parameter check (`bad` true: invalid)."""
        checks = [
            (n, getattr(self, n), ~(getattr(self, n) > 0), f"{n} must be positive")
            for n in _POSITIVE
        ]
        checks += [
            (n, getattr(self, n), ~(getattr(self, n) >= 0), f"{n} must be non-negative")
            for n in _NON_NEGATIVE
        ]
        checks += [
            (
                n,
                getattr(self, n),
                ~jnp.all(jnp.isfinite(getattr(self, n))),
                f"chassis point {n} must be finite",
            )
            for n in ("L", "E")
        ]
        # The geometry's own lengths (SwingAxle checks concrete ones when it is built; traced
        # ones, e.g. an optimiser's trial values, are checked here).
        checks += [
            (
                f"geometry.{n}",
                getattr(self.geometry, n),
                ~(getattr(self.geometry, n) > 0),
                f"link length {n} must be positive",
            )
            for n in _LENGTHS
        ]
        return checks

    def _checked(self) -> "NonlinearHalfCar":
        """The model with run-time checks on its (traced) parameters attached: an invalid value
        raises (`equinox.error_if`) with a message naming the parameter."""
        model = self
        for path, value, bad, message in self._value_checks():
            getter = _getter(path)
            model = eqx.tree_at(getter, model, eqx.error_if(getter(model), bad, message))
        return model

    def parameter_checks(self) -> list[ParameterCheck]:
        """Masses, inertia, stiffnesses and link lengths positive, damping non-negative,
        chassis points finite."""
        return [ParameterCheck(path, bad, text) for path, _, bad, text in self._value_checks()]

    # ------------------------------------------------------------------------------------
    # Kinematics

    def mass_matrix(self) -> Float[Array, "4 4"]:
        """`diag(m, J, m_1, m_2)`."""
        return jnp.diag(jnp.stack([self.m, self.J, self.m_1, self.m_2]))

    def _ports(self, q, sign, wheel):
        # `sign` ±1 and `wheel` the one-hot selector of the side's wheel in q[2:].
        z, phi = q[0], q[1]
        c, s = jnp.cos(sign * phi), jnp.sin(sign * phi)
        rotation = jnp.stack([jnp.stack([c, -s]), jnp.stack([s, c])])
        lift = jnp.stack([jnp.zeros_like(z), z])
        L = rotation @ self.L + lift
        E = rotation @ self.E + lift
        return jnp.concatenate([L, E, (self.E[1] + q[2:] @ wheel)[None]])

    def _side_arrays(self, dtype):
        return jnp.array([1.0, -1.0], dtype), jnp.eye(2, dtype=dtype)

    def port_positions(self, q: Float[Array, " 4"], side: int) -> Float[Array, " 5"]:
        """Positions `[L_y, L_z, E_y, E_z, G_z]` of one side's swing-axle ports, in that side's
        outboard frame, at coordinates `q`; their Jacobian over `q` is the chassis `J`.

        **Arguments:** `q = [z, φ, z_1, z_2]`; `side` +1 (right, side 1) or −1 (left, side 2).

        **Returns:** the five port positions [m].
        """
        if side not in (1, -1):
            raise ValueError(f"side must be +1 (right) or -1 (left), got {side}")
        q = as_float(q)
        signs, wheels = self._side_arrays(q.dtype)
        j = 0 if side == 1 else 1
        return self._ports(q, signs[j], wheels[j])

    def arm_reach(self, q: Float[Array, " 4"]) -> Float[Array, " 2"]:
        """`|G_z − E_z| / r4` of each side at `q`: 0 for a horizontal arm, 1 at the arm's reach
        (the simulation stops at `REACH_LIMIT`)."""
        signs = jnp.array([1.0, -1.0], dtype=q.dtype)
        # G_z − E_z with G_z = E_z,static + z_j and E rolled by s·φ and heaved by z.
        height = (self.E[1] + q[2:] - q[0] - signs * jnp.sin(q[1]) * self.E[0]
                  - jnp.cos(q[1]) * self.E[1])  # fmt: skip
        return jnp.abs(height) / self.geometry.r4

    def _pose(self, ports, checked: bool = False) -> tuple[SwingAxleState, Bool[Array, ""]]:
        """`(pose, ok)` at the port positions, the wheel height held inside the reach.

        Unchecked (the default): nothing raises and `ok` reports whether the mechanism
        assembled (the solvers' loops use the closed form `_rate_terms` instead). The
        parameter checks that could fail here (link lengths) do not change along a run and are
        made once, outside the loops
        (`_checked` or `_valid`); a damper mount that meets `L` mid-stroke makes the column
        length zero and the state non-finite, which the simulation reports as a failure.
        """
        L, E = ports[0:2], ports[2:4]
        r4 = self.geometry.r4
        reach = (ports[4] - E[1]) / r4
        reach = jnp.where(jnp.isfinite(reach), reach, 0.0)
        G_z = E[1] + r4 * jnp.clip(reach, -_REACH_CLAMP, _REACH_CLAMP)
        if checked:
            return self.geometry.solve_position(L, E, G_z), jnp.asarray(True)
        return self.geometry._assemble(L, E, G_z)

    def pose(self, q: Float[Array, " 4"], side: int) -> SwingAxleState:
        """The swing-axle pose of one side at coordinates `q`
        ([`bgjax.SwingAxle.solve_position`][] at the moved chassis points).

        Past the arm's reach the wheel height is held just inside it, so that the values stay
        finite; [`bgjax.simulate_nonlinear`][] stops and reports a state beyond
        `REACH_LIMIT`.
        """
        return self._pose(self.port_positions(q, side), checked=True)[0]

    def _rate_terms(self, q):
        """`(β1, ∂β1/∂z, ∂β1/∂φ, ∂β1/∂z_j, ok)`, each of both sides (right, left).

        The gradient of `β1(q)` through the ports and the assembly, in closed form for both
        sides at once: in the integrator's inner loop this costs a fraction of forward-mode
        autodiff of the assembly (no arctan2 for β6, which β1 does not need; no per-side
        vmap). `ok` as in `SwingAxle._assemble`: the link lengths are positive and the damper
        mount is off `L` (the wheel height is held inside the reach, as in `_pose`).
        """
        r1, r2, r4 = self.geometry.r1, self.geometry.r2, self.geometry.r4
        z, phi, wheel = q[0], q[1], q[2:]
        signs = jnp.array([1.0, -1.0], dtype=q.dtype)
        c, s = jnp.cos(phi), signs * jnp.sin(phi)  # cos and sin of each side's roll s·φ
        # D − L = R(s·φ) (E − L) + r1 (cos β5, sin β5): the heave cancels.
        p_y, p_z = self.E[0] - self.L[0], self.E[1] - self.L[1]
        # The wheel point's height over the moved pivot, in units of the arm's length.
        reach = (self.E[1] + wheel - z - s * self.E[0] - c * self.E[1]) / r4
        reach = jnp.where(jnp.isfinite(reach), reach, 0.0)
        sin5 = jnp.clip(reach, -_REACH_CLAMP, _REACH_CLAMP)
        cos5 = jnp.sqrt(1.0 - sin5**2)  # the branch cos β5 > 0
        d_y = c * p_y - s * p_z + r1 * cos5
        d_z = s * p_y + c * p_z + r1 * sin5
        rho = jnp.sqrt(d_y**2 + d_z**2)
        # ∂β1/∂q = (d/ρ) · ∂d/∂q; sin β5 moves with the wheel height inside the clamp only.
        inside = jnp.abs(reach) < _REACH_CLAMP
        per_sin5 = jnp.where(inside, r1 * (d_z - d_y * sin5 / cos5) / (rho * r4), 0.0)
        d_phi = signs * (d_y * (-s * p_y - c * p_z) + d_z * (c * p_y - s * p_z)) / rho
        d_phi = d_phi - per_sin5 * (signs * c * self.E[0] - jnp.sin(phi) * self.E[1])
        ok = (r1 > 0) & (r2 > 0) & (r4 > 0) & jnp.all(rho > 1e-9 * (1.0 + r1 + r2))
        return rho - r2, -per_sin5, d_phi, per_sin5, ok

    def _rates(self, q):
        """`(β1, rows, ok)` of both sides, `ok` whether both mechanisms assembled."""
        beta1, d_z, d_phi, d_wheel, ok = self._rate_terms(q)
        rows = jnp.concatenate([jnp.stack([d_z, d_phi], axis=1), jnp.diag(d_wheel)], axis=1)
        return beta1, rows, ok

    def spring_rate_rows(
        self, q: Float[Array, " 4"]
    ) -> tuple[Float[Array, " 2"], Float[Array, "2 4"]]:
        """`(β1, rows)`: both columns' extensions at `q` (right, left) and their rates over
        `q̇`, `β̇1 = rows @ q̇`; each row is `A_m[β̇1] · J`, the `β̇1` row of `A_m(β)` at the
        current pose times the chassis Jacobian `J = ∂ports/∂q` (computed as the gradient of
        `β1(q)`, which it is by definition, in closed form)."""
        beta1, rows, _ = self._rates(as_float(q))
        return beta1, rows

    # ------------------------------------------------------------------------------------
    # Statics

    def statics(self) -> NonlinearHalfCarStatics:
        """The static pose and preloads: at `q = 0` the spring preloads carry the body's weight
        (heave and roll balance; the mirrored sides carry equal shares) and the tyres carry
        the body and wheels.

        **Returns:** a [`NonlinearHalfCarStatics`][].
        """
        return _checked_statics(self)

    def _statics(self) -> NonlinearHalfCarStatics:
        """The statics, raising (`equinox.error_if`) if the springs cannot carry the body."""
        statics, ok = self._statics_and_validity()
        spring_force = eqx.error_if(
            statics.spring_force,
            ~ok,
            "the spring-damper axis is horizontal at the static pose: the springs cannot "
            "carry the body",
        )
        return statics._replace(spring_force=spring_force)

    def _statics_and_validity(self) -> tuple[NonlinearHalfCarStatics, Bool[Array, ""]]:
        """`(statics, ok)` without run-time errors: `ok` is false where the static pose does
        not assemble or the spring-damper axis is horizontal there (the statics are then
        finite placeholders)."""
        beta1, rows, assembled = self._rates(jnp.zeros(4, dtype=self.m.dtype))
        heave_ratio = rows[0, 0] + rows[1, 0]
        ok = assembled & (jnp.abs(heave_ratio) > _MIN_HEAVE_RATIO)
        heave_ratio = jnp.where(ok, heave_ratio, 1.0)
        # Heave: −(rows[0, 0] + rows[1, 0]) F0 − m g = 0; roll balances by symmetry.
        f0 = -self.m * self.g / heave_ratio
        spring_force = jnp.stack([f0, f0])
        # Wheel j: −rows[j, wheel j] F0 − m_j g + F_t,j = 0.
        tyre_force = jnp.stack([self.m_1, self.m_2]) * self.g + jnp.diagonal(rows[:, 2:]) * f0
        return NonlinearHalfCarStatics(beta1, spring_force, tyre_force), ok

    # ------------------------------------------------------------------------------------
    # Dynamics

    def _split(self, x, u):
        x, u = as_float(x), as_float(u)
        if x.shape != (8,):
            raise ValueError(f"state x = [q, q̇] must have shape (8,), got {x.shape}")
        if u.shape != (8,):
            raise ValueError(
                f"input u = [F (4), z0 (2), ż0 (2)] must have shape (8,), got {u.shape}"
            )
        return x[:4], x[4:], u[:4], u[4:6], u[6:]

    def _elements(self, x, u, statics):
        """Column extensions, spring-damper forces, the rate rows' terms (`_rate_terms`) and
        dynamic tyre loads."""
        q, qd, _, z0, z0d = self._split(x, u)
        beta1, d_z, d_phi, d_wheel, _ = self._rate_terms(q)
        k = jnp.stack([self.k_1, self.k_2])
        b = jnp.stack([self.b_1, self.b_2])
        rate = d_z * qd[0] + d_phi * qd[1] + d_wheel * qd[2:]  # rows @ q̇
        force = statics.spring_force + k * (beta1 - statics.beta1) + b * rate
        k_p = jnp.stack([self.k_p1, self.k_p2])
        b_p = jnp.stack([self.b_p1, self.b_p2])
        dynamic_tyre = k_p * (z0 - q[2:]) + b_p * (z0d - qd[2:])
        return beta1, force, (d_z, d_phi, d_wheel), dynamic_tyre

    def _accelerations(self, x, u, statics):
        q, _, forces, _, _ = self._split(x, u)
        beta1, spring, (d_z, d_phi, d_wheel), dynamic_tyre = self._elements(x, u, statics)
        # −rowsᵀ f + gravity + tyres, row by row of the rates' sparsity.
        body = -jnp.stack([d_z @ spring, d_phi @ spring]) - self.g * jnp.stack(
            [self.m, jnp.zeros_like(self.m)]
        )
        wheels = (-d_wheel * spring - self.g * jnp.stack([self.m_1, self.m_2])
                  + statics.tyre_force + dynamic_tyre)  # fmt: skip
        generalised = forces + jnp.concatenate([body, wheels])
        q_dd = generalised / jnp.stack([self.m, self.J, self.m_1, self.m_2])
        return q_dd, beta1, dynamic_tyre

    def _vector_field(self, x, u, statics):
        q_dd, _, _ = self._accelerations(x, u, statics)
        return jnp.concatenate([as_float(x)[4:], q_dd])

    def _output(self, x, u, statics):
        q_dd, beta1, dynamic_tyre = self._accelerations(x, u, statics)
        phi, phi_d = x[1], x[5]
        arm = self.E[0] + self.geometry.r4
        # Vertical acceleration of the body point at (±arm, 0): z̈ ± arm (cos φ φ̈ − sin φ φ̇²).
        rolling = arm * (jnp.cos(phi) * q_dd[1] - jnp.sin(phi) * phi_d**2)
        return jnp.concatenate([
            q_dd[:2],
            jnp.stack([q_dd[0] + rolling, q_dd[0] - rolling]),
            beta1 - statics.beta1,
            dynamic_tyre,
            q_dd[2:],
        ])  # fmt: skip

    def vector_field(
        self, t: Float[ArrayLike, ""], x: Float[ArrayLike, " 8"], u: Float[ArrayLike, " 8"]
    ) -> Float[Array, " 8"]:
        """`ẋ = f(x, u)` (time-invariant; `t` is accepted for diffrax's signature).

        **Arguments:** `t` [s]; `x = [q, q̇]`; `u = [F (4), z0 (2), ż0 (2)]`.

        **Returns:** `ẋ = [q̇, q̈]`.
        """
        del t
        return _vector_field(self, as_float(x), as_float(u))

    def output(self, x: Float[ArrayLike, " 8"], u: Float[ArrayLike, " 8"]) -> Float[Array, " 10"]:
        """The named outputs (`output_names`, in order) at state `x` and input `u`.

        **Returns:** body accelerations [m/s², rad/s²], suspension deflections [m], dynamic
        tyre loads [N] and wheel accelerations [m/s²].
        """
        return _output(self, as_float(x), as_float(u))

    # ------------------------------------------------------------------------------------
    # Small motions

    def linearised(self) -> HalfCar:
        """The linear [`bgjax.HalfCar`][] at the static pose
        ([`bgjax.HalfCar.from_swing_axle`][] with this model's geometry and parameters).

        It is the seed's roll-plane model, which keeps only the lateral positions of the
        anchors and the damper angle. It is the exact tangent of this model
        ([`NonlinearHalfCar.tangent_state_space`][]) when the damper is vertical at rest
        (`L_y = E_y + r1`) and the pivot is at the CM's height (`E_z = 0`); otherwise the
        tangent also holds the preload's geometric stiffness `F0 ∂²β1/∂q²` and the roll
        coupling of the anchors' lateral velocity (`cos β6 · (L_z − E_z) φ̇`), which the seed's
        model leaves out.
        """
        return HalfCar.from_swing_axle(
            self.geometry, self.L, self.E,
            m=self.m, J=self.J, m_1=self.m_1, m_2=self.m_2, k_1=self.k_1, k_2=self.k_2,
            b_1=self.b_1, b_2=self.b_2, k_p1=self.k_p1, k_p2=self.k_p2, b_p1=self.b_p1,
            b_p2=self.b_p2,
        )  # fmt: skip

    def tangent_state_space(self) -> tuple[Float[Array, "8 8"], Float[Array, "8 8"]]:
        """`(A, B)` of the exact linearisation `ẋ ≈ A x + B u` about the rest state
        (`x = 0`, `u = 0`), by automatic differentiation of the vector field."""
        return _tangent_state_space(self)


@eqx.filter_jit
def _tangent_state_space(model: NonlinearHalfCar):
    model = model._checked()
    statics = model._statics()
    x0 = jnp.zeros(8, dtype=model.m.dtype)
    a = jax.jacfwd(model._vector_field, argnums=0)(x0, x0, statics)
    b = jax.jacfwd(model._vector_field, argnums=1)(x0, x0, statics)
    return a, b


def _getter(path: str):
    """`"m"` -> `lambda model: model.m`; `"geometry.r1"` -> `lambda model: model.geometry.r1`."""

    def get(model):
        for name in path.split("."):
            model = getattr(model, name)
        return model

    return get


@eqx.filter_jit
def _checked_statics(model: NonlinearHalfCar) -> NonlinearHalfCarStatics:
    return model._checked()._statics()


@eqx.filter_jit
def _vector_field(model, x, u):
    model = model._checked()
    return model._vector_field(x, u, model._statics())


@eqx.filter_jit
def _output(model, x, u):
    model = model._checked()
    return model._output(x, u, model._statics())
