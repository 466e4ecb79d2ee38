"""Coupling mechanisms into a vehicle (seed 4.4.1–4.4.2).

*Computational coupling*: each corner's suspension is a module with power ports. Velocities
of its chassis anchor points and of the wheel go in; the spring-damper's deflection rate
comes out; efforts go back through the transpose of the same row (`A_mᵀ`). The modules share
one interface ([`AbstractCornerSuspension`][]) so a corner can be swapped between no geometry,
a swing axle and a double wishbone with nothing else changed.

*Analytic coupling*: [`couple_modules`][] assembles the modules' transformer moduli into the
vehicle's global structure and eliminates the internal variables (anchor velocities) with the
same name-based elimination as the mechanisms' loops ([`bgjax.LoopElimination`][]).
"""

import abc
from collections.abc import Sequence
from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._kinematics import (
    Body,
    DoubleWishbone,
    LoopElimination,
    SwingAxle,
    SwingAxleState,
)
from .._types import Array, ArrayLike, Float, as_float

__all__ = [
    "AbstractCornerSuspension",
    "DirectSuspension",
    "SwingArmSuspension",
    "Corner",
    "vehicle_transformers",
    "SwingAxleSuspension",
    "DoubleWishboneSuspension",
    "couple_modules",
    "anchor_velocity_rows",
]


class AbstractCornerSuspension(eqx.Module):
    """One corner's suspension as a power-port module, linearised at its static pose.

    Its ports are the velocities named by `input_names`: `v_<P>y`, `v_<P>z` of each chassis
    anchor point P (y outboard, z up) and the wheel's vertical velocity (last). Positions of
    the anchors are given relative to the vehicle's centre of mass, y measured outboard from
    the vehicle's centre plane. `rate_row()` is the spring-damper row of `A_m` over those
    ports; the efforts on the ports are `rate_row()ᵀ · f` for an element force `f`.
    """

    @property
    @abc.abstractmethod
    def input_names(self) -> tuple[str, ...]:
        """Port names; the wheel's vertical velocity last."""

    @abc.abstractmethod
    def anchor_points(self) -> dict[str, Float[Array, "2"] | None]:
        """Anchor name -> `(y_outboard, z)` relative to the CM, or `None` for the vehicle's own
        hard point at its corner (track/2, CM height)."""

    @abc.abstractmethod
    def rate_row(self) -> Float[Array, " n_in"]:
        """The deflection rate of the spring-damper over the input ports."""

    def flows(self, port_velocities: ArrayLike) -> Float[Array, ""]:
        """Forward through the module: the deflection rate from the port velocities."""
        return self.rate_row() @ as_float(port_velocities)

    def efforts(self, element_force: ArrayLike) -> Float[Array, " n_in"]:
        """Backward through the module: the port efforts from the element force (`A_mᵀ f`)."""
        return self.rate_row() * as_float(element_force)


class DirectSuspension(AbstractCornerSuspension):
    """No geometry: the spring-damper acts vertically between the chassis hard point H and the
    wheel, `A_m = [−1, 1]` over `[v_Hz, v_wheel]` (seed 4.4.1.2); rate positive in bump.

    An optional `motion_ratio` r (spring travel per wheel travel) scales the row to
    `[−r, r]`, as for a spring mounted part-way along a trailing arm.
    """

    motion_ratio: Float[Array, ""] = eqx.field(default=1.0, converter=as_float)

    @property
    def input_names(self) -> tuple[str, ...]:
        return ("v_Hz", "v_wheel")

    def anchor_points(self):
        return {"H": None}

    def rate_row(self):
        return self.motion_ratio * jnp.array([-1.0, 1.0])


class SwingAxleSuspension(AbstractCornerSuspension):
    """A swing axle at its static pose: the `β̇1` row of its `A_m` (4.37) over
    `[v_Ly, v_Lz, v_Ey, v_Ez, v_Gz]`; `β̇1` is the column's extension rate.

    **Arguments:** the geometry, the chassis points `L`, `E` as `(y_outboard, z)` relative to
    the CM, and the static wheel-point height `G_z`.
    """

    geometry: SwingAxle
    L: Float[Array, "2"] = eqx.field(converter=as_float)
    E: Float[Array, "2"] = eqx.field(converter=as_float)
    G_z: Float[Array, ""] = eqx.field(converter=as_float)

    @property
    def input_names(self) -> tuple[str, ...]:
        return ("v_Ly", "v_Lz", "v_Ey", "v_Ez", "v_wheel")

    def anchor_points(self):
        return {"L": self.L, "E": self.E}

    def rate_row(self):
        state = self.geometry.solve_position(self.L, self.E, self.G_z)
        return self.geometry.kinematic_matrix(state)[2]


class DoubleWishboneSuspension(AbstractCornerSuspension):
    """A double wishbone at its static pose: the `β̇1` row of its `A_m` (4.44) over
    `[v_Jy, v_Jz, v_Ly, v_Lz, v_Ey, v_Ez, v_Rz]`.

    **Arguments:** the geometry, chassis points `J`, `L`, `E` as `(y_outboard, z)` relative to
    the CM, the static wheel-point height `R_z`, and optionally the branch `guess`.
    """

    geometry: DoubleWishbone
    J: Float[Array, "2"] = eqx.field(converter=as_float)
    L: Float[Array, "2"] = eqx.field(converter=as_float)
    E: Float[Array, "2"] = eqx.field(converter=as_float)
    R_z: Float[Array, ""] = eqx.field(converter=as_float)
    guess: Float[Array, "3"] | None = None

    @property
    def input_names(self) -> tuple[str, ...]:
        return ("v_Jy", "v_Jz", "v_Ly", "v_Lz", "v_Ey", "v_Ez", "v_wheel")

    def anchor_points(self):
        return {"J": self.J, "L": self.L, "E": self.E}

    def rate_row(self):
        state = self.geometry.solve_position(self.J, self.L, self.E, self.R_z, self.guess)
        return self.geometry.kinematic_matrix(state)[4]


class SwingArmSuspension(AbstractCornerSuspension):
    """The roll-plane half car's linear swing arm (seed 4.4.1.1; METHOD.md §4): the swing
    axle's `β̇1` row at a horizontal arm (`β5 = 0`) with `β6 = alpha`, `r4 = l`, `r1 = l_m`,
    its upper anchor L at lateral distance `l_s` and its pivot E at `l_i` from the CM, both at
    CM height. Over the vertical velocities the row is
    `sin(alpha)·(−v_Lz + (1 − l_m/l)·v_Ez + (l_m/l)·v_wheel)`."""

    alpha: Float[Array, ""] = eqx.field(converter=as_float)
    l: Float[Array, ""] = eqx.field(converter=as_float)
    l_m: Float[Array, ""] = eqx.field(converter=as_float)
    l_s: Float[Array, ""] = eqx.field(converter=as_float)
    l_i: Float[Array, ""] = eqx.field(converter=as_float)

    @property
    def input_names(self) -> tuple[str, ...]:
        return ("v_Ly", "v_Lz", "v_Ey", "v_Ez", "v_wheel")

    def anchor_points(self):
        zero = jnp.zeros_like(self.l_s)
        return {"L": jnp.stack([self.l_s, zero]), "E": jnp.stack([self.l_i, zero])}

    def rate_row(self):
        # The column's length (β1 + r2) does not enter the β̇1 row; any positive value will do.
        axle = SwingAxle(r1=self.l_m, r2=jnp.ones_like(self.l), r4=self.l)
        state = SwingAxleState(
            beta5=jnp.zeros_like(self.alpha),
            beta6=self.alpha,
            beta1=jnp.zeros_like(self.alpha),
            G_y=self.l_i + self.l,
        )
        return axle.kinematic_matrix(state)[2]


def anchor_velocity_rows(
    point: Float[Array, "2"] | None,
    *,
    side: int,
    hard_point_y: ArrayLike,
    x: ArrayLike = 0.0,
) -> tuple[Float[Array, "3"], Float[Array, "3"]]:
    """Rows over the chassis velocities `(ż, φ̇, θ̇)` of an anchor's `(v_y, v_z)` in its corner's
    outboard frame: `v_z = ż + s·y·φ̇ − x·θ̇`, `v_y = −s·z·φ̇` for side `s` (+1 right, −1 left;
    roll φ > 0 raises the right side, pitch θ > 0 lowers the front).

    `point = None` stands for the corner's own hard point at `(hard_point_y, 0)`.
    """
    if side not in (1, -1):
        raise ValueError(f"side must be +1 (right) or -1 (left), got {side}")
    if point is None:
        y, z = as_float(hard_point_y), jnp.zeros(())
    else:
        y, z = point[0], point[1]
    x = as_float(x)
    zero = jnp.zeros_like(y)
    v_y = jnp.stack([zero, -side * z, zero])
    v_z = jnp.stack([jnp.ones_like(y), side * y, -x])
    return v_y, v_z


def couple_modules(
    modules: Sequence[tuple[str, Sequence[str], Sequence[str], ArrayLike]],
    independent: Sequence[str],
    outputs: Sequence[str],
) -> Float[Array, "n_out n_ind"]:
    """Analytic coupling: compose linear power-port modules by variable names.

    **Arguments:**

    - `modules`: `(name, input names, output names, matrix)` per module, with
      `outputs = matrix @ inputs`.
    - `independent`: the global independent velocities (e.g. `q̇` and the road velocities).
    - `outputs`: the global outputs wanted (e.g. the element deflection rates).

    Every other produced variable is an internal (intermediate) variable and is eliminated.
    Names are resolved with the same checks as [`bgjax.LoopElimination`][]; an internal loop
    is solved, and a singular one raises.

    **Returns:** the matrix from `independent` to `outputs`.
    """
    outputs = tuple(outputs)
    produced = [o for _, _, outs, _ in modules for o in outs]
    intermediate = tuple(o for o in produced if o not in outputs)
    bodies = [
        Body(name, tuple(ins), tuple(outs), lambda pose, k=k: pose[k])
        for k, (name, ins, outs, _) in enumerate(modules)
    ]
    loops = LoopElimination(bodies, independent, intermediate, outputs)
    matrices = tuple(as_float(m) for *_, m in modules)
    return loops(matrices).kinematic_matrix


class Corner(NamedTuple):
    """Where a suspension module sits on the vehicle.

    - `name`: e.g. `"FL"` or `"1"`; names the corner's elements `suspension_<name>` and
      `tyre_<name>`.
    - `suspension`: the module.
    - `x`: longitudinal position from the CM (forward positive).
    - `half_track`: lateral distance of the corner's hard point from the centre plane.
    - `side`: +1 right, −1 left.
    - `wheel`: the name of the wheel's coordinate rate among the vehicle's independent
      velocities; `road`: the name of the road velocity under it.
    """

    name: str
    suspension: AbstractCornerSuspension
    x: ArrayLike
    half_track: ArrayLike
    side: int
    wheel: str
    road: str


_BODY_COLUMNS = {"heave": 0, "roll": 1, "pitch": 2}


def vehicle_transformers(
    corners: Sequence[Corner],
    *,
    body: Sequence[str],
    independent: Sequence[str],
) -> tuple[Float[Array, "n_e n_q"], Float[Array, "n_e n_r"]]:
    """A vehicle's junction structure by analytic coupling of its modules.

    The chassis module maps the body velocities (`body`, a subsequence of
    `("heave", "roll", "pitch")`, each a rate named `<dof>_dot` in `independent`) to every
    anchor point's velocity; each corner's suspension module maps its anchors and wheel to its
    spring-damper rate; each tyre maps wheel and road to `ż0 − ż_wheel`. Eliminating the anchor
    velocities gives the element rates over `independent` (coordinate rates, then road rates).

    **Returns:** `(T, T_road)` with `δ̇ = T q̇ − T_road ż0`, elements ordered
    `suspension_<corner>` for every corner, then `tyre_<corner>`.
    """
    body = tuple(body)
    columns = [_BODY_COLUMNS[d] for d in body]
    chassis_rows, chassis_outputs, modules = [], [], []
    for c in corners:
        ports = c.suspension.input_names
        anchors = c.suspension.anchor_points()
        names = []
        for port in ports[:-1]:
            point_name, axis = port[2:-1], port[-1]
            v_y, v_z = anchor_velocity_rows(
                anchors[point_name], side=c.side, hard_point_y=c.half_track, x=c.x
            )
            chassis_rows.append((v_y if axis == "y" else v_z)[np.asarray(columns)])
            names.append(f"{c.name}.{port}")
        chassis_outputs += names
        modules.append(
            (
                f"suspension {c.name}",
                (*names, c.wheel),
                (f"suspension_{c.name}",),
                c.suspension.rate_row()[None, :],
            )
        )
    for c in corners:
        modules.append(
            (f"tyre {c.name}", (c.wheel, c.road), (f"tyre_{c.name}",), jnp.array([[-1.0, 1.0]]))
        )
    modules.insert(
        0,
        (
            "chassis",
            tuple(f"{d}_dot" for d in body),
            tuple(chassis_outputs),
            jnp.stack(chassis_rows),
        ),
    )
    elements = tuple(f"suspension_{c.name}" for c in corners) + tuple(
        f"tyre_{c.name}" for c in corners
    )
    g = couple_modules(modules, independent, elements)
    roads = [c.road for c in corners]
    n_q = len(independent) - len(roads)
    if tuple(independent[n_q:]) != tuple(roads):
        raise ValueError("independent must list the coordinate rates, then the road rates")
    return g[:, :n_q], -g[:, n_q:]
