"""Ride data in memory: one or more measured test runs, ready for fitting."""

import equinox as eqx

from .._roads import WheelInputs
from .._types import Array, Float

__all__ = ["RideRun"]


class RideRun(eqx.Module):
    """One measured test run.

    - `road`: the road input under each wheel on the run's time grid, a
      [`bgjax.WheelInputs`][] (its `ts` is the run's uniform time grid).
    - `measured`: the measured channels, shape `(n_times, n_channels)`, on `road.ts`.
    - `channels`: the channels' names, each one of the model's output channels
      (`heave_acceleration`, `suspension_deflection_FL`, ...).
    - `units`: one unit string per channel (SI: `m/s^2`, `m`, `N`, `rad/s^2`).
    - `name`: a label for reports (e.g. the file it came from).
    """

    road: WheelInputs
    measured: Float[Array, "n_times n_channels"]
    channels: tuple[str, ...] = eqx.field(static=True)
    units: tuple[str, ...] = eqx.field(static=True)
    name: str = eqx.field(static=True, default="run")

    def __check_init__(self):
        n_t = self.road.ts.shape[0]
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
    def ts(self) -> Float[Array, " n_times"]:
        return self.road.ts

    def channel(self, name: str) -> Float[Array, " n_times"]:
        if name not in self.channels:
            raise KeyError(f"run {self.name!r} has no channel {name!r}; it has {self.channels}")
        return self.measured[:, self.channels.index(name)]
