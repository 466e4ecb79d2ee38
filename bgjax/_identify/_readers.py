"""Ride data files, reading: each file type's table (CSV, NPZ, MDF4) and the metadata (JSON
sidecar or embedded), as read and before any check of their meaning. Readers only open files
for reading; every problem is a `RideDataError` naming the file, and the row and column where
they apply.
"""

import csv
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from ._formats import _OPTIONAL_KEYS, _REQUIRED_KEYS, FORMAT_VERSION, RideDataError, _Table

__all__: list[str] = []  # private: the loader reads through these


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


# Below this size the row-by-row reader (about 10 µs a row) is done before pandas would be
# imported (about 0.25 s): a run of a few thousand rows reads quicker without it.
_FAST_PARSE_BYTES = 2_000_000


def _read_csv(path: Path) -> _Table:
    """A CSV file's table: parsed by pandas' C reader where the file is plain (the header,
    then one row of numbers per line) and large, by `_read_csv_rows` otherwise, which also
    gives every error its row and column. Both read every number bit for bit the same."""
    table = _read_csv_fast(path) if path.stat().st_size >= _FAST_PARSE_BYTES else None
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
