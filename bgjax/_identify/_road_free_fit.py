"""Fitting a vehicle to ride data without a measured road: maximum likelihood, the road latent.

Each run's road is an ISO 8608 process (waviness 2) in the state of the vehicle's exact
discrete-time model (`road_state_space`): per track a white slope, so ISO 8608's PSD from the
band's lower edge (`BAND`, 0.011 cycles/m) up to whatever the sampling resolves, flat below
it (the height an Ornstein–Uhlenbeck process in distance: one state per track, stationary);
the full car's rear wheels meet the front track `wheelbase/speed` later through a delay line
of exact road points. Real roads keep ISO 8608's slope well beyond its tabulated band (to
several cycles/m, where the tyre's contact patch smooths them); a road synthesised *within*
the band only (`iso8608_profile`'s default upper edge 2.83 cycles/m), sampled finely enough to
resolve that edge, has less short-wave content than this model: `road_band=(0.011, 2.83)`
gives the model that edge (a first-order roll-off, an approximation of a sharp edge).
The Kalman filter of that model gives the data's Gaussian likelihood as a function of
everything unknown at once:

    θ = [vehicle parameters (as `free`), log G_d(n0) per run, log noise variance per channel].

The filter runs in its steady state (`_steady_state`): its covariance is the solution of the
Riccati equation, differentiated implicitly, so one likelihood is one DARE solve and one
`lax.scan` of matrix-vector products over the samples. The first samples of each run, while
the filter forgets its start (`warmup_samples`), are left out: the likelihood is that of the
rest given them. The minimiser is optimistix's BFGS on the mean negative log-likelihood per
measured value; the intervals come from the observed information, the Hessian of the
negative log-likelihood at the optimum (forward-over-reverse autodiff), which for a correct
model is the inverse covariance of the maximum-likelihood estimate.

What it assumes: constant speed per run; the road heights of the two tracks independent of
each other; white sensor noise, independent between channels; the channels from static
equilibrium (accelerations, deflections and tyre loads from their static values); the road
linear between samples (exact for the FOH discretisation, as the measured-road fit's road).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._models import FullCar, HalfCar, NonlinearHalfCar, QuarterCar
from .._roads import WheelInputs, iri
from .._roads._iso8608 import (
    ISO8608_MIN_SPATIAL_FREQUENCY,
    ISO8608_ROUGHNESS,
)
from ._data import RideRun
from ._parameters import ParameterSpace
from ._road_free import channel_model, road_state_space
from ._steady_state import steady_filter, steady_log_likelihood, steady_smoother, warmup_samples
from ._uncertainty import whiteness as _whiteness

__all__ = ["BAND", "RoadEstimateResult", "fit_without_road", "road_class_of"]

BAND = (ISO8608_MIN_SPATIAL_FREQUENCY, None)
"""The road model's default band [cycles/m]: ISO 8608's lower edge, no upper edge."""

_START_ROUGHNESS = ISO8608_ROUGHNESS["C"]
_MAX_ROAD_STATES = 400
# Doublings of the Riccati solver: at least this many (enough where the closed loop's slowest
# mode has ρ ≤ 1 − 2e-3), more in steps of ten, so that runs alike share compiled programs.
_MIN_DOUBLINGS = 20
_Z95 = 1.959963984540054
# The filter's start-up is left out until its effect on a standardised innovation is below
# this (a start one standard deviation off).
_WARMUP_TOLERANCE = 0.05


def road_class_of(roughness: float) -> str:
    """The ISO 8608 class letter (A to H) whose band holds `G_d(n0)` [m³]: each class spans a
    factor of 4 around its geometric mean (`ISO8608_ROUGHNESS`); below A is A, above H is H."""
    index = math.log(float(roughness) / ISO8608_ROUGHNESS["A"], 4.0)
    return "ABCDEFGH"[int(min(max(round(index), 0), 7))]


class RoadEstimateResult(eqx.Module):
    """What a road-free fit found out about one run's road.

    - `ts`: the run's time grid [s]; `road`: the smoothed road height under each wheel
      (`wheel_names`) [m], `(n_times, n_wheels)`, relative to the road's mean; `road_std` its
      standard deviation given all the data (the steady smoother's, per wheel): long waves,
      which accelerations and deflections barely see, make most of it.
    - `roughness`, `roughness_lower`, `roughness_upper`: ISO 8608 `G_d(n0)` [m³] and its 95 %
      interval (from the interval of its logarithm); `road_class` and `road_class_range` the
      letters they fall in.
    - `iri`: the International Roughness Index [m/km] of the smoothed road under each wheel
      of the first axle (`iri_wheels`), by [`bgjax.iri`][] at the run's speed.
    - `speed` [m/s], `wheel_inputs`: the smoothed road as a [`bgjax.WheelInputs`][], which
      [`bgjax.simulate`][] takes.
    """

    ts: np.ndarray
    road: np.ndarray
    road_std: np.ndarray
    roughness: float
    roughness_lower: float
    roughness_upper: float
    road_class: str = eqx.field(static=True)
    road_class_range: tuple[str, str] = eqx.field(static=True)
    iri: np.ndarray
    iri_wheels: tuple[str, ...] = eqx.field(static=True)
    speed: float
    wheel_inputs: WheelInputs
    wheel_names: tuple[str, ...] = eqx.field(static=True)


def _road_layout(model, run: RideRun):
    """`(track_of_wheel, delay_of_wheel [s], first-axle wheel indices)` of the model's road
    inputs: one track per side, the full car's rear wheels `wheelbase/speed` behind."""
    if isinstance(model, QuarterCar):
        return (0,), (0.0,), (0,)
    if isinstance(model, HalfCar):
        return (0, 1), (0.0, 0.0), (0, 1)
    if isinstance(model, FullCar):
        wheelbase = run.wheelbase if run.wheelbase is not None else float(model.a + model.b)
        delay = wheelbase / run.speed
        # Corners FL, FR, RL, RR: left track 0, right track 1.
        return (0, 1, 0, 1), (0.0, 0.0, delay, delay), (0, 1)
    raise ValueError(
        f"a fit without a measured road needs a linear vehicle (QuarterCar, HalfCar, "
        f"FullCar), got {type(model).__name__}"
    )


def _wheel_labels(model) -> tuple[str, ...]:
    """The suffix of each wheel's channels (`_FL`, `_1`, or `""`)."""
    if isinstance(model, QuarterCar):
        return ("",)
    if isinstance(model, HalfCar):
        return ("_1", "_2")
    return ("_FL", "_FR", "_RL", "_RR")


def _check_identifiable(model, run: RideRun, free_paths) -> None:
    """Without the road, a wheel's suspension is seen only through its deflection or its
    wheel's acceleration: warn, naming them, where a run has neither."""
    from ._fit import IdentifiabilityWarning

    missing = []
    for suffix in _wheel_labels(model):
        wanted = (f"suspension_deflection{suffix}", f"unsprung_acceleration{suffix}")
        if not any(c in run.channels for c in wanted):
            missing.append(" or ".join(wanted))
    if missing:
        warnings.warn(
            f"run {run.name!r} has no road and lacks {'; '.join(missing)}: without the road "
            f"the free parameters {list(free_paths)} are seen only through the body, and the "
            "road and the suspension cannot be told apart at those wheels. Measure the "
            "suspension deflections or the wheel accelerations.",
            IdentifiabilityWarning,
            stacklevel=3,
        )


class RoadFreeProblem(eqx.Module):
    """The negative log-likelihood of road-free runs as a function of θ (module docstring)."""

    model: eqx.Module
    space: ParameterSpace
    measured: tuple
    roughness0: jax.Array
    noise0: jax.Array
    skips: jax.Array
    n_values: jax.Array
    dts: tuple[float, ...] = eqx.field(static=True)
    speeds: tuple[float, ...] = eqx.field(static=True)
    channels: tuple[tuple[str, ...], ...] = eqx.field(static=True)
    noise_index: tuple[tuple[int, ...], ...] = eqx.field(static=True)
    tracks: tuple[tuple[int, ...], ...] = eqx.field(static=True)
    delays: tuple[tuple[float, ...], ...] = eqx.field(static=True)
    band: tuple[float, float | None] = eqx.field(static=True)
    n_doublings: int = eqx.field(static=True)

    @property
    def n_vehicle(self) -> int:
        return self.space.size

    def split(self, theta):
        n_v, n_r = self.n_vehicle, len(self.measured)
        return theta[:n_v], theta[n_v : n_v + n_r], theta[n_v + n_r :]

    def vehicle(self, theta_vehicle):
        return self.space.apply(self.model, self.space.to_physical(theta_vehicle))

    def filters(self, theta):
        theta_v, log_rough, log_noise = self.split(theta)
        model = self.vehicle(theta_v)
        roughness = self.roughness0 * jnp.exp(log_rough)
        noise = self.noise0 * jnp.exp(log_noise)
        out = []
        for i in range(len(self.measured)):
            system = road_state_space(
                model,
                dt=self.dts[i],
                speed=self.speeds[i],
                roughness=roughness[i],
                channels=self.channels[i],
                track_of_wheel=self.tracks[i],
                delay_of_wheel=self.delays[i],
                band=self.band,
            )
            variance = noise[jnp.asarray(self.noise_index[i])]
            out.append((system, steady_filter(system, variance, self.n_doublings)))
        return out

    def negative_log_likelihood(self, theta):
        total = 0.0
        for i, ((_, kf), y) in enumerate(zip(self.filters(theta), self.measured)):
            total = total - steady_log_likelihood(kf, y, self.skips[i])[0]
        return total


@eqx.filter_jit
def _filters(theta, problem: RoadFreeProblem):
    return problem.filters(theta)


@eqx.filter_jit
def _values_and_gradients(thetas, problem: RoadFreeProblem):
    """The negative log-likelihood and its gradient at each row of `thetas`. The fit calls it
    with a fixed number of rows (the point and its `2n` central-difference neighbours), so
    the start's check, the preconditioner and the observed information share one program."""
    return jax.vmap(jax.value_and_grad(problem.negative_log_likelihood))(thetas)


def _hessian(theta, problem: RoadFreeProblem):
    """`(f(θ), ∇f(θ), ∇²f(θ))`, the Hessian by central differences of the exact gradient:
    step `h = 1e-4` per coordinate (θ holds logarithms, so a relative step of 1e-4), error
    `O(h²)` ≈ 1e-8 of its entries, against the cost of compiling forward-over-reverse
    derivatives of the whole filter (several times the gradient's program)."""
    theta = np.asarray(theta)
    n = theta.size
    h = 1e-4
    points = np.concatenate([theta[None], theta + h * np.eye(n), theta - h * np.eye(n)])
    values, grads = (np.asarray(x) for x in _values_and_gradients(jnp.asarray(points), problem))
    hessian = (grads[1 : n + 1] - grads[n + 1 :]) / (2 * h)
    return values[0], grads[0], 0.5 * (hessian + hessian.T)


def _preconditioner(hessian) -> np.ndarray:
    """`T` with `Tᵀ |H| T = I` (`|H|`: the eigenvalues' magnitudes, floored at 1e-10 of the
    largest): BFGS in `u`, `θ = θ0 + T u`, starts from the identity as its inverse Hessian,
    so in these coordinates it starts close to Newton's step instead of a gradient step on
    parameters whose curvatures differ by orders of magnitude."""
    lam, vectors = np.linalg.eigh(hessian)
    magnitude = np.maximum(np.abs(lam), 1e-10 * np.max(np.abs(lam)))
    return vectors / np.sqrt(magnitude)[None, :]


class _Preconditioned(eqx.Module):
    """The minimiser's objective in preconditioned coordinates: the mean negative
    log-likelihood per measured value at `θ = origin + transform @ u`."""

    problem: RoadFreeProblem
    origin: jax.Array
    transform: jax.Array

    def theta(self, u):
        return self.origin + self.transform @ u

    def __call__(self, u, args):
        mean = self.problem.negative_log_likelihood(self.theta(u)) / self.problem.n_values
        return mean, None


_OPTIONS, _TAGS = {}, frozenset()


@eqx.filter_jit
def _init(solver, fn: _Preconditioned, u):
    f_struct, aux_struct = jax.eval_shape(lambda: fn(u, None))
    return solver.init(fn, u, None, _OPTIONS, f_struct, aux_struct, _TAGS)


@eqx.filter_jit
def _step(solver, fn: _Preconditioned, u, state):
    u, state, _ = solver.step(fn, u, None, _OPTIONS, state, _TAGS)
    done, result = solver.terminate(fn, u, None, _OPTIONS, state, _TAGS)
    # The loss at the last accepted point, which the step has evaluated already.
    return u, state, done, result == optx.RESULTS.successful, state.f_info.f


@eqx.filter_jit
def _smoothed(filters, problem: RoadFreeProblem):
    """Per run, from its `(system, steady filter)`: the smoothed road under each wheel, its
    standard deviation, the smoothed vehicle states, the standardised innovations and the
    one-step predictions."""
    out = []
    for (system, kf), y in zip(filters, problem.measured):
        smoothed = steady_smoother(kf, y, problem.n_doublings)
        _, standardised = steady_log_likelihood(kf, y)
        road = smoothed.states @ system.wheel_road.T
        road_var = jnp.einsum("ri,ij,rj->r", system.wheel_road, smoothed.covariance,
                              system.wheel_road)  # fmt: skip
        n_x = system.n_vehicle_states
        out.append((road, jnp.sqrt(jnp.maximum(road_var, 0.0)), smoothed.states[:, :n_x],
                    standardised, y - smoothed.innovations))  # fmt: skip
    return out


def fit_without_road(
    model,
    runs: Sequence[RideRun],
    *,
    free,
    warmup: float | Sequence[float] | None = None,
    road_band: tuple[float, float | None] = BAND,
    max_steps: int = 200,
    rtol: float = 1e-8,
    atol: float = 1e-8,
    progress=None,
):
    """The maximum-likelihood fit of [`bgjax.fit`][] for runs without a road (module
    docstring); `fit` calls it. Returns `(FitResult fields as a dict)`."""
    if isinstance(model, NonlinearHalfCar):
        raise ValueError(
            "a fit without a measured road needs a linear vehicle; the nonlinear-geometry half "
            "car is not supported (fit its linearisation, `model.linearised()`)"
        )
    try:
        lo, hi = road_band
        valid = float(lo) > 0 and (hi is None or float(hi) > float(lo))
    except (TypeError, ValueError):
        valid = False
    if not valid:
        raise ValueError(
            f"road_band must be (n_lo, n_hi) or (n_lo, None) in cycles/m with 0 < n_lo < n_hi "
            f"(a lower edge makes the road stationary, as the steady filter needs), got "
            f"{road_band!r}"
        )
    road_band = (float(lo), None if hi is None else float(hi))
    space = ParameterSpace(model, free)
    for run in runs:
        _check_identifiable(model, run, [p.path for p in space.parameters])
    noise_names: list[str] = []
    for run in runs:
        for c in run.channels:
            if c not in noise_names:
                noise_names.append(c)
    dts, speeds, tracks, delays, skips = [], [], [], [], []
    for run in runs:
        ts = np.asarray(run.ts)
        dts.append(float(ts[1] - ts[0]))
        speeds.append(float(run.speed))
        t, d, _ = _road_layout(model, run)
        tracks.append(t)
        delays.append(d)
        channel_model(model, run.channels)  # a clear error for a channel the model lacks
        n_road = sum(math.floor(x / dts[-1] + 1e-9) + 2 for x in d)
        if n_road > _MAX_ROAD_STATES:
            raise ValueError(
                f"run {run.name!r}: the rear wheels' delay line would hold about {n_road} "
                f"road states (wheelbase/speed = {max(d):.3g} s at a step of {dts[-1]:g} s); "
                f"at most {_MAX_ROAD_STATES}. Load the data with a coarser `resample=` step."
            )
    variances = np.zeros(len(noise_names))
    counts = np.zeros(len(noise_names))
    for run in runs:
        y = np.asarray(run.measured)
        for j, c in enumerate(run.channels):
            variances[noise_names.index(c)] += np.var(y[:, j])
            counts[noise_names.index(c)] += 1
    noise0 = 1e-2 * variances / counts
    if np.any(noise0 <= 0):
        zero = [c for c, v in zip(noise_names, noise0) if v <= 0]
        raise ValueError(f"channels {zero} are constant: they carry no information")

    def build(n_doublings, skips):
        return RoadFreeProblem(
            model=model,
            space=space,
            measured=tuple(jnp.asarray(r.measured) for r in runs),
            roughness0=jnp.full(len(runs), _START_ROUGHNESS),
            noise0=jnp.asarray(noise0),
            dts=tuple(dts),
            speeds=tuple(speeds),
            skips=jnp.asarray(skips, dtype=int),
            channels=tuple(r.channels for r in runs),
            noise_index=tuple(tuple(noise_names.index(c) for c in r.channels) for r in runs),
            tracks=tuple(tracks),
            delays=tuple(delays),
            band=road_band,
            n_doublings=n_doublings,
            n_values=jnp.asarray(
                float(
                    sum(
                        (r.measured.shape[0] - s) * r.measured.shape[1] for r, s in zip(runs, skips)
                    )
                )
            ),  # fmt: skip
        )

    theta0 = jnp.zeros(space.size + len(runs) + len(noise_names))
    # The start's filters fix the warm-up and the number of doublings (enough for the
    # slowest closed-loop mode, with margin: each doubling squares the remaining error).
    probe = build(_MIN_DOUBLINGS, [0] * len(runs))
    warmups = [warmup] * len(runs) if not isinstance(warmup, Sequence) else list(warmup)
    if len(warmups) != len(runs):
        raise ValueError(f"warmup needs one value per run ({len(runs)}), got {len(warmups)}")
    radius = 0.0
    for i, ((_, kf), run) in enumerate(zip(_filters(theta0, probe), runs)):
        n_t = run.measured.shape[0]
        if warmups[i] is None:
            skip = warmup_samples(kf, n_t, _WARMUP_TOLERANCE)
        else:
            skip = int(math.ceil(float(warmups[i]) / dts[i] - 1e-9))
        if n_t - skip < 100:
            raise ValueError(
                f"run {run.name!r} has {n_t} samples and its filter's start-up takes {skip}: "
                "too short for a fit without the road; give a longer run"
            )
        skips.append(skip)
        radius = max(radius, float(np.max(np.abs(np.linalg.eigvals(np.asarray(kf.closed_loop))))))
    # ρ^(2·2^j) ≤ e^-60: 2^j ≥ 30/(-ln ρ); three doublings more as margin. Rounded up to a
    # multiple of ten (a static size), so that runs alike reuse one compiled program.
    needed = math.log2(30.0 / max(-math.log(min(radius, 1 - 1e-12)), 1e-12)) + 3
    problem = build(int(min(max(10 * math.ceil(needed / 10), _MIN_DOUBLINGS), 40)), skips)

    value0, _, hessian0 = _hessian(theta0, problem)
    if not np.isfinite(value0) or not np.all(np.isfinite(hessian0)):
        raise ValueError("the likelihood is not finite at the start values")
    fn = _Preconditioned(problem, theta0, jnp.asarray(
        _preconditioner(hessian0 / float(problem.n_values))))  # fmt: skip
    solver = optx.BFGS(rtol=rtol, atol=atol)
    u = jnp.zeros_like(theta0)
    state = _init(solver, fn, u)
    history = [float(value0) / float(problem.n_values)]
    reason, converged, n = "maximum number of steps reached", False, 0
    for n in range(1, max_steps + 1):
        u, state, done, ok, loss = _step(solver, fn, u, state)
        history.append(float(loss))
        if progress is not None:
            progress(n, float(loss))
        if not np.isfinite(float(loss)):
            reason = "the likelihood became non-finite"
            break
        if bool(done):
            converged = bool(ok)
            reason = "converged (relative and absolute tolerances met)" if converged else "failed"
            break
    theta = fn.theta(u)

    _, _, hessian = _hessian(theta, problem)
    eigenvalues = np.linalg.eigvalsh(hessian)
    cov_theta = np.linalg.pinv(hessian)
    n_v = space.size
    labels = space.labels
    if eigenvalues[0] <= 1e-10 * eigenvalues[-1]:
        from ._fit import IdentifiabilityWarning

        weak = np.linalg.eigh(hessian)[1][:, 0]
        names = (
            list(labels)
            + [f"roughness[{r.name}]" for r in runs]
            + [f"noise[{c}]" for c in noise_names]
        )
        involved = [names[i] for i in np.argsort(-np.abs(weak))[:3]]
        warnings.warn(
            f"the likelihood is flat along a direction of the parameters (mostly {involved}): "
            "the data do not fix them; their intervals are not meaningful",
            IdentifiabilityWarning,
            stacklevel=3,
        )
    theta_v, log_rough, log_noise = (np.asarray(x) for x in problem.split(theta))
    p_hat, dp = jax.jvp(space.to_physical, (jnp.asarray(theta_v),), (jnp.ones(n_v),))
    p_hat, dp = np.asarray(p_hat), np.asarray(dp)
    cov_p = cov_theta[:n_v, :n_v] * np.outer(dp, dp)
    std = np.sqrt(np.clip(np.diag(cov_p), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_p / np.outer(std, std)

    smoothed = _smoothed(_filters(theta, problem), problem)
    estimates, white, x0s, fitted = [], [], [], []
    for i, (run, (road, road_std, states, standardised, prediction)) in enumerate(
        zip(runs, smoothed)
    ):
        sd = math.sqrt(max(cov_theta[n_v + i, n_v + i], 0.0))
        g = float(problem.roughness0[i]) * math.exp(log_rough[i])
        lo, hi = g * math.exp(-_Z95 * sd), g * math.exp(_Z95 * sd)
        ts = np.asarray(run.ts)
        road = np.asarray(road)
        _, _, first_axle = _road_layout(model, run)
        distance = speeds[i] * (ts - ts[0])
        iris = np.array([float(iri(distance, road[:, w])) for w in first_axle]) if (
            distance[-1] > 20.0) else np.full(len(first_axle), np.nan)  # fmt: skip
        slope = np.diff(road, axis=0) / np.diff(ts)[:, None]
        lm_roads = channel_model(model, run.channels).road_inputs
        inputs = WheelInputs(
            ts=jnp.asarray(ts),
            elevation=jnp.asarray(road),
            elevation_rate=jnp.asarray(np.concatenate([slope, slope[-1:]], axis=0)),
            jump_ts=jnp.zeros(0),
            wheel_names=tuple(lm_roads),
        )
        estimates.append(
            RoadEstimateResult(
                ts=ts,
                road=road,
                road_std=np.broadcast_to(np.asarray(road_std), road.shape).copy(),
                roughness=g,
                roughness_lower=lo,
                roughness_upper=hi,
                road_class=road_class_of(g),
                road_class_range=(road_class_of(lo), road_class_of(hi)),
                iri=iris,
                iri_wheels=tuple(lm_roads[w] for w in first_axle),
                speed=speeds[i],
                wheel_inputs=inputs,
                wheel_names=tuple(lm_roads),
            )
        )
        err = np.asarray(standardised)[skips[i] :]
        white.append({c: _whiteness(err[:, j]) for j, c in enumerate(run.channels)})
        x0s.append(np.asarray(states)[0])
        fitted.append(np.asarray(prediction))
    noise_sd = np.sqrt(np.clip(np.diag(cov_theta)[n_v + len(runs) :], 0.0, None))
    noise_var = np.asarray(problem.noise0) * np.exp(log_noise)
    noise = {
        c: {
            "std": float(math.sqrt(v)),
            # σ = sqrt(v): the interval of log v halved.
            "lower": float(math.sqrt(v) * math.exp(-0.5 * _Z95 * s)),
            "upper": float(math.sqrt(v) * math.exp(0.5 * _Z95 * s)),
        }
        for c, v, s in zip(noise_names, noise_var, noise_sd)
    }
    residuals = np.concatenate(
        [np.asarray(s[3])[k:].ravel() for s, k in zip(smoothed, skips)]
    ) / math.sqrt(float(problem.n_values))
    return dict(
        model=space.apply(model, jnp.asarray(p_hat)),
        labels=labels,
        start=space.initial_physical(),
        estimate=p_hat,
        std=std,
        lower=p_hat - _Z95 * std,
        upper=p_hat + _Z95 * std,
        covariance=cov_p,
        correlation=corr,
        residuals=residuals,
        loss=float(history[-1]),
        history=history,
        n_steps=n,
        converged=converged,
        reason=reason,
        covariance_method="observed information",
        classical_std=std,
        initial_states=tuple(x0s),
        initial_state_method=("stationary prior (filter start-up left out)",) * len(runs),
        warmup=tuple(s * dt for s, dt in zip(skips, dts)),
        whiteness=tuple(white),
        run_names=tuple(r.name for r in runs),
        channels=tuple(r.channels for r in runs),
        road="estimated",
        road_estimates=tuple(estimates),
        noise_std=noise,
        log_likelihood=-float(history[-1]) * float(problem.n_values),
        predictions=tuple(fitted),
    )
