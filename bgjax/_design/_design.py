"""Gradient-based suspension design: ride comfort against road holding, under limits.

The design objective of a vehicle over a batch of roads × speeds is

    J(p) = w_c · a_w(p) / a_w(p_0) + w_r · τ(p) / τ(p_0)

with `a_w` the ISO 2631-1 Wk-weighted RMS body acceleration and `τ` the dynamic tyre-load
ratio (RMS dynamic load over static load), each averaged over every road, speed (and tyre),
and normalised by the start design `p_0` so that the weights are dimensionless. Each run is
simulated exactly ([`bgjax.simulate`][]) and reduced by [`bgjax.ride_metrics`][]; the batch is
one `vmap` over roads and speeds.

Limits `m ≤ m_max` (suspension working space, tyre-load ratio or any other ride metric) become
normalised constraints `g = m / m_max − 1 ≤ 0`, one per run and per corner (or, with
`limits_apply_to="batch_mean"`, one per corner on the batch mean), handled either

- by the augmented Lagrangian (default; Powell–Hestenes–Rockafellar form for inequalities):
  `J + Σ [max(0, λ + μ g)² − λ²] / (2μ)`; every `multiplier_every` steps the multipliers
  are updated, `λ ← max(0, λ + μ g)`, and `μ` grows by `penalty_growth` when the worst
  violation has not shrunk to a quarter since the previous update; or
- by a fixed quadratic penalty, `J + (μ/2) Σ max(0, g)²`, whose optimum violates an active
  limit by O(1/μ).

Free parameters are reparameterised as in [`bgjax.fit`][] (positive ones in log space, bounded
ones through a logistic) and optimised with optax: one jitted step (value and gradient, optax
update, guard) and a Python loop over the optimiser steps, never over time steps.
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
from ._optimiser import _check_options, _optimise
from ._problem import DesignProblem
from ._results import DesignResult, ParetoResult

__all__ = ["design", "pareto_front"]


def _constraint_summary(problem, start, final, i, constraint_tolerance):
    out = {}
    for key, (limit, _) in problem.limits.items():
        g = np.asarray(final["limits"][key][i])
        g0 = np.asarray(start["limits"][key][0])
        out[key] = {
            "limit": limit,
            "worst": float(limit * (1.0 + g.max())),
            "start_worst": float(limit * (1.0 + g0.max())),
            "satisfied": bool(g.max() <= constraint_tolerance),
            "applies_to": problem.limits_apply_to,
        }
    return out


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
) -> DesignResult:
    """Optimise a vehicle's suspension parameters for ride comfort and road holding, under
    limits on working space, tyre load or any other ride metric (see the module notes).

    **Arguments:**

    - `vehicle`: the start design ([`bgjax.QuarterCar`][], [`bgjax.HalfCar`][],
      [`bgjax.FullCar`][] with any corner modules).
    - `roads`: a list of [`bgjax.RoadProfile`][]s of equal grids (e.g. ISO 8608 classes B–D),
      or one profile stacked with [`bgjax.stack_profiles`][].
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
    )
    out = _optimise(
        problem,
        weights,
        method=method,
        optimiser=optimiser,
        steps=steps,
        penalty=penalty,
        penalty_growth=penalty_growth,
        max_penalty=max_penalty,
        multiplier_every=multiplier_every,
        guard=guard,
        progress=progress,
    )
    start, final = out["start"], out["final"]
    physical = out["physical"][0]
    constraints = _constraint_summary(problem, start, final, 0, constraint_tolerance)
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
        satisfied=all(c["satisfied"] for c in constraints.values()),
        margins={k: float(v[0]) for k, v in final["margins"].items()},
        history={k: v[:, 0] for k, v in out["history"].items()},
        n_steps=out["n_steps"],
        reason=out["reason"],
        method=method,
        speeds=np.asarray(problem.speeds),
        road_labels=problem.road_labels,
        n_traces=out["n_traces"],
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
) -> ParetoResult:
    """The comfort / road-holding Pareto front: one design per weight, all optimised at once
    (the optimiser step is `vmap`ped over the weights: one loop, and one compilation unless an
    earlier run of the same structure and number of weights made it).

    Design `i` minimises `(1 − w_i) · a_w / a_w,0 + w_i · τ / τ_0`; a weighted sum finds the
    convex part of the front. As `w` grows, road holding improves and comfort worsens.

    **Arguments:** as [`design`][], with `weights`: road-holding weights `w` in `[0, 1]`,
    shape `(n,)`. `progress` callables receive per-design arrays.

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
    )
    pairs = np.stack([1.0 - w, w], axis=1)
    out = _optimise(
        problem,
        pairs,
        method=method,
        optimiser=optimiser,
        steps=steps,
        penalty=penalty,
        penalty_growth=penalty_growth,
        max_penalty=max_penalty,
        multiplier_every=multiplier_every,
        guard=guard,
        progress=progress,
    )
    start, final = out["start"], out["final"]
    comfort = np.asarray(out["final_summary"]["comfort"])
    road = np.asarray(out["final_summary"]["road_holding"])
    summaries = [
        _constraint_summary(problem, start, final, i, constraint_tolerance) for i in range(w.size)
    ]
    return ParetoResult(
        weights=w,
        comfort=comfort,
        road_holding=road,
        objective=pairs[:, 0] * comfort / out["comfort_ref"] + pairs[:, 1] * road / out["road_ref"],
        parameters=out["physical"],
        labels=problem.space.labels,
        vehicles=[problem.space.apply(vehicle, jnp.asarray(p)) for p in out["physical"]],
        satisfied=np.array([all(c["satisfied"] for c in s.values()) for s in summaries]),
        worst={k: np.array([s[k]["worst"] for s in summaries]) for k in problem.limits},
        limits={k: v for k, (v, _) in problem.limits.items()},
        history=out["history"],
        start=problem.space.initial_physical(),
        start_comfort=out["comfort_ref"],
        start_road_holding=out["road_ref"],
        n_steps=out["n_steps"],
        n_traces=out["n_traces"],
    )
