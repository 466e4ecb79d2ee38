"""Measured longitudinal profiles from text files: validated, resampled to a uniform spacing."""

import os
from pathlib import Path
from typing import Literal

import jax.numpy as jnp
import numpy as np

from ._profile import RoadProfile

_COLUMN_NAMES = ("distance", "elevation")


def load_profile(
    path: str | os.PathLike,
    *,
    spacing: float | None = None,
    delimiter: str | None = None,
    header_rows: int = 0,
    min_rows: int = 2,
    detrend: Literal["none", "mean", "linear"] = "none",
) -> RoadProfile:
    """Read a measured longitudinal profile (distance, elevation) and resample it uniformly.

    The file is text with two columns, distance [m] and elevation [m], separated by commas
    (CSV), semicolons, tabs or spaces. Blank lines and lines starting with `#` are skipped.
    Every problem raises `ValueError` naming the file, the row (the line number in the file,
    from 1) and the column. The file is only read, never written.

    Resampling is linear interpolation onto `first distance + k·spacing`; it does not low-pass
    filter, so resample to a coarser spacing only when the profile has no content above the new
    Nyquist frequency (the IRI's own 0.25 m moving average is applied by `iri`).

    **Arguments:**

    - `path`: the file.
    - `spacing`: the uniform spacing [m]; default the median step of the file (which reproduces
        an already uniform file's samples).
    - `delimiter`: the column separator; default: `","` if the first data row holds a comma,
        else `";"` if it holds a semicolon, else any run of whitespace.
    - `header_rows`: number of leading lines to skip (column titles).
    - `min_rows`: the fewest data rows accepted (at least 2).
    - `detrend`: `"none"` keeps absolute elevation; `"mean"` subtracts the mean; `"linear"`
        subtracts the least-squares line (removes the grade, which a ride simulation usually
        wants and the IRI ignores anyway).

    **Returns:**

    A one-track `RoadProfile` starting at the file's first distance.
    """
    path = Path(path)
    if not isinstance(header_rows, int) or header_rows < 0:
        raise ValueError(f"`header_rows` must be a non-negative integer, got {header_rows!r}.")
    if not isinstance(min_rows, int) or min_rows < 2:
        raise ValueError(f"`min_rows` must be an integer of at least 2, got {min_rows!r}.")
    if detrend not in ("none", "mean", "linear"):
        raise ValueError(f"`detrend` must be 'none', 'mean' or 'linear', got {detrend!r}.")
    with path.open("r", encoding="utf-8") as file:
        lines = file.read().splitlines()

    row_numbers, values = [], []
    for row_number, line in enumerate(lines, start=1):
        text = line.strip()
        if row_number <= header_rows or not text or text.startswith("#"):
            continue
        if delimiter is None:
            delimiter = "," if "," in text else ";" if ";" in text else ""
        cells = [cell.strip() for cell in (text.split(delimiter) if delimiter else text.split())]
        if len(cells) != 2:
            raise ValueError(
                f"{path}: row {row_number}: expected 2 columns (distance, elevation), found "
                f"{len(cells)}: {text!r}."
            )
        numbers = []
        for column, (cell, name) in enumerate(zip(cells, _COLUMN_NAMES), start=1):
            try:
                number = float(cell)
            except ValueError:
                raise ValueError(
                    f"{path}: row {row_number}, column {column} ({name}): {cell!r} is not a number."
                ) from None
            if not np.isfinite(number):
                raise ValueError(
                    f"{path}: row {row_number}, column {column} ({name}): {cell!r} is not finite."
                )
            numbers.append(number)
        row_numbers.append(row_number)
        values.append(numbers)

    if len(values) < min_rows:
        raise ValueError(
            f"{path}: too few rows: {len(values)} data rows, at least {min_rows} needed."
        )
    data = np.asarray(values)
    distance, elevation = data[:, 0], data[:, 1]
    steps = np.diff(distance)
    if np.any(steps <= 0):
        bad = int(np.argmax(steps <= 0)) + 1
        raise ValueError(
            f"{path}: row {row_numbers[bad]}, column 1 (distance): distance must increase "
            f"strictly; {distance[bad]} follows {distance[bad - 1]} (row {row_numbers[bad - 1]})."
        )

    if spacing is None:
        spacing = float(np.median(steps))
    spacing = float(spacing)
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"`spacing` must be positive, got {spacing}.")
    span = distance[-1] - distance[0]
    # tolerance: a file stepping exactly `spacing` keeps its last sample despite rounding
    n_points = int(np.floor(span / spacing * (1 + 1e-9))) + 1
    if n_points < 2:
        raise ValueError(f"{path}: the profile ({span} m) is shorter than one `spacing`.")
    grid = distance[0] + spacing * np.arange(n_points)
    resampled = np.interp(grid, distance, elevation)
    if detrend == "mean":
        resampled = resampled - resampled.mean()
    elif detrend == "linear":
        resampled = resampled - np.polyval(np.polyfit(grid, resampled, 1), grid)
    return RoadProfile(
        start_distance=distance[0], spacing=spacing, elevation=jnp.asarray(resampled)
    )
