"""Gradient-based suspension design: ride comfort against road holding, under limits.

The design objective of a vehicle over a batch of roads × speeds is

    J(p) = w_c · a_w(p) / a_w(p_0) + w_r · τ(p) / τ(p_0)

with `a_w` the ISO 2631-1 Wk-weighted RMS body acceleration and `τ` the dynamic tyre-load
ratio (RMS dynamic load over static load), each averaged over every road, speed (and tyre),
and normalised by the start design `p_0` so that the weights are dimensionless. A stationary
random road given by its spectrum ([`bgjax.ISO8608Road`][]) is evaluated exactly by
[`bgjax.spectral_ride_metrics`][] (the expectation, with no sampling error and no
simulation); a road profile (a realisation, a measured road, a road with events) is simulated
exactly and its [`bgjax.ride_metrics`][] reduced inside the recursion, as a sweep streams
them. The batch is one `vmap` over roads and speeds.

Limits `m ≤ m_max` (suspension working space, tyre-load ratio or any other ride metric) become
normalised constraints `g = m / m_max − 1 ≤ 0`, one per run and per corner (or, with
`limits_apply_to="batch_mean"`, one per corner on the batch mean). The physical limits, on
by default, are constraints of the same kind on the vehicle itself
([`bgjax._design._physical`][]): the static sag of each suspension under gravity (at most
0.2 m) and the body bounce frequency (1 to 2 Hz). All are handled either

- by the augmented Lagrangian (default; Powell–Hestenes–Rockafellar form for inequalities):
  `J + Σ [max(0, λ + μ g)² − λ²] / (2μ)`; every `multiplier_every` steps the multipliers
  are updated, `λ ← max(0, λ + μ g)`, and `μ` grows by `penalty_growth` when the worst
  violation has not shrunk to a quarter since the previous update; or
- by a fixed quadratic penalty, `J + (μ/2) Σ max(0, g)²`, whose optimum violates an active
  limit by O(1/μ).

Free parameters are reparameterised as in [`bgjax.fit`][] (positive ones in log space, bounded
ones through a logistic) and optimised with optax: one jitted step (value and gradient, optax
update, guard) and a Python loop over the optimiser steps, never over time steps.

**Infeasible limits.** When a design ends with a limit violated, each limit's best
achievable value is found: one more batched optimisation, one design per limit, each
minimising that limit's worst value (a smooth maximum over its runs and corners) under the
physical limits other than itself. A limit whose best value still exceeds it cannot be met by
any setting of the free parameters (within the physical limits) that the optimiser finds;
the result reports it so, with that value.
"""

from collections.abc import Callable, Mapping, Sequence
from typing import Literal

import jax.numpy as jnp
import numpy as np
import optax

from .._roads import RoadProfile
from ._assembly import (  # noqa: F401 (`_double_wishbone_margins`: for the geometry tests)
    AssemblyGuard,
    _double_wishbone_margins,
)
from ._optimiser import _check_options, _optimise, design_row
from ._physical import BOUNCE
from ._problem import DesignProblem
from ._results import DesignResult, ParetoResult

__all__ = ["design", "pareto_front"]


def _worst(problem, detail, key, i) -> float:
    """A limit's worst value in design `i`: the largest constrained metric, or for the bounce
    frequency the frequency itself."""
    if key == BOUNCE:
        return float(np.asarray(detail["vehicle_metrics"][BOUNCE])[i])
    limit = problem.physical_limits[key][0] if key not in problem.limits else None
    limit = problem.limits[key][0] if limit is None else limit
    g = np.asarray(detail["limits"][key][i])
    return float(limit * (1.0 + g.max()))


def _constraint_summary(problem, start, final, i, constraint_tolerance):
    out = {}
    ride = {k: (v, "every run" if problem.limits_apply_to == "every_run" else "batch mean")
            for k, (v, _) in problem.limits.items()}  # fmt: skip
    physical = {k: (v, "vehicle") for k, (v, _) in problem.physical_limits.items()}
    for key, (limit, applies_to) in {**ride, **physical}.items():
        g = np.asarray(final["limits"][key][i])
        out[key] = {
            "limit": list(limit) if isinstance(limit, tuple) else limit,
            "worst": _worst(problem, final, key, i),
            "start_worst": _worst(problem, start, key, 0),
            "satisfied": bool(g.max() <= constraint_tolerance),
            "applies_to": applies_to if key in ride else "vehicle",
        }
    return out


def _best_achievable(problem, keys, constraint_tolerance, **options) -> dict[str, dict]:
    """Per limit key: the best value of its worst run that a design minimising it alone (under
    the physical limits other than itself) reaches, and whether that meets the limit."""
    rows = np.stack([design_row(problem, 0.0, 0.0, limit=k) for k in keys])
    out = _optimise(problem, rows, **options)
    summary = {}
    for i, key in enumerate(keys):
        c = _constraint_summary(problem, out["start"], out["final"], i, constraint_tolerance)[key]
        summary[key] = {
            "limit": c["limit"],
            "best": c["worst"],
            "achievable": c["satisfied"],
            "parameters": dict(zip(problem.space.labels, out["physical"][i].tolist())),
        }
    return summary


def _make_problem(
    vehicle,
    roads,
    speeds,
    free,
    limits,
    limits_apply_to,
    layout,
    wheelbase,
    road_labels,
    simulate_options,
    physical_limits,
):
    return DesignProblem(
        vehicle,
        roads,
        speeds,
        free=free,
        limits=limits,
        limits_apply_to=limits_apply_to,
        layout=layout,
        wheelbase=wheelbase,
        road_labels=road_labels,
        simulate_options=simulate_options,
        physical_limits=physical_limits,
    )


def design(
    vehicle,
    roads: RoadProfile | Sequence[RoadProfile],
    speeds,
    *,
    free: Sequence[str] | Mapping[str, tuple[float, float] | None],
    comfort_weight: float = 1.0,
    road_holding_weight: float = 0.0,
    limits: Mapping[str, float] | None = None,
    limits_apply_to: Literal["every_run", "batch_mean"] = "every_run",
    method: Literal["augmented_lagrangian", "penalty"] = "augmented_lagrangian",
    optimiser: optax.GradientTransformation | None = None,
    steps: int = 200,
    penalty: float = 10.0,
    penalty_growth: float = 2.0,
    max_penalty: float = 1e4,
    multiplier_every: int = 20,
    constraint_tolerance: float = 1e-3,
    assembly: AssemblyGuard | None = None,
    progress: bool | Callable[[int, dict], None] | None = None,
    layout: str | None = None,
    wheelbase: float | None = None,
    road_labels: Sequence[str] | None = None,
    simulate_options: Mapping | None = None,
    physical_limits: Mapping | None = None,
    best_achievable: bool = True,
) -> DesignResult:
    """Optimise a vehicle's suspension parameters for ride comfort and road holding, under
    limits on working space, tyre load or any other ride metric (see the module notes).

    **Arguments:**

    - `vehicle`: the start design ([`bgjax.QuarterCar`][], [`bgjax.HalfCar`][],
      [`bgjax.FullCar`][] with any corner modules).
    - `roads`: a list of stationary roads, [`bgjax.ISO8608Road`][] (e.g. classes B and C;
      evaluated spectrally, exactly), and/or of [`bgjax.RoadProfile`][]s of equal grids
      (simulated: a road with events, a measured road, or a realisation of a random road,
      `ISO8608Road.profile(key, ...)` or [`bgjax.iso8608_profile`][], to evaluate it in the
      time domain by choice); or one profile stacked with [`bgjax.stack_profiles`][].
    - `speeds`: forward speeds [m/s]; every road is driven at every speed.
    - `free`: parameter paths (`"k_s"`, `"alpha"`, `"suspensions[0].G_z"`), or a mapping path
      → `(lo, hi)` bounds or `None`; positive parameters move in log space.
    - `comfort_weight`, `road_holding_weight`: `w_c`, `w_r` of the normalised objective.
    - `limits`: metric → largest allowed value, e.g. `{"working_space_rms": 0.012,
      "tyre_load_ratio": 0.3}`; a name constrains every corner's metric (`..._1`, `..._FL`)
      or one corner if it names it fully.
    - `limits_apply_to`: `"every_run"` (each road and speed must meet the limit) or
      `"batch_mean"` (the mean over the batch must).
    - `method`: `"augmented_lagrangian"` or `"penalty"` (fixed `penalty`).
    - `optimiser`: an optax transformation (default Adam at 0.05, decaying (cosine) to 1 % of
      that over the steps; steps in the reparameterised space: 0.05 is about 5 % of a
      positive parameter). The compiled step is
      keyed on this object: reuse one object across calls to reuse the compilation.
    - `steps`: optimiser steps.
    - `penalty`, `penalty_growth`, `max_penalty`, `multiplier_every`: `μ` and its schedule.
    - `constraint_tolerance`: a limit counts as met when `m / m_max − 1 ≤` this.
    - `assembly`: an [`AssemblyGuard`][] (default thresholds, barrier and backtracking).
    - `progress`: `True` for a progress bar, or a callable `(step, values)` called after each
      step with the step's history entries.
    - `layout`, `wheelbase`: as [`bgjax.wheel_inputs`][]; the layout defaults to the
      vehicle's (`quarter_car`, `roll_half_car`, `full_car`).
    - `road_labels`: one label per road, for reports.
    - `simulate_options`: keyword arguments for [`bgjax.simulate`][].
    - `physical_limits`: `None` for the defaults, `{"static_sag": 0.2, "body_bounce_frequency":
      (1.0, 2.0)}` (m, Hz), a mapping with either or both keys, or `{}` for none.
    - `best_achievable`: when a limit ends violated, find each limit's best achievable value
      (module notes; one more optimisation of as many steps).

    **Returns:** a [`DesignResult`][].
    """
    _check_options(method, steps, penalty, penalty_growth, multiplier_every, optimiser)
    weights = np.array([[comfort_weight, road_holding_weight]], dtype=float)
    if not (np.all(np.isfinite(weights)) and np.all(weights >= 0) and weights.sum() > 0):
        raise ValueError(
            f"comfort_weight and road_holding_weight must be finite, >= 0 and not "
            f"both 0; got {comfort_weight}, {road_holding_weight}"
        )
    guard = AssemblyGuard() if assembly is None else assembly
    problem = _make_problem(
        vehicle,
        roads,
        speeds,
        free,
        limits,
        limits_apply_to,
        layout,
        wheelbase,
        road_labels,
        simulate_options,
        physical_limits,
    )
    options = dict(
        method=method,
        optimiser=optimiser,
        steps=steps,
        penalty=penalty,
        penalty_growth=penalty_growth,
        max_penalty=max_penalty,
        multiplier_every=multiplier_every,
        guard=guard,
    )
    out = _optimise(problem, design_row(problem, *weights[0])[None], progress=progress, **options)
    start, final = out["start"], out["final"]
    physical = out["physical"][0]
    constraints = _constraint_summary(problem, start, final, 0, constraint_tolerance)
    satisfied = all(c["satisfied"] for c in constraints.values())
    feasibility = None
    if not satisfied and best_achievable:
        feasibility = _best_achievable(
            problem, list(constraints), constraint_tolerance, progress=None, **options
        )
    w_c, w_r = weights[0]
    comfort = float(out["final_summary"]["comfort"][0])
    road = float(out["final_summary"]["road_holding"][0])
    return DesignResult(
        vehicle=problem.space.apply(vehicle, jnp.asarray(physical)),
        labels=problem.space.labels,
        start=problem.space.initial_physical(),
        parameters=physical,
        comfort=comfort,
        road_holding=road,
        start_comfort=out["comfort_ref"],
        start_road_holding=out["road_ref"],
        objective=float(w_c * comfort / out["comfort_ref"] + w_r * road / out["road_ref"]),
        start_objective=float(w_c + w_r),
        weights=(float(w_c), float(w_r)),
        metrics={k: np.asarray(v[0]) for k, v in final["metrics"].items()},
        start_metrics={k: np.asarray(v[0]) for k, v in start["metrics"].items()},
        constraints=constraints,
        satisfied=satisfied,
        margins={k: float(v[0]) for k, v in final["margins"].items()},
        history={k: v[:, 0] for k, v in out["history"].items()},
        n_steps=out["n_steps"],
        reason=out["reason"],
        result=out["result"],
        method=method,
        speeds=np.asarray(problem.speeds),
        road_labels=problem.road_labels,
        n_traces=out["n_traces"],
        vehicle_metrics={k: float(v[0]) for k, v in final["vehicle_metrics"].items()},
        start_vehicle_metrics={k: float(v[0]) for k, v in start["vehicle_metrics"].items()},
        best_achievable=feasibility,
    )


def pareto_front(
    vehicle,
    roads: RoadProfile | Sequence[RoadProfile],
    speeds,
    *,
    free: Sequence[str] | Mapping[str, tuple[float, float] | None],
    weights,
    limits: Mapping[str, float] | None = None,
    limits_apply_to: Literal["every_run", "batch_mean"] = "every_run",
    method: Literal["augmented_lagrangian", "penalty"] = "augmented_lagrangian",
    optimiser: optax.GradientTransformation | None = None,
    steps: int = 200,
    penalty: float = 10.0,
    penalty_growth: float = 2.0,
    max_penalty: float = 1e4,
    multiplier_every: int = 20,
    constraint_tolerance: float = 1e-3,
    assembly: AssemblyGuard | None = None,
    progress: bool | Callable[[int, dict], None] | None = None,
    layout: str | None = None,
    wheelbase: float | None = None,
    road_labels: Sequence[str] | None = None,
    simulate_options: Mapping | None = None,
    physical_limits: Mapping | None = None,
    best_achievable: bool = True,
) -> ParetoResult:
    """The comfort / road-holding Pareto front: one design per weight, all optimised at once
    (the optimiser step is `vmap`ped over the weights: one loop, and one compilation unless an
    earlier run of the same structure and number of weights made it).

    Design `i` minimises `(1 − w_i) · a_w / a_w,0 + w_i · τ / τ_0`; a weighted sum finds the
    convex part of the front. As `w` grows, road holding improves and comfort worsens.

    **Arguments:** as [`design`][], with `weights`: road-holding weights `w` in `[0, 1]`,
    shape `(n,)`. `progress` callables receive per-design arrays. `best_achievable`: when a
    design of the front ends with a limit violated, find each limit's best achievable value
    as [`design`][] does (one more optimisation, every limit at once).

    **Returns:** a [`ParetoResult`][].
    """
    _check_options(method, steps, penalty, penalty_growth, multiplier_every, optimiser)
    w = np.asarray(weights, dtype=float)
    if w.ndim != 1 or w.size == 0:
        raise ValueError(
            f"weights must be a non-empty 1-D array of road-holding weights in "
            f"[0, 1], got shape {w.shape}"
        )
    if not np.all(np.isfinite(w) & (w >= 0) & (w <= 1)):
        raise ValueError(f"weights must lie in [0, 1] (road-holding share), got {w}")
    guard = AssemblyGuard() if assembly is None else assembly
    problem = _make_problem(
        vehicle,
        roads,
        speeds,
        free,
        limits,
        limits_apply_to,
        layout,
        wheelbase,
        road_labels,
        simulate_options,
        physical_limits,
    )
    pairs = np.stack([1.0 - w, w], axis=1)
    options = dict(
        method=method,
        optimiser=optimiser,
        steps=steps,
        penalty=penalty,
        penalty_growth=penalty_growth,
        max_penalty=max_penalty,
        multiplier_every=multiplier_every,
        guard=guard,
    )
    rows = np.stack([design_row(problem, *pair) for pair in pairs])
    out = _optimise(problem, rows, progress=progress, **options)
    start, final = out["start"], out["final"]
    comfort = np.asarray(out["final_summary"]["comfort"])
    road = np.asarray(out["final_summary"]["road_holding"])
    summaries = [
        _constraint_summary(problem, start, final, i, constraint_tolerance) for i in range(w.size)
    ]
    satisfied = np.array([all(c["satisfied"] for c in s.values()) for s in summaries])
    feasibility = None
    if not satisfied.all() and best_achievable:
        feasibility = _best_achievable(
            problem, list(summaries[0]), constraint_tolerance, progress=None, **options
        )
    return ParetoResult(
        weights=w,
        comfort=comfort,
        road_holding=road,
        objective=pairs[:, 0] * comfort / out["comfort_ref"] + pairs[:, 1] * road / out["road_ref"],
        parameters=out["physical"],
        labels=problem.space.labels,
        vehicles=[problem.space.apply(vehicle, jnp.asarray(p)) for p in out["physical"]],
        satisfied=satisfied,
        worst={k: np.array([s[k]["worst"] for s in summaries]) for k in summaries[0]},
        limits={k: s["limit"] for k, s in summaries[0].items()},
        history=out["history"],
        start=problem.space.initial_physical(),
        start_comfort=out["comfort_ref"],
        start_road_holding=out["road_ref"],
        n_steps=out["n_steps"],
        n_traces=out["n_traces"],
        best_achievable=feasibility,
    )
