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
rest given them. The likelihood is maximised by Fisher scoring (`_fisher_scoring`): the
innovations' derivatives along every coordinate of θ come from one forward-mode pass, and
give the gradient and the Fisher information together; a handful of damped scoring steps
converge. The intervals come from the observed information, the Hessian of the negative
log-likelihood at the optimum (forward-over-reverse autodiff), which for
a correct model is the inverse covariance of the maximum-likelihood estimate.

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
import jax.scipy.linalg as jsl
import numpy as np

from .._models import FullCar, HalfCar, NonlinearHalfCar, QuarterCar
from .._parameters import ParameterSpace
from .._results import RESULTS
from .._roads import WheelInputs, iri
from .._roads._iso8608 import (
    ISO8608_MIN_SPATIAL_FREQUENCY,
    ISO8608_ROUGHNESS,
)
from ._data import RideRun
from ._road_free import channel_model, road_state_space
from ._steady_state import (
    stationary_covariance,
    steady_filter,
    steady_innovations,
    steady_log_likelihood,
    steady_smoother,
    warmup_samples,
)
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
# this, for a start one unconditional standard deviation off (`warmup_samples`). By then the
# observable modes have decayed (about 1 s for a car); what remains are slow modes the data
# barely see (the whole car following the road's long waves), whose small, smooth effect
# does not bias the suspension's parameters: a tighter tolerance (0.05) waits for them, about
# 9 s, and gave estimates alike with larger intervals on five 30 s runs.
_WARMUP_TOLERANCE = 0.25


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

    @property
    def n_theta(self) -> int:
        return self.space.size + len(self.measured) + self.noise0.size

    def split(self, theta):
        n_v, n_r = self.n_vehicle, len(self.measured)
        return theta[:n_v], theta[n_v : n_v + n_r], theta[n_v + n_r :]

    def vehicle(self, theta_vehicle):
        return self.space.apply(self.model, self.space.to_physical(theta_vehicle))

    def filters(self, theta, runs: Sequence[int] | None = None):
        """`(system, steady filter)` of each run (of `runs`, default all) at `θ`."""
        theta_v, log_rough, log_noise = self.split(theta)
        model = self.vehicle(theta_v)
        roughness = self.roughness0 * jnp.exp(log_rough)
        noise = self.noise0 * jnp.exp(log_noise)
        out = []
        for i in range(len(self.measured)) if runs is None else runs:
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
def _observed_information(theta, problem: RoadFreeProblem):
    """The Hessian of the negative log-likelihood at `θ`, forward-over-reverse: the
    innovations' recursion and the Riccati solution carry their own derivative rules
    (`_steady_state`), so its cost is a few gradients', not one gradient per coordinate."""
    hessian = jax.jacfwd(jax.grad(problem.negative_log_likelihood))(theta)
    return 0.5 * (hessian + hessian.T)


@eqx.filter_jit
def _scoring_terms(theta, problem: RoadFreeProblem):
    """`(f, g, I)` at `θ`: the negative log-likelihood, its gradient, and the Fisher
    information with the sample's innovation derivatives (Harvey 1989, §3.4),

        I_ij = Σ_k ∂_iν_kᵀ S⁻¹ ∂_jν_k + (N/2) tr(S⁻¹ ∂_iS S⁻¹ ∂_jS),
        g_i  = Σ_k ∂_iν_kᵀ S⁻¹ ν_k + (N/2) tr(S⁻¹ ∂_iS) − ½ Σ_k ν_kᵀ S⁻¹ ∂_iS S⁻¹ ν_k,

    summed over the runs' used samples (`N` of them per run), all from one forward-mode
    pass: the innovations' and their covariance's derivatives along the `n` coordinates."""
    f = jnp.zeros(())
    g = jnp.zeros_like(theta)
    info = jnp.zeros((theta.size, theta.size), theta.dtype)
    for i, y in enumerate(problem.measured):

        def innovations(th, i=i, y=y):
            _, kf = problem.filters(th, runs=(i,))[0]
            nu = steady_innovations(kf, y)
            factor = kf.innovation_factor
            return (nu, factor @ factor.T), (nu, factor)

        (d_nu, d_cov), (nu, factor) = jax.jacfwd(innovations, has_aux=True)(theta)
        n_t, n_y = nu.shape
        used = (jnp.arange(n_t) >= problem.skips[i]).astype(nu.dtype)
        n_used = jnp.sum(used)
        # Standardised: e = L⁻¹ν, E_i = L⁻¹∂_iν, M_i = L⁻¹ ∂_iS L⁻ᵀ.
        e = jsl.solve_triangular(factor, nu.T, lower=True).T * used[:, None]
        big_e = jnp.einsum("jl,kli->kji", jnp.linalg.inv(factor), d_nu) * used[:, None, None]
        m = jsl.solve_triangular(factor, d_cov.reshape(n_y, -1), lower=True).reshape(d_cov.shape)
        m = jsl.solve_triangular(factor, jnp.moveaxis(m, 0, 1).reshape(n_y, -1), lower=True)
        m = jnp.moveaxis(m.reshape(d_cov.shape), 0, 1)  # (n_y, n_y, n), L⁻¹ dS L⁻ᵀ
        scatter = e.T @ e
        log_det = jnp.sum(jnp.log(jnp.diagonal(factor))) + 0.5 * n_y * math.log(2.0 * math.pi)
        f = f + 0.5 * jnp.sum(e**2) + n_used * log_det
        g = g + (jnp.einsum("kj,kji->i", e, big_e)
                 + 0.5 * n_used * jnp.einsum("jji->i", m)
                 - 0.5 * jnp.einsum("jl,jli->i", scatter, m))  # fmt: skip
        flat = big_e.reshape(-1, theta.size)
        info = info + flat.T @ flat + 0.5 * n_used * jnp.einsum("jli,jlm->im", m, m)
    return f, g, 0.5 * (info + info.T)


def _fisher_scoring(problem: RoadFreeProblem, theta0, *, max_steps, tolerance, progress):
    """Maximum likelihood by Fisher scoring with Levenberg–Marquardt damping: the step
    `δ = −(I + λ diag I)⁻¹ g` (`_scoring_terms`), accepted where the likelihood gains at
    least a small part of what the quadratic model predicts, `λ` adapted as in Nielsen
    (1999). Scoring converges in a handful of steps where BFGS needs a hundred (its first
    steps know nothing of the curvatures, which differ by orders of magnitude between
    stiffnesses, dampings and noise variances). Stops when the step is below `tolerance`
    standard errors: the next scoring step `δ = −I⁻¹ g` from the accepted point (with
    `I⁻¹` the covariance of the estimate, `δᵀ I δ = gᵀ I⁻¹ g`). Returns `(θ, history, n,
    converged, reason, code)`, the history the mean negative log-likelihood per measured
    value, `code` a `RESULTS`."""
    n_values = float(problem.n_values)
    theta = jnp.asarray(theta0)
    f, g, info = (np.asarray(x) for x in _scoring_terms(theta, problem))
    if not (np.isfinite(f) and np.all(np.isfinite(g)) and np.all(np.isfinite(info))):
        raise ValueError("the likelihood is not finite at the start values")
    history = [float(f) / n_values]
    damping, growth = 1e-3, 2.0
    reason, converged, n = "maximum number of steps reached", False, 0
    code = RESULTS.max_steps_reached
    for n in range(1, max_steps + 1):
        scale = np.maximum(np.diag(info), 1e-12 * np.max(np.diag(info)))
        step = -np.linalg.solve(info + damping * np.diag(scale), g)
        predicted = -(g @ step + 0.5 * step @ info @ step)
        trial = theta + jnp.asarray(step)
        f_new, g_new, info_new = (np.asarray(x) for x in _scoring_terms(trial, problem))
        ratio = (f - f_new) / predicted if predicted > 0 else -1.0
        finite = np.isfinite(f_new) and np.all(np.isfinite(g_new)) and np.all(np.isfinite(info_new))
        if finite and ratio > 1e-4:
            theta, f, g, info = trial, f_new, g_new, info_new
            damping *= max(1.0 / 3.0, 1.0 - (2.0 * ratio - 1.0) ** 3)
            growth = 2.0
            history.append(float(f) / n_values)
            if progress is not None:
                progress(n, history[-1])
            if float(g @ np.linalg.lstsq(info, g, rcond=None)[0]) <= tolerance**2:
                reason, converged = "converged (the step is below the estimate's precision)", True
                code = RESULTS.successful
                break
        else:
            damping *= growth
            growth *= 2.0
            history.append(history[-1])
            if progress is not None:
                progress(n, history[-1])
            if damping > 1e16:
                reason, code = "failed: no step improves the likelihood", RESULTS.stalled
                break
    return theta, history, n, converged, reason, code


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


def road_free_problem(
    model,
    runs: Sequence[RideRun],
    *,
    free,
    warmup: float | Sequence[float] | None = None,
    road_band: tuple[float, float | None] = BAND,
) -> tuple[RoadFreeProblem, list[str]]:
    """The likelihood of road-free runs (`RoadFreeProblem`) with its start `θ = 0` fixing the
    filters' warm-up and the Riccati solver's doublings, and the names of the noise
    variances' channels (θ's last block), after checking the model, the band and the runs."""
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
    for i, ((system, kf), run) in enumerate(zip(_filters(theta0, probe), runs)):
        n_t = run.measured.shape[0]
        if warmups[i] is None:
            skip = warmup_samples(kf, n_t, _WARMUP_TOLERANCE, stationary_covariance(system))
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

    return problem, noise_names


def fit_without_road(
    model,
    runs: Sequence[RideRun],
    *,
    free,
    warmup: float | Sequence[float] | None = None,
    road_band: tuple[float, float | None] = BAND,
    max_steps: int = 100,
    tolerance: float = 1e-2,
    progress=None,
):
    """The maximum-likelihood fit of [`bgjax.fit`][] for runs without a road (module
    docstring); `fit` calls it. Returns `(FitResult fields as a dict)`."""
    problem, noise_names = road_free_problem(model, runs, free=free, warmup=warmup,
                                             road_band=road_band)  # fmt: skip
    space, dts, speeds = problem.space, problem.dts, problem.speeds
    skips = [int(k) for k in np.asarray(problem.skips)]
    theta0 = jnp.zeros(problem.n_theta)
    theta, history, n, converged, reason, code = _fisher_scoring(
        problem, theta0, max_steps=max_steps, tolerance=tolerance, progress=progress)  # fmt: skip

    hessian = np.asarray(_observed_information(theta, problem))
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
        result=code,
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
