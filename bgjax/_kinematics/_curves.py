"""Kinematic curves of a corner suspension over its wheel travel: damper length and motion
ratio, camber and camber gain, track change, instant centre, roll-centre height, wheel rate.

Every travel point is one pose of the mechanism ([`SwingAxle.solve_position`][],
[`DoubleWishbone.solve_position`][]), all of them at once in one `jax.vmap`; the rates are rows
of the pose's Kinematic Constraint Matrix `A_m` (4.37, 4.44) at the wheel-point column, not
finite differences. The instant centre and the roll centre are built in homogeneous
coordinates, so parallel arms (an instant centre at infinity) still give a roll centre.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._types import ArrayLike, Float, as_float, is_concrete
from ._suspensions import DoubleWishbone, SwingAxle

__all__ = ["kinematic_curves"]

#: Arms whose lines meet at an angle with a sine below this are parallel: the instant centre
#: is at infinity (beyond ~1e9 times the arms' distance) and reported as such, not as a number.
PARALLEL_TOLERANCE = 1e-9

#: The variables, in order, with their units and meaning (the `xarray` attributes).
VARIABLES: dict[str, tuple[str, str]] = {
    "damper_length": ("m", "length of the spring-damper column L to D (beta1 + r2)"),
    "motion_ratio": ("m/m", "d(damper_length)/d(travel); negative where the damper shortens "
                     "in bump"),
    "camber": ("rad", "camber change from the design position, positive with the top of the "
               "wheel leaning outboard (+y): minus the carrier's anticlockwise rotation"),
    "camber_gain": ("rad/m", "d(camber)/d(travel)"),
    "track_change": ("m", "lateral movement of the contact patch from the design position, "
                     "positive outboard (+y)"),
    "instant_centre_y": ("m", "lateral position of the wheel carrier's instant centre "
                         "relative to the chassis (NaN where instant_centre_at_infinity)"),
    "instant_centre_z": ("m", "height of the wheel carrier's instant centre relative to the "
                         "chassis (NaN where instant_centre_at_infinity)"),
    "instant_centre_at_infinity": ("1", "the arms are parallel: the instant centre lies at "
                                   "infinity along them"),
    "roll_centre_height": ("m", "height of the roll centre (on the centre plane y = 0) above "
                           "the ground line through the contact patch"),
    "wheel_rate": ("N/m", "spring_rate * motion_ratio**2: vertical rate at the wheel point of a "
                   "spring of rate spring_rate along the damper axis"),
}  # fmt: skip


def _line(point, direction_angle):
    """The line through `point` along `u(angle)` in homogeneous form `(n, c)`, `n·x + c = 0`,
    with `n` a unit normal."""
    n = jnp.stack([-jnp.sin(direction_angle), jnp.cos(direction_angle)])
    return jnp.concatenate([n, -(n @ point)[None]])


# ----------------------------------------------------------------------------------------
# Per mechanism: assemble a pose (`solve`), rebuild it differentiably from its solved angles
# (`rebuild`), and measure what the curves need of it (`measure`). `points` holds the chassis
# points as the mechanism's solve_position takes them.


def _swing_axle_solve(axle: SwingAxle, points, travel, guess):
    L, E = points
    state, ok = axle._assemble(L, E, travel)
    return ok, jnp.stack([state.beta5]), state


def _swing_axle_rebuild(axle: SwingAxle, points, travel, angles):
    L, E = points
    return axle._assemble(L, E, travel)[0]  # closed form: cheaper than anything else


def _swing_axle_measure(axle: SwingAxle, points, travel, state):
    L, E = points
    # [ω_s, ω_h, β̇1, v_Gy] by v_Gz: the one column the rates over travel need
    a = axle.kinematic_matrix(state, check=False, inputs=("v_Gz",))
    return {
        "wheel": jnp.stack([state.G_y, travel]),
        "carrier": state.beta5,
        "damper_length": state.beta1 + axle.r2,
        "motion_ratio": a[2, 0],
        "carrier_rate": a[1, 0],
        # The arm turns about the pivot E: the instant centre, (y, z, 1) in homogeneous form.
        "instant_centre": jnp.concatenate([E, jnp.ones((1,), E.dtype)]),
    }


def _double_wishbone_solve(dw: DoubleWishbone, points, travel, guess):
    J, L, E = points
    state, ok = dw._assemble(J, L, E, travel, guess)
    return ok, jnp.stack([state.beta5, state.beta7, state.beta8]), state


def _double_wishbone_rebuild(dw: DoubleWishbone, points, travel, angles):
    """One Newton step on the 4-bar closure from solved angles (held constant): the same
    pose to rounding, and its derivatives those of the implicit-function theorem."""
    J, L, E = points
    args = (J, E, travel)
    step = jnp.linalg.solve(jax.jacfwd(dw._closure)(angles, args), dw._closure(angles, args))
    return dw._state_from_angles(L, E, angles - step)[0]


def _double_wishbone_measure(dw: DoubleWishbone, points, travel, state):
    J, L, E = points
    # [ω_h, ω_s, ω_b, ω_k, β̇1, v_Ry] by v_Rz: the one column the rates over travel need
    a = dw.kinematic_matrix(state, check=False, inputs=("v_Rz",))
    # The kingpin's instant centre: where the lower arm's line E→G meets the upper arm's J→B.
    lower, upper = _line(E, state.beta5), _line(J, state.beta7)
    return {
        "wheel": jnp.stack([state.R_y, travel]),
        "carrier": state.beta8,
        "damper_length": state.beta1 + dw.r2,
        "motion_ratio": a[4, 0],
        "carrier_rate": a[3, 0],
        "instant_centre": jnp.cross(lower, upper),  # third entry: sin(β7 − β5)
    }


def _poses(mechanism, points, travel, traced: bool):
    """Every pose in one vmap: `(ok, measures)`.

    Traced, the poses are solved without gradients first, then rebuilt from safe inputs (an
    unreachable point replaced by the first reachable one, its solved angles held constant),
    so that the gradients of the valid points stay finite whatever the others hold."""
    if isinstance(mechanism, SwingAxle):
        solve, rebuild, measure = _swing_axle_solve, _swing_axle_rebuild, _swing_axle_measure
    else:
        solve, rebuild = _double_wishbone_solve, _double_wishbone_rebuild
        measure = _double_wishbone_measure
    batch = {f: jax.vmap(f, in_axes=(None, None, 0, 0)) for f in (solve, rebuild, measure)}
    if not traced:  # concrete: nothing to differentiate, one pass
        ok, _, state = batch[solve](mechanism, points, travel, None)
        return ok, batch[measure](mechanism, points, travel, state)
    frozen = jax.lax.stop_gradient((mechanism, points, travel))
    ok, angles, _ = batch[solve](*frozen, None)  # the double wishbone from its default guess
    fallback = jnp.argmax(ok)  # the first reachable point (the design point if it is)
    travel = jnp.where(ok, travel, travel[fallback])
    angles = jax.lax.stop_gradient(jnp.where(ok[:, None], angles, angles[fallback]))
    state = batch[rebuild](mechanism, points, travel, angles)
    return ok, batch[measure](mechanism, points, travel, state)


# ----------------------------------------------------------------------------------------
# The curves, as pure functions of arrays


def _curves(mechanism, points, travel, wheel_radius, design_travel, spring_rate, traced):
    travel = jnp.concatenate([design_travel[None], travel])  # the design point first
    ok, pose = _poses(mechanism, points, travel, traced)
    design_ok, ok = ok[0], ok[1:]
    valid = ok & design_ok

    # Carrier rotation from the design position, wrapped to (−π, π].
    turn = pose["carrier"] - pose["carrier"][0]
    turn = jnp.arctan2(jnp.sin(turn), jnp.cos(turn))
    # The wheel plane is vertical at the design position and turns with the carrier: the
    # patch lies wheel_radius below the wheel point along it.
    wheel = pose["wheel"]
    patch = wheel + wheel_radius * jnp.stack([jnp.sin(turn), -jnp.cos(turn)], axis=1)

    # Instant centre (homogeneous (h_y, h_z, w)); at infinity where the arms are parallel.
    centre = pose["instant_centre"]
    h_y, h_z, w = centre[:, 0], centre[:, 1], centre[:, 2]
    at_infinity = ~(jnp.abs(w) >= PARALLEL_TOLERANCE)
    w_safe = jnp.where(at_infinity, 1.0, w)
    nan = jnp.asarray(jnp.nan, travel.dtype)
    centre_y = jnp.where(at_infinity, nan, h_y / w_safe)
    centre_z = jnp.where(at_infinity, nan, h_z / w_safe)

    # Roll centre: the line from the patch P through the instant centre (homogeneous, so
    # also along the arms when they are parallel) meets the centre plane y = 0 at
    # z = (P_z h_y − P_y h_z) / (h_y − P_y w).
    p_y, p_z = patch[:, 0], patch[:, 1]
    run = h_y - p_y * w  # the line's lateral extent (zero: a vertical line)
    rise = h_z - p_z * w
    vertical = ~(jnp.abs(run) > 1e-12 * jnp.hypot(run, rise))
    run_safe = jnp.where(vertical, 1.0, run)
    roll_centre_z = (p_z * h_y - p_y * h_z) / run_safe
    roll_centre_height = jnp.where(vertical, nan, roll_centre_z - p_z)

    out = {
        "travel": travel[1:],
        "damper_length": pose["damper_length"][1:],
        "motion_ratio": pose["motion_ratio"][1:],
        "camber": 0.0 - turn[1:],  # (0 − x, not −x: no −0.0 at the design point)
        "camber_gain": -pose["carrier_rate"][1:],
        "track_change": (p_y - p_y[0])[1:],
        "instant_centre_y": centre_y[1:],
        "instant_centre_z": centre_z[1:],
        "instant_centre_at_infinity": at_infinity[1:],
        "roll_centre_height": roll_centre_height[1:],
    }
    if spring_rate is not None:
        out["wheel_rate"] = spring_rate * out["motion_ratio"] ** 2
    for name, value in out.items():
        if name not in ("travel", "instant_centre_at_infinity"):
            out[name] = jnp.where(valid, value, nan)
    out["instant_centre_at_infinity"] = valid & out["instant_centre_at_infinity"]
    out["valid"] = valid
    out["design_valid"] = design_ok
    return out


def _pack(points, travel, wheel_radius, design_travel, spring_rate) -> np.ndarray:
    """Concrete arguments as one vector: an eager call transfers one array, not six."""
    spring = [] if spring_rate is None else [spring_rate[None]]
    return np.concatenate([travel, design_travel[None], wheel_radius[None], *spring, *points])


def _packed_curves(mechanism, packed, *, n_travel: int, spring: bool):
    n_points = 2 if isinstance(mechanism, SwingAxle) else 3
    travel, rest = packed[:n_travel], packed[n_travel:]
    design_travel, wheel_radius = rest[0], rest[1]
    spring_rate = rest[2] if spring else None
    flat = rest[3 if spring else 2 :]
    points = tuple(flat[2 * i : 2 * i + 2] for i in range(n_points))
    return _curves(mechanism, points, travel, wheel_radius, design_travel, spring_rate,
                   traced=False)  # fmt: skip


# A plain jit (its C++ dispatch costs a fraction of filter_jit's) of one array and the
# mechanism, for eager calls; traced calls run `_curves` inside the caller's trace.
_compiled_curves = jax.jit(_packed_curves, static_argnames=("n_travel", "spring"))


# ----------------------------------------------------------------------------------------
# The entry point


def _unreachable_reason(mechanism, points, value: float) -> str:
    if isinstance(mechanism, SwingAxle):
        E = np.asarray(points[1])
        r4 = float(mechanism.r4)
        if not abs(value - E[1]) < r4:
            return f"the wheel point is out of the arm's reach, |G_z - E_z| >= r4 = {r4:g} m"
        return "the damper mount D meets the chassis point L (the damper axis is undefined)"
    return (
        "the 4-bar J-B-G-E does not close there (upper arm r5 and kingpin r8 cannot meet), "
        "Newton did not converge from the default guess, or the damper mount D meets L"
    )


def _check_reachable(mechanism, points, travel, design_travel, out) -> None:
    valid = np.asarray(out["valid"])  # the one transfer of a call that succeeds
    if valid.all():
        return
    name = "G_z" if isinstance(mechanism, SwingAxle) else "R_z"
    if not bool(out["design_valid"]):
        value = float(design_travel)
        raise ValueError(
            f"design_travel = {value:g} m ({name}) cannot be reached: "
            f"{_unreachable_reason(mechanism, points, value)}; pass a reachable design_travel="
        )
    bad = np.flatnonzero(~valid)
    if bad.size:
        i = int(bad[0])
        value = float(travel[i])
        more = f" ({bad.size - 1} more after it)" if bad.size > 1 else ""
        raise ValueError(
            f"travel[{i}] = {value:g} m ({name}) cannot be reached{more}: "
            f"{_unreachable_reason(mechanism, points, value)}"
        )


def _to_dataset(mechanism, out: dict, wheel_radius, design_travel, spring_rate):
    try:
        import xarray as xr
    except ImportError as e:
        raise ImportError(
            "kinematic_curves(..., as_dataset=True) needs xarray: pip install 'bgjax[xarray]', "
            "or pass as_dataset=False for a dict of JAX arrays"
        ) from e
    out = jax.device_get(out)  # one transfer for all variables
    name = "G_z" if isinstance(mechanism, SwingAxle) else "R_z"
    carrier = "arm (beta5)" if isinstance(mechanism, SwingAxle) else "kingpin (beta8)"
    data_vars = {
        key: ("travel", np.asarray(out[key]), {"units": units, "long_name": meaning})
        for key, (units, meaning) in VARIABLES.items()
        if key in out
    }
    meaning = f"wheel-point height {name}, as solve_position takes it"
    travel = ("travel", np.asarray(out["travel"]), {"units": "m", "long_name": meaning})
    attrs = {
        "mechanism": type(mechanism).__name__,
        "wheel_carrier": carrier,
        "design_travel": float(design_travel),
        "wheel_radius": float(wheel_radius),
    }
    if spring_rate is not None:
        attrs["spring_rate"] = float(spring_rate)
    return xr.Dataset(data_vars, coords={"travel": travel}, attrs=attrs)


def _argument(x, name: str, dtype, shape: tuple[int, ...] | None = None):
    """`x` as a float array: numpy of `dtype` when every input is concrete (`dtype` not None:
    no JAX dispatch per argument in an eager call), JAX's own otherwise; `shape` checked."""
    x = as_float(x) if dtype is None else np.asarray(x, dtype=dtype)
    if shape is not None and x.shape != shape:
        what = "a point (y, z) of shape (2,)" if shape == (2,) else "a scalar"
        raise ValueError(f"{name} must be {what}, got shape {x.shape}")
    return x


def _check_nonnegative(x, name: str):
    if isinstance(x, np.ndarray):
        if not (np.isfinite(x) and x >= 0):
            raise ValueError(f"{name} must be finite and non-negative, got {float(x)}")
        return x
    return eqx.error_if(x, ~(x >= 0), f"{name} must be non-negative")


def kinematic_curves(
    mechanism: SwingAxle | DoubleWishbone,
    *,
    travel: Float[ArrayLike, " n"],
    L: ArrayLike,
    E: ArrayLike,
    J: ArrayLike | None = None,
    wheel_radius: Float[ArrayLike, ""],
    spring_rate: Float[ArrayLike, ""] | None = None,
    design_travel: Float[ArrayLike, ""] = 0.0,
    as_dataset: bool = True,
) -> Any:
    """A corner suspension's kinematic curves over its wheel travel.

    Planar, in the vehicle's y–z plane (METHOD.md §3): `y` lateral, outboard positive, with
    `y = 0` the vehicle's centre plane, so the chassis points must be given from it; `z` up.
    All lengths in metres, angles in radians.

    **Arguments:**

    - `mechanism`: a [`SwingAxle`][] or a [`DoubleWishbone`][].
    - `travel`: wheel-point heights, shape `(n,)`, as `solve_position` takes them: `G_z` for
      the swing axle, `R_z` for the double wishbone (absolute heights in the chassis frame,
      not displacements).
    - `L`, `E`: the chassis points, each `(y, z)`: damper top and lower-arm pivot.
    - `J`: the double wishbone's upper-arm pivot `(y, z)`; must be `None` for a swing axle.
    - `wheel_radius`: the contact patch lies this far below the wheel point along the wheel
      plane (non-negative).
    - `spring_rate`: optional rate [N/m] of a spring along the damper axis; gives `wheel_rate`.
    - `design_travel`: the design position's wheel-point height (default 0), where the wheel
      plane is vertical and camber and track change are zero. It must be reachable.
    - `as_dataset`: return an `xarray.Dataset` (needs the optional `xarray` dependency);
      `False`: a dict of JAX arrays, which can be traced (jit, vmap, grad).

    **Returns:** over the dimension `travel`:

    - `damper_length` [m]: the column's length L→D, `β1 + r2`.
    - `motion_ratio` [m/m]: d(damper_length)/d(travel), the `β̇1` row of `A_m` at the
      wheel-point column; negative where the damper shortens in bump.
    - `camber` [rad]: the wheel carrier's rotation from the design position (swing axle: the
      arm, `β5`; double wishbone: the kingpin, `β8`), in the SAE sense: positive with the top
      of the wheel leaning outboard, so `camber = −(β − β_design)`. A swing axle gains
      negative camber in bump.
    - `camber_gain` [rad/m]: d(camber)/d(travel), minus the `ω_h` (swing axle) or `ω_k`
      (double wishbone) row of `A_m` at the wheel-point column.
    - `track_change` [m]: the contact patch's lateral movement from the design position,
      positive outboard (one wheel's, not the axle's).
    - `instant_centre_y`, `instant_centre_z` [m]: the wheel carrier's instant centre of
      rotation relative to the chassis, in the chassis frame (swing axle: the pivot `E`;
      double wishbone: where the lines of the lower arm E→G and the upper arm J→B meet).
    - `instant_centre_at_infinity` (bool): the arms are parallel (the sine of the angle
      between them below `1e-9`); `instant_centre_y`, `instant_centre_z` are NaN there and
      the roll centre is built with the line through the patch parallel to the arms.
    - `roll_centre_height` [m]: where the line from the contact patch through the instant
      centre meets the centre plane `y = 0`, as a height above the (horizontal) ground line
      through the patch. NaN where that line is vertical (it never meets the centre plane).
    - `wheel_rate` [N/m], only with `spring_rate`: `spring_rate · motion_ratio²`, the vertical
      rate at the wheel point per unit travel of a spring of that rate along the damper axis;
      the term of the spring's preload times the motion ratio's own derivative is left out
      (exact for an unloaded spring, the usual installation-ratio convention).

    With `as_dataset=False` the dict also holds `travel`, `valid` (per point) and
    `design_valid`.

    **Unreachable travel.** With concrete inputs, a travel value the mechanism cannot reach
    (the arm out of reach, a 4-bar that cannot close, the damper mount on `L`) raises a
    `ValueError` that names the first such value and its index; so does an unreachable
    `design_travel`. Traced (inside `jit`, `vmap` or `grad`, `as_dataset=False` only), such a
    point is NaN in every variable and false in `valid`; an unreachable design position makes
    every point invalid. The gradients of the valid points stay finite. A negative
    `wheel_radius` or `spring_rate` is a `ValueError` (traced: an error at run time).

    The double wishbone is assembled at each point from its [`DoubleWishbone.default_guess`][]
    (kingpin upright, both arms outboard), the branch `solve_position` takes by default.
    """
    if not isinstance(mechanism, SwingAxle | DoubleWishbone):
        raise TypeError(
            "kinematic_curves takes a SwingAxle or a DoubleWishbone, got "
            f"{type(mechanism).__name__}"
        )
    if isinstance(mechanism, SwingAxle) and J is not None:
        raise ValueError("J is the double wishbone's upper-arm pivot; a SwingAxle has none")
    if isinstance(mechanism, DoubleWishbone) and J is None:
        raise ValueError("a DoubleWishbone needs J, its upper-arm pivot (y, z)")
    concrete = is_concrete(mechanism, travel, L, E, J, wheel_radius, spring_rate, design_travel)
    dtype = jnp.result_type(float) if concrete else None  # float64 with x64, else float32
    named = (("J", J), ("L", L), ("E", E)) if J is not None else (("L", L), ("E", E))
    points = tuple(_argument(p, f"point {n}", dtype, (2,)) for n, p in named)
    travel = _argument(travel, "travel", dtype)
    if travel.ndim != 1 or travel.shape[0] == 0:
        raise ValueError(
            f"travel must be a non-empty 1-D array of heights, got shape {travel.shape}"
        )
    wheel_radius = _argument(wheel_radius, "wheel_radius", dtype, ())
    wheel_radius = _check_nonnegative(wheel_radius, "wheel_radius")
    design_travel = _argument(design_travel, "design_travel", dtype, ())
    if spring_rate is not None:
        spring_rate = _argument(spring_rate, "spring_rate", dtype, ())
        spring_rate = _check_nonnegative(spring_rate, "spring_rate")
    if as_dataset and not concrete:
        raise ValueError(
            "kinematic_curves(..., as_dataset=True) needs concrete inputs; inside jit, vmap or "
            "grad pass as_dataset=False for a dict of JAX arrays"
        )
    if concrete:
        packed = _pack(points, travel, wheel_radius, design_travel, spring_rate)
        out = _compiled_curves(mechanism, packed, n_travel=travel.shape[0],
                               spring=spring_rate is not None)  # fmt: skip
        _check_reachable(mechanism, points, travel, design_travel, out)
    else:
        out = _curves(mechanism, points, travel, wheel_radius, design_travel, spring_rate,
                      traced=True)  # fmt: skip
    if as_dataset:
        return _to_dataset(mechanism, out, wheel_radius, design_travel, spring_rate)
    return out
