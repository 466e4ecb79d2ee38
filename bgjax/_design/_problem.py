"""The design problem: vehicle, free parameters, roads × speeds and limits, resolved once."""

import math
from collections.abc import Mapping, Sequence
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._identify._parameters import ParameterSpace
from .._models import FullCar, HalfCar, QuarterCar
from .._roads import RoadProfile, wheel_inputs
from .._simulate import ride_metrics, simulate, stack_profiles
from .._types import Array, Float

__all__ = ["DesignProblem"]

COMFORT_METRIC = "comfort_wk"
ROAD_HOLDING_PREFIX = "tyre_load_ratio"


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
