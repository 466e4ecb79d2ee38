"""Command-line start-up: does a second run reuse the first one's compiled programs?

Each command runs twice as a whole process (`python -m bgjax ...`) with a fresh, empty
persistent compilation cache (`BGJAX_CACHE_DIR`): the first run compiles and fills it, the
second loads from it. Reported: the wall time of each, their ratio (target: the second at
most 40 % of the first) and, as floors no cache can remove, the time of `import jax` alone and
of importing what `bgjax fit` uses (bgjax imports each name on first use). Commands:
`bgjax kinematics`, `bgjax fit` of the shipped half-car sample, and `bgjax fit` of a 7-DOF
full-car run written here with `bgjax.save_ride_data`.

`--quick` proves the script runs: the imports and `bgjax vehicle` (no compilation) once.

    python -m experiments.cli_second_run [--quick] [--out DIR] [--force]
"""

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from experiments._common import default_out_dir, pass_fail, refuse_existing, run_cli, write_outputs

NAME = "cli_second_run"


def _timed(argv, env) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, *argv], env=env, check=True, capture_output=True,
                   timeout=900)  # fmt: skip
    return time.perf_counter() - t


def _full_car_data(folder: Path) -> Path:
    """A 20 s, 200 Hz full-car run with 5 % sensor noise, as a ride-data CSV."""
    import jax
    import numpy as np

    import bgjax

    car = bgjax.example_full_car()
    road = bgjax.iso8608_profile(
        jax.random.key(0),
        length=300.0,
        spacing=0.075,
        road_class="C",
        tracks=bgjax.IndependentTracks(),
    )
    inputs = bgjax.wheel_inputs(road, 15.0, layout="full_car", wheelbase=2.6)
    n = 4001
    inputs = bgjax.WheelInputs(
        ts=inputs.ts[:n],
        elevation=inputs.elevation[:n],
        elevation_rate=inputs.elevation_rate[:n],
        jump_ts=inputs.jump_ts[:0],
        wheel_names=inputs.wheel_names,
    )
    channels = ("heave_acceleration", "roll_acceleration", "pitch_acceleration") + tuple(
        f"suspension_deflection_{c}" for c in bgjax.CORNERS
    )
    sim = np.asarray(bgjax.simulate(car, inputs, outputs=channels).outputs)
    meas = sim + 0.05 * sim.std(axis=0) * np.random.default_rng(0).normal(size=sim.shape)
    run = bgjax.RideRun(
        inputs, meas, channels, ("m/s^2", "rad/s^2", "rad/s^2") + ("m",) * 4, name="full_car_run"
    )
    path = folder / "full_car_run.csv"
    bgjax.save_ride_data(path, run)
    return path


def main(quick: bool = False, out_dir: str | os.PathLike | None = None, *,
         force: bool = False) -> dict:  # fmt: skip
    """Time each command's first and second run; write `cli_second_run.json` and `.md`.

    **Returns:** the results dict, with `"files"` naming the files written.
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    out = default_out_dir(NAME, quick) if out_dir is None else Path(out_dir)
    names = [out / f"{NAME}.json", out / f"{NAME}.md"]
    refuse_existing(names, force)
    rows = {}
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        env = dict(os.environ)
        env.pop("EQX_ON_ERROR", None)
        env.pop("XLA_FLAGS", None)  # the suite's unoptimised compiles are not a user's
        imports = {
            "jax": _timed(["-c", "import jax"], env),
            "the fit's modules": _timed(
                ["-c", "import bgjax; bgjax.fit, bgjax.write_fit_report, bgjax.load_ride_data"], env
            ),
        }
        if quick:
            commands = {"vehicle": ["-m", "bgjax", "vehicle", "--model", "quarter-car"]}
        else:
            data = _full_car_data(scratch)
            commands = {
                "kinematics": ["-m", "bgjax", "kinematics"],
                "fit half-car sample": ["-m", "bgjax", "fit", "--out", str(scratch / "f1"),
                                        "--force"],
                "fit full-car 20 s": ["-m", "bgjax", "fit", str(data), "--model", "full-car",
                                      "--out", str(scratch / "f2"), "--force"],
            }  # fmt: skip
        for i, (label, argv) in enumerate(commands.items()):
            cache_env = dict(env, BGJAX_CACHE_DIR=str(scratch / f"cache{i}"))
            first = _timed(argv, cache_env)
            # A quick run proves the command runs; timing it twice would prove nothing more.
            second = first if quick else _timed(argv, cache_env)
            rows[label] = {"first_s": first, "second_s": second, "ratio": second / first}
    # A quick run compiles nothing: its ratio is no measurement of the cache.
    targets = {} if quick else {f"{k}: second run <= 40 % of the first": v["ratio"] <= 0.4
                                for k, v in rows.items()}  # fmt: skip
    results = {"quick": quick, "import_s": imports, "commands": rows, "targets": targets}
    lines = [
        f"# Command line: first and second run ({'quick' if quick else 'full'})",
        "",
        "Imports alone: " + ", ".join(f"{k} {v:.2f} s" for k, v in imports.items()),
        "",
        "| command | first run [s] | second run [s] | second / first |",
        "|---|---:|---:|---:|",
    ]
    lines += [
        f"| {k} | {v['first_s']:.2f} | {v['second_s']:.2f} | {100 * v['ratio']:.0f} % |"
        for k, v in rows.items()
    ]
    lines += [""] + [f"- {k}: {pass_fail(v)}" for k, v in results["targets"].items()]
    table = "\n".join(lines) + "\n"
    files = write_outputs(names, (json.dumps(results, indent=1) + "\n", table))
    print(table)
    results["files"] = files
    return results


if __name__ == "__main__":
    sys.exit(run_cli(main, NAME, __doc__, quick_help="import and `bgjax vehicle` only"))
