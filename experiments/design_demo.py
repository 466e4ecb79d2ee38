"""Suspension design demo: a roll-plane half car optimised for comfort under limits.

The start design is `bgjax.example_half_car()`. Free: both springs and dampers, the spring
axis angle `alpha` and the spring mount `l_m` along the arm. The objective is the ISO 2631-1
Wk-weighted RMS body acceleration averaged over ISO 8608 class B, C and D roads (two
independent wheel tracks) driven at 10, 20 and 30 m/s, subject to limits on the RMS
suspension working space and the dynamic tyre-load ratio on every road and speed (augmented
Lagrangian, optax Adam). The comfort / road-holding Pareto front is then computed as one
batched optimisation over the weights.

Writes `design.json`, `table.txt`, `history.png` and `pareto_front.png`; quick mode skips
the single design and keeps the Pareto sweep (short roads, two speeds, 25 steps, three
weights), compiled with most XLA optimisations off.

    python -m experiments.design_demo [--quick] [--out DIR] [--force]
"""

import os
import sys
from pathlib import Path

import jax
import numpy as np

from experiments._common import (
    default_out_dir,
    jit_if_quick,
    quick_compilation,
    refuse_existing,
    run_cli,
)

jax.config.update("jax_enable_x64", True)

import bgjax  # noqa: E402
from bgjax._design import design, pareto_front, write_design_report  # noqa: E402

FREE = {
    "k_1": None,
    "k_2": None,
    "b_1": None,
    "b_2": None,
    # sin(alpha) is all the linear model sees: the bounds pick the inboard-leaning branch
    "alpha": (0.1, 1.5707963267948966),
    "l_m": (0.05, 0.41),
}  # the mount stays on the arm (l = 0.42 m)
# On every road and speed: RMS working space [m], dynamic tyre load over static load.
LIMITS = {"working_space_rms": 0.012, "tyre_load_ratio": 0.9}
CLASSES = ("B", "C", "D")


def main(
    quick: bool = False, out_dir: str | os.PathLike | None = None, force: bool = False
) -> Path:
    """Run the design and the Pareto sweep and write the report; returns its folder.

    - `quick`: 10 m roads, two speeds, 25 steps, three weights and no separate design,
      compiled with most XLA optimisations off (`experiments._common.quick_compilation`): a
      smoke run, seconds.
    - `out_dir`: the report folder (default: a new timestamped folder under
      `out/design_demo/`); an existing one is kept unless `force=True`.
    """
    out = default_out_dir("design_demo", quick) if out_dir is None else Path(out_dir)
    # refuse before spending minutes on the run
    refuse_existing([out], force, "output folder {path} exists; pass --force to replace it")
    length, speeds = (10.0, [10.0, 30.0]) if quick else (100.0, [10.0, 20.0, 30.0])
    steps, weights = (25, np.array([0.0, 0.5, 1.0])) if quick else (300, np.linspace(0.0, 1.0, 9))
    # A class's roughness as an argument: in a quick run, one compilation for all three roads.
    profile = jit_if_quick(
        quick,
        lambda key, roughness: bgjax.iso8608_profile(
            key, length=length, spacing=0.05, roughness=roughness, tracks=bgjax.IndependentTracks()
        ),
    )
    roads = [profile(jax.random.key(i), bgjax.iso8608_roughness(c)) for i, c in enumerate(CLASSES)]
    labels = [f"ISO 8608 class {c}" for c in CLASSES]
    car = bgjax.example_half_car()
    common = dict(free=FREE, limits=LIMITS, steps=steps, road_labels=labels)
    result = None
    if not quick:  # quick mode: the batched Pareto run alone (one compilation)
        print(
            f"[design_demo] design: {len(roads)} roads x {len(speeds)} speeds, {steps} steps",
            flush=True,
        )
        result = design(car, roads, speeds, progress=True, **common)
        print(result.format_table(), flush=True)
    print(f"[design_demo] Pareto front over {weights.size} weights (one batched run)", flush=True)
    with quick_compilation(quick):
        # quick: no best-achievable analysis (a second compilation)
        front = pareto_front(car, roads, speeds, weights=weights, progress=not quick,
                             best_achievable=not quick, **common)  # fmt: skip
    print(front.format_table(), flush=True)
    folder = write_design_report(
        out,
        result,
        front,
        force=force,
        extra={
            "vehicle": "example_half_car",
            "speeds": speeds,
            "roads": labels,
            "road_length_m": length,
            "quick": quick,
        },
    )
    print(f"[design_demo] report written to {folder}/")
    return folder


if __name__ == "__main__":
    sys.exit(run_cli(main, None, __doc__))
