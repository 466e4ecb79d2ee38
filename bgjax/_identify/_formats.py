"""Ride data files, the format: the wheel layouts with their columns, the units each kind of
quantity accepts, the sidecar's keys, and the error every reader and check raises.

The format is documented in `docs/ride-data.md`. In short: a CSV (or NPZ) table with a `time`
column, the road input (per-wheel vertical displacement, or a longitudinal profile plus the speed,
or none at all plus the speed) and measured channels named as the model's output channels, and a
JSON sidecar `<stem>.json` with the wheel layout, the road input kind and every column's unit. MDF4
logger files (ASAM MDF) are read through the optional `asammdf` package, with the same sidecar plus
a mapping from logger channel names to bgjax names.
"""

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._models import CORNERS, STANDARD_GRAVITY

__all__ = ["RIDE_DATA_UNITS", "RideDataError", "ride_data_columns"]


FORMAT_VERSION = 1
DEFAULT_MIN_SAMPLES = 100
DEFAULT_TIME_TOLERANCE = 1e-6
_DATA_SUFFIXES = (".csv", ".npz", ".mf4")

# Units each kind of quantity accepts, and the factor that takes a value to SI. The first
# entry is the SI unit the loader converts to; the others are documented aliases.
RIDE_DATA_UNITS: dict[str, dict[str, float]] = {
    "time": {"s": 1.0, "ms": 1e-3},
    "length": {"m": 1.0, "mm": 1e-3, "cm": 1e-2},
    "acceleration": {
        "m/s^2": 1.0,
        "m/s²": 1.0,
        "m s-2": 1.0,
        "m/s2": 1.0,
        "g": STANDARD_GRAVITY,
    },
    "angular_acceleration": {
        "rad/s^2": 1.0,
        "rad/s²": 1.0,
        "rad s-2": 1.0,
        "rad/s2": 1.0,
        "deg/s^2": math.pi / 180.0,
        "deg/s²": math.pi / 180.0,
    },
    "force": {"N": 1.0, "kN": 1e3},
}
"""The units a ride-data sidecar may give each kind of quantity, with the factor that takes a
value to SI: `RIDE_DATA_UNITS[kind][unit]`. The first unit of each kind is the SI unit the
loader converts to; the others are accepted aliases."""


@dataclass(frozen=True)
class _Layout:
    wheel_names: tuple[str, ...]  # as `wheel_inputs` names them for this layout
    road_columns: tuple[str, ...]  # as the model's `road_inputs`, in the same order
    channels: dict[str, str]  # output channel -> quantity kind
    profile_columns: tuple[tuple[str, ...], ...]  # accepted sets of profile columns
    needs_wheelbase: bool


def _corner_channels(suffixes: Sequence[str]) -> dict[str, str]:
    channels = {}
    for kind, quantity in (
        ("sprung_acceleration", "acceleration"),
        ("suspension_deflection", "length"),
        ("tyre_load", "force"),
        ("unsprung_acceleration", "acceleration"),
    ):
        channels.update({f"{kind}{suffix}": quantity for suffix in suffixes})
    return channels


_ONE_TRACK = ("profile",)
_TWO_TRACKS = ("profile_left", "profile_right")  # the order of `RoadProfile` tracks

# The layouts of bgjax's ride models; channel names are the models' `output_names`.
_LAYOUTS: dict[str, _Layout] = {
    "quarter_car": _Layout(
        wheel_names=("wheel",),
        road_columns=("road",),
        channels=_corner_channels([""]),
        profile_columns=(_ONE_TRACK,),
        needs_wheelbase=False,
    ),
    "roll_half_car": _Layout(
        wheel_names=("right", "left"),
        road_columns=("road_1", "road_2"),
        channels={
            "heave_acceleration": "acceleration",
            "roll_acceleration": "angular_acceleration",
            **_corner_channels(["_1", "_2"]),
        },
        profile_columns=(_ONE_TRACK, _TWO_TRACKS),
        needs_wheelbase=False,
    ),
    "full_car": _Layout(
        wheel_names=("front_left", "front_right", "rear_left", "rear_right"),
        road_columns=tuple(f"road_{corner}" for corner in CORNERS),
        channels={
            "heave_acceleration": "acceleration",
            "roll_acceleration": "angular_acceleration",
            "pitch_acceleration": "angular_acceleration",
            **_corner_channels([f"_{corner}" for corner in CORNERS]),
        },
        profile_columns=(_ONE_TRACK, _TWO_TRACKS),
        needs_wheelbase=True,
    ),
}

_REQUIRED_KEYS = ("layout", "road_input", "units")
_OPTIONAL_KEYS = (
    "format_version",
    "name",
    "description",
    "speed",
    "wheelbase",
    "jump_times",
    "sensors",
    "channel_map",
)


def ride_data_columns(layout: str) -> dict[str, str]:
    """The columns a ride-data file of a wheel layout may hold, with their SI units.

    **Arguments:**

    - `layout`: `"quarter_car"`, `"roll_half_car"` or `"full_car"`.

    **Returns:**

    A dict column name -> SI unit: `time`, the per-wheel road columns, the profile columns
    and the measured channels (the model's output channels), in that order.
    """
    if layout not in _LAYOUTS:
        raise ValueError(f"Unknown wheel `layout` {layout!r}; choose one of {sorted(_LAYOUTS)}.")
    spec = _LAYOUTS[layout]
    profile = dict.fromkeys(name for names in spec.profile_columns for name in names)
    columns = {"time": "s"}
    columns.update({name: "m" for name in (*spec.road_columns, *profile)})
    columns.update({name: _si_unit(kind) for name, kind in spec.channels.items()})
    return columns


def _si_unit(quantity: str) -> str:
    return next(iter(RIDE_DATA_UNITS[quantity]))


class RideDataError(ValueError):
    """A ride-data file (or its sidecar) breaks the format.

    The message starts with the file, then the row and the column where they apply. The same
    are attributes, for programs:

    - `path`: the file at fault (the data file, or the sidecar for a metadata problem).
    - `column`: the column's name, or `None`.
    - `row`: for a CSV file the line number in the file (the header is the first line, so it
        matches an editor's line numbers); for NPZ and MDF4 the sample index from 0; or
        `None`.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        message: str,
        *,
        column: str | None = None,
        row: int | None = None,
        row_label: str = "row",
    ):
        self.path = str(path)
        self.column = column
        self.row = row
        where = [self.path]
        if row is not None:
            where.append(f"{row_label} {row}")
        if column is not None:
            where.append(f"column {column!r}")
        super().__init__(f"{', '.join(where)}: {message}")


@dataclass
class _Table:
    """A data file's columns as read, before any check of their meaning."""

    path: Path
    columns: list[str]
    data: np.ndarray  # (n_samples, n_columns), float64, in the file's units; owned: loading
    # converts it to SI in place
    rows: np.ndarray  # the row number reported in errors, per sample
    row_label: str  # "row" (CSV line numbers) or "sample" (array index)
    header_row: int | None  # where the column names are, for header errors
