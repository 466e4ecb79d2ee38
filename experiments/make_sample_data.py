"""Make the sample ride dataset shipped inside the package (what `bgjax fit` fits with no data).

A roll-plane half car with swing-arm geometry, with known parameters
(`bgjax.example_half_car()`), drives an ISO 8608 class C road (two independent tracks) at
15 m/s; four channels are "measured" with realistic sensor noise: body heave and roll
accelerations (accelerometers, 0.02 m/s² and 0.02 rad/s² RMS white noise) and both spring
deflections (displacement sensors, 0.2 mm RMS). The truth is written beside the data so that
reports can show it next to the fit.

    python -m experiments.make_sample_data            # rewrites bgjax/data/ (asks for --force)
    python -m experiments.make_sample_data --quick --out /tmp/sample
"""

import json
import os
import sys
from pathlib import Path

import jax
import numpy as np

from experiments._common import quick_compilation, refuse_existing, run_cli

jax.config.update("jax_enable_x64", True)

import bgjax  # noqa: E402

PACKAGE_DATA = Path(bgjax.__file__).resolve().parent / "data"
CHANNELS = (
    "heave_acceleration",
    "roll_acceleration",
    "suspension_deflection_1",
    "suspension_deflection_2",
)
NOISE = {
    "heave_acceleration": 0.02,
    "roll_acceleration": 0.02,
    "suspension_deflection_1": 2e-4,
    "suspension_deflection_2": 2e-4,
}
UNITS = {
    "heave_acceleration": "m/s^2",
    "roll_acceleration": "rad/s^2",
    "suspension_deflection_1": "m",
    "suspension_deflection_2": "m",
}
SPEED, SAMPLE_RATE = 15.0, 200.0
FREE = ("k_1", "k_2", "b_1", "b_2", "alpha", "l_m")
# The linear roll-plane model sees the spring axis only through sin(alpha), so alpha and
# pi - alpha fit equally well: the bounds pick the inboard-leaning branch.
BOUNDS = {"alpha": (0.1, 1.5707963267948966)}


def make_run(duration: float, seed: int = 2026) -> bgjax.RideRun:
    truth = bgjax.example_half_car()
    spacing = SPEED / SAMPLE_RATE
    road = bgjax.iso8608_profile(
        jax.random.key(seed),
        length=SPEED * duration,
        spacing=spacing,
        road_class="C",
        tracks=bgjax.IndependentTracks(),
    )
    inputs = bgjax.wheel_inputs(road, SPEED, layout="roll_half_car")
    sim = np.asarray(bgjax.simulate(truth, inputs, outputs=CHANNELS).outputs)
    rng = np.random.default_rng(seed)
    noise = np.array([NOISE[c] for c in CHANNELS])
    measured = sim + noise * rng.normal(size=sim.shape)
    return bgjax.RideRun(
        inputs, measured, CHANNELS, tuple(UNITS[c] for c in CHANNELS), name="half_car_class_c"
    )


def main(
    quick: bool = False, out_dir: str | os.PathLike | None = None, force: bool = False
) -> Path:
    """Write the dataset (CSV + JSON sidecar) and `truth.json`; returns the data folder.

    `quick`: a 2 s record instead of 12 s, simulated with most XLA optimisations off
    (`experiments._common.quick_compilation`)."""
    out = Path(out_dir) if out_dir is not None else PACKAGE_DATA
    data_dir = out / "sample_ride"
    data_dir.mkdir(parents=True, exist_ok=True)
    with quick_compilation(quick):
        run = make_run(2.0 if quick else 12.0)
    sensors = {
        c: {
            "kind": "accelerometer" if "acceleration" in c else "displacement",
            "noise_rms": NOISE[c],
        }
        for c in CHANNELS
    }
    bgjax.save_ride_data(
        data_dir / f"{run.name}.csv",
        run,
        overwrite=force,
        sensors=sensors,
        description="Synthetic: bgjax.example_half_car() on an ISO 8608 class "
        "C road at 15 m/s, with sensor noise (see truth.json).",
    )
    truth = bgjax.example_half_car()
    free = [f"{p}={BOUNDS[p][0]}:{BOUNDS[p][1]}" if p in BOUNDS else p for p in FREE]
    record = {
        "model": "half-car",
        "free": free,
        "truth": {name: float(getattr(truth, name)) for name in FREE},
        "speed": SPEED,
        "sample_rate": SAMPLE_RATE,
        "noise_rms": NOISE,
    }
    truth_path = out / "sample_ride_truth.json"
    refuse_existing([truth_path], force, "{path} exists; pass --force to replace it")
    # not write_atomic: its temporary file is private (0600), the shipped file is not
    tmp = truth_path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record, indent=2) + "\n")
    os.replace(tmp, truth_path)
    return data_dir


if __name__ == "__main__":
    sys.exit(run_cli(main, None, __doc__, print_result=True))
