"""Ride data in memory: one or more measured test runs, ready for fitting."""

import math
import numbers

import equinox as eqx
import jax.numpy as jnp

from .._roads import WheelInputs
from .._types import Array, Float

__all__ = ["RideRun"]


def _positive_finite(value) -> bool:
    return (
        isinstance(value, numbers.Real)
        and not isinstance(value, bool)
        and math.isfinite(value)
        and value > 0
    )


class RideRun(eqx.Module):
    """One measured test run, with or without the road under its wheels.

    - `road`: the road input under each wheel on the run's time grid, a
      [`bgjax.WheelInputs`][] (its `ts` is the run's uniform time grid); or `None` for a run
      whose road was not measured (`road_input: "none"` in a ride-data file), whose time grid
      is then `time`.
    - `measured`: the measured channels, shape `(n_times, n_channels)`, on the run's time grid
      `ts`.
    - `channels`: the channels' names, each one of the model's output channels
      (`heave_acceleration`, `suspension_deflection_FL`, `unsprung_acceleration_FL`, ...).
    - `units`: one unit string per channel (SI: `m/s^2`, `m`, `N`, `rad/s^2`).
    - `name`: a label for reports (e.g. the file it came from).
    - `time`: keyword only; the run's uniform time grid [s], shape `(n_times,)`, for a run
      without a road (`road=None`), where it is required; `None` when there is a road (its
      `road.ts` is the grid).
    - `speed`: keyword only; the vehicle's forward speed [m/s], a positive finite number.
      Required without a road (a road-free fit models the unmeasured road by its roughness
      per metre, which the speed turns into time); optional, and informative only, with one.
    - `wheelbase`: keyword only; the distance from the front to the rear axle [m], a positive
      finite number, or `None` (optional; with it a road-free full-car model can put the rear
      wheels on the front wheels' road, `wheelbase / speed` later).
    """

    road: WheelInputs | None
    measured: Float[Array, "n_times n_channels"]
    channels: tuple[str, ...] = eqx.field(static=True)
    units: tuple[str, ...] = eqx.field(static=True)
    name: str = eqx.field(static=True, default="run")
    time: Float[Array, " n_times"] | None = None
    speed: float | None = eqx.field(static=True, default=None)
    wheelbase: float | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        n_t = jnp.shape(self.measured)[0] if jnp.ndim(self.measured) else 0
        if self.road is None:
            if self.time is None:
                raise ValueError(
                    f"run {self.name!r}: a run without a road needs `time`, its time grid "
                    f"of shape (n_times,) = ({n_t},)"
                )
            if jnp.ndim(self.time) != 1 or jnp.shape(self.time)[0] != n_t:
                raise ValueError(
                    f"run {self.name!r}: `time` must be 1-D with one time per row of "
                    f"measured, shape ({n_t},), got {jnp.shape(self.time)}"
                )
            if not _positive_finite(self.speed):
                raise ValueError(
                    f"run {self.name!r}: a run without a road needs `speed`, the forward "
                    f"speed in m/s, a positive finite number; got {self.speed!r}"
                )
        else:
            if self.time is not None:
                raise ValueError(
                    f"run {self.name!r}: `time` is for a run without a road; with a road the "
                    "time grid is `road.ts`, so pass time=None"
                )
            n_t = self.road.ts.shape[0]
            if self.speed is not None and not _positive_finite(self.speed):
                raise ValueError(
                    f"run {self.name!r}: `speed` must be None or a positive finite number "
                    f"(m/s), got {self.speed!r}"
                )
        if self.wheelbase is not None and not _positive_finite(self.wheelbase):
            raise ValueError(
                f"run {self.name!r}: `wheelbase` must be None or a positive finite number "
                f"(m), got {self.wheelbase!r}"
            )
        if self.measured.ndim != 2 or self.measured.shape != (n_t, len(self.channels)):
            raise ValueError(
                f"run {self.name!r}: measured must have shape (n_times, n_channels) = "
                f"({n_t}, {len(self.channels)}), got {self.measured.shape}"
            )
        if len(self.units) != len(self.channels):
            raise ValueError(f"run {self.name!r}: one unit per channel is needed")
        if len(set(self.channels)) != len(self.channels):
            raise ValueError(f"run {self.name!r}: channel names repeat: {self.channels}")

    @property
    def has_road(self) -> bool:
        """Whether the run carries the road under its wheels (`road` is not `None`)."""
        return self.road is not None

    @property
    def ts(self) -> Float[Array, " n_times"]:
        """The run's time grid [s]: `road.ts` with a road, else `time`."""
        return self.road.ts if self.road is not None else self.time

    def channel(self, name: str) -> Float[Array, " n_times"]:
        if name not in self.channels:
            raise KeyError(f"run {self.name!r} has no channel {name!r}; it has {self.channels}")
        return self.measured[:, self.channels.index(name)]
