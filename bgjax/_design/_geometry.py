"""Suspension geometry designed to target kinematic curves: link lengths and hardpoints by
least squares through the poses and `A_m`, assemblable over the whole wheel travel.

The unknowns are the named free link lengths and hardpoint coordinates of a corner module
([`bgjax.SwingAxleSuspension`][], [`bgjax.DoubleWishboneSuspension`][]). The residuals are

- per target, `weight · (curve − value) / tolerance`: at the design position for a scalar
  value, over every travel point (divided by `√n`, so a whole curve weighs as one number)
  for a curve of values, with the curves of [`bgjax.kinematic_curves`][] (traced: every pose
  in one `vmap`, the rates rows of `A_m`);
- per assembly margin of [`bgjax.assembly_margins`][] at every travel point (the design's
  guard, [`bgjax.AssemblyGuard`][]), a barrier `√ω · (1 − s)² / s` for `s = m / width < 1`
  and 0 beyond (C¹ at `s = 1`, infinite at the boundary); not on the loop conditioning (the
  reciprocal condition number of `I − Y_D`), which the kinematics layer computes without a
  derivative: that margin is kept by rejection alone.

A trial point where any margin at any travel point is not positive (or a pose cannot be
built) has non-finite residuals, which the Levenberg–Marquardt trust region of optimistix
rejects; the start must be assemblable with margin, so every accepted iterate is. Free
lengths move in log space (they stay positive), coordinates and `rho4` linearly, scaled by
the start's arm length `r4`. The Jacobian is forward mode: through the poses (the 4-bar
solved with its inputs held, then one Newton step from the solution, which carries the
implicit-function theorem's derivatives) and `A_m`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._io import replacing_folder, write_atomically
from .._junction import DoubleWishboneSuspension, SwingAxleSuspension
from .._kinematics import DOUBLE_WISHBONE_LOOPS, DoubleWishboneState, kinematic_curves
from .._kinematics._curves import VARIABLES, _to_dataset
from .._parameters import AbstractTransform, LinearTransform, LogTransform
from .._results import RESULTS, from_optimistix
from .._types import Array, ArrayLike, Float
from ._assembly import AssemblyGuard, _column, _swing_axle_margins

__all__ = [
    "CurveTarget",
    "GeometryDesignResult",
    "design_geometry",
    "plot_kinematic_curves",
    "write_geometry_report",
]

#: The curves a target may name, with the default tolerance of each (the residual's unit).
DEFAULT_TOLERANCES: dict[str, float] = {
    "damper_length": 1e-3,  # m
    "motion_ratio": 1e-2,  # m/m
    "camber": math.radians(0.1),  # rad
    "camber_gain": math.radians(0.1) / 0.01,  # rad/m: 0.1 deg per 10 mm
    "track_change": 1e-3,  # m
    "instant_centre_y": 1e-2,  # m
    "instant_centre_z": 1e-2,  # m
    "roll_centre_height": 1e-3,  # m
    "wheel_rate": 1e2,  # N/m
}

_LOOP_MARGIN = "loop conditioning (rcond of I - Y_D)"
_TARGETABLE = tuple(DEFAULT_TOLERANCES)  # wheel_rate last: present only with a spring rate

# How the table shows each curve: (unit, factor from SI).
_DISPLAY = {
    "damper_length": ("mm", 1e3),
    "motion_ratio": ("-", 1.0),
    "camber": ("deg", 180.0 / math.pi),
    "camber_gain": ("deg/10mm", 180.0 / math.pi * 0.01),
    "track_change": ("mm", 1e3),
    "instant_centre_y": ("mm", 1e3),
    "instant_centre_z": ("mm", 1e3),
    "roll_centre_height": ("mm", 1e3),
    "wheel_rate": ("N/mm", 1e-3),
}

_POINTS = {SwingAxleSuspension: ("L", "E"), DoubleWishboneSuspension: ("J", "L", "E")}
_LENGTHS = {SwingAxleSuspension: ("r1", "r2", "r4"),
            DoubleWishboneSuspension: ("r1", "r2", "r4", "r5", "r7", "r8")}  # fmt: skip
_ANGLES = {SwingAxleSuspension: (), DoubleWishboneSuspension: ("rho4",)}
_WHEEL = {SwingAxleSuspension: "G_z", DoubleWishboneSuspension: "R_z"}


@dataclass(frozen=True)
class CurveTarget:
    """One target of [`design_geometry`][].

    **Arguments:**

    - `value`: a scalar, the curve's value at the design position (the module's static wheel
      height); or one value per travel point, shape `(n,)`, a curve to follow over the travel.
      SI units, as [`bgjax.kinematic_curves`][] gives the curve (rad/m for `camber_gain`).
    - `tolerance`: the residual's unit, `(curve − value) / tolerance`, and what the report
      counts as met (default per curve: 1 mm, 0.01 for the motion ratio, 0.1° of camber,
      0.1°/10 mm of camber gain, 100 N/m of wheel rate).
    - `weight`: a further factor on the residual (default 1).
    """

    value: Any
    tolerance: float | None = None
    weight: float = 1.0


@dataclass(frozen=True)
class GeometryDesignResult:
    """The outcome of [`design_geometry`][].

    - `suspension`, `start`: the designed and the start corner module.
    - `labels`, `start_values`, `values`: per scalar free parameter (`"r5"`, `"J_y"` ...) its
      name, start and designed value [m, rad].
    - `targets`: name → `{"value", "at", "tolerance", "weight", "before", "after",
      "error_before", "error_after", "met"}`; `at` is `"design"` (a scalar: `before`, `after`
      are the curve's values there) or `"travel"` (a curve: `before`, `after` are the curves
      over the travel, the errors their RMS deviation); `met`: error within tolerance.
    - `curves_before`, `curves_after`: the curves of [`bgjax.kinematic_curves`][] over the
      travel (an `xarray.Dataset`; its coordinate `wheel_travel` is the travel from the design
      position, bump positive).
    - `lowest_margin`: the least assembly margin over every travel point (positive);
      `margins`: the least of each margin over the travel.
    - `loss`, `start_loss`: `½‖r‖²` of the residuals (targets and barrier).
    - `converged`, `reason`, `n_steps`: the least-squares solve's verdict; `result` its
      [`bgjax.RESULTS`][] code.
    - `travel`, `wheel_radius`, `spring_rate`: as passed.
    """

    suspension: SwingAxleSuspension | DoubleWishboneSuspension
    start: SwingAxleSuspension | DoubleWishboneSuspension
    labels: tuple[str, ...]
    start_values: np.ndarray
    values: np.ndarray
    targets: dict[str, dict]
    curves_before: Any
    curves_after: Any
    lowest_margin: float
    margins: dict[str, float]
    loss: float
    start_loss: float
    converged: bool
    reason: str
    result: RESULTS
    n_steps: int
    travel: np.ndarray
    wheel_radius: float
    spring_rate: float | None = None

    @property
    def met(self) -> bool:
        """Every target within its tolerance."""
        return all(t["met"] for t in self.targets.values())

    def format_table(self) -> str:
        """The free parameters (start, designed, unit), then the targets (target, before,
        after in readable units: mm, deg, deg/10 mm), then the margins and the verdict."""
        rows = [[n, f"{s:.5g}", f"{v:.5g}", "rad" if n == "rho4" else "m"]
                for n, s, v in zip(self.labels, self.start_values, self.values)]  # fmt: skip
        lines = _columns(["parameter", "start", "designed", "unit"], rows)
        rows = []
        for name, t in self.targets.items():
            unit, k = _DISPLAY[name]
            if t["at"] == "design":
                shown = [f"{k * t['value']:.4g}", f"{k * t['before']:.4g}", f"{k * t['after']:.4g}"]
            else:
                shown = ["curve", f"rms err {k * t['error_before']:.3g}",
                         f"rms err {k * t['error_after']:.3g}"]  # fmt: skip
            rows.append([name, t["at"], *shown, f"{k * t['tolerance']:.3g}", unit,
                         "met" if t["met"] else "NOT MET"])  # fmt: skip
        head = ["target", "at", "target", "before", "after", "tolerance", "unit", ""]
        lines += [""] + _columns(head, rows)
        travel = 1e3 * self.travel
        lines += [
            "",
            f"travel: {travel.min():+.4g} to {travel.max():+.4g} mm from the design position "
            f"({travel.size} points); wheel radius {self.wheel_radius:g} m",
            f"lowest assembly margin over the travel: {self.lowest_margin:.4g} "
            f"({min(self.margins, key=self.margins.get)})",
            f"loss 1/2|r|^2: {self.start_loss:.4g} -> {self.loss:.4g}; {self.reason} "
            f"after {self.n_steps} steps",
        ]
        return "\n".join(lines)

    def record(self) -> dict:
        """A JSON-ready record (non-finite numbers as `null`)."""

        def curves(ds):
            return {name: ds[name].values.tolist() for name in VARIABLES if name in ds}

        return _finite_json(
            {
                "mechanism": type(self.suspension.geometry).__name__,
                "converged": self.converged,
                "result": str(self.result),
                "reason": self.reason,
                "n_steps": self.n_steps,
                "met": self.met,
                "loss": self.loss,
                "start_loss": self.start_loss,
                "parameters": [
                    {
                        "name": n,
                        "start": float(s),
                        "designed": float(v),
                        "unit": "rad" if n == "rho4" else "m",
                    }
                    for n, s, v in zip(self.labels, self.start_values, self.values)
                ],  # fmt: skip
                "targets": {
                    n: {
                        k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else v)
                        for k, v in t.items()
                    }
                    for n, t in self.targets.items()
                },  # fmt: skip
                "lowest_margin": self.lowest_margin,
                "margins": self.margins,
                "travel": self.travel.tolist(),
                "wheel_radius": self.wheel_radius,
                "spring_rate": self.spring_rate,
                "suspension": _module_record(self.suspension),
                "start_suspension": _module_record(self.start),
                "curves_before": curves(self.curves_before),
                "curves_after": curves(self.curves_after),
            }
        )


# ----------------------------------------------------------------------------------------
# The problem: static structure, arrays as leaves


class _Target(eqx.Module):
    # The curve is picked by a dynamic index, so that designs with other target names (and
    # the same counts) reuse the compiled solve.
    index: Array
    at_design: bool = eqx.field(static=True)
    value: Float[Array, "..."]
    scale: Float[Array, ""]  # weight / tolerance (/ √n for a curve)


class _GeometryProblem(eqx.Module):
    """The residuals as a pure function of the free parameters `θ`; a second design of the
    same structure (names, travel count) reuses the compiled solve."""

    start: SwingAxleSuspension | DoubleWishboneSuspension
    labels: tuple[str, ...] = eqx.field(static=True)
    # Lengths in log space, angles and points linearly on the arm's length scale.
    transforms: tuple[AbstractTransform, ...]
    heights: Float[Array, " n1"]  # the design height first, then the travel points
    wheel_radius: Float[Array, ""]
    spring_rate: Float[Array, ""] | None
    targets: tuple[_Target, ...]
    tolerance: float = eqx.field(static=True)
    loop_tolerance: float = eqx.field(static=True)
    barrier_weight: float = eqx.field(static=True)
    barrier_width: float = eqx.field(static=True)

    def values(self, theta) -> Float[Array, " p"]:
        return jnp.stack([
            t.to_physical(theta[i], _get(self.start, n))
            for i, (n, t) in enumerate(zip(self.labels, self.transforms))
        ])  # fmt: skip

    def suspension(self, theta):
        return _with_values(self.start, self.labels, self.values(theta))

    def curves(self, s) -> dict:
        points = {n: getattr(s, n) for n in _POINTS[type(s)]}
        return kinematic_curves(s.geometry, travel=self.heights, **points,
                                wheel_radius=self.wheel_radius, spring_rate=self.spring_rate,
                                design_travel=self.heights[0], as_dataset=False)  # fmt: skip

    def margins(self, s) -> tuple[dict, Float[Array, "n1 k"]]:
        """Every assembly margin at every height: (name → (n1,), stacked (n1, k))."""
        if isinstance(s, SwingAxleSuspension):  # closed form

            def at(h):
                moved = eqx.tree_at(lambda m: m.G_z, s, h)
                return _swing_axle_margins(moved, self.tolerance, self.loop_tolerance)

            named = jax.vmap(at)(self.heights)
        else:
            # The 4-bar is solved with its inputs held constant (the root find is not
            # differentiated), then rebuilt by one Newton step from that solution, whose
            # derivatives are the implicit-function theorem's (as kinematic_curves does). Where
            # it does not close, the margins are -1 and their derivatives are never used.
            frozen = jax.lax.stop_gradient(s)
            g = frozen.geometry

            def solve(h):
                return g._solve_angles(
                    frozen.J, frozen.E, h, g.default_guess(frozen.J, frozen.E, h)
                )

            angles, closed = jax.vmap(solve)(self.heights)

            def at(h, a):
                return _double_wishbone_margins_at(s, h, a, self.tolerance, self.loop_tolerance)

            named = jax.vmap(at)(self.heights, jax.lax.stop_gradient(angles))
            named = {k: jnp.where(closed, v, -1.0) for k, v in named.items()}
        return named, jnp.stack([jnp.asarray(v, float) for v in named.values()], axis=1)

    def target_residuals(self, curves) -> Float[Array, " m"]:
        out = []
        table = jnp.stack([curves[name] for name in _TARGETABLE if name in curves])
        for t in self.targets:
            c = table[t.index]
            out.append(((c[0] - t.value) * t.scale)[None] if t.at_design
                       else (c[1:] - t.value) * t.scale)  # fmt: skip
        return jnp.concatenate(out)

    def residuals(self, theta, args=None) -> Float[Array, " m"]:
        s = self.suspension(theta)
        return self.assemble(self.curves(s), self.margins(s)[0])

    def assemble(self, curves, named) -> Float[Array, " m"]:
        """The residual vector from the curves and the margins (name → (n1,))."""
        m = jnp.stack([named[k] for k in sorted(named)], axis=1)
        feasible = jnp.all(m > 0) & jnp.all(curves["valid"]) & curves["design_valid"]
        r = self.target_residuals(curves)
        if self.barrier_weight > 0:
            # Not on the loop conditioning: the kinematics layer holds it without derivative
            # (it only tells where the loop solve degrades), so it is kept by rejection alone.
            barred = [named[k] for k in sorted(named) if k != _LOOP_MARGIN]
            u = jnp.stack(barred, axis=1).reshape(-1) / self.barrier_width
            inside = jnp.clip(u, 1e-12, 1.0)
            barrier = jnp.where(u < 1.0, (1.0 - inside) ** 2 / inside, 0.0)
            r = jnp.concatenate([r, math.sqrt(self.barrier_weight) * barrier])
        # Non-finite outside the assemblable region: the trust region rejects such a step.
        return jnp.where(feasible & jnp.all(jnp.isfinite(r)), r, jnp.nan)

    def loss(self, theta) -> Float[Array, ""]:
        """`½‖r‖²`."""
        r = self.residuals(theta)
        return 0.5 * jnp.sum(r**2)


def _double_wishbone_margins_at(s: DoubleWishboneSuspension, height, angles, tolerance,
                                loop_tolerance) -> dict:  # fmt: skip
    """The margins of the design layer's [`bgjax.assembly_margins`][] for a double wishbone
    at wheel height `height`, from its solved 4-bar `angles`: the same quantities, built
    from one Newton step on the closure from `angles` instead of a differentiated root find
    (tests/test_geometry_design.py checks them against `assembly_margins`)."""
    g = s.geometry
    args = (s.J, s.E, height)
    angles = angles - jnp.linalg.solve(jax.jacfwd(g._closure)(angles, args),
                                       g._closure(angles, args))  # fmt: skip
    jac = jax.jacfwd(g._closure)(angles, args)  # at the rebuilt angles: they carry θ
    beta5, beta7, beta8 = angles[0], angles[1], angles[2]
    beta6, rho = _column(g.r1, s.L, s.E, beta5)
    state = DoubleWishboneState(
        beta5=beta5,
        beta6=beta6,
        beta7=beta7,
        beta8=beta8,
        beta1=rho - g.r2,
        R_y=s.E[0] + g.r4 * jnp.cos(beta5) + g.r7 * jnp.cos(beta8 + g.rho4),
    )
    dead_centre = jnp.abs(jnp.linalg.det(jac)) / (g.r4 * g.r5 * jnp.maximum(g.r8, g.r7))
    rcond = DOUBLE_WISHBONE_LOOPS((g, state), check=False).reciprocal_condition
    return {
        "4-bar closes": jnp.ones_like(beta5),
        "lower arm (cos beta5)": jnp.cos(beta5) - tolerance,
        "upper arm (cos beta7)": jnp.cos(beta7) - tolerance,
        "kingpin (|sin beta8|)": jnp.abs(jnp.sin(beta8)) - tolerance,
        "damper column length / r4": rho / g.r4 - tolerance,
        "4-bar away from dead centre (normalised det)": dead_centre - tolerance,
        "loop conditioning (rcond of I - Y_D)": rcond - loop_tolerance,
    }


@eqx.filter_jit
def _evaluate(problem: _GeometryProblem, theta):
    """The curves, the margins (name → per height) and the loss `½‖r‖²` at `θ`: one compiled
    program for the start and the design alike."""
    s = problem.suspension(theta)
    curves = problem.curves(s)
    named, _ = problem.margins(s)
    return curves, named, 0.5 * jnp.sum(problem.assemble(curves, named) ** 2)


@eqx.filter_jit
def _solve(problem: _GeometryProblem, solver, max_steps: int):
    zero = jnp.zeros(len(problem.labels))
    sol = optx.least_squares(problem.residuals, solver, zero, max_steps=max_steps, throw=False)
    return sol.value, sol.result, sol.stats["num_steps"]


# ----------------------------------------------------------------------------------------
# Names: free parameters and targets


def _free_names(cls) -> dict[str, type[AbstractTransform]]:
    """Every scalar free name of a module type → its transform's class."""
    out: dict[str, type[AbstractTransform]] = {n: LogTransform for n in _LENGTHS[cls]}
    out.update({n: LinearTransform for n in _ANGLES[cls]})
    for p in _POINTS[cls]:
        out.update({f"{p}_y": LinearTransform, f"{p}_z": LinearTransform})
    return out


def _get(s, label: str):
    if "_" not in label or label == "rho4":
        return getattr(s.geometry, label)
    point, axis = label.split("_")
    return getattr(s, point)[0 if axis == "y" else 1]


def _with_values(s, labels, values):
    geometry = {}
    points = {p: getattr(s, p) for p in _POINTS[type(s)]}
    for i, label in enumerate(labels):
        if "_" in label and label != "rho4":
            point, axis = label.split("_")
            points[point] = points[point].at[0 if axis == "y" else 1].set(values[i])
        else:
            geometry[label] = values[i]
    names = list(geometry) + list(points)
    leaves = [geometry[n] for n in geometry] + [points[n] for n in points]

    def where(m):
        return [getattr(m.geometry, n) for n in geometry] + [getattr(m, n) for n in points]

    return eqx.tree_at(where, s, leaves) if names else s


def _expand_free(
    s, free: Sequence[str]
) -> tuple[tuple[str, ...], tuple[type[AbstractTransform], ...]]:
    cls = type(s)
    known = _free_names(cls)
    if isinstance(free, str) or not isinstance(free, Sequence) or not free:
        raise ValueError(
            f"free must be a non-empty list of names, e.g. ['r5', 'J']; a {cls.__name__} has "
            f"{_quoted(_free_choices(cls))}"
        )
    labels = []
    for name in free:
        if not isinstance(name, str):
            raise ValueError(f"free names must be strings, got {name!r}")
        if name in _POINTS[cls]:
            expanded = [f"{name}_y", f"{name}_z"]
        elif name in known:
            expanded = [name]
        else:
            other = [c for c in (SwingAxleSuspension, DoubleWishboneSuspension) if c is not cls]
            if name in _free_choices(other[0]):
                raise ValueError(
                    f"free name {name!r}: a {cls.__name__} ({type(s.geometry).__name__}) has "
                    f"no {name} (that is a {other[0].__name__}'s); its free names: "
                    f"{_quoted(_free_choices(cls))}"
                )
            raise ValueError(
                f"unknown free name {name!r}; a {cls.__name__} has {_quoted(_free_choices(cls))}"
            )
        for label in expanded:
            if label in labels:
                raise ValueError(f"free name {label!r} is given twice")
            labels.append(label)
    for label in labels:
        if known[label] is LogTransform and not float(_get(s, label)) > 0:
            raise ValueError(
                f"free length {label} = {float(_get(s, label)):g} m: a free length moves in "
                "log space and must start positive"
            )
    return tuple(labels), tuple(known[n] for n in labels)


def _free_choices(cls) -> list[str]:
    return [*_LENGTHS[cls], *_ANGLES[cls], *_POINTS[cls],
            *(f"{p}_{a}" for p in _POINTS[cls] for a in "yz")]  # fmt: skip


def _quoted(names) -> str:
    return ", ".join(repr(n) for n in names)


def _make_targets(targets, n: int, spring_rate) -> tuple:
    if not isinstance(targets, Mapping) or not targets:
        raise ValueError(
            "targets must be a non-empty mapping of curve name to target, e.g. "
            "{'camber_gain': -0.87, 'roll_centre_height': 0.06}; curves: "
            f"{_quoted(DEFAULT_TOLERANCES)}"
        )
    out = []
    for name, target in targets.items():
        if name not in DEFAULT_TOLERANCES:
            hint = (
                " (a flag, not a curve to target)" if name == "instant_centre_at_infinity" else ""
            )
            raise ValueError(
                f"unknown target {name!r}{hint}; the curves are {_quoted(DEFAULT_TOLERANCES)}"
            )
        if name == "wheel_rate" and spring_rate is None:
            raise ValueError("target 'wheel_rate' needs spring_rate= (the spring's rate, N/m)")
        t = target if isinstance(target, CurveTarget) else CurveTarget(target)
        value = np.asarray(t.value, dtype=float)
        if value.ndim == 0:
            at_design = True
        elif value.shape == (n,):
            at_design = False
        else:
            raise ValueError(
                f"target {name!r}: a scalar (at the design position) or one value per travel "
                f"point, shape ({n},), got shape {value.shape}"
            )
        if not np.all(np.isfinite(value)):
            raise ValueError(f"target {name!r} must be finite, got {t.value!r}")
        tolerance = DEFAULT_TOLERANCES[name] if t.tolerance is None else float(t.tolerance)
        if not (math.isfinite(tolerance) and tolerance > 0):
            raise ValueError(f"target {name!r}: tolerance must be positive, got {t.tolerance!r}")
        if not (math.isfinite(t.weight) and t.weight > 0):
            raise ValueError(f"target {name!r}: weight must be positive, got {t.weight!r}")
        scale = t.weight / tolerance / (1.0 if at_design else math.sqrt(n))
        index = jnp.asarray(_TARGETABLE.index(name))
        target = _Target(index=index, at_design=at_design, value=jnp.asarray(value),
                         scale=jnp.asarray(scale))  # fmt: skip
        out.append((name, target, tolerance, float(t.weight)))
    return tuple(out)


def _check_targets(specs, start_curves) -> None:
    """What the start's curves tell about the targets: a motion ratio of the other sign, an
    instant centre at infinity."""
    for name, t, _, _ in specs:
        start = np.asarray(start_curves[name])
        value = np.asarray(t.value)
        if name == "motion_ratio" and np.any(value * start[0] < 0):
            raise ValueError(
                f"target 'motion_ratio' {np.ravel(value)[0]:g} has the opposite sign of the "
                f"start geometry's ({start[0]:.3g}): the motion ratio is d(damper length)/"
                "d(travel), negative where the damper shortens in bump; give it with that sign"
            )
        if name.startswith("instant_centre") and np.any(np.isnan(start)):
            raise ValueError(
                f"target {name!r}: the start geometry's arms are parallel (the instant centre "
                "is at infinity); target roll_centre_height instead, or start from arms that meet"
            )


# ----------------------------------------------------------------------------------------
# The entry point


def _unassemblable(problem, s, curves, named, label: str) -> str | None:
    """What keeps `s` from assembling with margin over the travel, or None."""
    heights = np.asarray(problem.heights)
    valid = np.concatenate([[bool(curves["design_valid"])], np.asarray(curves["valid"])])
    wheel = _WHEEL[type(s)]
    base = heights[0]
    for i in range(heights.size):
        bad = [(k, float(v[i])) for k, v in named.items() if not float(v[i]) > 0]
        if bad or not valid[i]:
            where = (
                "at the design position"
                if i == 0
                else (f"at travel {1e3 * (heights[i] - base):+.4g} mm")
            )
            what = (
                "; ".join(f"{k} = {v:.3g}" for k, v in bad)
                if bad
                else ("the pose cannot be built (the 4-bar does not close from the default guess)")
            )
            return (
                f"the {label} does not assemble with the required margin over the travel: "
                f"{where} ({wheel} = {heights[i]:.4g} m): {what} (margins must be positive; "
                f"AssemblyGuard.tolerance = {problem.tolerance:g})"
            )
    return None


def _build_problem(suspension, targets, free, travel, wheel_radius, spring_rate, guard):
    """The problem (names checked) and the targets' `(target, tolerance, weight)`."""
    labels, kinds = _expand_free(suspension, free)
    size = jnp.asarray(float(suspension.geometry.r4))  # the arm's length: a move's scale
    transforms = tuple(
        LogTransform() if k is LogTransform else LinearTransform(size) for k in kinds
    )
    wheel = _WHEEL[type(suspension)]
    base = float(getattr(suspension, wheel))
    heights = jnp.asarray(np.concatenate([[base], base + travel]))
    problem = _GeometryProblem(
        start=suspension,
        labels=labels,
        transforms=transforms,
        heights=heights,
        wheel_radius=jnp.asarray(float(wheel_radius)),
        spring_rate=None if spring_rate is None else jnp.asarray(float(spring_rate)),
        targets=(),
        tolerance=float(guard.tolerance),
        loop_tolerance=float(guard.loop_tolerance),
        barrier_weight=float(guard.barrier_weight),
        barrier_width=float(guard.barrier_width),
    )
    specs = _make_targets(targets, travel.size, spring_rate)
    problem = dataclasses.replace(problem, targets=tuple(t for _, t, _, _ in specs))
    return problem, specs


def design_geometry(
    suspension: SwingAxleSuspension | DoubleWishboneSuspension,
    *,
    targets: Mapping[str, float | ArrayLike | CurveTarget],
    free: Sequence[str],
    travel: Float[ArrayLike, " n"],
    wheel_radius: float,
    spring_rate: float | None = None,
    assembly: AssemblyGuard | None = None,
    solver: optx.AbstractLeastSquaresSolver | None = None,
    max_steps: int = 100,
) -> GeometryDesignResult:
    """Design a corner's geometry (link lengths, hardpoints) to target kinematic curves.

    Least squares (Levenberg–Marquardt, optimistix) on the targets' residuals through the
    poses and `A_m` of [`bgjax.kinematic_curves`][], with a barrier on the assembly margins of
    [`bgjax.assembly_margins`][] at every travel point; steps that leave the assemblable region
    are rejected, so the design assembles with margin over the whole travel (module notes).

    **Arguments:**

    - `suspension`: the start, a [`bgjax.SwingAxleSuspension`][] or
      [`bgjax.DoubleWishboneSuspension`][] (chassis points from the vehicle's centre plane, as
      in a [`bgjax.FullCar`][]); its static wheel height (`G_z`, `R_z`) is the design position.
      The double wishbone is assembled from its default branch (`guess` is not used).
    - `targets`: curve name → target: a scalar (at the design position), one value per
      travel point (a curve), or a [`CurveTarget`][] with its tolerance and weight. Names:
      `damper_length`, `motion_ratio`, `camber`, `camber_gain`, `track_change`,
      `instant_centre_y`, `instant_centre_z`, `roll_centre_height`, `wheel_rate` (needs
      `spring_rate`), in SI units as `kinematic_curves` gives them (camber gain in rad/m:
      −0.5°/10 mm is −0.873; the motion ratio signed, negative where the damper shortens in
      bump).
    - `free`: names to design: link lengths (`"r1"`, `"r2"`, `"r4"`, and for a double
      wishbone `"r5"`, `"r7"`, `"r8"`, the angle `"rho4"`), hardpoints (`"J"`, `"L"`, `"E"`:
      both coordinates) or single coordinates (`"J_y"`, `"E_z"` ...).
    - `travel`: wheel travel from the design position [m], bump positive, shape `(n,)`, e.g.
      `numpy.linspace(-0.08, 0.08, 17)`: where curve targets are given and where the design
      must assemble with margin.
    - `wheel_radius`: the contact patch lies this far below the wheel point [m].
    - `spring_rate`: optional spring rate along the damper axis [N/m], for `wheel_rate`.
    - `assembly`: an [`bgjax.AssemblyGuard`][]: its `tolerance`, `loop_tolerance` (the margins'
      thresholds), `barrier_weight` and `barrier_width` (`backtracking` is not used: the trust
      region rejects a step instead). Default `AssemblyGuard()`.
    - `solver`: an optimistix least-squares solver (default
      `optimistix.LevenbergMarquardt(rtol=1e-8, atol=1e-10)`).
    - `max_steps`: the solver's step limit.

    **Returns:** a [`GeometryDesignResult`][]: the designed module, the curves before and
    after, per target its values and whether it is met, the margins;
    [`write_geometry_report`][] writes its table, plots and JSON.

    **Raises:** `ValueError` for an unknown target or free name, a name the module does not
    have (`"J"` on a swing axle), a target of the wrong shape, a motion-ratio target of the
    wrong sign, `wheel_rate` without `spring_rate`, and a start that does not assemble with
    margin over the travel (naming the travel point and the margin).
    """
    if not isinstance(suspension, SwingAxleSuspension | DoubleWishboneSuspension):
        raise TypeError(
            "design_geometry designs a SwingAxleSuspension or a DoubleWishboneSuspension, got "
            f"{type(suspension).__name__}"
        )
    travel = np.asarray(travel, dtype=float)
    if travel.ndim != 1 or travel.size == 0 or not np.all(np.isfinite(travel)):
        raise ValueError(f"travel must be a non-empty 1-D array of finite values [m], got "
                         f"shape {travel.shape}")  # fmt: skip
    if not (math.isfinite(wheel_radius) and wheel_radius >= 0):
        raise ValueError(f"wheel_radius must be finite and >= 0, got {wheel_radius!r}")
    if spring_rate is not None and not (math.isfinite(spring_rate) and spring_rate >= 0):
        raise ValueError(f"spring_rate must be finite and >= 0, got {spring_rate!r}")
    if not (isinstance(max_steps, int) and max_steps >= 1):
        raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
    guard = AssemblyGuard(barrier_weight=1e-4) if assembly is None else assembly
    solver = optx.LevenbergMarquardt(rtol=1e-8, atol=1e-10) if solver is None else solver
    problem, specs = _build_problem(suspension, targets, free, travel, wheel_radius,
                                    spring_rate, guard)  # fmt: skip
    labels, base = problem.labels, float(problem.heights[0])
    zero = jnp.zeros(len(labels))
    start_curves, start_margins, start_loss = jax.device_get(_evaluate(problem, zero))
    reason = _unassemblable(problem, suspension, start_curves, start_margins, "start geometry")
    if reason is not None:
        raise ValueError(reason)
    _check_targets(specs, start_curves)
    theta, result, n_steps = jax.device_get(_solve(problem, solver, max_steps))
    designed = problem.suspension(theta)
    curves, named, loss = jax.device_get(_evaluate(problem, jnp.asarray(theta)))
    if _unassemblable(problem, designed, curves, named, "design") is not None:
        raise RuntimeError("bgjax bug: an accepted step left the assemblable region")
    margins = {k: float(np.min(v)) for k, v in named.items()}

    def dataset(s, curves):
        out = {k: np.asarray(v)[1:] for k, v in curves.items() if k != "design_valid"}
        ds = _to_dataset(s.geometry, out, wheel_radius, base, spring_rate)
        meaning = "wheel travel from the design position, bump positive"
        return ds.assign_coords(
            wheel_travel=("travel", travel, {"units": "m", "long_name": meaning})
        )

    table = {}
    for name, t, tolerance, weight in specs:
        before, after = np.asarray(start_curves[name]), np.asarray(curves[name])
        value = np.asarray(t.value)
        if t.at_design:
            b, a = float(before[0]), float(after[0])
            eb, ea = abs(b - float(value)), abs(a - float(value))
            entry = dict(value=float(value), at="design", before=b, after=a)
        else:
            eb = float(np.sqrt(np.mean((before[1:] - value) ** 2)))
            ea = float(np.sqrt(np.mean((after[1:] - value) ** 2)))
            entry = dict(value=value, at="travel", before=before[1:], after=after[1:])
        table[name] = dict(**entry, tolerance=tolerance, weight=weight, error_before=eb,
                             error_after=ea, met=bool(ea <= tolerance))  # fmt: skip
    return GeometryDesignResult(
        suspension=designed,
        start=suspension,
        labels=labels,
        start_values=np.asarray(problem.values(jnp.zeros(len(labels)))),
        values=np.asarray(problem.values(theta)),
        targets=table,
        curves_before=dataset(suspension, start_curves),
        curves_after=dataset(designed, curves),
        lowest_margin=min(margins.values()),
        margins=margins,
        loss=float(loss),
        start_loss=float(start_loss),
        converged=bool(result == optx.RESULTS.successful),
        reason=optx.RESULTS[result] or "converged",
        result=from_optimistix(result),
        n_steps=int(n_steps),
        travel=travel,
        wheel_radius=float(wheel_radius),
        spring_rate=None if spring_rate is None else float(spring_rate),
    )


# ----------------------------------------------------------------------------------------
# The report


def _columns(head, rows) -> list[str]:
    widths = [max(len(r[j]) for r in [head] + rows) for j in range(len(head))]
    line = lambda r: "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip()  # noqa: E731
    return [line(head), line(["-" * w for w in widths])] + [line(r) for r in rows]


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


def _module_record(s) -> dict:
    g = s.geometry
    out = {"type": type(s).__name__}
    out.update({n: float(getattr(g, n)) for n in (*_LENGTHS[type(s)], *_ANGLES[type(s)])})
    out.update({p: np.asarray(getattr(s, p)).tolist() for p in _POINTS[type(s)]})
    out[_WHEEL[type(s)]] = float(getattr(s, _WHEEL[type(s)]))
    return out


def plot_kinematic_curves(
    datasets: Mapping[str, Any],
    path: str | os.PathLike,
    *,
    title: str = "",
    targets: Mapping[str, dict] | None = None,
    overwrite: bool = False,
) -> Path:
    """Plot kinematic curves over the wheel travel into one PNG file: damper length, motion
    ratio, camber, camber gain, track change and roll-centre height, in mm and degrees.

    **Arguments:**

    - `datasets`: label → `xarray.Dataset` of [`bgjax.kinematic_curves`][] (or a
      [`GeometryDesignResult`][]'s `curves_before`, `curves_after`); each is drawn over its
      travel from its design position.
    - `path`: the PNG file, written atomically.
    - `title`: the figure's title.
    - `targets`: optional, a [`GeometryDesignResult`][]'s `targets`: drawn as stars (at the
      design position) or dashed curves.
    - `overwrite`: replace an existing file (without it an existing file is an error).

    **Returns:** the path written.
    """
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = ("damper_length", "motion_ratio", "camber", "camber_gain", "track_change",
             "roll_centre_height")  # fmt: skip
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5), sharex=True)
    for ax, name in zip(axes.flat, names):
        unit, k = _DISPLAY[name]
        for i, (label, ds) in enumerate(datasets.items()):
            x = ds["wheel_travel"].values if "wheel_travel" in ds.coords else (
                ds["travel"].values - ds.attrs.get("design_travel", 0.0))  # fmt: skip
            ax.plot(1e3 * x, k * ds[name].values, color=f"C{i}", lw=1.4, label=label)
        t = (targets or {}).get(name)
        if t is not None:
            if t["at"] == "design":
                ax.plot([0.0], [k * t["value"]], "k*", ms=10, label="target")
            else:
                x = 1e3 * np.asarray(next(iter(datasets.values()))["wheel_travel"].values)
                ax.plot(x, k * np.asarray(t["value"]), "k--", lw=1.0, label="target")
        ax.set_title(f"{name.replace('_', ' ')} [{unit}]", fontsize=9)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("wheel travel from design [mm], bump +")
    axes.flat[0].legend(fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    path = Path(path)
    write_atomically(path, buffer.getvalue(), overwrite)
    return path


def write_geometry_report(
    out: str | os.PathLike,
    result: GeometryDesignResult,
    *,
    vehicle=None,
    force: bool = False,
    extra: Mapping | None = None,
) -> Path:
    """Write a geometry design's report into the folder `out`: `table.txt`, `result.json`
    (parameters, targets, margins, both modules and both sets of curves), `curves.png`
    (before, after and the targets over the travel) and, given a `vehicle`, `vehicle.json`
    (a vehicle file, [`bgjax.load_vehicle`][] reads it).

    Atomic, as [`bgjax.write_fit_report`][]: written into a fresh folder beside `out`, which
    then replaces it; an existing `out` is kept unless `force` is given.

    **Arguments:** `out`, `result` (a [`GeometryDesignResult`][]), `vehicle` (optional: the
    vehicle with the designed corner modules), `force`, `extra` (more entries for
    `result.json`).

    **Returns:** the folder written.
    """
    from .._models import save_vehicle

    with replacing_folder(out, force) as tmp:
        record = {**result.record(), **(extra or {})}
        (tmp / "result.json").write_text(json.dumps(record, indent=2, allow_nan=False) + "\n")
        (tmp / "table.txt").write_text(result.format_table() + "\n")
        plot_kinematic_curves({"start": result.curves_before, "designed": result.curves_after},
                    tmp / "curves.png", targets=result.targets,
                    title=f"{type(result.suspension.geometry).__name__}: kinematic curves "
                          "before and after the design")  # fmt: skip
        if vehicle is not None:
            save_vehicle(tmp / "vehicle.json", vehicle, description="geometry by "
                         "bgjax.design_geometry")  # fmt: skip
    return Path(out)
