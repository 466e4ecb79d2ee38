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

**Assemblability.** A geometry step can leave the region where the suspension can be built (a
wheel out of the arm's reach, a 4-bar that no longer closes, a singular `I − Y_D`), where the
kinematics layer raises. The design never evaluates the model there. It keeps every iterate
assemblable with a margin ([`assembly_margins`][]) in two ways:

1. a barrier `ω Σ φ(m / width)`, `φ(s) = −log s + s − 1` for `s < 1` and 0 beyond (smooth,
   zero and flat away from the boundary), so the optimiser feels the boundary coming; and
2. backtracking: the optimiser's update is halved (up to `backtracking` times) until the
   candidate's margins are all positive, and rejected (step scale 0) if none is. Margins are
   cheap (no simulation), so all halvings are tested at once.

An optimum that lies outside the assemblable region therefore ends on its boundary, inside
by the tolerance, with the history's `step_scale` showing the rejected or shortened steps.
"""

import functools
import json
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import optimistix as optx

from .._identify._parameters import ParameterSpace
from .._io import replacing_folder
from .._junction import DoubleWishboneSuspension, SwingAxleSuspension
from .._kinematics import (
    DOUBLE_WISHBONE_LOOPS,
    SWING_AXLE_LOOPS,
    DoubleWishboneState,
    SwingAxleState,
)
from .._models import CORNERS, PARAMETER_UNITS, FullCar, HalfCar, QuarterCar
from .._roads import RoadProfile, wheel_inputs
from .._simulate import ride_metrics, simulate, stack_profiles
from .._types import Array, Float

__all__ = [
    "AssemblyGuard",
    "DesignProblem",
    "DesignResult",
    "ParetoResult",
    "assembly_margins",
    "design",
    "pareto_front",
    "write_design_report",
]

COMFORT_METRIC = "comfort_wk"
ROAD_HOLDING_PREFIX = "tyre_load_ratio"

# ----------------------------------------------------------------------------------------
# Assembly margins


def _unit(angle):
    return jnp.stack([jnp.cos(angle), jnp.sin(angle)])


def _sqrt_or_self(x):
    """`sqrt(x)` where `x > 0`, `x` itself below: continuous, negative out of reach, and with
    finite gradients everywhere (the plain `sqrt` has an infinite slope at 0)."""
    positive = x > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), x)


def _safe_norm(d):
    sq = jnp.sum(d**2)
    positive = sq > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, sq, 1.0)), 0.0)


def _column(r1, L, E, beta5):
    """The damper column D → L without raising: `(β6, |D − L|)`."""
    d = E + r1 * _unit(beta5) - L
    rho = _safe_norm(d)
    safe = jnp.where(rho > 0, d, jnp.ones_like(d))
    return jnp.arctan2(safe[1], safe[0]), rho


def _flag(ok):
    return jnp.where(ok, 1.0, -1.0)


def _swing_axle_margins(s: SwingAxleSuspension, tolerance, loop_tolerance):
    g = s.geometry
    sine = (s.G_z - s.E[1]) / g.r4
    cos5 = _sqrt_or_self(1.0 - sine**2)
    beta5 = jnp.arcsin(jnp.clip(sine, -1.0 + 1e-9, 1.0 - 1e-9))
    beta6, rho = _column(g.r1, s.L, s.E, beta5)
    state = SwingAxleState(
        beta5=beta5, beta6=beta6, beta1=rho - g.r2, G_y=s.E[0] + g.r4 * jnp.cos(beta5)
    )
    rcond = SWING_AXLE_LOOPS((g, state), check=False).reciprocal_condition
    return {
        "lower arm reach (cos beta5)": cos5 - tolerance,
        "damper column length / r4": rho / g.r4 - tolerance,
        "loop conditioning (rcond of I - Y_D)": rcond - loop_tolerance,
    }


def _double_wishbone_margins(s: DoubleWishboneSuspension, tolerance, loop_tolerance):
    g = s.geometry
    guess = g.default_guess(s.J, s.E, s.R_z) if s.guess is None else s.guess
    args = (s.J, s.E, s.R_z)
    # The same Newton solve as DoubleWishbone.solve_position, with its verdict kept as a number.
    sol = optx.root_find(
        g._closure, optx.Newton(rtol=1e-12, atol=1e-12), guess, args=args, max_steps=64, throw=False
    )
    angles = sol.value
    residual = jnp.max(jnp.abs(g._closure(angles, args)))
    closed = (
        (sol.result == optx.RESULTS.successful)
        & (residual < 1e-9 * (g.r4 + g.r5 + g.r8 + g.r7))
        & jnp.all(jnp.isfinite(angles))
    )
    angles = jnp.where(closed, angles, guess)
    beta5, beta7, beta8 = angles[0], angles[1], angles[2]
    beta6, rho = _column(g.r1, s.L, s.E, beta5)
    g_y = s.E[0] + g.r4 * jnp.cos(beta5)
    state = DoubleWishboneState(
        beta5=beta5,
        beta6=beta6,
        beta7=beta7,
        beta8=beta8,
        beta1=rho - g.r2,
        R_y=g_y + g.r7 * jnp.cos(beta8 + g.rho4),
    )
    jac = jax.jacfwd(g._closure)(angles, args)
    dead_centre = jnp.abs(jnp.linalg.det(jac)) / (g.r4 * g.r5 * jnp.maximum(g.r8, g.r7))
    rcond = DOUBLE_WISHBONE_LOOPS((g, state), check=False).reciprocal_condition
    margins = {
        "lower arm (cos beta5)": jnp.cos(beta5) - tolerance,
        "upper arm (cos beta7)": jnp.cos(beta7) - tolerance,
        "kingpin (|sin beta8|)": jnp.abs(jnp.sin(beta8)) - tolerance,
        "damper column length / r4": rho / g.r4 - tolerance,
        "4-bar away from dead centre (normalised det)": dead_centre - tolerance,
        "loop conditioning (rcond of I - Y_D)": rcond - loop_tolerance,
    }
    # A 4-bar that does not close has no pose: every other quantity is then meaningless.
    margins = {k: jnp.where(closed, v, -1.0) for k, v in margins.items()}
    return {"4-bar closes": _flag(closed), **margins}


def assembly_margins(
    vehicle, *, tolerance: float = 0.05, loop_tolerance: float = 1e-6
) -> dict[str, Float[Array, ""]]:
    """How far a vehicle is from a suspension pose that cannot be assembled, without raising.

    The kinematics layer raises (`equinox.error_if`) at a pose that cannot be built; this
    gives the same verdicts as numbers, so an optimiser can test a step before taking it.
    Every margin is dimensionless with its threshold already subtracted:

    - every vehicle: its own parameter checks (positive masses, stiffnesses ...), as ±1;
    - half car: `|sin(alpha)| − tolerance` (a horizontal spring axis carries nothing);
    - swing-axle corner: `cos β5 − tolerance` (negative when `|G_z − E_z| > r4`), the damper
      column length over `r4`, and the reciprocal condition number of the loop matrix
      `I − Y_D` minus `loop_tolerance`;
    - double-wishbone corner: whether Newton closes the 4-bar J-B-G-E (±1); `cos β5`,
      `cos β7`, `|sin β8|` (lower arm, upper arm, kingpin causality); the column length over
      `r4`; the closure Jacobian's determinant over `r4·r5·max(r8, r7)` (zero at a dead-centre
      pose, where the 4-bar locks); the loop conditioning.

    **Arguments:**

    - `vehicle`: a [`bgjax.QuarterCar`][], [`bgjax.HalfCar`][] or [`bgjax.FullCar`][] (any
      corner modules).
    - `tolerance`: least acceptable geometric value; 0.05 keeps an arm 3° from vertical.
    - `loop_tolerance`: least acceptable reciprocal condition number of `I − Y_D`.

    **Returns:** name → margin; the vehicle is assemblable with margin when every value is
    positive. jit, vmap and grad compatible; it never raises for a bad pose (its purpose).
    """
    out = {}
    for name, bad, message in vehicle._value_checks():
        out[f"{message} ({name})"] = _flag(~jnp.any(bad))
    if isinstance(vehicle, HalfCar):
        out["spring axis (|sin alpha|)"] = jnp.abs(jnp.sin(vehicle.alpha)) - tolerance
    for corner, s in zip(CORNERS, getattr(vehicle, "suspensions", None) or ()):
        if isinstance(s, SwingAxleSuspension):
            margins = _swing_axle_margins(s, tolerance, loop_tolerance)
        elif isinstance(s, DoubleWishboneSuspension):
            margins = _double_wishbone_margins(s, tolerance, loop_tolerance)
        else:
            continue
        out.update({f"{corner} {k}": v for k, v in margins.items()})
    return out


def _all_positive(margins: dict) -> jax.Array:
    values = jnp.stack([jnp.asarray(v, float) for v in margins.values()])
    return jnp.all(values > 0)  # NaN counts as a failure


def _lowest(margins: dict) -> jax.Array:
    values = jnp.stack([jnp.asarray(v, float) for v in margins.values()])
    return jnp.min(jnp.where(jnp.isnan(values), -jnp.inf, values))


def _barrier(margins: dict, width: float) -> jax.Array:
    """`Σ φ(m / width)`, `φ(s) = −log s + s − 1` below 1, 0 above (C¹ at s = 1)."""
    s = jnp.stack([jnp.asarray(v, float) for v in margins.values()]) / width
    inside = jnp.clip(s, 1e-300, 1.0)
    return jnp.sum(jnp.where(s < 1.0, -jnp.log(inside) + inside - 1.0, 0.0))


@dataclass(frozen=True)
class AssemblyGuard:
    """How a design keeps its geometry assemblable (see the module notes).

    - `tolerance`, `loop_tolerance`: the thresholds of [`assembly_margins`][].
    - `barrier_weight`: `ω`, the barrier's weight relative to the normalised objective (0: no
      barrier, backtracking only).
    - `barrier_width`: where the barrier starts, in margin units.
    - `backtracking`: how many halvings of a step to try before rejecting it.
    """

    tolerance: float = 0.05
    loop_tolerance: float = 1e-6
    barrier_weight: float = 1e-2
    barrier_width: float = 0.05
    backtracking: int = 8

    def __post_init__(self):
        for name in ("tolerance", "loop_tolerance", "barrier_weight"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"AssemblyGuard.{name} must be finite and >= 0, got {value}")
        if not (math.isfinite(self.barrier_width) and self.barrier_width > 0):
            raise ValueError(
                f"AssemblyGuard.barrier_width must be positive, got {self.barrier_width}"
            )
        if not (isinstance(self.backtracking, int) and self.backtracking >= 1):
            raise ValueError(
                f"AssemblyGuard.backtracking must be an integer >= 1, got {self.backtracking!r}"
            )

    def margins(self, vehicle) -> dict[str, jax.Array]:
        return assembly_margins(
            vehicle, tolerance=self.tolerance, loop_tolerance=self.loop_tolerance
        )


# ----------------------------------------------------------------------------------------
# The design problem: static configuration, resolved once


_DEFAULT_LAYOUT = {QuarterCar: "quarter_car", HalfCar: "roll_half_car", FullCar: "full_car"}


def _default_layout(vehicle) -> str:
    for cls, layout in _DEFAULT_LAYOUT.items():
        if isinstance(vehicle, cls):
            return layout
    raise ValueError(f"no default wheel layout for a {type(vehicle).__name__}; pass layout=")


def _stack_roads(roads) -> RoadProfile:
    if isinstance(roads, RoadProfile):
        if roads.elevation.ndim == 2:  # one road
            roads = stack_profiles([roads])
    else:
        roads = list(roads)
        if not roads or not all(isinstance(r, RoadProfile) for r in roads):
            raise ValueError(
                "roads must be a non-empty list of bgjax.RoadProfile (e.g. "
                "bgjax.iso8608_profile) or one stacked profile"
            )
        roads = stack_profiles(roads)
    if roads.elevation.ndim != 3:
        raise ValueError("roads must be profiles or one profile stacked with stack_profiles")
    return roads


class DesignProblem(eqx.Module):
    """A design problem: vehicle, free parameters, batch of roads × speeds and limits.

    Everything static (parameter paths and transforms, metric names, which metrics each limit
    constrains) is resolved here, once; its methods are pure functions of the unconstrained
    parameter vector `theta` ([`bgjax.fit`][]'s reparameterisation). It is an equinox module
    whose arrays (the vehicle's parameters, the roads, the speeds, the limits' values) are
    leaves: [`design`][] and [`pareto_front`][] hand it to one module-level compiled step, so
    a later call with the same structure reuses that compilation: other start values (of the
    same sign, so the same log or linear transform), roads of the same length, other limit
    values or weights. The free parameters' paths and bounds, the metric names and the limits'
    keys are static: changing them compiles anew.

    **Arguments:** as [`design`][].
    """

    vehicle: object
    space: ParameterSpace
    theta_start: Float[Array, " n_free"]
    roads: RoadProfile
    speeds: Float[Array, " n_speeds"]
    simulate_options: dict
    limit_values: dict[str, Float[Array, ""]]
    road_labels: tuple[str, ...] = eqx.field(static=True)
    layout: str = eqx.field(static=True)
    wheelbase: float | None = eqx.field(static=True)
    channels: tuple[str, ...] = eqx.field(static=True)
    metric_names: tuple[str, ...] = eqx.field(static=True)
    road_holding_names: tuple[str, ...] = eqx.field(static=True)
    limits_apply_to: str = eqx.field(static=True)
    # (limit key, the metric names it constrains), in the order the user gave the limits.
    limit_metrics: tuple[tuple[str, tuple[str, ...]], ...] = eqx.field(static=True)

    def __init__(
        self,
        vehicle,
        roads: RoadProfile | Sequence[RoadProfile],
        speeds,
        *,
        free: Sequence[str] | Mapping[str, tuple[float, float] | None],
        limits: Mapping[str, float] | None = None,
        limits_apply_to: Literal["every_run", "batch_mean"] = "every_run",
        layout: str | None = None,
        wheelbase: float | None = None,
        road_labels: Sequence[str] | None = None,
        simulate_options: Mapping | None = None,
    ):
        if not hasattr(vehicle, "linear_model") or not hasattr(vehicle, "_value_checks"):
            raise TypeError(
                f"design needs a bgjax vehicle (QuarterCar, HalfCar, FullCar), got "
                f"{type(vehicle).__name__}"
            )
        self.vehicle = vehicle
        self.space = ParameterSpace(vehicle, free)
        # θ of the vehicle's own values: the optimiser starts there (θ = 0 is the reference
        # value only for unbounded parameters; for bounded ones it is mid-range).
        self.theta_start = jnp.asarray(self.space.to_theta(self.space.initial_physical()))
        self.roads = _stack_roads(roads)
        n_roads = self.roads.elevation.shape[0]
        speeds = np.atleast_1d(np.asarray(speeds, dtype=float))
        if speeds.ndim != 1 or speeds.size == 0:
            raise ValueError(
                f"speeds must be a non-empty 1-D list of speeds [m/s], got shape {speeds.shape}"
            )
        if not np.all(np.isfinite(speeds) & (speeds > 0)):
            raise ValueError(f"speeds must be finite and positive [m/s], got {speeds}")
        self.speeds = jnp.asarray(speeds)
        self.road_labels = (
            tuple(road_labels)
            if road_labels is not None
            else tuple(f"road_{j}" for j in range(n_roads))
        )
        if len(self.road_labels) != n_roads:
            raise ValueError(f"{len(self.road_labels)} road labels for {n_roads} roads")
        self.layout = _default_layout(vehicle) if layout is None else layout
        self.wheelbase = None if wheelbase is None else float(wheelbase)
        options = dict(simulate_options or {})
        for key in ("outputs", "throw"):
            if key in options:
                raise ValueError(f"simulate_options may not set {key!r}: design chooses it")
        self.simulate_options = options
        # Abstractly: an eager linear_model() would dispatch (and compile) op by op.
        names = eqx.filter_eval_shape(lambda v: v.linear_model(), vehicle).output_names
        body = "heave_acceleration" if "heave_acceleration" in names else "sprung_acceleration"
        self.channels = (body,) + tuple(
            n for n in names if n.startswith(("suspension_deflection", "tyre_load"))
        )
        # Metric names (and every shape or layout error) from one abstract evaluation.
        shapes = jax.eval_shape(lambda t: self.batch_metrics(t)[0], jnp.zeros(self.space.size))
        self.metric_names = tuple(shapes)
        self.road_holding_names = tuple(
            n for n in self.metric_names if n.startswith(ROAD_HOLDING_PREFIX)
        )
        if limits_apply_to not in ("every_run", "batch_mean"):
            raise ValueError(
                f"limits_apply_to must be 'every_run' or 'batch_mean', got {limits_apply_to!r}"
            )
        self.limits_apply_to = limits_apply_to
        checked = self._check_limits(limits or {})
        self.limit_metrics = tuple((k, names) for k, (_, names) in checked.items())
        self.limit_values = {k: jnp.asarray(v, dtype=float) for k, (v, _) in checked.items()}

    @property
    def limits(self) -> dict[str, tuple[float, tuple[str, ...]]]:
        """Per limit key: its value and the metric names it constrains."""
        return {k: (float(self.limit_values[k]), names) for k, names in self.limit_metrics}

    def _check_limits(self, limits: Mapping[str, float]) -> dict[str, tuple[float, tuple]]:
        out = {}
        for key, value in limits.items():
            matched = tuple(n for n in self.metric_names if n == key or n.startswith(f"{key}_"))
            if not matched:
                raise ValueError(
                    f"limit {key!r} names no ride metric of this vehicle; its "
                    f"metrics are {self.metric_names}"
                )
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"limit {key!r} must be a number, got {value!r}") from None
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"limit {key!r} must be finite and positive, got {value}")
            out[key] = (value, matched)
        return out

    @property
    def n_constraints(self) -> int:
        per = (
            1
            if self.limits_apply_to == "batch_mean"
            else (self.roads.elevation.shape[0] * self.speeds.shape[0])
        )
        return sum(len(m) for _, m in self.limit_metrics) * per

    def vehicle_at(self, theta: Float[Array, " n_free"]):
        """The vehicle at the unconstrained parameters `theta`."""
        return self.space.apply(self.vehicle, self.space.to_physical(theta))

    def _run_metrics(self, vehicle, road, speed):
        inputs = wheel_inputs(road, speed, layout=self.layout, wheelbase=self.wheelbase)
        result = simulate(
            vehicle, inputs, outputs=self.channels, throw=False, **self.simulate_options
        )
        # A failed run may hold inf/NaN, which the metrics' own checks would raise on: feed
        # them zeros and mark the run's metrics inf, so the objective says it failed.
        clean = jnp.where(result.success, result.outputs, 0.0)
        values = ride_metrics(vehicle, eqx.tree_at(lambda r: r.outputs, result, clean))
        return {k: jnp.where(result.success, v, jnp.inf) for k, v in values.items()}, (
            result.success
        )

    def batch_metrics(self, theta) -> tuple[dict[str, jax.Array], jax.Array]:
        """Every ride metric of every run, name → `(n_roads, n_speeds)`, and the runs'
        success flags."""
        vehicle = self.vehicle_at(theta)
        per_speed = jax.vmap(self._run_metrics, in_axes=(None, None, 0))
        per_road = jax.vmap(per_speed, in_axes=(None, 0, None))
        return per_road(vehicle, self.roads, self.speeds)

    def comfort_and_road_holding(self, metrics) -> tuple[jax.Array, jax.Array]:
        """Batch means: Wk-weighted RMS body acceleration [m/s²] and tyre-load ratio (over
        every tyre too)."""
        comfort = jnp.mean(metrics[COMFORT_METRIC])
        road = jnp.mean(jnp.stack([metrics[n] for n in self.road_holding_names]))
        return comfort, road

    def objective(
        self,
        theta: Float[Array, " n_free"],
        comfort_weight: float = 1.0,
        road_holding_weight: float = 0.0,
        comfort_scale: float = 1.0,
        road_holding_scale: float = 1.0,
    ) -> tuple[Float[Array, ""], dict[str, jax.Array]]:
        """`J = w_c · a_w / a_w,ref + w_r · τ / τ_ref` at `theta` (scales default to 1: the raw
        weighted sum), and the run metrics it came from."""
        metrics, _ = self.batch_metrics(theta)
        comfort, road = self.comfort_and_road_holding(metrics)
        value = (
            comfort_weight * comfort / comfort_scale
            + road_holding_weight * road / road_holding_scale
        )
        return value, metrics

    def constraint_values(self, metrics) -> dict[str, jax.Array]:
        """Per limit, the normalised constraints `m / m_max − 1` (≤ 0 when satisfied), shape
        `(n_matched_metrics, n_roads, n_speeds)` or `(n_matched_metrics,)` for batch means."""
        out = {}
        for key, names in self.limit_metrics:
            m = jnp.stack([metrics[n] for n in names])
            if self.limits_apply_to == "batch_mean":
                m = jnp.mean(m, axis=(1, 2))
            out[key] = m / self.limit_values[key] - 1.0
        return out

    def constraint_vector(self, metrics) -> jax.Array:
        parts = [g.reshape(-1) for g in self.constraint_values(metrics).values()]
        return jnp.concatenate(parts) if parts else jnp.zeros((0,))


# ----------------------------------------------------------------------------------------
# Results


def _unit_of(label: str) -> str:
    return PARAMETER_UNITS.get(label.split("[")[0].split(".")[-1], "")


@dataclass
class DesignResult:
    """The outcome of [`design`][].

    - `vehicle`: the vehicle with the optimised parameters; `labels`, `start`, `parameters`:
      per scalar free parameter, its name, start and optimised value (physical units).
    - `comfort`, `road_holding`: batch means at the optimum (Wk-weighted RMS body acceleration
      [m/s²], tyre-load ratio); `start_comfort`, `start_road_holding` at the start.
    - `objective`, `start_objective`: the normalised weighted objective `J`.
    - `metrics`, `start_metrics`: every ride metric, name → `(n_roads, n_speeds)`.
    - `constraints`: per limit, `{"limit", "worst" (the largest constrained metric value),
      "satisfied"}`; `satisfied`: all of them (within `constraint_tolerance`).
    - `margins`: the final [`assembly_margins`][] (all positive).
    - `history`: name → per-step array: `objective`, `comfort`, `road_holding`, `lagrangian`,
      `max_violation` (largest `g`, clipped at 0), `lowest_margin`, `step_scale` (1 full
      step, < 1 shortened by backtracking, 0 rejected), `penalty` (μ); all at the iterate
      before each step.
    - `n_steps`, `reason`; `n_traces`: how often this call compiled the step function (1
      for a new problem structure, 0 where an earlier call's compilation was reused).
    """

    vehicle: object
    labels: tuple[str, ...]
    start: np.ndarray
    parameters: np.ndarray
    comfort: float
    road_holding: float
    start_comfort: float
    start_road_holding: float
    objective: float
    start_objective: float
    weights: tuple[float, float]
    metrics: dict[str, np.ndarray]
    start_metrics: dict[str, np.ndarray]
    constraints: dict[str, dict]
    satisfied: bool
    margins: dict[str, float]
    history: dict[str, np.ndarray]
    n_steps: int
    reason: str
    method: str
    speeds: np.ndarray
    road_labels: tuple[str, ...]
    n_traces: int = 1

    def table(self) -> list[dict]:
        """Rows `parameter, start, optimised, change_percent, unit`."""
        return [
            dict(
                parameter=n,
                start=float(s),
                optimised=float(p),
                change_percent=float(100.0 * (p - s) / s) if s != 0 else float("nan"),
                unit=_unit_of(n),
            )
            for n, s, p in zip(self.labels, self.start, self.parameters)
        ]

    def format_table(self) -> str:
        """The result as a text table: parameters, then metrics and limits."""
        rows = [
            [
                r["parameter"],
                f"{r['start']:.5g}",
                f"{r['optimised']:.5g}",
                "" if not math.isfinite(r["change_percent"]) else f"{r['change_percent']:+.1f}%",
                r["unit"],
            ]
            for r in self.table()
        ]
        lines = _text_table(["parameter", "start", "optimised", "change", "unit"], rows)
        metric_rows = [
            [
                "comfort: Wk-weighted RMS body acceleration [m/s^2]",
                f"{self.start_comfort:.5g}",
                f"{self.comfort:.5g}",
                "",
            ],
            [
                "road holding: dynamic tyre-load ratio [-]",
                f"{self.start_road_holding:.5g}",
                f"{self.road_holding:.5g}",
                "",
            ],
            [
                "objective J (normalised)",
                f"{self.start_objective:.5g}",
                f"{self.objective:.5g}",
                "",
            ],
        ]
        for key, c in self.constraints.items():
            metric_rows.append(
                [
                    f"limit {key} (worst run)",
                    f"{c['start_worst']:.5g}",
                    f"{c['worst']:.5g}",
                    f"<= {c['limit']:.5g}: {'ok' if c['satisfied'] else 'VIOLATED'}",
                ]
            )
        lines += [""] + _text_table(["metric", "start", "optimised", "limit"], metric_rows)
        return "\n".join(lines)

    def record(self) -> dict:
        """A JSON-ready record (finite numbers only)."""
        return {
            "method": self.method,
            "weights": list(self.weights),
            "n_steps": self.n_steps,
            "reason": self.reason,
            "satisfied": self.satisfied,
            "parameters": [
                {
                    k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                    for k, v in r.items()
                }
                for r in self.table()
            ],
            "comfort": self.comfort,
            "road_holding": self.road_holding,
            "start_comfort": self.start_comfort,
            "start_road_holding": self.start_road_holding,
            "objective": self.objective,
            "start_objective": self.start_objective,
            "constraints": self.constraints,
            "margins": self.margins,
            "speeds": self.speeds.tolist(),
            "road_labels": list(self.road_labels),
            "metrics": {k: v.tolist() for k, v in self.metrics.items()},
            "history": {k: v.tolist() for k, v in self.history.items()},
        }


@dataclass
class ParetoResult:
    """The comfort / road-holding trade-off of [`pareto_front`][], one design per weight.

    - `weights`: `(n,)`, the weight `w` of road holding (comfort gets `1 − w`).
    - `comfort`, `road_holding`, `objective`: `(n,)` batch means at each optimum.
    - `parameters`: `(n, n_free)` physical values; `labels`; `vehicles`: one per weight.
    - `satisfied`: `(n,)`, every limit met; `worst`: limit name → `(n,)` worst metric value.
    - `history`: name → `(n_steps, n)`, as [`DesignResult`][]'s.
    - `start_comfort`, `start_road_holding`: of the common start design.
    """

    weights: np.ndarray
    comfort: np.ndarray
    road_holding: np.ndarray
    objective: np.ndarray
    parameters: np.ndarray
    labels: tuple[str, ...]
    vehicles: list
    satisfied: np.ndarray
    worst: dict[str, np.ndarray]
    limits: dict[str, float]
    history: dict[str, np.ndarray]
    start: np.ndarray
    start_comfort: float
    start_road_holding: float
    n_steps: int
    n_traces: int = 1

    def table(self) -> list[dict]:
        """One row per weight: `road_holding_weight, comfort, road_holding, satisfied`, the
        parameters."""
        rows = []
        for i, w in enumerate(self.weights):
            row = {
                "road_holding_weight": float(w),
                "comfort": float(self.comfort[i]),
                "road_holding": float(self.road_holding[i]),
                "satisfied": bool(self.satisfied[i]),
            }
            row.update({n: float(self.parameters[i, j]) for j, n in enumerate(self.labels)})
            rows.append(row)
        return rows

    def format_table(self) -> str:
        head = ["w_road", "comfort [m/s^2]", "tyre-load ratio", "limits"] + list(self.labels)
        rows = [
            [
                f"{r['road_holding_weight']:.3g}",
                f"{r['comfort']:.5g}",
                f"{r['road_holding']:.5g}",
                "ok" if r["satisfied"] else "VIOLATED",
            ]
            + [f"{r[n]:.5g}" for n in self.labels]
            for r in self.table()
        ]
        return "\n".join(_text_table(head, rows))

    def record(self) -> dict:
        return {
            "rows": self.table(),
            "labels": list(self.labels),
            "start": self.start.tolist(),
            "start_comfort": self.start_comfort,
            "start_road_holding": self.start_road_holding,
            "limits": self.limits,
            "worst": {k: v.tolist() for k, v in self.worst.items()},
            "n_steps": self.n_steps,
            "history": {k: v.tolist() for k, v in self.history.items()},
        }


def _text_table(head, rows) -> list[str]:
    widths = [max(len(str(r[j])) for r in [head] + rows) for j in range(len(head))]
    line = lambda r: "  ".join(str(c).ljust(w) for c, w in zip(r, widths)).rstrip()  # noqa: E731
    return [line(head), line(["-" * w for w in widths])] + [line(r) for r in rows]


# ----------------------------------------------------------------------------------------
# The optimisation: one jitted (and vmapped over designs) step, a Python loop over steps


_METHODS = ("augmented_lagrangian", "penalty")


def _check_options(method, steps, penalty, penalty_growth, multiplier_every, optimiser):
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    if not (isinstance(steps, int) and not isinstance(steps, bool) and steps >= 1):
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    if not (math.isfinite(penalty) and penalty > 0):
        raise ValueError(f"penalty must be finite and positive, got {penalty}")
    if not (math.isfinite(penalty_growth) and penalty_growth >= 1):
        raise ValueError(f"penalty_growth must be >= 1, got {penalty_growth}")
    if not (isinstance(multiplier_every, int) and multiplier_every >= 1):
        raise ValueError(f"multiplier_every must be a positive integer, got {multiplier_every!r}")
    if optimiser is not None and not isinstance(optimiser, optax.GradientTransformation):
        raise ValueError(
            f"optimiser must be an optax.GradientTransformation (e.g. "
            f"optax.adam(0.05)), got {type(optimiser).__name__}"
        )


@functools.lru_cache(maxsize=64)
def _default_optimiser(steps: int) -> optax.GradientTransformation:
    # Adam whose step decays (cosine) to 1 % over the run: early steps move fast, late ones
    # settle on an active limit instead of bouncing across it. Cached: the compiled step is
    # keyed on the optimiser object, so one object per `steps` lets later runs reuse it.
    return optax.adam(optax.cosine_decay_schedule(0.05, steps, alpha=0.01))


class _StepSettings(eqx.Module):
    """The optimiser's options that shape the compiled step (static) and the penalty
    schedule's numbers (leaves)."""

    optimiser: optax.GradientTransformation = eqx.field(static=True)
    guard: AssemblyGuard = eqx.field(static=True)
    augmented_lagrangian: bool = eqx.field(static=True)
    multiplier_every: int = eqx.field(static=True)
    penalty_growth: Float[Array, ""]
    max_penalty: Float[Array, ""]


def _lagrangian(problem: DesignProblem, settings: _StepSettings, theta, w, lam, mu, scales):
    guard = settings.guard
    vehicle = problem.vehicle_at(theta)
    objective, metrics = problem.objective(theta, w[0], w[1], scales[0], scales[1])
    comfort, road = problem.comfort_and_road_holding(metrics)
    g = problem.constraint_vector(metrics)
    if settings.augmented_lagrangian:
        penalty_term = jnp.sum(jnp.maximum(lam + mu * g, 0.0) ** 2 - lam**2) / (2 * mu)
    else:
        penalty_term = 0.5 * mu * jnp.sum(jnp.maximum(g, 0.0) ** 2)
    margins = guard.margins(vehicle)
    total = objective + penalty_term
    if guard.barrier_weight > 0:
        total = total + guard.barrier_weight * _barrier(margins, guard.barrier_width)
    violation = jnp.max(jnp.maximum(g, 0.0)) if g.shape[0] else jnp.zeros(())
    aux = dict(
        objective=objective,
        comfort=comfort,
        road_holding=road,
        max_violation=violation,
        lowest_margin=_lowest(margins),
        constraints=g,
        detail=dict(metrics=metrics, margins=margins, limits=problem.constraint_values(metrics)),
    )
    return total, aux


def _step(problem: DesignProblem, settings: _StepSettings, carry, w, scales):
    """One optimiser step of one design: `(carry, record)`."""
    theta, opt_state, lam, mu, count, last_violation = carry
    guard = settings.guard
    (total, aux), grad = jax.value_and_grad(_lagrangian, argnums=2, has_aux=True)(
        problem, settings, theta, w, lam, mu, scales
    )
    finite = jnp.isfinite(total) & jnp.all(jnp.isfinite(grad))
    grad = jnp.where(finite, grad, 0.0)
    updates, new_state = settings.optimiser.update(grad, opt_state, theta)
    halvings = 0.5 ** jnp.arange(guard.backtracking)
    ok = jax.vmap(lambda c: _all_positive(guard.margins(problem.vehicle_at(theta + c * updates))))(
        halvings
    )
    accepted = finite & jnp.any(ok)
    scale = jnp.where(accepted, halvings[jnp.argmax(ok)], 0.0)
    new_theta = theta + scale * updates
    new_state = jax.tree.map(lambda a, b: jnp.where(finite, a, b), new_state, opt_state)
    g = aux.pop("constraints")
    violation = aux["max_violation"]
    if settings.augmented_lagrangian and g.shape[0]:
        outer = (count + 1) % settings.multiplier_every == 0
        lam = jnp.where(outer & finite, jnp.maximum(lam + mu * g, 0.0), lam)
        grow = outer & (violation > 0.25 * last_violation)
        new_mu = jnp.where(
            grow, jnp.minimum(mu * settings.penalty_growth, settings.max_penalty), mu
        )
        last_violation = jnp.where(outer, violation, last_violation)
    else:
        new_mu = mu
    record = dict(aux, lagrangian=total, step_scale=scale, finite=finite, penalty=mu)
    return (new_theta, new_state, lam, new_mu, count + 1, last_violation), record


# How often `_design_step` has been traced (each trace is a compilation), for the results'
# `n_traces`.
_STEP_TRACES = [0]


@eqx.filter_jit
def _design_step(problem: DesignProblem, settings: _StepSettings, carry, w, scales):
    """One step of every design at once (`vmap` over the designs' carries and weights)."""
    _STEP_TRACES[0] += 1
    return jax.vmap(lambda c, ww: _step(problem, settings, c, ww, scales))(carry, w)


def _optimise(
    problem: DesignProblem,
    weights: np.ndarray,
    *,
    method,
    optimiser,
    steps,
    penalty,
    penalty_growth,
    max_penalty,
    multiplier_every,
    guard: AssemblyGuard,
    progress,
):
    """Optimise `len(weights)` designs at once (`weights`: `(n, 2)` comfort and road-holding
    weights), all from the problem's start design.

    One compiled function does everything: the step, and (called once more at the start and
    at the end, its update discarded) the evaluation of the start and the final designs. It
    is compiled once per problem structure, number of designs and options, not per call; a
    custom optimiser is part of that key by identity (one object reused across calls shares
    the compilation, a new `optax.adam(...)` per call compiles each time).
    """
    n = weights.shape[0]
    optimiser = _default_optimiser(steps) if optimiser is None else optimiser
    n_free = problem.space.size
    settings = _StepSettings(
        optimiser=optimiser, guard=guard, augmented_lagrangian=method == "augmented_lagrangian",
        multiplier_every=int(multiplier_every), penalty_growth=jnp.asarray(penalty_growth,
                                                                           dtype=float),
        max_penalty=jnp.asarray(max_penalty, dtype=float),
    )  # fmt: skip
    traces_before = _STEP_TRACES[0]

    start_margins = guard.margins(problem.vehicle)
    failing = [k for k, v in start_margins.items() if not bool(jnp.asarray(v) > 0)]
    if failing:
        raise ValueError(
            f"the start design is not assemblable with the required margin "
            f"(AssemblyGuard): {failing}"
        )

    def run_step(carry, w, scales):
        return _design_step(problem, settings, carry, w, scales)

    theta0 = jnp.broadcast_to(jnp.asarray(problem.theta_start), (n, n_free))
    carry = (
        theta0,
        jax.vmap(optimiser.init)(theta0),
        jnp.zeros((n, problem.n_constraints)),
        jnp.full((n,), penalty, dtype=float),
        jnp.zeros((n,), jnp.int32),
        jnp.full((n,), jnp.inf, dtype=float),
    )
    w = jnp.asarray(weights, dtype=float)
    _, start = run_step(carry, w, jnp.ones(2))  # evaluation only: the update is discarded
    start = jax.device_get(start)
    comfort_ref = float(start["comfort"][0])
    road_ref = float(start["road_holding"][0])
    if not (np.all(start["finite"]) and math.isfinite(comfort_ref) and math.isfinite(road_ref)):
        raise ValueError(
            "the start design's simulation fails on some road or speed; check the "
            "vehicle and the roads"
        )
    if not (comfort_ref > 0 and road_ref > 0):
        raise ValueError(
            "the start design has a zero comfort or road-holding metric (a flat "
            "road?); the objective cannot be normalised"
        )
    scales = jnp.array([comfort_ref, road_ref])

    records = []
    bar = None
    if progress is True:
        from tqdm.auto import tqdm

        bar = tqdm(total=steps, desc="design", unit="step", leave=False)
    reason = f"ran all {steps} steps"
    for i in range(steps):
        carry, record = run_step(carry, w, scales)
        record = jax.device_get(record)
        record.pop("detail")
        records.append(record)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(
                objective=f"{float(np.mean(record['objective'])):.4g}",
                violation=f"{float(np.max(record['max_violation'])):.2g}",
            )
        elif callable(progress):
            progress(i, {k: (v[0] if n == 1 else v) for k, v in record.items()})
        if not np.all(record["finite"]):
            reason = (
                f"stopped at step {i}: the objective or its gradient is not finite (a "
                "simulation failed)"
            )
            break
    if bar is not None:
        bar.close()
    history = {k: np.stack([np.asarray(r[k]) for r in records]) for k in records[0]}
    theta = carry[0]
    _, final = run_step(carry, w, scales)  # evaluation of the final designs
    final = jax.device_get(final)
    physical = np.asarray(jax.vmap(problem.space.to_physical)(theta))
    return dict(
        start=start["detail"],
        final=final["detail"],
        start_summary=start,
        final_summary=final,
        physical=physical,
        history=history,
        comfort_ref=comfort_ref,
        road_ref=road_ref,
        reason=reason,
        n_steps=len(records),
        n_traces=_STEP_TRACES[0] - traces_before,
    )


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


# ----------------------------------------------------------------------------------------
# Reports


def _finite_json(tree):
    if isinstance(tree, dict):
        return {k: _finite_json(v) for k, v in tree.items()}
    if isinstance(tree, list | tuple):
        return [_finite_json(v) for v in tree]
    if isinstance(tree, float | np.floating):
        return float(tree) if math.isfinite(tree) else None
    if isinstance(tree, np.integer | np.bool_):
        return tree.item()
    return tree


def _plot_history(path: Path, result: DesignResult):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = result.history
    k = np.arange(result.n_steps)
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    axes[0].plot(k, h["objective"], label="objective J")
    axes[0].plot(k, h["lagrangian"], lw=0.8, ls="--", label="with penalty and barrier")
    axes[0].set_ylabel("normalised")
    axes[0].legend(fontsize=8)
    axes[1].plot(k, h["comfort"], color="C2")
    axes[1].set_ylabel("comfort a_w [m/s²]")
    axes[2].semilogy(
        k, np.maximum(h["max_violation"], 1e-12), color="C3", label="worst limit violation"
    )
    axes[2].semilogy(
        k, np.maximum(h["lowest_margin"], 1e-12), color="C4", label="lowest assembly margin"
    )
    axes[2].set_ylabel("normalised")
    axes[2].set_xlabel("optimiser step")
    axes[2].legend(fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    fig.suptitle(f"design history ({result.method})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_pareto_history(path: Path, pareto: ParetoResult):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for i, w in enumerate(pareto.weights):
        ax.plot(pareto.history["objective"][:, i], lw=1.0, label=f"w_road = {w:.2g}")
    ax.set_xlabel("optimiser step")
    ax.set_ylabel("normalised objective J")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.suptitle("Pareto sweep: every design's history (one batched run)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_pareto(path: Path, pareto: ParetoResult, design_result: DesignResult | None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    order = np.argsort(pareto.weights)
    ax.plot(
        pareto.road_holding[order],
        pareto.comfort[order],
        "-o",
        ms=4,
        label="Pareto front (weighted sum)",
    )
    for i in order:
        ax.annotate(
            f"w={pareto.weights[i]:.2g}",
            (pareto.road_holding[i], pareto.comfort[i]),
            fontsize=7,
            xytext=(4, 4),
            textcoords="offset points",
        )
    ax.plot([pareto.start_road_holding], [pareto.start_comfort], "ks", label="start design")
    if design_result is not None:
        ax.plot([design_result.road_holding], [design_result.comfort], "r*", ms=10, label="design")
    bad = ~pareto.satisfied
    if np.any(bad):
        ax.plot(
            pareto.road_holding[bad], pareto.comfort[bad], "x", color="C3", label="limit violated"
        )
    ax.set_xlabel("road holding: dynamic tyre-load ratio [-]  (lower is better)")
    ax.set_ylabel("comfort: Wk-weighted RMS body acceleration [m/s²]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_design_report(
    out: str | os.PathLike,
    result: DesignResult | None = None,
    pareto: ParetoResult | None = None,
    *,
    force: bool = False,
    extra: Mapping | None = None,
) -> Path:
    """Write `design.json`, `table.txt` and the plots (`history.png`, `pareto_front.png`) of a
    design and/or a Pareto front into the folder `out`.

    Atomic: everything is written into a fresh folder beside `out`, which then replaces it;
    an existing `out` is kept unless `force=True`.

    **Returns:** the folder.
    """
    if result is None and pareto is None:
        raise ValueError("nothing to report: pass a DesignResult and/or a ParetoResult")
    with replacing_folder(out, force) as tmp:
        record = dict(extra or {})
        text = []
        if result is not None:
            record["design"] = result.record()
            text += ["Design", "======", result.format_table(), ""]
            _plot_history(tmp / "history.png", result)
        if pareto is not None:
            record["pareto_front"] = pareto.record()
            if result is None:
                _plot_pareto_history(tmp / "history.png", pareto)
            text += ["Pareto front (comfort vs road holding)", "=" * 39, pareto.format_table(), ""]
            _plot_pareto(tmp / "pareto_front.png", pareto, result)
        (tmp / "design.json").write_text(
            json.dumps(_finite_json(record), indent=2, allow_nan=False) + "\n"
        )
        (tmp / "table.txt").write_text("\n".join(text))
    return Path(out)
