"""From geometry to ride: a double wishbone designed for camber gain and roll-centre height, put
into the full car as its corner modules, and the ride metrics before and after.

1. Start: the corner of `bgjax.example_full_car("double-wishbone")`, whose arms are nearly
   parallel at the design position (no camber gain, the roll centre on the ground).
2. `bgjax.design_geometry` moves the upper-arm pivot J and the lower-arm pivot E (four
   coordinates) until the camber gain at the design position is −0.5°/10 mm of bump and the
   roll centre 60 mm above the ground, assemblable with the design guard's margin over ±80 mm
   of wheel travel. The designed geometry is checked by an independent construction here
   (scipy's root finder on the 4-bar closure, central differences, the graphical roll centre).
3. The designed module goes to all four corners (the full car mirrors it); both cars are
   simulated exactly (`bgjax.simulate`) over the same ISO 8608 roads, independent left and
   right tracks, at each speed, and reduced by `bgjax.ride_metrics`: Wk-weighted comfort,
   RMS suspension working space and dynamic tyre-load ratio per corner. Beside them the
   spring-damper's motion ratio at the design position, which is what moves the ride: the
   full car is linearised at its static pose, so the geometry enters through the rate row of
   each corner's `A_m` (the motion ratio and the anchors' lateral rows), not through camber.

Outputs: `geometry_to_ride.json`, `geometry_to_ride.md` and the design's report folder
`geometry/` (table, curves before and after, JSON, the designed car as `vehicle.json`).

`--quick`: 9 travel points, one 60 m class C road at one speed, XLA optimisations off.

Run: `python -m experiments.geometry_to_ride [--quick] [--out DIR] [--force]`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
from pathlib import Path

import numpy as np
import scipy.optimize

from experiments._common import (
    check_finite,
    default_out_dir,
    quick_compilation,
    refuse_existing,
    run_cli,
    write_outputs,
)

__all__ = ["main", "run_experiment"]

NAME = "geometry_to_ride"
CAMBER_GAIN = math.radians(-0.5) / 0.01  # [rad/m]
ROLL_CENTRE = 0.06  # [m]
WHEEL_RADIUS = 0.3  # [m]


def _unit(t):
    return np.array([np.cos(t), np.sin(t)])


def check_design_point(s) -> dict:
    """Camber gain and roll-centre height of a double-wishbone module at its design position,
    by construction (scipy root on the 4-bar, central differences, line intersections)."""
    g = {k: float(getattr(s.geometry, k)) for k in ("r4", "r5", "r7", "r8", "rho4")}
    J, E, R_z = np.asarray(s.J), np.asarray(s.E), float(s.R_z)

    def pose(h, guess):
        def closure(a):
            G = E + g["r4"] * _unit(a[0])
            loop = G + g["r8"] * _unit(a[2]) - J - g["r5"] * _unit(a[1])
            return [loop[0], loop[1], G[1] + g["r7"] * np.sin(a[2] + g["rho4"]) - h]

        return scipy.optimize.root(closure, guess, method="hybr", tol=1e-14).x

    a = pose(R_z, (0.0, 0.0, np.pi / 2))
    step = 1e-5
    gain = -(pose(R_z + step, a)[2] - pose(R_z - step, a)[2]) / (2 * step)
    G = E + g["r4"] * _unit(a[0])
    B = J + g["r5"] * _unit(a[1])
    R = G + g["r7"] * _unit(a[2] + g["rho4"])
    u = np.linalg.solve(np.column_stack([G - E, -(B - J)]), J - E)[0]
    centre = E + u * (G - E)
    patch = R - np.array([0.0, WHEEL_RADIUS])
    d = centre - patch
    return {
        "camber_gain": gain,
        "roll_centre_height": (patch + (-patch[0] / d[0]) * d)[1] - patch[1],
    }


def run_experiment(quick: bool, out: Path, progress=print) -> dict:
    import jax

    import bgjax

    car = bgjax.example_full_car("double-wishbone")
    start = car.suspensions[0]
    travel = np.linspace(-0.08, 0.08, 9 if quick else 17)
    progress("designing the geometry")
    result = bgjax.design_geometry(
        start,
        targets={"camber_gain": CAMBER_GAIN, "roll_centre_height": ROLL_CENTRE},
        free=["J", "E"],
        travel=travel,
        wheel_radius=WHEEL_RADIUS,
    )
    print(result.format_table())
    designed_car = dataclasses.replace(car, suspensions=[result.suspension] * 4)
    bgjax.write_geometry_report(out / "geometry", result, vehicle=designed_car, force=True)
    check = check_design_point(result.suspension)

    classes = ["C"] if quick else ["B", "C", "D"]
    speeds = [20.0] if quick else [15.0, 25.0]
    length = 60.0 if quick else 250.0
    roads = [
        bgjax.iso8608_profile(
            jax.random.key(i),
            length=length,
            spacing=0.05,
            road_class=c,
            tracks=bgjax.IndependentTracks(),
        )  # fmt: skip
        for i, c in enumerate(classes)
    ]
    wheelbase = float(car.a + car.b)

    @jax.jit
    def metrics(vehicle, road, speed):
        inputs = bgjax.wheel_inputs(road, speed, layout="full_car", wheelbase=wheelbase)
        return bgjax.ride_metrics(vehicle, bgjax.simulate(vehicle, inputs))

    runs = []
    for c, road in zip(classes, roads):
        for v in speeds:
            progress(f"simulating class {c} at {v:g} m/s")
            before = jax.device_get(metrics(car, road, v))
            after = jax.device_get(metrics(designed_car, road, v))
            runs.append({
                "road_class": c,
                "speed": v,
                "before": {k: float(x) for k, x in before.items()},
                "after": {k: float(x) for k, x in after.items()},
            })  # fmt: skip
    rate_before = np.asarray(start.rate_row())
    rate_after = np.asarray(result.suspension.rate_row())
    return {
        "targets": {"camber_gain_rad_per_m": CAMBER_GAIN, "roll_centre_height_m": ROLL_CENTRE},
        "design": {
            "converged": result.converged,
            "met": result.met,
            "n_steps": result.n_steps,
            "free": dict(zip(result.labels, result.values.tolist())),
            "start": dict(zip(result.labels, result.start_values.tolist())),
            "lowest_margin": result.lowest_margin,
            "camber_gain": {
                "before": result.targets["camber_gain"]["before"],
                "after": result.targets["camber_gain"]["after"],
                "independent_check": check["camber_gain"],
            },
            "roll_centre_height": {
                "before": result.targets["roll_centre_height"]["before"],
                "after": result.targets["roll_centre_height"]["after"],
                "independent_check": check["roll_centre_height"],
            },
        },  # fmt: skip
        "motion_ratio_at_design": {
            "before": float(rate_before[-1]),
            "after": float(rate_after[-1]),
        },
        "rate_row": {
            "names": list(start.input_names),
            "before": rate_before.tolist(),
            "after": rate_after.tolist(),
        },  # fmt: skip
        "runs": runs,
        "travel_points": int(travel.size),
        "road_length_m": length,
    }


def markdown(results: dict) -> str:
    d = results["design"]
    deg = math.degrees(1) * 0.01
    lines = [
        "# From geometry to ride",
        "",
        f"Design ({'met' if d['met'] else 'NOT met'}, {d['n_steps']} steps, lowest assembly "
        f"margin over the travel {d['lowest_margin']:.3g}):",
        "",
        "| quantity | start | designed | independent check |",
        "| --- | --- | --- | --- |",
        f"| camber gain [deg/10 mm] | {deg * d['camber_gain']['before']:.4f} | "
        f"{deg * d['camber_gain']['after']:.4f} | "
        f"{deg * d['camber_gain']['independent_check']:.4f} |",
        f"| roll-centre height [mm] | {1e3 * d['roll_centre_height']['before']:.2f} | "
        f"{1e3 * d['roll_centre_height']['after']:.2f} | "
        f"{1e3 * d['roll_centre_height']['independent_check']:.2f} |",
    ]
    for name in d["free"]:
        lines.append(f"| {name} [m] | {d['start'][name]:.4f} | {d['free'][name]:.4f} | |")
    m = results["motion_ratio_at_design"]
    lines += [
        f"| motion ratio at design [-] | {m['before']:.4f} | {m['after']:.4f} | |",
        "",
        "Ride (full car, four designed corners; exact simulation):",
        "",
        "| road | speed [m/s] | metric | before | after | change |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    shown = ("comfort_wk", "working_space_rms_FL", "working_space_rms_RL", "tyre_load_ratio_FL",
             "tyre_load_ratio_RL")  # fmt: skip
    for run in results["runs"]:
        for k in shown:
            b, a = run["before"][k], run["after"][k]
            lines.append(f"| {run['road_class']} | {run['speed']:g} | {k} | {b:.5g} | {a:.5g} | "
                         f"{100 * (a / b - 1):+.1f} % |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(quick: bool = False, out_dir: str | os.PathLike | None = None, *,
         force: bool = False) -> dict:  # fmt: skip
    """Run the experiment and write `geometry_to_ride.json`, `.md` and `geometry/`.

    **Arguments:** `quick` (9 travel points, one short road, one speed, XLA optimisations off),
    `out_dir` (default a new folder under `out/geometry_to_ride/`), `force` (replace existing
    result files).

    **Returns:** the results dict, with `"files"` naming the files written.
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    out = default_out_dir(NAME, quick) if out_dir is None else Path(out_dir)
    names = (out / f"{NAME}.json", out / f"{NAME}.md")
    refuse_existing([*names, out / "geometry"], force)
    out.mkdir(parents=True, exist_ok=True)
    with quick_compilation(quick):
        results = run_experiment(quick, out, progress=lambda s: print(f"[{NAME}] {s}", flush=True))
    results["quick"] = quick
    check_finite(results, label=f"{NAME} result ")
    table = markdown(results)
    files = write_outputs(names, (json.dumps(results, indent=2, allow_nan=False) + "\n", table),
                          force=force)  # fmt: skip
    print(table)
    results["files"] = files + [str(out / "geometry")]
    return results


if __name__ == "__main__":
    sys.exit(run_cli(main, NAME, __doc__, quick_help="9 travel points, one short road"))
