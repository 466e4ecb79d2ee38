"""Ride data files, loading: the files a path names, each file's table and metadata checked
against the format (layout, columns, units, sensors), its time grid checked (uniform, enough
samples) or resampled, and the run built (`RideRun` with its road input).

The loader only opens files for reading. Every problem raises `RideDataError` naming the file,
and where they apply the column and the row.
"""

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from .._roads import RoadProfile, WheelInputs, wheel_inputs
from ._data import RideRun
from ._formats import (
    _DATA_SUFFIXES,
    _LAYOUTS,
    _ONE_TRACK,
    _TWO_TRACKS,
    DEFAULT_MIN_SAMPLES,
    DEFAULT_TIME_TOLERANCE,
    RIDE_DATA_UNITS,
    RideDataError,
    _si_unit,
    _Table,
)
from ._readers import _metadata_of, _parse_metadata, _read_csv, _read_mdf, _read_npz, _read_sidecar

__all__ = ["load_ride_data", "ride_data_layout"]


def ride_data_layout(path: str | os.PathLike | Sequence[str | os.PathLike]) -> str:
    """The wheel layout that ride-data files hold, read from their metadata alone (the data
    tables are not read, so a file's other faults are left to `load_ride_data`).

    **Arguments:**

    - `path`: a data file, a directory of them or a sequence of data files, as for
        [`bgjax.load_ride_data`][].

    **Returns:**

    `"quarter_car"`, `"roll_half_car"` or `"full_car"`: the layout every file holds.

    **Raises:**

    `RideDataError` naming the file whose metadata is missing or malformed, whose layout is
    unknown, or (for several files) whose layout differs from the first file's.
    """
    first: tuple[Path, str] | None = None
    for file in _data_files(path):
        meta, meta_path = _metadata_of(file)
        layout = meta["layout"]
        if not isinstance(layout, str) or layout not in _LAYOUTS:
            raise RideDataError(
                meta_path, f"unknown 'layout' {layout!r}; choose one of {sorted(_LAYOUTS)}."
            )
        if first is None:
            first = (file, layout)
        elif layout != first[1]:
            raise RideDataError(
                file,
                f"holds {layout!r} ride data, but {first[0].name} holds {first[1]!r}: the "
                "files hold more than one layout.",
            )
    return first[1]


def load_ride_data(
    path: str | os.PathLike | Sequence[str | os.PathLike],
    *,
    resample: float | None = None,
    min_samples: int = DEFAULT_MIN_SAMPLES,
    time_tolerance: float = DEFAULT_TIME_TOLERANCE,
) -> list[RideRun]:
    """Read measured test runs from ride-data files, validating everything.

    Each data file is a CSV (`.csv`), NPZ (`.npz`) or MDF4 (`.mf4`, needs the optional
    `asammdf` package) with a JSON sidecar `<stem>.json` beside it (an NPZ may instead hold
    its metadata in an array `metadata`). The format and its rules are in `docs/ride-data.md`.
    Values are converted to SI units. The files are only opened for reading.

    **Arguments:**

    - `path`: a data file, a directory (every `.csv`, `.npz` and `.mf4` file in it, sorted by
        name, not recursive) or a sequence of data files.
    - `resample`: `None` to require uniform sampling (within `time_tolerance`); or a time step
        [s] onto which every column is linearly interpolated (`numpy.interp`), on the grid
        `t0 + k·resample` from the first time `t0` up to the last. Linear interpolation does
        not low-pass filter: downsample only data with no content above the new Nyquist
        frequency.
    - `min_samples`: the fewest samples a run may have, at least 2 (interpolation and the
        road rate need two). The default 100 is a floor below which no ride-model fit is
        meaningful — at 100 Hz it is one second, one period of body bounce — not a guarantee
        that a run is long enough.
    - `time_tolerance`: sampling counts as uniform when every time step differs from the
        median step by at most this fraction of it (the median, so that a dropped sample is
        reported at the row after the gap).

    **Returns:**

    A list of [`bgjax.RideRun`][], one per file, in the order of `path`. A run's `road` is a
    [`bgjax.WheelInputs`][] on the file's (or the resampled) time grid, or `None` for a file
    with `road_input: "none"`, whose run carries the grid as `time`. The sidecar's `speed`
    and `wheelbase`, where given, are the run's `speed` and `wheelbase`.

    **Raises:**

    `RideDataError` (a `ValueError`) naming the file, the column and the row; `ImportError`
    for an MDF4 file when `asammdf` is missing.
    """
    if not isinstance(min_samples, int) or isinstance(min_samples, bool) or min_samples < 2:
        raise ValueError(
            f"`min_samples` must be an integer of at least 2, got {_plain(min_samples)!r}."
        )
    if not (isinstance(time_tolerance, int | float) and 0 <= time_tolerance < 1):
        raise ValueError(
            f"`time_tolerance` must be a number in [0, 1), got {_plain(time_tolerance)!r}."
        )
    if resample is not None:
        if not (
            isinstance(resample, int | float | np.floating)
            and np.isfinite(resample)
            and resample > 0
        ):
            raise ValueError(
                f"`resample` must be None or a positive time step in s, got {_plain(resample)!r}."
            )
        resample = float(resample)
    runs = []
    for file in _data_files(path):
        runs.append(_load_one(file, resample, min_samples, float(time_tolerance)))
    return runs


def _plain(value):
    """A numpy scalar as the Python number it holds, so a message shows `0.5`, not
    `np.float64(0.5)`."""
    return value.item() if isinstance(value, np.generic) else value


def _data_files(path) -> list[Path]:
    if isinstance(path, str | os.PathLike):
        path = Path(path)
        if path.is_dir():
            files = sorted(
                p for p in path.iterdir() if p.is_file() and p.suffix.lower() in _DATA_SUFFIXES
            )
            if not files:
                raise RideDataError(
                    path, f"the directory holds no ride-data file ({', '.join(_DATA_SUFFIXES)})."
                )
            stems: dict[str, Path] = {}
            for file in files:
                if file.stem in stems:
                    raise RideDataError(
                        file,
                        f"shares its stem with {stems[file.stem].name}, so both would use the "
                        f"sidecar {file.stem}.json; rename one.",
                    )
                stems[file.stem] = file
            return files
        paths = [path]
    else:
        paths = [Path(p) for p in path]
        if not paths:
            raise ValueError("`path` is an empty list: give at least one ride-data file.")
    for file in paths:
        # existence first: a mistyped name is a missing file, whatever its suffix
        if not file.exists():
            raise RideDataError(file, "no such file or directory.")
        if file.suffix.lower() not in _DATA_SUFFIXES:
            raise RideDataError(
                file, f"unknown file type; ride data are {', '.join(_DATA_SUFFIXES)} files."
            )
        if not file.is_file():
            raise RideDataError(file, "not a file.")
    return paths


def _load_one(path: Path, resample, min_samples: int, time_tolerance: float) -> RideRun:
    suffix = path.suffix.lower()
    sidecar = path.with_suffix(".json")
    if suffix == ".npz":
        table, embedded = _read_npz(path)
        if embedded is not None and sidecar.exists():
            raise RideDataError(
                path,
                f"holds its metadata in the array 'metadata' and has a sidecar {sidecar.name} "
                "as well; keep one of them.",
            )
        if embedded is not None:
            meta, meta_path = _parse_metadata(path, embedded), path
        else:
            meta, meta_path = _read_sidecar(path, sidecar), sidecar
    else:
        meta, meta_path = _read_sidecar(path, sidecar), sidecar
        if suffix == ".csv":
            table = _read_csv(path)
        else:
            table, meta = _read_mdf(path, meta, meta_path)
    if "channel_map" in meta and suffix != ".mf4":
        raise RideDataError(meta_path, "'channel_map' applies to MDF4 files only.")
    return _build_run(table, meta, meta_path, resample, min_samples, time_tolerance)


def _check_metadata(meta: dict[str, Any], meta_path: Path, path: Path):
    """The sidecar's layout, road input, speed, wheelbase and name, each checked:
    `(layout_name, road_input, speed, wheelbase, name)`."""
    layout_name = meta["layout"]
    if not isinstance(layout_name, str) or layout_name not in _LAYOUTS:
        raise RideDataError(
            meta_path, f"unknown 'layout' {layout_name!r}; choose one of {sorted(_LAYOUTS)}."
        )
    layout = _LAYOUTS[layout_name]
    road_input = meta["road_input"]
    if road_input not in ("wheels", "profile", "none"):
        raise RideDataError(
            meta_path,
            f"'road_input' must be 'wheels', 'profile' or 'none', got {road_input!r}.",
        )
    speed = _positive_number(meta, "speed", meta_path)
    wheelbase = _positive_number(meta, "wheelbase", meta_path)
    if road_input == "none":
        if speed is None:
            raise RideDataError(
                meta_path,
                "a run without a road (road_input 'none') needs 'speed' (m/s), the forward "
                "speed it was driven at.",
            )
        if meta.get("jump_times"):
            raise RideDataError(
                meta_path,
                "'jump_times' mark steps of the road, but road_input is 'none' (no road).",
            )
    if road_input == "profile":
        if speed is None:
            raise RideDataError(meta_path, "a 'profile' road input needs 'speed' (m/s).")
        if layout.needs_wheelbase and wheelbase is None:
            raise RideDataError(
                meta_path,
                f"a 'profile' road input on layout {layout_name!r} needs 'wheelbase' (m).",
            )
    name = meta.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise RideDataError(meta_path, f"'name' must be a non-empty string, got {name!r}.")

    return layout_name, road_input, speed, wheelbase, name


def _in_si_units(table: _Table, factors: list[float], min_samples: int) -> np.ndarray:
    """The table's values, all finite and enough of them, converted to SI."""
    path = table.path
    data = table.data
    if not np.isfinite(data).all():
        sample, column = np.argwhere(~np.isfinite(data))[0]
        raise RideDataError(
            path,
            f"{float(data[sample, column])} is not a finite number (NaN or inf).",
            column=table.columns[column],
            row=int(table.rows[sample]),
            row_label=table.row_label,
        )
    n = data.shape[0]
    if n < min_samples:
        raise RideDataError(
            path,
            f"too few samples: {n}, at least {min_samples} needed (`min_samples`; a fit needs "
            "the run to span the model's slowest mode).",
        )
    # SI units; a factor of 1 leaves the file's numbers bit for bit. In place: the table is
    # this load's own array, and a long log's largest (a copy would double the peak memory).
    for j, f in enumerate(factors):
        if f != 1.0:
            data[:, j] *= f
    return data


def _uniform_time(table: _Table, data, resample, min_samples: int, time_tolerance: float):
    """`(ts, data)` on a uniform time grid: the file's own, checked (strictly increasing,
    steps within `time_tolerance` of the median step), or `resample`'s, interpolated."""
    path = table.path
    ts = data[:, 0]
    steps = np.diff(ts)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0)) + 1
        raise RideDataError(
            path,
            f"time must increase strictly; {float(ts[k])!r} s follows {float(ts[k - 1])!r} s "
            f"({table.row_label} {int(table.rows[k - 1])}).",
            column="time",
            row=int(table.rows[k]),
            row_label=table.row_label,
        )
    if resample is None:
        # the median, not the mean: one dropped sample shifts the mean step of every row (so
        # the first step would be reported), but leaves the median where the steps are
        median_step = float(np.median(steps))
        off = np.abs(steps - median_step) > time_tolerance * median_step
        if off.any():
            k = int(np.argmax(off)) + 1
            step, median = _distinct(float(steps[k - 1]), median_step)
            raise RideDataError(
                path,
                f"sampling is not uniform: the step to this {table.row_label} is {step} s, the "
                f"median step {median} s (tolerance {time_tolerance:g} of it); pass "
                "`resample=` a time step to interpolate onto a uniform grid.",
                column="time",
                row=int(table.rows[k]),
                row_label=table.row_label,
            )
    else:
        n = int(np.floor((ts[-1] - ts[0]) / resample + 1e-9)) + 1
        if n < min_samples:
            raise RideDataError(
                path,
                f"too few samples after resampling at {resample:g} s: {n}, at least "
                f"{min_samples} needed.",
            )
        grid = ts[0] + resample * np.arange(n)
        data = np.stack([grid] + [np.interp(grid, ts, col) for col in data[:, 1:].T], axis=1)
        ts = grid

    return ts, data


def _build_run(
    table: _Table,
    meta: dict[str, Any],
    meta_path: Path,
    resample: float | None,
    min_samples: int,
    time_tolerance: float,
) -> RideRun:
    """The run of one file's table and metadata, in steps: the metadata, the columns and
    their units, the values in SI, the time grid (checked or resampled), the run."""
    path = table.path
    layout_name, road_input, speed, wheelbase, name = _check_metadata(meta, meta_path, path)
    layout = _LAYOUTS[layout_name]

    quantities = _check_columns(table, layout_name, road_input)
    factors = _check_units(table, meta, meta_path, quantities)
    _check_sensors(meta, meta_path, table.columns)

    data = _in_si_units(table, factors, min_samples)
    ts, data = _uniform_time(table, data, resample, min_samples, time_tolerance)

    jump_ts = _jump_times(meta, meta_path, factors[0])
    columns = table.columns
    channel_index = [j for j, c in enumerate(columns) if c in layout.channels]
    if channel_index and channel_index == list(range(channel_index[0], channel_index[-1] + 1)):
        measured = jnp.asarray(data[:, channel_index[0] : channel_index[-1] + 1])  # a view
    else:
        measured = jnp.asarray(data[:, channel_index])
    channels = tuple(columns[j] for j in channel_index)
    units = tuple(_si_unit(quantities[columns[j]]) for j in channel_index)
    if road_input == "none":
        return RideRun(
            None,
            measured,
            channels,
            units,
            name=name,
            time=jnp.asarray(ts),
            speed=speed,
            wheelbase=wheelbase,
        )
    road = _road_inputs(layout_name, road_input, columns, ts, data, jump_ts, speed, wheelbase)
    return RideRun(
        road=road,
        measured=measured,
        channels=channels,
        units=units,
        name=name,
        speed=speed,
        wheelbase=wheelbase,
    )


def _distinct(a: float, b: float) -> tuple[str, str]:
    """Two numbers as text, with the fewest significant digits (at least 6) that tell them
    apart: a step off by a millionth must not print as the median it differs from."""
    for digits in range(6, 18):
        text_a, text_b = f"{a:.{digits}g}", f"{b:.{digits}g}"
        if text_a != text_b:
            return text_a, text_b
    return repr(a), repr(b)


def _road_inputs(
    layout_name: str,
    road_input: str,
    columns: list[str],
    ts: np.ndarray,
    data: np.ndarray,
    jump_ts: np.ndarray,
    speed: float | None,
    wheelbase: float | None,
) -> WheelInputs:
    """The per-wheel road input of a validated table, in SI units, on the time grid `ts`."""
    layout = _LAYOUTS[layout_name]
    if road_input == "wheels":
        elevation = np.stack([data[:, columns.index(c)] for c in layout.road_columns], axis=1)
        # the slope of the linear interpolant on each interval, last row repeated
        slope = np.diff(elevation, axis=0) / np.diff(ts)[:, None]
        return WheelInputs(
            ts=jnp.asarray(ts),
            elevation=jnp.asarray(elevation),
            elevation_rate=jnp.asarray(np.concatenate([slope, slope[-1:]], axis=0)),
            jump_ts=jnp.asarray(jump_ts),
            wheel_names=layout.wheel_names,
        )
    tracks = _TWO_TRACKS if _TWO_TRACKS[0] in columns else _ONE_TRACK
    profile = np.stack([data[:, columns.index(c)] for c in tracks], axis=1)
    n = ts.shape[0]
    time_step = (ts[-1] - ts[0]) / (n - 1)
    # the profile column is the road under the front axle: distance = speed·(t - t0)
    road = wheel_inputs(
        RoadProfile(start_distance=0.0, spacing=speed * time_step, elevation=profile),
        speed,
        layout=layout_name,
        wheelbase=wheelbase,
        time_step=time_step,
        n_times=n,
    )
    return WheelInputs(
        ts=jnp.asarray(ts),
        elevation=road.elevation,
        elevation_rate=road.elevation_rate,
        jump_ts=jnp.sort(jnp.concatenate([road.jump_ts + ts[0], jnp.asarray(jump_ts)])),
        wheel_names=road.wheel_names,
    )


def _positive_number(meta: dict[str, Any], key: str, meta_path: Path) -> float | None:
    if key not in meta:
        return None
    value = meta[key]
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not (math.isfinite(value) and value > 0)
    ):
        raise RideDataError(meta_path, f"'{key}' must be a positive number, got {value!r}.")
    return float(value)


def _check_columns(table: _Table, layout_name: str, road_input: str) -> dict[str, str]:
    """Each column's quantity kind; errors for unknown, misplaced or missing columns."""
    path, columns, row = table.path, table.columns, table.header_row
    row_label = "row"
    layout = _LAYOUTS[layout_name]
    if columns[0] != "time":
        raise RideDataError(
            path,
            "the first column must be 'time'.",
            column=columns[0],
            row=row,
        )
    all_road = {c: name for name, spec in _LAYOUTS.items() for c in spec.road_columns}
    all_profile = set(_ONE_TRACK + _TWO_TRACKS)
    road_columns = layout.road_columns if road_input == "wheels" else ()
    quantities = {"time": "time"}
    for name in columns[1:]:
        if name in layout.channels:
            quantities[name] = layout.channels[name]
        elif name in road_columns or (road_input == "profile" and name in all_profile):
            quantities[name] = "length"
        elif road_input == "none" and (name in all_road or name in all_profile):
            raise RideDataError(
                path,
                f"{'a road' if name in all_road else 'a profile'} column, but the sidecar says "
                'road_input "none" (no road was measured): drop the column, or set '
                "road_input to 'wheels' or 'profile'.",
                column=name,
                row=row,
                row_label=row_label,
            )
        elif name in all_road or name in all_profile:
            owner = (
                f"a road input of layout {all_road[name]!r}"
                if name in all_road
                else "a profile column"
            )
            expected = (
                ", ".join(layout.road_columns)
                if road_input == "wheels"
                else " or ".join("+".join(s) for s in layout.profile_columns)
            )
            raise RideDataError(
                path,
                f"{owner}, which does not match the sidecar's layout {layout_name!r} with "
                f"road_input {road_input!r}: its road columns are {expected}.",
                column=name,
                row=row,
                row_label=row_label,
            )
        else:
            raise RideDataError(
                path,
                f"unknown channel; layout {layout_name!r} has the channels "
                f"{', '.join(layout.channels)}.",
                column=name,
                row=row,
                row_label=row_label,
            )
    if road_input == "wheels":
        missing = [c for c in layout.road_columns if c not in columns]
        if missing:
            raise RideDataError(
                path,
                f"missing road column(s) {missing}: layout {layout_name!r} has the wheels "
                f"{', '.join(layout.road_columns)}.",
                column=missing[0],
                row=row,
                row_label=row_label,
            )
    elif road_input == "profile":
        present = tuple(c for c in columns if c in all_profile)
        if not any(set(present) == set(s) for s in layout.profile_columns):
            raise RideDataError(
                path,
                f"profile columns {list(present)} do not fit layout {layout_name!r}: give "
                f"{' or '.join('+'.join(s) for s in layout.profile_columns)}.",
                row=row,
                row_label=row_label,
            )
    if not any(name in layout.channels for name in columns):
        raise RideDataError(
            path,
            f"no measured channel; layout {layout_name!r} has {', '.join(layout.channels)}.",
            row=row,
            row_label=row_label,
        )
    return quantities


def _check_units(
    table: _Table, meta: dict[str, Any], meta_path: Path, quantities: dict[str, str]
) -> list[float]:
    units = meta["units"]
    if not isinstance(units, dict):
        raise RideDataError(meta_path, "'units' must be an object from column name to unit.")
    extra = [name for name in units if name not in quantities]
    if extra:
        raise RideDataError(
            meta_path,
            f"'units' names column(s) {extra} that {table.path.name} does not have.",
            column=extra[0],
        )
    factors = []
    for name in table.columns:
        quantity = quantities[name]
        accepted = RIDE_DATA_UNITS[quantity]
        if name not in units:
            raise RideDataError(
                meta_path,
                f"missing unit in 'units' (a {quantity.replace('_', ' ')}, in "
                f"{_si_unit(quantity)}).",
                column=name,
            )
        unit = units[name]
        if not isinstance(unit, str) or unit not in accepted:
            raise RideDataError(
                meta_path,
                f"unit {unit!r} is not a unit of {quantity.replace('_', ' ')}; accepted: "
                f"{', '.join(repr(u) for u in accepted)}.",
                column=name,
            )
        factors.append(accepted[unit])
    return factors


def _check_sensors(meta: dict[str, Any], meta_path: Path, columns: list[str]) -> None:
    sensors = meta.get("sensors", {})
    if not isinstance(sensors, dict):
        raise RideDataError(meta_path, "'sensors' must be an object keyed by column name.")
    for name in sensors:
        if name not in columns:
            raise RideDataError(
                meta_path,
                "'sensors' describes a column the data file does not have.",
                column=name,
            )


def _jump_times(meta: dict[str, Any], meta_path: Path, factor: float) -> np.ndarray:
    jumps = meta.get("jump_times", [])
    if not isinstance(jumps, list) or not all(
        isinstance(t, int | float) and not isinstance(t, bool) and math.isfinite(t) for t in jumps
    ):
        raise RideDataError(meta_path, "'jump_times' must be a list of finite numbers.")
    jumps = np.sort(np.asarray(jumps, dtype=float))
    return jumps * factor if factor != 1.0 else jumps
