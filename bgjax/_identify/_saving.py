"""Ride data files, saving: a run written in the format the loader reads, atomically."""

import io
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._io import write_files_atomically
from ._data import RideRun
from ._formats import _LAYOUTS, DEFAULT_TIME_TOLERANCE, FORMAT_VERSION, _Table
from ._loading import _build_run

__all__ = ["save_ride_data"]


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
        outputs = {  # the sidecar first: a data file without its sidecar is not loadable
            path.with_suffix(".json"): meta_text.encode("utf-8"),
            path: ("\n".join(lines) + "\n").encode("utf-8"),
        }
    else:
        buffer = io.BytesIO()
        arrays = {name: data[:, j] for j, name in enumerate(columns)}
        np.savez(buffer, **arrays, metadata=np.asarray(meta_text))
        outputs = {path: buffer.getvalue()}
    # Data file and sidecar as one: both new, or (after any error) both as they were.
    write_files_atomically(outputs, overwrite)
    return sorted(outputs, key=lambda p: p.suffix == ".json")  # the data file first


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
