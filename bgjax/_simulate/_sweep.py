"""Batched sweeps over parameter sets × roads × speeds, chunked, sharded and with progress.

One member of a sweep builds a vehicle from its parameter set and reduces its ride over its
road at its speed to scalar metrics, all inside one jitted, vmapped function. With the default
metrics ([`ride_metrics`][]) and a linear vehicle the member streams: the metrics are reduced
inside the time recursion, the Wk weighting filter's states beside the car's, the wheel
inputs interpolated from the road in blocks (`_streaming`), so a member holds `O(states)`,
not its trajectory. Other metrics take the trajectory route: wheel inputs, a full
[`bgjax.simulate`][], then the metrics function on the result. Members are processed in
chunks of fixed size (one compilation serves every chunk); a chunk is split over the
available JAX devices with `jax.sharding` when there are several.
"""

import csv
import io
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .._io import write_atomically
from .._metrics import dynamic_tyre_load, suspension_working_space, weighted_rms
from .._models import (
    AbstractLinearVehicle,
    AbstractVehicle,
    LinearRideModel,
    NonlinearHalfCar,
    static_tyre_loads,
)
from .._roads import RoadProfile, wheel_inputs
from ._lti import SimulationResult
from ._simulate import simulate
from ._streaming import ride_channels, streaming_ride_metrics, streaming_roads, streams_with

__all__ = ["SweepResult", "ride_metrics", "stack_profiles", "sweep"]


def ride_metrics(vehicle, result: SimulationResult) -> dict[str, jax.Array]:
    """The standard ride metrics of one simulated run.

    - `comfort_wk`: ISO 2631-1 Wk-weighted RMS of the body's vertical acceleration
      (`heave_acceleration`, or `sprung_acceleration` for the quarter car) [m/s²];
    - per suspension `working_space_rms_<c>`, `working_space_peak_<c>` [m];
    - per tyre `tyre_load_ratio_<c>`: dynamic tyre load RMS over the static load.
    """
    dt = result.ts[1] - result.ts[0]
    body, deflections, tyres = ride_channels(result.output_names)
    out = {"comfort_wk": weighted_rms(result[body], dt, "Wk")}
    static = static_tyre_loads(vehicle)
    for name, suffix in deflections:
        sws = suspension_working_space(result[name])
        out[f"working_space_rms{suffix}"] = sws.rms
        out[f"working_space_peak{suffix}"] = sws.peak
    for i, (name, suffix) in enumerate(tyres):
        out[f"tyre_load_ratio{suffix}"] = dynamic_tyre_load(result[name] + static[i], static[i])
    return out


def stack_profiles(profiles: Sequence[RoadProfile]) -> RoadProfile:
    """Stack road profiles of equal shape into one batched profile (leading axis: road)."""
    profiles = list(profiles)
    if not profiles:
        raise ValueError("no road profiles to stack")
    shapes = {p.elevation.shape for p in profiles}
    if len(shapes) != 1 or len({p.event_distances.shape for p in profiles}) != 1:
        raise ValueError(
            f"road profiles must have equal grids and event counts to be swept together, got "
            f"elevation shapes {sorted(shapes)}"
        )
    return jax.tree.map(lambda *x: jnp.stack(x), *profiles)


@dataclass(frozen=True)
class SweepResult:
    """Metrics of a sweep on named axes `(parameter_set, road, speed)`.

    - `metrics`: name → array of shape `(n_parameter_sets, n_roads, n_speeds)`.
    - `success`: per member, whether its simulation succeeded (failed members' metrics are
      NaN, so they cannot be mistaken for results).
    - `parameters`: name → per-parameter-set values (leading axis `parameter_set`).
    - `speeds`: `(n_speeds,)` [m/s]; `road_labels`: one label per road.
    """

    metrics: dict[str, np.ndarray]
    success: np.ndarray
    parameters: dict[str, np.ndarray]
    speeds: np.ndarray
    road_labels: tuple[str, ...]

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.success.shape

    def to_xarray(self):
        """An `xarray.Dataset` with dimensions `parameter_set`, `road`, `speed` (needs the
        optional `xarray` dependency: `pip install bgjax[xarray]`)."""
        try:
            import xarray as xr
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError("to_xarray needs xarray: pip install 'bgjax[xarray]'") from e
        dims = ("parameter_set", "road", "speed")
        data = {k: (dims, v) for k, v in self.metrics.items()}
        data["success"] = (dims, self.success)
        for k, v in self.parameters.items():
            v = np.asarray(v)
            data[f"parameter_{k}"] = (
                ("parameter_set",) + tuple(f"{k}_axis{i}" for i in range(1, v.ndim)),
                v,
            )
        coords = {
            "parameter_set": np.arange(self.shape[0]),
            "road": list(self.road_labels),
            "speed": self.speeds,
        }
        return xr.Dataset(data, coords=coords)

    def rows(self) -> list[dict]:
        """The tidy table: one row per member, columns `parameter_set, road, speed, success`,
        the scalar parameters and the metrics."""
        scalar_parameters = {
            k: np.asarray(v) for k, v in self.parameters.items() if np.asarray(v).ndim == 1
        }
        out = []
        for i, j, k in np.ndindex(*self.shape):
            row = {
                "parameter_set": i,
                "road": self.road_labels[j],
                "speed": self.speeds[k],
                "success": bool(self.success[i, j, k]),
            }
            row.update({name: v[i] for name, v in scalar_parameters.items()})
            row.update({name: v[i, j, k] for name, v in self.metrics.items()})
            out.append(row)
        return out

    def to_csv(self, path: str | os.PathLike, *, overwrite: bool = False) -> None:
        """Write the tidy table as CSV, atomically (`bgjax._io.write_atomically`: a reader
        never sees half a file, an interrupted write leaves the old one); refuses to replace
        an existing file unless `overwrite=True`."""
        path = Path(path)
        if path.exists() and not overwrite:  # before the table is built
            raise FileExistsError(f"{path} exists; pass overwrite=True to replace it")
        rows = self.rows()
        text = io.StringIO(newline="")
        writer = csv.DictWriter(text, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
        write_atomically(path, text.getvalue().encode("utf-8"), overwrite)


def _batch_size(tree) -> int:
    sizes = {np.shape(x)[0] for x in jax.tree.leaves(tree)}
    if len(sizes) != 1:
        raise ValueError(f"every parameter must have the same leading (batch) size, got {sizes}")
    return sizes.pop()


def _value_checks_pass(vehicle) -> jax.Array:
    """Whether a (traced) vehicle passes its models' value checks, without raising."""
    if not isinstance(vehicle, AbstractVehicle):
        raise TypeError(
            f"sweep's build must return a bgjax vehicle (an AbstractVehicle such as QuarterCar, "
            f"HalfCar, FullCar, NonlinearHalfCar or a LinearRideModel), got "
            f"{type(vehicle).__name__}"
        )
    return vehicle.parameters_valid()


@eqx.filter_jit
def _valid_sets(build, params):
    return jax.vmap(lambda p: _value_checks_pass(build(p)))(params)


@dataclass(frozen=True)
class _MemberSetup:
    """What every member of a sweep shares and its compilation depends on (hashable): one
    compiled chunk serves every chunk and every later sweep with the same setup and shapes."""

    build: Callable
    metrics: Callable
    stream: bool
    layout: str
    wheelbase: float | None
    tracks: tuple[int, ...]
    behind: tuple[float, ...]
    n_roads: int
    n_speeds: int
    n_times: int
    block: int
    pad: int


def _member(
    index, params, roads, padded, speeds, valid_sets, stand_in, options, setup: _MemberSetup
):
    """Metrics and success of member `index` (parameter set, road, speed in C order)."""
    n_r, n_s = setup.n_roads, setup.n_speeds
    i, j, k = index // (n_r * n_s), (index // n_s) % n_r, index % n_s
    ok = valid_sets[i]
    i = jnp.where(ok, i, stand_in)
    vehicle = setup.build(jax.tree.map(lambda x: x[i], params))
    if setup.stream:
        behind = jnp.asarray(setup.behind, dtype=roads.spacing.dtype)
        values, success = streaming_ride_metrics(
            vehicle, padded, j, roads.spacing[j], speeds[k], behind, tracks=setup.tracks,
            pad=setup.pad, n_times=setup.n_times, block=setup.block,
        )  # fmt: skip
        success = success & ok
    else:
        road = jax.tree.map(lambda x: x[j], roads)
        inputs = wheel_inputs(road, speeds[k], layout=setup.layout, wheelbase=setup.wheelbase)
        result = simulate(vehicle, inputs, **options)
        result = eqx.tree_at(lambda r: r.success, result, result.success & ok)
        success = result.success
        # A failed member's trajectory may hold inf/NaN; the metrics' own input checks would
        # then stop the whole chunk. Feed them zeros instead and mark the member NaN below.
        clean = jnp.where(success, result.outputs, 0.0)
        values = setup.metrics(vehicle, eqx.tree_at(lambda r: r.outputs, result, clean))
    nan = jnp.asarray(jnp.nan)
    values = {name: jnp.where(success, v, nan) for name, v in values.items()}
    return values, success


@eqx.filter_jit
def _run_chunk(index, params, roads, padded, speeds, valid_sets, stand_in, options, *, setup):
    def one(i):
        return _member(i, params, roads, padded, speeds, valid_sets, stand_in, options, setup)

    return jax.vmap(one)(index)


def _streams(build, params, metrics, options) -> tuple[bool, str]:
    """Whether the members can stream (and why not)."""
    if metrics is not ride_metrics:
        return False, "the metrics are not bgjax.ride_metrics"
    if not streams_with(options):
        return False, f"simulate_options {sorted(set(options) - {'throw'})} need the trajectory"
    vehicle = eqx.filter_eval_shape(build, jax.tree.map(lambda x: x[0], params))
    if isinstance(vehicle, NonlinearHalfCar):
        return False, "the nonlinear-geometry half car has no exact linear recursion"
    if not isinstance(vehicle, (LinearRideModel, AbstractLinearVehicle)):
        return False, f"a {type(vehicle).__name__} is not a linear vehicle"
    return True, ""


def sweep(
    build: Callable[[Mapping[str, jax.Array]], object],
    parameters: Mapping[str, jax.typing.ArrayLike],
    roads: RoadProfile | Sequence[RoadProfile],
    speeds: jax.typing.ArrayLike,
    *,
    layout: str,
    wheelbase: float | None = None,
    metrics: Callable = ride_metrics,
    road_labels: Sequence[str] | None = None,
    chunk_size: int = 256,
    progress: bool = False,
    devices: Sequence[jax.Device] | None = None,
    simulate_options: Mapping | None = None,
    streaming: bool | None = None,
    block_size: int = 256,
) -> SweepResult:
    """Simulate every combination of parameter set × road × speed and reduce each to metrics.

    **Arguments:**

    - `build`: `parameters -> vehicle`, called on one parameter set (traced).
    - `parameters`: name → array whose leading axis enumerates the parameter sets.
    - `roads`: a list of [`bgjax.RoadProfile`][]s of equal grids, or one profile stacked with
      [`bgjax.stack_profiles`][].
    - `speeds`: forward speeds [m/s], positive; each run samples its road at
      `spacing / speed`.
    - `layout`, `wheelbase`: as for [`bgjax.wheel_inputs`][].
    - `metrics`: `(vehicle, SimulationResult) -> dict of scalars`, default
      [`bgjax.ride_metrics`][].
    - `chunk_size`: members per compiled call.
    - `progress`: show a progress bar over chunks.
    - `devices`: split each chunk over these devices (default: all local devices; one device
      needs no sharding). For several hosts, call `jax.distributed.initialize()` first and pass
      `jax.devices()`: the same code shards over the global mesh.
    - `simulate_options`: keyword arguments for [`bgjax.simulate`][] (`throw` is always
      `False` here: failures are reported per member in `success`).
    - `streaming`: reduce the metrics inside the time recursion (memory `O(states)` per
      member, no trajectory): possible for the default [`bgjax.ride_metrics`][] of a linear
      vehicle on the exact path. `None` (default): stream whenever possible; `False`: the
      trajectory route (simulate, then `metrics`), which gives the same numbers to round-off;
      `True`: stream or raise.
    - `block_size`: when streaming, samples whose wheel inputs are interpolated from the road
      at once (memory `O(chunk_size · block_size)`).

    A member whose parameter set the vehicle's value checks reject (a non-positive mass or
    stiffness, negative damping) or whose simulation fails has NaN metrics and
    `success = False`; the other members are unaffected.

    **Returns:** a [`bgjax.SweepResult`][].
    """
    params = {k: jnp.asarray(v) for k, v in parameters.items()}
    n_p = _batch_size(params)
    if not isinstance(roads, RoadProfile):
        roads = stack_profiles(roads)
    if roads.elevation.ndim != 3:
        raise ValueError(
            "roads must be a list of profiles or a stacked profile (see stack_profiles)"
        )
    n_r = roads.elevation.shape[0]
    speeds = jnp.atleast_1d(jnp.asarray(speeds, dtype=float))
    if speeds.ndim != 1:
        raise ValueError(f"speeds must be a scalar or 1-D, got shape {speeds.shape}")
    if not np.all(np.isfinite(np.asarray(speeds)) & (np.asarray(speeds) > 0)):
        raise ValueError(f"speeds must be positive and finite, got {np.asarray(speeds)}")
    n_s = speeds.shape[0]
    labels = (
        tuple(road_labels) if road_labels is not None else tuple(f"road_{j}" for j in range(n_r))
    )
    if len(labels) != n_r:
        raise ValueError(f"{len(labels)} road labels for {n_r} roads")
    options = dict(simulate_options or {})
    options["throw"] = False
    if chunk_size < 1 or block_size < 1:
        raise ValueError("chunk_size and block_size must be at least 1")
    # The layout and wheelbase checked once, concretely, on the first road and speed.
    wheel_inputs(jax.tree.map(lambda x: x[0], roads), speeds[0], layout=layout, wheelbase=wheelbase)

    # Invalid parameter sets (a non-positive stiffness, ...) would stop the whole compiled
    # chunk at the models' run-time checks: they are simulated with a valid stand-in set and
    # reported as failed members instead, so that one bad member hides no other result.
    valid = np.asarray(_valid_sets(build, params))
    if not valid.any():
        build(jax.tree.map(lambda x: x[0], params))  # the model's own error, concretely
        raise ValueError("no parameter set of the sweep is valid")
    stand_in = int(np.argmax(valid))
    valid_sets = jnp.asarray(valid)

    can_stream, why_not = _streams(build, params, metrics, options)
    if streaming and not can_stream:
        raise ValueError(f"streaming=True, but the members cannot stream: {why_not}")
    stream = can_stream if streaming is None else bool(streaming)
    padded, tracks, behind, pad = None, (), (), 0
    if stream:
        padded, tracks, behind, pad, _, _ = streaming_roads(roads, layout, wheelbase, block_size)
    setup = _MemberSetup(
        build=build, metrics=metrics, stream=stream, layout=layout,
        wheelbase=None if wheelbase is None else float(wheelbase), tracks=tracks,
        behind=behind, n_roads=n_r, n_speeds=n_s, n_times=roads.elevation.shape[1],
        block=int(block_size), pad=pad,
    )  # fmt: skip

    devices = list(jax.devices() if devices is None else devices)
    n_dev = len(devices)
    chunk = max(n_dev, (min(chunk_size, n_p * n_r * n_s) + n_dev - 1) // n_dev * n_dev)
    sharding = NamedSharding(Mesh(np.array(devices), ("batch",)), PartitionSpec("batch"))

    total = n_p * n_r * n_s
    starts = range(0, total, chunk)
    if progress:
        from tqdm.auto import tqdm

        starts = tqdm(starts, desc="sweep", unit="chunk")
    collected, ok = [], []
    for start in starts:
        index = np.arange(start, start + chunk)
        index = np.where(index < total, index, 0)  # pad the last chunk with a valid member
        index = jnp.asarray(index)
        if n_dev > 1:
            index = jax.device_put(index, sharding)
        values, success = _run_chunk(
            index, params, roads, padded, speeds, valid_sets, jnp.asarray(stand_in), options,
            setup=setup,
        )  # fmt: skip
        n_valid = min(chunk, total - start)
        collected.append({k: np.asarray(v)[:n_valid] for k, v in values.items()})
        ok.append(np.asarray(success)[:n_valid])
    shape = (n_p, n_r, n_s)
    result_metrics = {
        k: np.concatenate([c[k] for c in collected]).reshape(shape) for k in collected[0]
    }
    return SweepResult(
        metrics=result_metrics,
        success=np.concatenate(ok).reshape(shape),
        parameters={k: np.asarray(v) for k, v in params.items()},
        speeds=np.asarray(speeds),
        road_labels=labels,
    )
