"""Reading an ordinary logger file: how fast `bgjax.load_ride_data` reads a large CSV ride
log, and how much memory the whole process needs for it.

The file: a full-car run without a road (`road_input: "none"`), 1,000,000 rows at 1 kHz
(about 17 minutes) of `time` and eleven channels, nine significant digits as loggers write
them, about 150 MB, in a temporary folder. Measured, in one process:

- the table reader (`_read_csv`: pandas' C parser where the file is plain) against the
  row-by-row reader that gives every error its row and column (`_read_csv_rows`, the reader
  bgjax had before), in alternating rounds (`paired_speedup`); both must give the same table,
  bit for bit. Target ≥ 20×;
- the whole `load_ride_data` (the reader plus every check of the data) once;
- the peak memory of a fresh process that imports bgjax and loads the file, against the
  file's size (target ≤ 4×), next to a process that only imports bgjax (Linux: `VmHWM`).

`--quick` uses 20,000 rows and one round, and leaves the peak memory out (SKIP).

    python -m experiments.ride_data_reading [--quick] [--out DIR] [--force]
"""

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from experiments._common import (
    default_out_dir,
    paired_speedup,
    refuse_existing,
    run_cli,
    write_outputs,
)
from experiments.identification_without_road import CHANNELS, UNITS  # a test car's log

NAME = "ride_data_reading"
_PEAK = """
import sys
import bgjax
if sys.argv[1] != "-":
    (run,) = bgjax.load_ride_data(sys.argv[1])
# VmHWM, not ru_maxrss: the latter carries the parent's peak over fork and exec.
status = open("/proc/self/status").read().split("VmHWM:")[1]
print(int(status.split()[0]) * 1024)
"""


def write_log(folder: Path, n_rows: int, seed: int = 0) -> Path:
    """A ride log of `n_rows` samples at 1 kHz with its sidecar; the data file's path."""
    rng = np.random.default_rng(seed)
    scales = 10.0 ** rng.uniform(-3, 1, len(CHANNELS))
    path = folder / "log.csv"
    with path.open("w", newline="") as file:
        file.write(",".join(("time",) + CHANNELS) + "\n")
        for start in range(0, n_rows, 100_000):  # in blocks: the text of all rows is large
            rows = np.arange(start, min(start + 100_000, n_rows))
            block = np.column_stack([rows * 1e-3, rng.normal(size=(rows.size, len(CHANNELS)))
                                     * scales])  # fmt: skip
            np.savetxt(file, block, fmt="%.9g", delimiter=",")
    meta = {"layout": "full_car", "road_input": "none", "speed": 20.0,
            "units": {"time": "s", **dict(zip(CHANNELS, UNITS))}}  # fmt: skip
    (folder / "log.json").write_text(json.dumps(meta, indent=2))
    return path


def peak_memory(path: Path | None) -> int:
    """Peak resident memory [bytes] of a fresh process that imports bgjax and loads `path`
    (only imports it for `None`)."""
    out = subprocess.run([sys.executable, "-c", _PEAK, "-" if path is None else str(path)],
                         capture_output=True, text=True, check=True)  # fmt: skip
    return int(out.stdout.split()[-1])


def main(quick: bool = False, out_dir: str | os.PathLike | None = None, *,
         force: bool = False) -> dict:  # fmt: skip
    """Run the benchmark and write `ride_data_reading.json` and `.md`."""
    import bgjax
    from bgjax._identify._readers import _read_csv, _read_csv_rows

    out = default_out_dir(NAME, quick) if out_dir is None else Path(out_dir)
    names = [out / f"{NAME}.json", out / f"{NAME}.md"]
    refuse_existing(names, force)
    n_rows, pairs = (20_000, 1) if quick else (1_000_000, 3)
    with tempfile.TemporaryDirectory() as folder:
        path = write_log(Path(folder), n_rows)
        size = path.stat().st_size
        fast, rows = _read_csv(path), _read_csv_rows(path)
        same = bool(np.array_equal(fast.data, rows.data) and fast.columns == rows.columns
                    and np.array_equal(fast.rows, rows.rows))  # fmt: skip
        if not same:
            raise AssertionError("the two readers disagree on the benchmark's file")
        speed = paired_speedup(lambda: _read_csv(path), lambda: _read_csv_rows(path), pairs,
                               inner=3)  # fmt: skip
        t = time.perf_counter()
        (run,) = bgjax.load_ride_data(path)
        load_s = time.perf_counter() - t
        assert run.measured.shape == (n_rows, len(CHANNELS))
        # Two fresh processes that import bgjax: left out of a quick run.
        peak, baseline = (None, None) if quick else (peak_memory(path), peak_memory(None))
    if quick:  # a small file says nothing about either target
        targets = {"table reader >= 20x the row-by-row reader": "SKIP (quick)",
                   "peak memory <= 4x the file": "SKIP (quick)"}  # fmt: skip
        memory = "- peak memory: SKIP (quick)"
    else:
        targets = {"table reader >= 20x the row-by-row reader": speed["speedup"] >= 20.0,
                   "peak memory <= 4x the file": peak <= 4 * size}  # fmt: skip
        memory = (f"- peak memory of a process loading it: {peak / 1e6:.0f} MB, "
                  f"{peak / size:.2f}× the file (importing bgjax alone: "
                  f"{baseline / 1e6:.0f} MB)")  # fmt: skip
    results = {"quick": quick, "rows": n_rows, "columns": 1 + len(CHANNELS), "file_bytes": size,
               "readers_agree": same, "reader": speed, "load_ride_data_s": load_s,
               "peak_memory_bytes": peak, "import_only_peak_bytes": baseline,
               "peak_over_file": None if quick else peak / size, "targets": targets}  # fmt: skip
    verdict = {True: "PASS", False: "FAIL"}
    table = "\n".join([
        f"# Reading a CSV ride log ({n_rows:,} rows × {1 + len(CHANNELS)} columns, "
        f"{size / 1e6:.0f} MB)",
        "",
        "| what | time |",
        "|---|---:|",
        f"| table reader (pandas' C parser) | {speed['fast_s']:.3f} s |",
        f"| row-by-row reader | {speed['slow_s']:.2f} s |",
        f"| speed-up, median of {speed['pairs']} alternating rounds | {speed['speedup']:.1f}× "
        f"({speed['ratio_min']:.1f}–{speed['ratio_max']:.1f}×) |",
        f"| whole `load_ride_data` | {load_s:.3f} s |",
        "",
        f"- both readers give the same table, bit for bit: {same}",
        memory,
        "",
    ] + [f"- {k}: {verdict.get(v, v)}" for k, v in targets.items()] + [""])  # fmt: skip
    write_outputs(names, [json.dumps(results, indent=2, default=float), table], force=force)
    print(table)
    results["files"] = [str(n) for n in names]
    return results


if __name__ == "__main__":
    sys.exit(run_cli(main, NAME, __doc__))
