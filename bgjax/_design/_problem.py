"""The design problem: vehicle, free parameters, roads × speeds and limits, resolved once.

Roads come in two kinds, evaluated by two routes:

- a stationary random road given by its spectrum, [`bgjax.ISO8608Road`][]: its metrics are
  the exact expectations of [`bgjax.spectral_ride_metrics`][] (smooth in the parameters, no
  sampling error, no simulation);
- a [`bgjax.RoadProfile`][] (one realisation of a random road, a measured road, a road with
  events such as bumps, potholes or kerbs): simulated exactly, the metrics of
  [`bgjax.ride_metrics`][] reduced inside the recursion as [`bgjax.sweep`][] streams them (or,
  with `simulate_options` only the trajectory route has, [`bgjax.simulate`][] then
  [`bgjax.ride_metrics`][]).

A batch may hold both; each run's metrics are then the names both routes define (a
spectrum has no peaks).
"""

import copy
import math
from collections.abc import Mapping, Sequence
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._metrics import ISO8608Road
from .._models import AbstractLinearVehicle, FullCar, HalfCar, QuarterCar
from .._parameters import ParameterSpace
from .._roads import RoadProfile, wheel_inputs
from .._simulate import ride_metrics, simulate, stack_profiles
from .._simulate._streaming import streaming_ride_metrics, streaming_roads, streams_with
from .._types import Array, Float
from ._physical import BOUNCE, check_physical_limits, physical_metrics

__all__ = ["DesignProblem"]

COMFORT_METRIC = "comfort_wk"
ROAD_HOLDING_PREFIX = "tyre_load_ratio"


_DEFAULT_LAYOUT = {QuarterCar: "quarter_car", HalfCar: "roll_half_car", FullCar: "full_car"}


def _default_layout(vehicle) -> str:
    for cls, layout in _DEFAULT_LAYOUT.items():
        if isinstance(vehicle, cls):
            return layout
    raise ValueError(f"no default wheel layout for a {type(vehicle).__name__}; pass layout=")


def _split_roads(roads) -> tuple[RoadProfile | None, tuple, tuple[tuple[int, int], ...]]:
    """`(stacked profiles or None, spectra, order)`: `order[j]` is road `j`'s `(route,
    index)`, route 0 the profiles, 1 the spectra."""
    if isinstance(roads, RoadProfile | ISO8608Road):
        roads = [roads]
    roads = list(roads)
    if not roads or not all(isinstance(r, RoadProfile | ISO8608Road) for r in roads):
        raise ValueError(
            "roads must be a non-empty list of bgjax.ISO8608Road (a stationary road, "
            "evaluated spectrally) and/or bgjax.RoadProfile (simulated: e.g. "
            "bgjax.iso8608_profile, a measured road, a road with events), or one stacked "
            "profile"
        )
    profiles, spectra, order = [], [], []
    for road in roads:
        if isinstance(road, ISO8608Road):
            order.append((1, len(spectra)))
            spectra.append(road)
        elif road.elevation.ndim == 3:  # a stacked batch
            if len(roads) != 1:
                raise ValueError("a stacked profile is the whole batch: pass it alone")
            order += [(0, j) for j in range(road.elevation.shape[0])]
            profiles = road
        else:
            order.append((0, len(profiles)))
            profiles.append(road)
    if isinstance(profiles, list):
        profiles = stack_profiles(profiles) if profiles else None
    if profiles is not None and profiles.elevation.ndim != 3:
        raise ValueError("roads must be profiles or one profile stacked with stack_profiles")
    return profiles, tuple(spectra), tuple(order)


def _road_label(route: int, index: int, spectra) -> str:
    return spectra[index].label if route == 1 else f"road_{index}"


def _unlabelled(road: ISO8608Road) -> ISO8608Road:
    """The road's spectrum without its class letter (a static label)."""
    return ISO8608Road(
        roughness=road.roughness,
        waviness=road.waviness,
        min_spatial_frequency=road.min_spatial_frequency,
        max_spatial_frequency=road.max_spatial_frequency,
        tracks=road.tracks,
        quadrature=road.quadrature,
    )


# Samples per block of road read at once by the streaming recursion.
_STREAM_BLOCK = 256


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
    roads: RoadProfile | None  # the simulated ones, stacked
    spectra: tuple[ISO8608Road, ...]  # the stationary ones, evaluated spectrally
    speeds: Float[Array, " n_speeds"]
    simulate_options: dict
    # The simulated roads as the streaming recursion reads them (None: the trajectory route)
    padded: Array | None
    limit_values: dict[str, Float[Array, ""]]
    physical_values: dict[str, Float[Array, " 2"]]  # (lo, hi); lo 0 for an upper limit
    road_labels: tuple[str, ...] = eqx.field(static=True)
    layout: str = eqx.field(static=True)
    wheelbase: float | None = eqx.field(static=True)
    channels: tuple[str, ...] = eqx.field(static=True)
    metric_names: tuple[str, ...] = eqx.field(static=True)
    road_holding_names: tuple[str, ...] = eqx.field(static=True)
    limits_apply_to: str = eqx.field(static=True)
    # (limit key, the metric names it constrains), in the order the user gave the limits.
    limit_metrics: tuple[tuple[str, tuple[str, ...]], ...] = eqx.field(static=True)
    # (physical limit key, the vehicle metric names it constrains)
    physical_limit_metrics: tuple[tuple[str, tuple[str, ...]], ...] = eqx.field(static=True)
    road_order: tuple[tuple[int, int], ...] = eqx.field(static=True)
    # (tracks, behind, pad, n_times, block) of the streaming recursion, or None
    streaming: tuple | None = eqx.field(static=True)

    def without_labels(self) -> "DesignProblem":
        """The same problem without its names for people (the road labels, the stationary
        roads' class letters), which are static and so would make a design on roads of other
        classes compile anew; the compiled step takes this one."""
        new = copy.copy(self)
        # Frozen module, private copy: set the two label fields on the copy only.
        object.__setattr__(new, "road_labels", tuple("" for _ in self.road_labels))
        object.__setattr__(new, "spectra", tuple(_unlabelled(road) for road in self.spectra))
        return new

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
        physical_limits: Mapping | None = None,
    ):
        if not isinstance(vehicle, AbstractLinearVehicle):
            raise TypeError(
                f"design needs a bgjax vehicle (QuarterCar, HalfCar, FullCar), got "
                f"{type(vehicle).__name__}"
            )
        self.vehicle = vehicle
        self.space = ParameterSpace(vehicle, free)
        # θ of the vehicle's own values: the optimiser starts there (θ = 0 is the reference
        # value only for unbounded parameters; for bounded ones it is mid-range).
        self.theta_start = jnp.asarray(self.space.to_theta(self.space.initial_physical()))
        self.roads, self.spectra, self.road_order = _split_roads(roads)
        n_roads = len(self.road_order)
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
            else tuple(_road_label(r, i, self.spectra) for r, i in self.road_order)
        )
        if len(self.road_labels) != n_roads:
            raise ValueError(f"{len(self.road_labels)} road labels for {n_roads} roads")
        self.layout = _default_layout(vehicle) if layout is None else layout
        if self.spectra and self.layout != _DEFAULT_LAYOUT.get(type(vehicle)):
            raise ValueError(
                f"an ISO8608Road is evaluated on the {type(vehicle).__name__}'s own wheel "
                f"layout, not {self.layout!r}; pass road profiles for another layout"
            )
        self.wheelbase = None if wheelbase is None else float(wheelbase)
        options = dict(simulate_options or {})
        for key in ("outputs", "throw"):
            if key in options:
                raise ValueError(f"simulate_options may not set {key!r}: design chooses it")
        self.simulate_options = options
        # The metrics of simulated roads are reduced inside the exact recursion (as a sweep's
        # are): no trajectory, no FFT; the same numbers to round-off. Options only the
        # trajectory route has (another solver) keep that route.
        self.padded, self.streaming = None, None
        if self.roads is not None:  # the layout and wheelbase checked, on the first road
            first = jax.tree.map(lambda x: x[0], self.roads)
            jax.eval_shape(lambda: wheel_inputs(first, speeds[0], layout=self.layout,
                                                wheelbase=self.wheelbase))  # fmt: skip
        if self.roads is not None and streams_with(options):
            roads = streaming_roads(self.roads, self.layout, self.wheelbase, _STREAM_BLOCK)
            self.padded, self.streaming = roads.padded, tuple(roads[1:])
        names = vehicle.output_names  # abstractly (AbstractLinearVehicle): no compile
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
        physical = check_physical_limits(physical_limits)
        vehicle_names = tuple(jax.eval_shape(physical_metrics, vehicle))
        self.physical_limit_metrics = tuple(
            (k, tuple(n for n in vehicle_names if n == k or n.startswith(f"{k}_")))
            for k in physical
        )
        self.physical_values = {
            k: jnp.asarray(v if isinstance(v, tuple) else (0.0, v), dtype=float)
            for k, v in physical.items()
        }

    @property
    def limits(self) -> dict[str, tuple[float, tuple[str, ...]]]:
        """Per ride limit key: its value and the metric names it constrains."""
        return {k: (float(self.limit_values[k]), names) for k, names in self.limit_metrics}

    @property
    def physical_limits(self) -> dict[str, tuple[float | tuple[float, float], tuple[str, ...]]]:
        """Per physical limit key: its value (a maximum, or a `(lo, hi)` range) and the vehicle
        metric names it constrains."""
        out = {}
        for k, names in self.physical_limit_metrics:
            lo, hi = (float(v) for v in self.physical_values[k])
            out[k] = ((lo, hi) if k == BOUNCE else hi, names)
        return out

    def constraint_blocks(self) -> tuple[tuple[str, int, int], ...]:
        """`(limit key, start, stop)` of each limit's entries in [`constraint_vector`][]."""
        per = (
            1
            if self.limits_apply_to == "batch_mean"
            else (len(self.road_order) * self.speeds.shape[0])
        )
        sizes = [(k, len(m) * per) for k, m in self.limit_metrics]
        sizes += [
            (k, 2 * len(m) if k == BOUNCE else len(m)) for k, m in self.physical_limit_metrics
        ]
        out, start = [], 0
        for key, size in sizes:
            out.append((key, start, start + size))
            start += size
        return tuple(out)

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
        blocks = self.constraint_blocks()
        return blocks[-1][2] if blocks else 0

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

    def _streamed_metrics(self, vehicle, road: int, spacing, speed):
        tracks, behind, pad, n_times, block = self.streaming
        values, success = streaming_ride_metrics(
            vehicle, self.padded, road, spacing, speed, jnp.asarray(behind, spacing.dtype),
            tracks=tracks, pad=pad, n_times=n_times, block=block, reverse_mode=True,
        )  # fmt: skip
        return {k: jnp.where(success, v, jnp.inf) for k, v in values.items()}, success

    def _spectral_metrics(self, vehicle, road: ISO8608Road, speed):
        values = road.ride_metrics(vehicle, speed, wheelbase=self.wheelbase)
        # A faulty member (an unstable trial vehicle) is NaN: mark it inf, as a failed run.
        success = jnp.all(jnp.stack([jnp.isfinite(v) for v in values.values()]))
        return {k: jnp.where(success, v, jnp.inf) for k, v in values.items()}, success

    def _route_metrics(self, vehicle):
        """Per route: `(metrics, success)` of the simulated roads (or `None`), and of each
        spectral road; name → `(n, n_speeds)` / `(n_speeds,)`."""
        simulated = None
        if self.streaming is not None:
            per_speed = jax.vmap(self._streamed_metrics, in_axes=(None, None, None, 0))
            n_roads = self.roads.elevation.shape[0]
            simulated = jax.vmap(per_speed, in_axes=(None, 0, 0, None))(
                vehicle, jnp.arange(n_roads), self.roads.spacing, self.speeds
            )
        elif self.roads is not None:
            per_speed = jax.vmap(self._run_metrics, in_axes=(None, None, 0))
            simulated = jax.vmap(per_speed, in_axes=(None, 0, None))(
                vehicle, self.roads, self.speeds
            )
        per_speed = jax.vmap(self._spectral_metrics, in_axes=(None, None, 0))
        spectral = [per_speed(vehicle, road, self.speeds) for road in self.spectra]
        return simulated, spectral

    def batch_metrics(self, theta) -> tuple[dict[str, jax.Array], jax.Array]:
        """Every ride metric of every run, name → `(n_roads, n_speeds)`, and the runs'
        success flags."""
        simulated, spectral = self._route_metrics(self.vehicle_at(theta))
        names = getattr(self, "metric_names", None)
        if names is None:  # during __init__: the names both routes define
            keys = [set(simulated[0])] if simulated is not None else []
            keys += [set(m) for m, _ in spectral]
            first = simulated[0] if simulated is not None else spectral[0][0]
            names = tuple(k for k in first if all(k in s for s in keys))

        metrics = {}
        for name in names:
            rows = [
                simulated[0][name][index] if route == 0 else spectral[index][0][name]
                for route, index in self.road_order
            ]
            metrics[name] = jnp.stack(rows)
        success = jnp.stack(
            [
                simulated[1][index] if route == 0 else spectral[index][1]
                for route, index in self.road_order
            ]
        )
        return metrics, success

    def vehicle_metrics(self, theta) -> dict[str, jax.Array]:
        """The physical limits' metrics of the vehicle at `theta`: `static_sag<suffix>` [m]
        per suspension and `body_bounce_frequency` [Hz] ([`bgjax._design._physical`][])."""
        return physical_metrics(self.vehicle_at(theta))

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

    def constraint_values(self, metrics, vehicle_metrics=None) -> dict[str, jax.Array]:
        """Per limit, the normalised constraints (≤ 0 when satisfied): `m / m_max − 1` of a
        ride limit, shape `(n_matched_metrics, n_roads, n_speeds)` or `(n_matched_metrics,)`
        for batch means; of a physical limit (with `vehicle_metrics`), `m / m_max − 1` per
        suspension for the sag, `(f / hi − 1, 1 − f / lo)` for the bounce frequency."""
        out = {}
        for key, names in self.limit_metrics:
            m = jnp.stack([metrics[n] for n in names])
            if self.limits_apply_to == "batch_mean":
                m = jnp.mean(m, axis=(1, 2))
            out[key] = m / self.limit_values[key] - 1.0
        if vehicle_metrics is not None:
            for key, names in self.physical_limit_metrics:
                m = jnp.stack([vehicle_metrics[n] for n in names])
                lo, hi = self.physical_values[key][0], self.physical_values[key][1]
                if key == BOUNCE:
                    out[key] = jnp.concatenate([m / hi - 1.0, 1.0 - m / lo])
                else:
                    out[key] = m / hi - 1.0
        return out

    def constraint_vector(self, metrics, vehicle_metrics=None) -> jax.Array:
        parts = [g.reshape(-1) for g in self.constraint_values(metrics, vehicle_metrics).values()]
        return jnp.concatenate(parts) if parts else jnp.zeros((0,))
