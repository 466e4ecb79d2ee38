"""The results of a design and of a Pareto front: tables and JSON-ready records."""

import math
from dataclasses import dataclass, field

import numpy as np

from .._models import PARAMETER_UNITS
from .._results import RESULTS

__all__ = ["DesignResult", "ParetoResult"]


def _unit_of(label: str) -> str:
    return PARAMETER_UNITS.get(label.split("[")[0].split(".")[-1], "")


@dataclass(frozen=True)
class DesignResult:
    """The outcome of [`design`][].

    - `vehicle`: the vehicle with the optimised parameters; `labels`, `start`, `parameters`:
      per scalar free parameter, its name, start and optimised value (physical units).
    - `comfort`, `road_holding`: batch means at the optimum (Wk-weighted RMS body acceleration
      [m/s²], tyre-load ratio); `start_comfort`, `start_road_holding` at the start.
    - `objective`, `start_objective`: the normalised weighted objective `J`.
    - `metrics`, `start_metrics`: every ride metric, name → `(n_roads, n_speeds)`.
    - `constraints`: per limit, the ride limits and then the physical ones, `{"limit",
      "worst" (the largest constrained metric value; for the bounce frequency, the
      frequency), "start_worst", "satisfied", "applies_to"}`; `satisfied`: all of them
      (within `constraint_tolerance`).
    - `vehicle_metrics`, `start_vehicle_metrics`: the physical limits' metrics
      (`static_sag<suffix>` [m], `body_bounce_frequency` [Hz]).
    - `best_achievable`: `None` when every limit is met; else per limit `{"limit", "best"
      (its best worst value found by minimising it alone under the other physical
      limits), "achievable" (whether that meets the limit), "parameters"}`.
    - `margins`: the final [`assembly_margins`][] (all positive).
    - `history`: name → per-step array: `objective`, `comfort`, `road_holding`, `lagrangian`,
      `max_violation` (largest `g`, clipped at 0), `lowest_margin`, `step_scale` (1 full
      step, < 1 shortened by backtracking, 0 rejected), `penalty` (μ); all at the iterate
      before each step.
    - `n_steps`, `reason`; `result`, its [`bgjax.RESULTS`][] code (`successful` when it ran
      its steps, `nonfinite` when a simulation failed); `n_traces`: how often this call
      compiled the step function (1 for a new problem structure, 0 where an earlier call's
      compilation was reused).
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
    result: RESULTS
    method: str
    speeds: np.ndarray
    road_labels: tuple[str, ...]
    n_traces: int = 1
    vehicle_metrics: dict[str, float] = field(default_factory=dict)
    start_vehicle_metrics: dict[str, float] = field(default_factory=dict)
    best_achievable: dict[str, dict] | None = None

    @property
    def infeasible(self) -> tuple[str, ...]:
        """The limits that no setting the optimiser found meets (each minimised alone)."""
        return _infeasible(self.best_achievable)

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
                    f"limit {key} ({'worst run' if c['applies_to'] != 'vehicle' else 'vehicle'})",
                    f"{c['start_worst']:.5g}",
                    f"{c['worst']:.5g}",
                    f"{_bound(c['limit'])}: {'ok' if c['satisfied'] else 'VIOLATED'}",
                ]
            )
        lines += [""] + _text_table(["metric", "start", "optimised", "limit"], metric_rows)
        lines += _feasibility_lines(self.best_achievable)
        return "\n".join(lines)

    def record(self) -> dict:
        """A JSON-ready record (finite numbers only)."""
        return {
            "method": self.method,
            "weights": list(self.weights),
            "n_steps": self.n_steps,
            "result": str(self.result),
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
            "vehicle_metrics": self.vehicle_metrics,
            "start_vehicle_metrics": self.start_vehicle_metrics,
            "best_achievable": self.best_achievable,
            "infeasible": list(self.infeasible),
            "margins": self.margins,
            "speeds": self.speeds.tolist(),
            "road_labels": list(self.road_labels),
            "metrics": {k: v.tolist() for k, v in self.metrics.items()},
            "history": {k: v.tolist() for k, v in self.history.items()},
        }


@dataclass(frozen=True)
class ParetoResult:
    """The comfort / road-holding trade-off of [`pareto_front`][], one design per weight.

    - `weights`: `(n,)`, the weight `w` of road holding (comfort gets `1 − w`).
    - `comfort`, `road_holding`, `objective`: `(n,)` batch means at each optimum.
    - `parameters`: `(n, n_free)` physical values; `labels`; `vehicles`: one per weight.
    - `satisfied`: `(n,)`, every limit met (ride and physical); `worst`: limit name →
      `(n,)` worst metric value (for the bounce frequency, the frequency); `limits`: limit
      name → its value (a `[lo, hi]` range for the bounce frequency).
    - `history`: name → `(n_steps, n)`, as [`DesignResult`][]'s.
    - `start_comfort`, `start_road_holding`: of the common start design.
    - `best_achievable`: `None` when every design of the front meets every limit; else, as
      [`DesignResult`][]'s, per limit its best worst value when minimised alone;
      `infeasible`: the limits no setting meets.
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
    best_achievable: dict[str, dict] | None = None

    @property
    def infeasible(self) -> tuple[str, ...]:
        """The limits that no setting the optimiser found meets (each minimised alone)."""
        return _infeasible(self.best_achievable)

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
        return "\n".join(_text_table(head, rows) + _feasibility_lines(self.best_achievable))

    def record(self) -> dict:
        return {
            "rows": self.table(),
            "best_achievable": self.best_achievable,
            "infeasible": list(self.infeasible),
            "labels": list(self.labels),
            "start": self.start.tolist(),
            "start_comfort": self.start_comfort,
            "start_road_holding": self.start_road_holding,
            "limits": self.limits,
            "worst": {k: v.tolist() for k, v in self.worst.items()},
            "n_steps": self.n_steps,
            "history": {k: v.tolist() for k, v in self.history.items()},
        }


def _infeasible(best_achievable: dict[str, dict] | None) -> tuple[str, ...]:
    if best_achievable is None:
        return ()
    return tuple(k for k, v in best_achievable.items() if not v["achievable"])


def _feasibility_lines(best_achievable: dict[str, dict] | None) -> list[str]:
    """The report's best-achievable table and verdict (nothing when every limit was met)."""
    if best_achievable is None:
        return []
    rows = [
        [key, f"{v['best']:.5g}", _bound(v["limit"]),
         "yes" if v["achievable"] else "NO: infeasible"]
        for key, v in best_achievable.items()
    ]  # fmt: skip
    lines = [
        "",
        "Limits not all met. Each limit minimised alone (under the other physical limits):",
    ]
    lines += _text_table(["limit", "best achievable", "limit", "can be met"], rows)
    infeasible = _infeasible(best_achievable)
    if infeasible:
        lines.append(
            f"infeasible: {', '.join(infeasible)} (no setting of the free "
            "parameters found meets it); loosen it, free more parameters, or "
            "leave out the roads and speeds that exceed it"
        )
    else:
        lines.append("each limit can be met alone but not all together (or more steps are needed)")
    return lines


def _bound(limit) -> str:
    if isinstance(limit, list | tuple):
        return f"in [{limit[0]:.5g}, {limit[1]:.5g}]"
    return f"<= {limit:.5g}"


def _text_table(head, rows) -> list[str]:
    widths = [max(len(str(r[j])) for r in [head] + rows) for j in range(len(head))]
    line = lambda r: "  ".join(str(c).ljust(w) for c, w in zip(r, widths)).rstrip()  # noqa: E731
    return [line(head), line(["-" * w for w in widths])] + [line(r) for r in rows]
