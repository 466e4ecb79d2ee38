"""Kinematic Constraint Matrices of both suspensions against autodiff, over a sweep of poses.

For the swing axle (seed eq. 4.37) and the double wishbone (eq. 4.44), `A_m` assembled by the
loop elimination from the body matrices is compared, pose by pose, with

- `jax.jacfwd` of the library's position kinematics (`position_outputs`), and
- central differences of an independent position solution written here in numpy/scipy
  (closed-form trigonometry for the swing axle, `scipy.optimize.root` on the 4-bar closure
  for the double wishbone),

over the wheel's travel: the swing axle's `G_z` over (nearly) the whole reach of its arm and
a little beyond, the double wishbone's `R_z` over its assemblable range and a little beyond.

**Assembly.** Each pose is first assembled with the library's `solve_position` (one compiled
function, called pose by pose): a pose it refuses with its "cannot be assembled" error is
recorded as such. The double wishbone is swept by continuation from the design pose (each
pose starts Newton from its neighbour's solution, so the sweep stays on one assembly branch),
and the edges of its range are located by bisection; the range is checked against a numpy
reference (circle intersection of the upper arm and the kingpin).

**Singular poses.** A pose is flagged near-singular where a body's `det M0`
(`causality_determinants`, divided by its link length: the cosine of the arm angle, the sine
of the kingpin angle) falls below `DETERMINANT_THRESHOLD`, or where the reciprocal condition
number of the loop elimination's `I − Y_D` (`SWING_AXLE_LOOPS`, `DOUBLE_WISHBONE_LOOPS`) falls
below `RCOND_THRESHOLD`. The comparisons at all assemblable poses run in one `jax.vmap`.

Outputs: `kinematic_matrices.json`, `kinematic_matrices.md` (tables) and
`kinematic_matrices.png` (the `A_m` entries against the pose, singular and unassemblable
regions shaded).

Run: `python -m experiments.kinematic_matrices [--quick] [--out DIR] [--force]`.
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from experiments._common import (
    default_out_dir,
    figure_png,
    quick_compilation,
    refuse_existing,
    run_cli,
    write_outputs,
)

__all__ = ["main", "sweep_swing_axle", "sweep_double_wishbone"]

NAME = "kinematic_matrices"

# The geometries of the tour (docs/index.md) [m, rad]; chassis points as (y, z).
SWING_AXLE = dict(r1=0.25, r2=0.20, r4=0.40)
SWING_AXLE_POINTS = dict(L=(0.25, 0.45), E=(0.0, 0.0))
DOUBLE_WISHBONE = dict(r1=0.25, r2=0.2, r4=0.4, r5=0.3, r7=0.1, r8=0.304, rho4=-1.736)
DOUBLE_WISHBONE_POINTS = dict(J=(0.05, 0.3), L=(0.25, 0.45), E=(0.0, 0.0))

#: `|det M0|` over the body's link length (|cos| of an arm angle, |sin| of the kingpin
#: angle) below this marks a near-singular causality (an arm within ~3° of vertical).
DETERMINANT_THRESHOLD = 0.05
#: Reciprocal condition number of `I − Y_D` below this marks a near-singular loop.
RCOND_THRESHOLD = 1e-3
#: Step of the central differences of the numpy kinematics [m].
FD_STEP = 1e-6


# --------------------------------------------------------------------------------------------
# Independent numpy / scipy position kinematics (the references)


def _unit(t):
    return np.array([np.cos(t), np.sin(t)])


def numpy_swing_axle(x: np.ndarray, g: dict) -> np.ndarray:
    """`[β6, β5, β1, G_y]` from `x = [L_y, L_z, E_y, E_z, G_z]`, plain trigonometry."""
    L, E, G_z = x[0:2], x[2:4], x[4]
    beta5 = np.arcsin((G_z - E[1]) / g["r4"])
    d = E + g["r1"] * _unit(beta5) - L
    return np.array([np.arctan2(d[1], d[0]), beta5, np.hypot(*d) - g["r2"],
                     E[0] + g["r4"] * np.cos(beta5)])  # fmt: skip


def numpy_double_wishbone(x: np.ndarray, g: dict, guess: np.ndarray) -> np.ndarray:
    """`[β5, β6, β7, β8, β1, R_y]` from `x = [J, L, E, R_z]`: scipy's root on the closure."""
    import scipy.optimize

    J, L, E, R_z = x[0:2], x[2:4], x[4:6], x[6]

    def closure(a):
        G = E + g["r4"] * _unit(a[0])
        loop = G + g["r8"] * _unit(a[2]) - J - g["r5"] * _unit(a[1])
        return [loop[0], loop[1], G[1] + g["r7"] * np.sin(a[2] + g["rho4"]) - R_z]

    a = scipy.optimize.root(closure, guess, method="hybr", tol=1e-14).x
    if np.max(np.abs(closure(a))) > 1e-12:
        return np.full(6, np.nan)
    G = E + g["r4"] * _unit(a[0])
    d = E + g["r1"] * _unit(a[0]) - L
    R_y = G[0] + g["r7"] * np.cos(a[2] + g["rho4"])
    return np.array([a[0], np.arctan2(d[1], d[0]), a[1], a[2], np.hypot(*d) - g["r2"], R_y])


def central_differences(f, x: np.ndarray, h: float = FD_STEP) -> np.ndarray:
    """The Jacobian of `f` at `x` by central differences."""
    cols = []
    for i in range(len(x)):
        dx = np.zeros_like(x)
        dx[i] = h
        cols.append((f(x + dx) - f(x - dx)) / (2 * h))
    return np.stack(cols, axis=1)


def numpy_wheel_height_range(g: dict, points: dict, beta5_design: float,
                             branch: float) -> tuple[float, float]:  # fmt: skip
    """The wheel heights `R_z` reachable by continuous motion from the design pose.

    The 4-bar J–B–G–E closes where the circles about G (radius r8, the kingpin) and about J
    (radius r5, the upper arm) meet; `branch` (±1) picks the intersection by the sign of
    `(G − J) × (B − J)`. Walking the lower-arm angle from its design value in both
    directions, the wheel height moves monotonically until the 4-bar stops closing or `R_z`
    turns back (a singular pose of the map from `R_z` to the mechanism): that stretch is the
    range a continuation in `R_z` can reach.
    """
    J, E = np.asarray(points["J"], float), np.asarray(points["E"], float)
    beta5 = np.linspace(-np.pi / 2, np.pi / 2, 200001)
    G = E[:, None] + g["r4"] * np.stack([np.cos(beta5), np.sin(beta5)])
    d_vec = G - J[:, None]
    d = np.hypot(*d_vec)
    closes = (d <= g["r5"] + g["r8"]) & (d >= abs(g["r5"] - g["r8"]))
    a = (g["r5"] ** 2 - g["r8"] ** 2 + d**2) / (2 * d)
    h = np.sqrt(np.clip(g["r5"] ** 2 - a**2, 0.0, None))
    e = d_vec / d
    B = J[:, None] + a * e + branch * h * np.stack([-e[1], e[0]])
    beta8 = np.arctan2(B[1] - G[1], B[0] - G[0])
    R_z = G[1] + g["r7"] * np.sin(beta8 + g["rho4"])
    i0 = int(np.argmin(np.abs(beta5 - beta5_design)))
    ends = []
    for step in (-1, 1):
        i = i0
        direction = 0.0
        while 0 <= i + step < len(beta5) and closes[i + step]:
            change = R_z[i + step] - R_z[i]
            if direction and np.sign(change) != direction:
                break
            direction = direction or float(np.sign(change))
            i += step
        ends.append(float(R_z[i]))
    return min(ends), max(ends)


# --------------------------------------------------------------------------------------------
# The sweeps


def _is_assembly_error(error: Exception) -> bool:
    return "cannot be assembled" in str(error)


def _assembly_message(error: Exception) -> str:
    """The library's message line out of an `EquinoxRuntimeError` (which adds stack notes)."""
    return next(line.strip() for line in str(error).splitlines() if "cannot be assembled" in line)


def _finite_or_none(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _compare(a_m, jac, fd, rcond, ratios, assembled):
    """Per-pose rows of the comparison table, from the vmapped results (numpy arrays)."""
    rows = []
    k = 0
    for ok in assembled:
        if not ok:
            rows.append(None)
            continue
        a, j, f = a_m[k], jac[k], fd[k]
        scale = max(float(np.max(np.abs(j))), 1.0)
        finite = bool(np.all(np.isfinite(a)) and np.all(np.isfinite(j)))
        singular = [name for name, r in ratios.items() if abs(float(r[k])) < DETERMINANT_THRESHOLD]
        if not finite or float(rcond[k]) < RCOND_THRESHOLD:
            singular.append("loop I - Y_D")
        rows.append(dict(
            max_abs_error_vs_jacfwd=_finite_or_none(np.max(np.abs(a - j))) if finite else None,
            max_rel_error_vs_jacfwd=(_finite_or_none(np.max(np.abs(a - j)) / scale)
                                     if finite else None),
            max_rel_error_vs_numpy_fd=(_finite_or_none(np.max(np.abs(a - f)) / scale)
                                       if finite and np.all(np.isfinite(f)) else None),
            reciprocal_condition=_finite_or_none(rcond[k]),
            determinant_ratios={n: _finite_or_none(r[k]) for n, r in ratios.items()},
            max_abs_entry=_finite_or_none(np.max(np.abs(a))) if finite else None,
            singular=singular,
            flag="near-singular (" + ", ".join(singular) + ")" if singular else "ok",
        ))  # fmt: skip
        k += 1
    return rows


def sweep_swing_axle(n_poses: int, approach: tuple[int, ...] = (2, 3, 4)) -> dict:
    """`A_m` of the swing axle against autodiff and numpy differences over `G_z`.

    `G_z − E_z` runs uniformly over `[−1.02 r4, 1.02 r4]`: the arm's whole reach and a little
    beyond (cannot assemble), plus the poses `±(1 − 10⁻ᵏ) r4`, `k` in `approach`, that close
    in on the ends of the reach, where the arm turns vertical (`cos β5 → 0`, singular).
    """
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    import bgjax
    from bgjax._kinematics import SWING_AXLE_LOOPS

    axle = bgjax.SwingAxle(**SWING_AXLE)
    L, E = (jnp.asarray(SWING_AXLE_POINTS[p], float) for p in ("L", "E"))
    r4 = SWING_AXLE["r4"]
    near_ends = [sign * (1 - 10.0**-k) for k in approach for sign in (-1, 1)]
    poses = float(E[1]) + r4 * np.unique(np.concatenate([np.linspace(-1.02, 1.02, n_poses),
                                                         near_ends]))  # fmt: skip

    solve = eqx.filter_jit(lambda G_z: axle.solve_position(L, E, G_z))
    assembled, errors = [], {}
    for i, G_z in enumerate(poses):
        try:
            jax.block_until_ready(solve(jnp.asarray(G_z)))
            assembled.append(True)
        except eqx.EquinoxRuntimeError as error:
            if not _is_assembly_error(error):
                raise
            assembled.append(False)
            errors[i] = _assembly_message(error)

    def at_pose(x):
        state = axle.solve_position(x[0:2], x[2:4], x[4])
        loops = SWING_AXLE_LOOPS((axle, state), check=False)
        jac = jax.jacfwd(lambda y: axle.position_outputs(y[0:2], y[2:4], y[4]))(x)
        dets = axle.causality_determinants(state)
        ratios = {
            "lower arm": dets["lower arm"] / axle.r4,
            "telescopic column": dets["telescopic column"] / axle.r2,
        }
        return loops.kinematic_matrix, jac, loops.reciprocal_condition, ratios

    inputs = np.array([[*SWING_AXLE_POINTS["L"], *SWING_AXLE_POINTS["E"], G_z]
                       for G_z, ok in zip(poses, assembled) if ok])  # fmt: skip
    a_m, jac, rcond, ratios = jax.tree.map(np.asarray, jax.jit(jax.vmap(at_pose))(inputs))
    fd = np.stack([central_differences(lambda y: numpy_swing_axle(y, SWING_AXLE), x)
                   for x in inputs])  # fmt: skip
    rows = _compare(a_m, jac, fd, rcond, ratios, assembled)
    table = []
    for i, (G_z, row) in enumerate(zip(poses, rows)):
        entry = dict(G_z=float(G_z), G_z_over_reach=float((G_z - float(E[1])) / r4))
        if row is None:
            entry.update(flag="cannot assemble", error=errors[i])
        else:
            entry.update(row)
        table.append(entry)
    return dict(
        mechanism="swing axle",
        equation="4.37",
        geometry=SWING_AXLE,
        chassis_points={k: list(v) for k, v in SWING_AXLE_POINTS.items()},
        pose_variable="G_z",
        rows=list(bgjax.SwingAxle.output_names),
        columns=list(bgjax.SwingAxle.input_names),
        reach=[float(E[1]) - r4, float(E[1]) + r4],
        poses=table,
        kinematic_matrices=_matrices_by_pose(a_m, assembled),
    )


def _matrices_by_pose(a_m, assembled):
    """A_m per pose (None where it could not be assembled or is not finite), for the JSON."""
    out, k = [], 0
    for ok in assembled:
        if ok:
            out.append(a_m[k].tolist() if np.all(np.isfinite(a_m[k])) else None)
            k += 1
        else:
            out.append(None)
    return out


def sweep_double_wishbone(n_poses: int, approach: tuple[int, ...] = (2, 3, 4),
                          bisection_steps: int = 40) -> dict:  # fmt: skip
    """`A_m` of the double wishbone against autodiff and scipy differences over `R_z`.

    The assemblable range `[lo, hi]` is found by continuation from the design pose (`R_z = 0`
    on the default guess's branch) and bisection at both ends; the sweep covers it uniformly
    and 15% beyond on each side, plus the poses `10⁻ᵏ` of the range inside each end (`k` in
    `approach`), where the mechanism turns singular.
    """
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    import bgjax
    from bgjax._kinematics import DOUBLE_WISHBONE_LOOPS

    dw = bgjax.DoubleWishbone(**DOUBLE_WISHBONE)
    J, L, E = (jnp.asarray(DOUBLE_WISHBONE_POINTS[p], float) for p in ("J", "L", "E"))
    solve = eqx.filter_jit(lambda R_z, guess: dw.solve_position(J, L, E, R_z, guess))

    def try_solve(R_z, guess):
        try:
            st = jax.block_until_ready(solve(jnp.asarray(R_z, float), jnp.asarray(guess, float)))
        except eqx.EquinoxRuntimeError as error:
            if not _is_assembly_error(error):
                raise
            return None, _assembly_message(error)
        return np.array([st.beta5, st.beta7, st.beta8]), None

    design_R_z = 0.0
    design, _ = try_solve(design_R_z, dw.default_guess(J, E, design_R_z))
    if design is None:
        raise RuntimeError("the double wishbone does not assemble at its design pose")

    def edge(direction):
        """Bisect for the end of the range reachable by continuation from the design pose."""
        good, guess, step = design_R_z, design, 0.02
        bad = None
        while bad is None:  # march out until assembly fails
            trial = good + direction * step
            angles, _ = try_solve(trial, guess)
            if angles is None:
                bad = trial
            else:
                good, guess = trial, angles
            if abs(good - design_R_z) > 4 * DOUBLE_WISHBONE["r4"]:
                raise RuntimeError("the double wishbone sweep did not find an end of its range")
        for _ in range(bisection_steps):
            mid = 0.5 * (good + bad)
            angles, _ = try_solve(mid, guess)
            if angles is None:
                bad = mid
            else:
                good, guess = mid, angles
        return good

    lo, hi = edge(-1.0), edge(+1.0)
    span = hi - lo
    near_ends = [x for k in approach for x in (lo + 10.0**-k * span, hi - 10.0**-k * span)]
    poses = np.unique(np.concatenate([np.linspace(lo - 0.15 * span, hi + 0.15 * span, n_poses),
                                      near_ends]))  # fmt: skip
    n_poses = len(poses)
    # Continuation over the grid, outward from the pose nearest the design pose.
    guesses: dict[int, np.ndarray] = {}
    errors: dict[int, str] = {}
    i0 = int(np.argmin(np.abs(poses - design_R_z)))
    for order in (range(i0, n_poses), range(i0, -1, -1)):
        guess = design
        for i in order:
            angles, error = try_solve(poses[i], guess)
            if angles is None:
                errors[i] = error
            else:
                guesses[i], guess = angles, angles
    assembled = [i in guesses for i in range(n_poses)]

    branch_G = np.asarray(E) + DOUBLE_WISHBONE["r4"] * _unit(design[0])
    branch_B = branch_G + DOUBLE_WISHBONE["r8"] * _unit(design[2])
    gj, bj = branch_G - np.asarray(J), branch_B - np.asarray(J)
    branch = float(np.sign(gj[0] * bj[1] - gj[1] * bj[0]))
    reference = numpy_wheel_height_range(DOUBLE_WISHBONE, DOUBLE_WISHBONE_POINTS,
                                         float(design[0]), branch)  # fmt: skip

    def at_pose(x, guess):
        state = dw.solve_position(x[0:2], x[2:4], x[4:6], x[6], guess)
        loops = DOUBLE_WISHBONE_LOOPS((dw, state), check=False)
        jac = jax.jacfwd(lambda y: dw.position_outputs(y[0:2], y[2:4], y[4:6], y[6], guess))(x)
        dets = dw.causality_determinants(state)
        ratios = {"lower arm": dets["lower arm"] / dw.r4, "upper arm": dets["upper arm"] / dw.r5,
                  "kingpin": dets["kingpin"] / dw.r8,
                  "telescopic column": dets["telescopic column"] / dw.r2}  # fmt: skip
        return loops.kinematic_matrix, jac, loops.reciprocal_condition, ratios

    p = DOUBLE_WISHBONE_POINTS
    idx = [i for i in range(n_poses) if assembled[i]]
    inputs = np.array([[*p["J"], *p["L"], *p["E"], poses[i]] for i in idx])
    guess_batch = np.stack([guesses[i] for i in idx])
    a_m, jac, rcond, ratios = jax.tree.map(
        np.asarray, jax.jit(jax.vmap(at_pose))(inputs, guess_batch)
    )
    fd = np.stack([
        central_differences(lambda y, g=g: numpy_double_wishbone(y, DOUBLE_WISHBONE, g), x)
        for x, g in zip(inputs, guess_batch)
    ])  # fmt: skip
    rows = _compare(a_m, jac, fd, rcond, ratios, assembled)
    table = []
    for i, (R_z, row) in enumerate(zip(poses, rows)):
        entry = dict(R_z=float(R_z))
        if row is None:
            entry.update(flag="cannot assemble", error=errors[i])
        else:
            entry.update(row)
            entry["angles_beta5_beta7_beta8"] = guesses[i].tolist()
        table.append(entry)
    return dict(
        mechanism="double wishbone",
        equation="4.44",
        geometry=DOUBLE_WISHBONE,
        chassis_points={k: list(v) for k, v in DOUBLE_WISHBONE_POINTS.items()},
        pose_variable="R_z",
        rows=list(bgjax.DoubleWishbone.output_names),
        columns=list(bgjax.DoubleWishbone.input_names),
        assemblable_range=dict(
            library_continuation_and_bisection=[lo, hi],
            numpy_circle_intersection=list(reference),
            difference=max(abs(lo - reference[0]), abs(hi - reference[1])),
            design_R_z=design_R_z,
        ),
        poses=table,
        kinematic_matrices=_matrices_by_pose(a_m, assembled),
    )


# --------------------------------------------------------------------------------------------
# Summaries, tables, figure


def summarise(sweep: dict) -> dict:
    """Counts and the worst errors, split into regular and near-singular poses."""
    rows = sweep["poses"]
    regular = [r for r in rows if r["flag"] == "ok"]
    singular = [r for r in rows if r["flag"].startswith("near-singular")]

    def worst(rs, key):
        values = [r[key] for r in rs if r.get(key) is not None]
        return max(values) if values else None

    return dict(
        n_poses=len(rows),
        n_regular=len(regular),
        n_near_singular=len(singular),
        n_cannot_assemble=sum(r["flag"] == "cannot assemble" for r in rows),
        max_abs_error_vs_jacfwd_regular=worst(regular, "max_abs_error_vs_jacfwd"),
        max_rel_error_vs_jacfwd_regular=worst(regular, "max_rel_error_vs_jacfwd"),
        max_rel_error_vs_numpy_fd_regular=worst(regular, "max_rel_error_vs_numpy_fd"),
        max_rel_error_vs_jacfwd_near_singular=worst(singular, "max_rel_error_vs_jacfwd"),
    )


def _fmt(x, spec=".2e"):
    return "—" if x is None else format(x, spec)


def markdown(results: dict) -> str:
    lines = [
        "# Kinematic Constraint Matrices against autodiff of the position kinematics",
        "",
        "`A_m` from the loop elimination against `jax.jacfwd` of `position_outputs` and central "
        f"differences (step {FD_STEP:g} m) of an independent numpy/scipy position solution. "
        "Relative errors are divided by `max(1, max|jacfwd|)`. Near-singular: a body's "
        f"`|det M0|`/length < {DETERMINANT_THRESHOLD:g} or the loop's reciprocal condition < "
        f"{RCOND_THRESHOLD:g}." + (" **Quick mode.**" if results["quick"] else ""),
        "",
    ]
    for key in ("swing_axle", "double_wishbone"):
        sweep, summary = results[key], results["summary"][key]
        var = sweep["pose_variable"]
        lines += [
            f"## {sweep['mechanism'].capitalize()} (seed eq. {sweep['equation']})",
            "",
            f"Rows {', '.join(sweep['rows'])}; columns {', '.join(sweep['columns'])}.",
            "",
        ]
        if "assemblable_range" in sweep:
            r = sweep["assemblable_range"]
            lib, ref = r["library_continuation_and_bisection"], r["numpy_circle_intersection"]
            lines += [
                f"Assemblable range of R_z (continuation from R_z = {r['design_R_z']:g} m): "
                f"library [{lib[0]:.6f}, {lib[1]:.6f}] m, numpy circle intersection "
                f"[{ref[0]:.6f}, {ref[1]:.6f}] m (difference {r['difference']:.1e} m).",
                "",
            ]
        else:
            lines += [f"Reach of G_z: [{sweep['reach'][0]:g}, {sweep['reach'][1]:g}] m.", ""]
        lines += [
            f"{summary['n_poses']} poses: {summary['n_regular']} regular, "
            f"{summary['n_near_singular']} near-singular, {summary['n_cannot_assemble']} "
            "cannot assemble. Worst at regular poses: "
            f"{_fmt(summary['max_abs_error_vs_jacfwd_regular'])} absolute and "
            f"{_fmt(summary['max_rel_error_vs_jacfwd_regular'])} relative against jacfwd, "
            f"{_fmt(summary['max_rel_error_vs_numpy_fd_regular'])} relative against numpy "
            "differences.",
            "",
            f"| {var} [m] | max abs err vs jacfwd | max rel err vs jacfwd | max rel err vs numpy "
            "FD | max abs entry | rcond(I − Y_D) | min det ratio | flag |",
            "|---:|---:|---:|---:|---:|---:|---:|---|",
        ]
        for row in sweep["poses"]:
            ratios = [v for v in row.get("determinant_ratios", {}).values() if v is not None]
            lines.append(
                f"| {row[var]:.6f} | {_fmt(row.get('max_abs_error_vs_jacfwd'))} "
                f"| {_fmt(row.get('max_rel_error_vs_jacfwd'))} "
                f"| {_fmt(row.get('max_rel_error_vs_numpy_fd'))} "
                f"| {_fmt(row.get('max_abs_entry'), '.3g')} "
                f"| {_fmt(row.get('reciprocal_condition'))} "
                f"| {_fmt(min(map(abs, ratios)) if ratios else None, '.3f')} | {row['flag']} |"
            )
        lines.append("")
    return "\n".join(lines)


def figure(results: dict):
    """The A_m entries against the pose, per mechanism; shaded where singular/unassemblable."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(13, 9), constrained_layout=True)
    for ax, key in zip(axes, ("swing_axle", "double_wishbone")):
        sweep = results[key]
        var = sweep["pose_variable"]
        x = np.array([row[var] for row in sweep["poses"]])
        # Each pose shades the interval between the midpoints to its neighbours.
        bounds = np.concatenate([x[:1], 0.5 * (x[1:] + x[:-1]), x[-1:]])
        for row, left, right in zip(sweep["poses"], bounds[:-1], bounds[1:]):
            if row["flag"] == "cannot assemble":
                ax.axvspan(left, right, color="0.8", lw=0)
            elif row["flag"] != "ok":
                ax.axvspan(left, right, color="tab:orange", alpha=0.4, lw=0)
        mats = sweep["kinematic_matrices"]
        n_rows, n_cols = len(sweep["rows"]), len(sweep["columns"])
        for r in range(n_rows):
            for c in range(n_cols):
                y = np.array([m[r][c] if m is not None else np.nan for m in mats])
                if np.nanmax(np.abs(y), initial=0.0) > 1e-12:
                    ax.plot(x, y, lw=1, label=f"{sweep['rows'][r]} / {sweep['columns'][c]}")
        ax.set_yscale("symlog", linthresh=1.0)
        ax.set_xlabel(f"{var} [m]")
        ax.set_ylabel("A_m entry")
        ax.set_title(f"{sweep['mechanism']} (eq. {sweep['equation']}); grey: cannot assemble, "
                     "orange: near-singular")  # fmt: skip
        ax.legend(fontsize=6, ncol=2, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


# --------------------------------------------------------------------------------------------
# Files and entry point


def main(quick: bool = False, out_dir: str | os.PathLike | None = None, *,
         force: bool = False) -> dict:  # fmt: skip
    """Run both sweeps and write `kinematic_matrices.{json,md,png}`.

    **Arguments:**

    - `quick`: 41 uniform poses per mechanism (plus 6 closing in on the ends of the range)
      instead of 401 (plus 10), compiled with most XLA optimisations off
      (`experiments._common.quick_compilation`).
    - `out_dir`: output folder; default a new timestamped folder under
      `out/kinematic_matrices/`. Existing result files are never replaced unless `force`.
    - `force`: allow replacing the result files in `out_dir`.

    **Returns:** the results dict, with `"files"` naming the files written.

    Enables float64 in JAX.
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    out = default_out_dir(NAME, quick) if out_dir is None else Path(out_dir)
    names = [out / f"{NAME}.{ext}" for ext in ("json", "md", "png")]
    refuse_existing(names, force)
    n, approach = (41, (2, 3, 4)) if quick else (401, (2, 3, 4, 5, 6))
    with quick_compilation(quick):
        results = dict(quick=quick, swing_axle=sweep_swing_axle(n, approach),
                       double_wishbone=sweep_double_wishbone(n, approach))  # fmt: skip
    results["summary"] = {k: summarise(results[k]) for k in ("swing_axle", "double_wishbone")}
    results["thresholds"] = dict(
        determinant_ratio=DETERMINANT_THRESHOLD,
        reciprocal_condition=RCOND_THRESHOLD,
        fd_step=FD_STEP,
    )
    text = json.dumps(results, indent=1, allow_nan=False) + "\n"
    table = markdown(results)
    png = figure_png(figure(results))
    files = write_outputs(names, (text.encode(), table.encode(), png))
    print(table.split("\n## ")[0])
    for key in ("swing_axle", "double_wishbone"):
        print(key, results["summary"][key])
    print("written:", ", ".join(files))
    results["files"] = files
    return results


if __name__ == "__main__":
    sys.exit(run_cli(main, NAME, __doc__, quick_help="41 poses per mechanism"))
