"""Ride data files: measured test runs on disk, read with validation and written atomically.

The format is documented in `docs/ride-data.md`. In short: a CSV (or NPZ) table with a `time`
column, the road input (per-wheel vertical displacement, or a longitudinal profile plus the speed,
or none at all plus the speed) and measured channels named as the model's output channels, and a
JSON sidecar `<stem>.json` with the wheel layout, the road input kind and every column's unit. MDF4
logger files (ASAM MDF) are read through the optional `asammdf` package, with the same sidecar plus
a mapping from logger channel names to bgjax names.

The loader only opens files for reading. Every problem raises `RideDataError` naming the file,
and where they apply the column and the row.
"""

import csv
import io
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from .._io import write_atomically as _write_atomically
from .._models import CORNERS, STANDARD_GRAVITY
from .._roads import RoadProfile, WheelInputs, wheel_inputs
from ._data import RideRun

__all__ = [
    "RIDE_DATA_UNITS",
    "RideDataError",
    "load_ride_data",
    "ride_data_columns",
    "ride_data_layout",
    "save_ride_data",
]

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


def _metadata_of(path: Path) -> tuple[dict[str, Any], Path]:
    """`(metadata, where it was read)` of one data file, without reading its table."""
    sidecar = path.with_suffix(".json")
    if path.suffix.lower() == ".npz":
        array = None
        try:
            with np.load(path, allow_pickle=False) as archive:
                array = archive["metadata"] if "metadata" in archive.files else None
            readable = array is None or (array.shape == () and array.dtype.kind == "U")
        except Exception:  # numpy raises several types for a file that is no NPZ
            readable = False
        # what the quick look cannot read, the full reader rejects with the reason
        embedded = (None if array is None else str(array)) if readable else _read_npz(path)[1]
        if embedded is not None:
            if sidecar.exists():
                raise RideDataError(
                    path,
                    f"holds its metadata in the array 'metadata' and has a sidecar "
                    f"{sidecar.name} as well; keep one of them.",
                )
            return _parse_metadata(path, embedded), path
    return _read_sidecar(path, sidecar), sidecar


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


# ----------------------------------------------------------------------------------------------
# reading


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


def _read_sidecar(path: Path, sidecar: Path) -> dict[str, Any]:
    if not sidecar.is_file():
        raise RideDataError(
            path, f"no sidecar: the metadata file {sidecar.name} must lie beside it."
        )
    try:
        text = sidecar.read_text(encoding="utf-8")
    except UnicodeDecodeError as error:
        raise RideDataError(sidecar, f"not UTF-8 text ({error}).") from None
    return _parse_metadata(sidecar, text)


def _parse_metadata(meta_path: Path, text: str) -> dict[str, Any]:
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as error:
        raise RideDataError(
            meta_path, f"not valid JSON: {error.msg} (line {error.lineno}, column {error.colno})."
        ) from None
    if not isinstance(meta, dict):
        raise RideDataError(meta_path, "the metadata must be a JSON object ({...}).")
    missing = [key for key in _REQUIRED_KEYS if key not in meta]
    if missing:
        raise RideDataError(
            meta_path, f"missing required key(s) {missing}; required are {list(_REQUIRED_KEYS)}."
        )
    unknown = [key for key in meta if key not in _REQUIRED_KEYS + _OPTIONAL_KEYS]
    if unknown:
        raise RideDataError(
            meta_path,
            f"unknown key(s) {unknown}; allowed are {list(_REQUIRED_KEYS + _OPTIONAL_KEYS)}.",
        )
    version = meta.get("format_version", FORMAT_VERSION)
    if version != FORMAT_VERSION:
        raise RideDataError(
            meta_path, f"format_version {version!r} is not supported (this is {FORMAT_VERSION})."
        )
    return meta


def _read_csv(path: Path) -> _Table:
    """A CSV file's table: parsed by pandas' C reader where the file is plain (the header,
    then one row of numbers per line), by `_read_csv_rows` otherwise, which also gives every
    error its row and column."""
    table = _read_csv_fast(path)
    return _read_csv_rows(path) if table is None else table


def _read_csv_fast(path: Path) -> _Table | None:
    """The fast parse, or `None` where it cannot vouch for the result: a header it cannot
    read, or any cell that is not a plain number (quoted cells too). Blank lines among the
    data (which the row-by-row reader skips) and missing cells read as `NaN`, not told apart
    from a written `nan`: any `NaN` defers, so that each line after the header is one row and
    the row numbers hold."""
    import pandas as pd

    try:
        header, header_row = None, 0
        with path.open(encoding="utf-8-sig", newline="") as file:
            reader = csv.reader(file)  # as the row-by-row reader finds it
            for lines, cells in enumerate(reader, start=1):
                if reader.line_num != lines:  # a quoted line break: pandas counts rows
                    return None
                if not cells or (len(cells) == 1 and not cells[0].strip()):
                    continue
                if cells[0].lstrip().startswith("#"):
                    continue
                header, header_row = [cell.strip() for cell in cells], reader.line_num
                break
        if header is None:
            return None
        _check_header(path, header, header_row)
        # No `names`: pandas then takes the column count from the first row and refuses a
        # longer row (with names, surplus cells would silently become an index). No quoting:
        # a quoted cell (which could hide a line break) fails the parse and defers.
        frame = pd.read_csv(
            path, header=None, skiprows=header_row, skipinitialspace=True,
            skip_blank_lines=False, dtype=np.float64, engine="c", encoding="utf-8-sig",
            quoting=csv.QUOTE_NONE,
        )  # fmt: skip
        # The frame's own block (column-major), no copy: this is the largest array loading
        # holds, and the checks after it read it column by column.
        data = frame.to_numpy(dtype=np.float64, copy=False)
        del frame
        if data.shape[1] != len(header):
            return None
    except RideDataError:
        raise
    except Exception:  # malformed for the fast parse: the row-by-row reader says where
        return None
    # Every line after the header is a row: a blank one reads as NaN, so any NaN defers.
    if np.isnan(data).any():
        return None
    rows = np.arange(header_row + 1, header_row + 1 + data.shape[0])
    return _Table(path, header, data, rows, "row", header_row)


def _read_csv_rows(path: Path) -> _Table:
    try:
        text = path.read_text(encoding="utf-8-sig")  # -sig: a spreadsheet's byte-order mark
    except UnicodeDecodeError as error:
        raise RideDataError(path, f"not UTF-8 text ({error}).") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    header, header_row, rows, values = None, None, [], []
    try:
        for cells in reader:
            line = reader.line_num
            if not cells or (len(cells) == 1 and not cells[0].strip()):
                continue
            if cells[0].lstrip().startswith("#"):
                continue
            cells = [cell.strip() for cell in cells]
            if header is None:
                header, header_row = cells, line
                _check_header(path, header, header_row)
                continue
            if len(cells) != len(header):
                raise RideDataError(
                    path,
                    f"{len(cells)} cells, but the header (row {header_row}) names "
                    f"{len(header)} columns.",
                    row=line,
                )
            numbers = []
            for name, cell in zip(header, cells):
                try:
                    numbers.append(float(cell))
                except ValueError:
                    raise RideDataError(
                        path, f"{cell!r} is not a number.", column=name, row=line
                    ) from None
            rows.append(line)
            values.append(numbers)
    except csv.Error as error:
        raise RideDataError(path, f"malformed CSV: {error}.", row=reader.line_num) from None
    if header is None:
        raise RideDataError(path, "empty: no header row naming the columns.")
    data = np.asarray(values, dtype=float).reshape(len(values), len(header))
    return _Table(path, header, data, np.asarray(rows), "row", header_row)


def _check_header(path: Path, header: list[str], row: int | None) -> None:
    for index, name in enumerate(header):
        if not name:
            raise RideDataError(path, f"column {index + 1} has no name.", row=row)
    seen = set()
    for name in header:
        if name in seen:
            raise RideDataError(path, "the column name appears twice.", column=name, row=row)
        seen.add(name)


def _read_npz(path: Path) -> tuple[_Table, str | None]:
    try:
        archive = np.load(path, allow_pickle=False)
    except Exception as error:  # numpy raises several types for a file that is no NPZ
        raise RideDataError(path, f"not a readable NPZ archive ({error}).") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise RideDataError(path, "not an NPZ archive (a single .npy array?).")
    with archive:
        arrays, metadata = {}, None
        for key in archive.files:
            try:
                array = archive[key]
            except ValueError as error:  # object arrays need pickle, which we refuse
                raise RideDataError(path, f"cannot be read ({error}).", column=key) from None
            if key == "metadata":
                if array.shape != () or array.dtype.kind != "U":
                    raise RideDataError(
                        path, "the 'metadata' array must be a 0-d string (the JSON text)."
                    )
                metadata = str(array)
                continue
            if array.ndim != 1:
                raise RideDataError(
                    path,
                    f"must be 1-D (one value per sample), got shape {array.shape}.",
                    column=key,
                )
            if array.dtype.kind not in "iuf":
                raise RideDataError(
                    path, f"must hold real numbers, got dtype {array.dtype}.", column=key
                )
            arrays[key] = array.astype(float)
    if "time" not in arrays:
        raise RideDataError(path, "no array 'time'.")
    columns = ["time"] + [key for key in arrays if key != "time"]
    n = arrays["time"].shape[0]
    for name in columns:
        if arrays[name].shape[0] != n:
            short = min(n, arrays[name].shape[0])
            raise RideDataError(
                path,
                f"has {arrays[name].shape[0]} samples but 'time' has {n}: every column needs "
                "the same length.",
                column=name,
                row=short,
                row_label="sample",
            )
    data = np.stack([arrays[name] for name in columns], axis=1)
    return _Table(path, columns, data, np.arange(n), "sample", None), metadata


def _read_mdf(path: Path, meta: dict[str, Any], meta_path: Path) -> tuple[_Table, dict[str, Any]]:
    try:
        from asammdf import MDF
    except ImportError as error:
        raise ImportError(
            f"{path}: reading MDF4 files needs the optional extra 'mdf' "
            "(pip install 'bgjax[mdf]', which installs asammdf)."
        ) from error
    channel_map = meta.get("channel_map")
    if not isinstance(channel_map, dict) or not channel_map:
        raise RideDataError(
            meta_path,
            "an MDF4 file needs 'channel_map': an object from logger channel names to bgjax "
            "column names.",
        )
    targets = list(channel_map.values())
    for target in targets:
        if not isinstance(target, str) or target == "time":
            raise RideDataError(
                meta_path,
                f"'channel_map' value {target!r} must be a bgjax column name other than 'time' "
                "(the time comes from the file's master channel).",
            )
        if targets.count(target) > 1:
            raise RideDataError(meta_path, "two logger channels map to it.", column=target)
    # units from the sidecar, else the logger's own; the master channel is in seconds
    units = dict(meta["units"]) if isinstance(meta["units"], dict) else None
    signals = {}
    with MDF(str(path)) as mdf:
        for logger_name, target in channel_map.items():
            try:
                signal = mdf.get(logger_name)
            except Exception:  # asammdf raises MdfException for a missing channel
                raise RideDataError(
                    path,
                    f"the logger channel {logger_name!r} (mapped to {target!r}) is missing.",
                    column=target,
                ) from None
            samples = np.asarray(signal.samples)
            if samples.ndim != 1 or samples.dtype.kind not in "iuf":
                raise RideDataError(
                    path,
                    f"logger channel {logger_name!r} is not a scalar numeric signal.",
                    column=target,
                )
            if units is not None and target not in units and getattr(signal, "unit", ""):
                units[target] = signal.unit
            signals[target] = (np.asarray(signal.timestamps, dtype=float), samples.astype(float))
    if units is not None:
        meta = dict(meta, units={**units, "time": "s"})
    first = targets[0]
    ts = signals[first][0]
    for target in targets[1:]:
        if not np.array_equal(signals[target][0], ts):
            raise RideDataError(
                path,
                f"its time stamps differ from those of {first!r}; bgjax needs one time base "
                "(resample the channels to a common raster in the logger software).",
                column=target,
            )
    data = np.stack([ts] + [signals[target][1] for target in targets], axis=1)
    table = _Table(path, ["time", *targets], data, np.arange(ts.shape[0]), "sample", None)
    return table, meta


def _build_run(
    table: _Table,
    meta: dict[str, Any],
    meta_path: Path,
    resample: float | None,
    min_samples: int,
    time_tolerance: float,
) -> RideRun:
    path = table.path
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

    quantities = _check_columns(table, layout_name, road_input)
    factors = _check_units(table, meta, meta_path, quantities)
    _check_sensors(meta, meta_path, table.columns)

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


# ----------------------------------------------------------------------------------------------
# writing


def save_ride_data(
    path: str | os.PathLike,
    run: RideRun,
    *,
    overwrite: bool = False,
    sensors: Mapping[str, Any] | None = None,
    description: str | None = None,
) -> list[Path]:
    """Write one run as a ride-data file: CSV plus JSON sidecar, or a self-contained NPZ.

    The road is written as per-wheel displacement columns (`road_input: "wheels"`), or, for a run
    without a road (`run.road` is `None`), not at all (`road_input: "none"`, the layout read from
    the run's channels); the run's `speed` and `wheelbase`, where set, go into the sidecar. The road
    rate is not stored, since the loader recomputes it as the slope of the linear interpolant (which
    is what `wheel_inputs` gives). Floats are written with `repr`, the shortest text that reads back
    to the same float64, so `load_ride_data` reproduces the run exactly. Each file is written to a
    temporary file in the same directory and moved into place, so a reader never sees half a file
    and an interrupted write leaves nothing behind.

    **Arguments:**

    - `path`: the data file, ending in `.csv` (the sidecar `<stem>.json` goes beside it) or
        `.npz` (the metadata goes inside, as the array `metadata`).
    - `run`: the run, a [`bgjax.RideRun`][] with one of the layouts' wheel sets, or without a
        road and with channels of one layout only (a per-wheel channel tells the roll half
        car from the full car).
    - `overwrite`: replace existing files; without it an existing file is an error and
        nothing is written.
    - `sensors`: optional sensor metadata per column (type, position, serial number ...),
        stored in the sidecar for people; the loader checks only that it names columns.
    - `description`: optional free text for the sidecar.

    **Returns:**

    The paths written (data file first).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".npz"):
        raise ValueError(f"{path}: save_ride_data writes .csv or .npz files.")
    layout_name = _layout_of(run)
    layout = _LAYOUTS[layout_name]
    road_columns = layout.road_columns if run.has_road else ()
    columns = ["time", *road_columns, *run.channels]
    ts = np.asarray(run.ts, dtype=float)
    road = [np.asarray(run.road.elevation, float)] if run.has_road else []
    data = np.concatenate([ts[:, None], *road, np.asarray(run.measured, float)], axis=1)
    units = {"time": "s", **{c: "m" for c in road_columns}}
    units.update(zip(run.channels, run.units))
    meta: dict[str, Any] = {
        "format_version": FORMAT_VERSION,
        "name": run.name,
        "layout": layout_name,
        "road_input": "wheels" if run.has_road else "none",
        "units": units,
    }
    if run.speed is not None:
        meta["speed"] = float(run.speed)
    if run.wheelbase is not None:
        meta["wheelbase"] = float(run.wheelbase)
    if run.has_road and run.road.jump_ts.shape[0]:
        meta["jump_times"] = [float(t) for t in np.asarray(run.road.jump_ts)]
    if sensors:
        meta["sensors"] = dict(sensors)
    if description is not None:
        meta["description"] = description
    # validate exactly as the loader will, before anything touches the disk
    # (on a copy: loading converts the table's units in place)
    table = _Table(path, columns, data.copy(), np.arange(ts.shape[0]), "sample", None)
    _build_run(table, meta, path, None, 2, DEFAULT_TIME_TOLERANCE)
    try:
        meta_text = json.dumps(meta, indent=2, ensure_ascii=False, allow_nan=False) + "\n"
    except (TypeError, ValueError) as error:
        raise ValueError(f"{path}: the metadata cannot be written as JSON ({error}).") from None

    if suffix == ".csv":
        lines = [",".join(columns)]
        lines += [",".join(repr(float(x)) for x in row) for row in data.tolist()]
        outputs = {
            path: ("\n".join(lines) + "\n").encode("utf-8"),
            path.with_suffix(".json"): meta_text.encode("utf-8"),
        }
    else:
        buffer = io.BytesIO()
        arrays = {name: data[:, j] for j, name in enumerate(columns)}
        np.savez(buffer, **arrays, metadata=np.asarray(meta_text))
        outputs = {path: buffer.getvalue()}
    if not overwrite:
        for target in outputs:
            if target.exists():
                raise FileExistsError(
                    f"{target} exists; refusing to overwrite it (pass overwrite=True)."
                )
    written: list[Path] = []
    try:
        # the sidecar first: a data file without its sidecar is not loadable
        for target in reversed(list(outputs)):
            _write_atomically(target, outputs[target], overwrite)
            written.append(target)
    except BaseException:
        if not overwrite:
            for target in written:  # only files this call created
                target.unlink(missing_ok=True)
        raise
    return list(outputs)


def _layout_of(run: RideRun) -> str:
    if not run.has_road:
        # without a road the channels tell the layout: the per-corner ones are the layout's own
        fits = [n for n, spec in _LAYOUTS.items() if all(c in spec.channels for c in run.channels)]
        if len(fits) == 1:
            return fits[0]
        raise ValueError(
            f"run {run.name!r}: a run without a road has its layout read from its channels "
            f"{run.channels}, and "
            + (
                f"they fit several layouts ({', '.join(fits)}); add a per-wheel channel."
                if fits
                else "they fit no ride-data layout's channels."
            )
        )
    for name, layout in _LAYOUTS.items():
        if run.road.wheel_names == layout.wheel_names:
            return name
    raise ValueError(
        f"run {run.name!r}: wheels {run.road.wheel_names} match no ride-data layout "
        f"({', '.join(f'{n}: {s.wheel_names}' for n, s in _LAYOUTS.items())})."
    )
