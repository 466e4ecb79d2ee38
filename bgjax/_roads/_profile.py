"""Longitudinal road profiles and the per-wheel road inputs a vehicle sees when it drives them.

This is the hand-over between roads and the simulation layer. A `RoadProfile` knows distance
and elevation only; `wheel_inputs` turns it, a constant speed and a wheel layout into
`WheelInputs`: per-wheel elevation `z0(t)` and rate `ż0(t)` on one uniform time grid, plus the
times of the road's discontinuities. Nothing here knows about a vehicle beyond where its wheels
are (wheelbase, which track).
"""

from typing import TYPE_CHECKING, Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._checks import check_positive, is_concrete, scalar

if TYPE_CHECKING:  # diffrax is imported where it is used: the exact path never needs it
    import diffrax


class RoadProfile(eqx.Module):
    """A road's elevation along its length, on a uniform distance grid, for one or two tracks.

    Between grid points the road is linear (the piecewise-linear interpolant of the samples);
    before the first and after the last point it holds the end elevation, so a vehicle can stand
    on the road before it starts. Tracks are the wheel paths: one (both sides of the vehicle see
    the same road) or two, in the order left, right.

    **Arguments:**

    - `start_distance`: distance of the first grid point [m].
    - `spacing`: distance between grid points [m], positive.
    - `elevation`: elevation at the grid points [m], shape `(n_points, n_tracks)`, with
        `n_tracks` 1 or 2 and at least two points. A 1-D array is taken as one track.
    - `event_distances`: distances [m] where the road's slope or elevation is discontinuous
        (start and end of a bump, a kerb edge ...). They become `WheelInputs.jump_ts`. Empty for
        random and measured roads, whose slope changes at every grid point.
    """

    start_distance: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    spacing: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    elevation: Float[Array, "n_points n_tracks"] = eqx.field(converter=jnp.asarray)
    event_distances: Float[Array, " n_events"] = eqx.field(converter=jnp.asarray)

    def __init__(
        self,
        start_distance: ArrayLike,
        spacing: ArrayLike,
        elevation: ArrayLike,
        event_distances: ArrayLike | None = None,
    ):
        elevation = jnp.asarray(elevation, dtype=float)
        if elevation.ndim == 1:
            elevation = elevation[:, None]
        self.start_distance = scalar("start_distance", start_distance)
        self.spacing = scalar("spacing", spacing)
        self.elevation = elevation
        if event_distances is None:
            event_distances = jnp.zeros((0,))
        self.event_distances = jnp.asarray(event_distances, dtype=float)

    def __check_init__(self):
        if self.elevation.ndim != 2 or self.elevation.shape[1] not in (1, 2):
            raise ValueError(
                "RoadProfile `elevation` must have shape (n_points, n_tracks) with n_tracks 1 or "
                f"2 (left, right); got shape {self.elevation.shape}."
            )
        if self.elevation.shape[0] < 2:
            raise ValueError(
                f"RoadProfile needs at least 2 grid points, got {self.elevation.shape[0]}."
            )
        if self.event_distances.ndim != 1:
            raise ValueError(
                "RoadProfile `event_distances` must be 1-D, got shape "
                f"{self.event_distances.shape}."
            )
        if is_concrete(self.spacing) and not float(self.spacing) > 0:
            raise ValueError(f"RoadProfile `spacing` must be positive, got {float(self.spacing)}.")
        if is_concrete(self.elevation) and not np.all(np.isfinite(np.asarray(self.elevation))):
            raise ValueError("RoadProfile `elevation` must be finite (no NaN or inf).")

    @property
    def n_points(self) -> int:
        """Number of grid points."""
        return self.elevation.shape[0]

    @property
    def n_tracks(self) -> int:
        """Number of tracks: 1 (same road under both sides) or 2 (left, right)."""
        return self.elevation.shape[1]

    @property
    def distance(self) -> Float[Array, " n_points"]:
        """Distance of each grid point [m]."""
        return self.start_distance + self.spacing * jnp.arange(self.n_points)

    @property
    def length(self) -> Float[Array, ""]:
        """Distance from the first to the last grid point [m]."""
        return self.spacing * (self.n_points - 1)

    def elevation_at(self, distance: Float[ArrayLike, "*shape"]) -> Float[Array, "*shape n_tracks"]:
        """Elevation of each track at `distance` [m], linear between grid points, held at the ends.

        **Arguments:**

        - `distance`: distances [m], any shape.

        **Returns:**

        Elevation [m], shape `distance.shape + (n_tracks,)`.
        """
        distance = jnp.asarray(distance, dtype=float)
        grid = self.distance
        per_track = jax.vmap(lambda track: jnp.interp(distance, grid, track), out_axes=-1)
        return per_track(self.elevation.T)


# Wheel layouts: (name, track, longitudinal distance behind the front axle in wheelbases).
# Track 0 is the left track, 1 the right one; on a one-track road both map to it.
# The roll-plane half car is ordered (right, left): side 1 is +y (right) in the half car model.
_LAYOUTS = {
    "quarter_car": (("wheel", 0, 0.0),),
    "roll_half_car": (("right", 1, 0.0), ("left", 0, 0.0)),
    "pitch_half_car": (("front", 0, 0.0), ("rear", 0, 1.0)),
    "full_car": (
        ("front_left", 0, 0.0),
        ("front_right", 1, 0.0),
        ("rear_left", 0, 1.0),
        ("rear_right", 1, 1.0),
    ),
}

WheelLayout = Literal["quarter_car", "roll_half_car", "pitch_half_car", "full_car"]
"""The wheel layouts [`bgjax.wheel_inputs`][] knows: which wheels a model has, and which
track and axle each one runs on."""


class WheelInputs(eqx.Module):
    """Road elevation and its rate under each wheel, sampled on a uniform time grid.

    The signal between samples is the linear interpolant of the samples (a first-order hold).
    Two ways to use it, which see the very same input:

    - inside a diffrax vector field: `path = inputs.interpolation()` once, then
        `path.evaluate(t)` gives `z0(t)` and `path.derivative(t)` gives `ż0(t)` for all wheels;
        pass `inputs.jump_ts` to `diffrax.ClipStepSizeController(..., jump_ts=...)` (and, on
        a rough road whose slope changes at every sample, `step_ts=inputs.ts` saves the
        adaptive controller from rejecting steps at each kink);
    - for an exact discretisation of a linear model with a first-order hold on `z0` (and a
        zero-order hold on `ż0` over each step): the samples `elevation[k]` and
        `elevation_rate[k]`, the slope over `[ts[k], ts[k+1]]`.

    **Fields:**

    - `ts`: sample times [s], uniform, starting at 0 when the front axle is at the road's first
        grid point.
    - `elevation`: `z0` [m], shape `(n_times, n_wheels)`.
    - `elevation_rate`: `ż0` [m/s], shape `(n_times, n_wheels)`: row `k` is the slope of the
        interpolant on `[ts[k], ts[k+1]]` (the right derivative); the last row repeats the slope
        of the last interval.
    - `jump_ts`: sorted times [s] at which a wheel crosses one of the road's
        `event_distances`; may include times outside `[ts[0], ts[-1]]`.
    - `wheel_names`: the wheel order, e.g. `("front_left", "front_right", "rear_left",
        "rear_right")`.
    """

    ts: Float[Array, " n_times"]
    elevation: Float[Array, "n_times n_wheels"]
    elevation_rate: Float[Array, "n_times n_wheels"]
    jump_ts: Float[Array, " n_jumps"]
    wheel_names: tuple[str, ...] = eqx.field(static=True)

    def __check_init__(self):
        n_times = self.ts.shape[0]
        n_wheels = len(self.wheel_names)
        for name in ("elevation", "elevation_rate"):
            shape = getattr(self, name).shape
            if shape != (n_times, n_wheels):
                raise ValueError(
                    f"WheelInputs `{name}` must have shape (n_times, n_wheels) = "
                    f"({n_times}, {n_wheels}), got {shape}."
                )

    @property
    def n_wheels(self) -> int:
        """Number of wheels."""
        return len(self.wheel_names)

    def interpolation(self) -> "diffrax.LinearInterpolation":
        """The piecewise-linear `z0(t)` of all wheels, as a `diffrax.LinearInterpolation`.

        **Returns:**

        A path whose `evaluate(t)` is `z0(t)` and `derivative(t)` is `ż0(t)`, each of shape
        `(n_wheels,)`, for `t` in `[ts[0], ts[-1]]`.
        """
        import diffrax

        return diffrax.LinearInterpolation(ts=self.ts, ys=self.elevation)


def wheel_inputs(
    road: RoadProfile,
    speed: Float[ArrayLike, ""],
    *,
    layout: WheelLayout = "full_car",
    wheelbase: Float[ArrayLike, ""] | None = None,
    time_step: Float[ArrayLike, ""] | None = None,
    n_times: int | None = None,
) -> WheelInputs:
    """Per-wheel road inputs for a vehicle driving `road` at constant `speed`.

    At time `t` the front axle is at distance `start_distance + speed·t`; the rear axle is
    `wheelbase` behind it, so it sees the same track `wheelbase/speed` later. Left wheels run
    on the left track, right wheels on the right one (the same track on a one-track road).
    Before the road starts the rear wheels stand on the road's first elevation.

    **Arguments:**

    - `road`: the road.
    - `speed`: forward speed [m/s], positive.
    - `layout`: which wheels, in which order:
        - `"quarter_car"`: `(wheel,)` on the left track;
        - `"roll_half_car"`: `(right, left)`, side 1 then side 2 of the roll-plane half car;
        - `"pitch_half_car"`: `(front, rear)` on the left track;
        - `"full_car"`: `(front_left, front_right, rear_left, rear_right)`.
    - `wheelbase`: front to rear axle [m]; needed for `"pitch_half_car"` and `"full_car"`.
    - `time_step`: sample interval [s]; default `road.spacing / speed`, so the front wheels
        are sampled exactly at the road's grid points (and the rear ones too when the wheelbase
        is a multiple of the spacing): then the first-order hold reproduces the road exactly.
    - `n_times`: number of samples; default: enough for the front axle to reach the road's
        last grid point. Must be given when `time_step` or `speed` is traced (under `jit`),
        unless `time_step` is left at its default, where it is `road.n_points`.

    **Returns:**

    A `WheelInputs`.
    """
    if layout not in _LAYOUTS:
        raise ValueError(f"Unknown wheel `layout` {layout!r}; choose one of {sorted(_LAYOUTS)}.")
    wheels = _LAYOUTS[layout]
    needs_wheelbase = any(behind > 0 for _, _, behind in wheels)
    if needs_wheelbase and wheelbase is None:
        raise ValueError(f"Layout {layout!r} needs the `wheelbase` (front to rear axle, m).")
    speed = check_positive("speed", scalar("speed", speed))
    wheelbase = (
        check_positive("wheelbase", scalar("wheelbase", wheelbase))
        if wheelbase is not None
        else jnp.asarray(0.0)
    )

    if time_step is None:
        time_step = road.spacing / speed
        if n_times is None:
            n_times = road.n_points
    else:
        time_step = check_positive("time_step", scalar("time_step", time_step))
        if n_times is None:
            if not is_concrete(time_step, speed, road.spacing):
                raise ValueError(
                    "`n_times` must be given when `time_step` or `speed` is traced: the number "
                    "of samples fixes an array shape."
                )
            n_times = int(np.floor(float(road.length / (speed * time_step)) + 1e-9)) + 1
    if not isinstance(n_times, int) or n_times < 2:
        raise ValueError(f"`n_times` must be an integer of at least 2, got {n_times!r}.")

    track_of_wheel = np.array([min(track, road.n_tracks - 1) for _, track, _ in wheels])
    behind_front = jnp.asarray([behind for _, _, behind in wheels]) * wheelbase

    return _sample_wheels(
        road,
        speed,
        time_step,
        behind_front,
        track_of_wheel=tuple(int(t) for t in track_of_wheel),
        n_times=n_times,
        wheel_names=tuple(name for name, _, _ in wheels),
    )


@eqx.filter_jit
def _sample_wheels(
    road: RoadProfile,
    speed: Float[Array, ""],
    time_step: Float[Array, ""],
    behind_front: Float[Array, " n_wheels"],
    *,
    track_of_wheel: tuple[int, ...],
    n_times: int,
    wheel_names: tuple[str, ...],
) -> WheelInputs:
    ts = time_step * jnp.arange(n_times)
    # distance of each wheel's contact point: shape (n_times, n_wheels)
    wheel_distance = road.start_distance + speed * ts[:, None] - behind_front[None, :]
    tracks = road.elevation[:, np.asarray(track_of_wheel)]
    elevation = jax.vmap(jnp.interp, in_axes=(1, None, 1), out_axes=1)(
        wheel_distance, road.distance, tracks
    )
    slope_per_step = jnp.diff(elevation, axis=0) / time_step
    elevation_rate = jnp.concatenate([slope_per_step, slope_per_step[-1:]], axis=0)

    # a wheel reaches a road event when the front axle is `behind_front` past it
    crossing = (road.event_distances[:, None] - road.start_distance + behind_front[None, :]) / speed
    jump_ts = jnp.sort(crossing.reshape(-1))
    return WheelInputs(
        ts=ts,
        elevation=elevation,
        elevation_rate=elevation_rate,
        jump_ts=jump_ts,
        wheel_names=wheel_names,
    )
