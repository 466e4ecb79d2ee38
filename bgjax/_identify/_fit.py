"""`fit`: suspension parameters from measured ride data, with honest uncertainty.

The loss is a weighted least squares over the measured channels of one or more runs, each
channel normalised by its own scale (its RMS), optionally restricted to a frequency band.
Gradients flow through the closed model and the simulation — and, for geometry parameters,
through the suspension's Kinematic Constraint Matrix — so stiffness, damping, link lengths and
angles are fitted together.

What is assumed about the start of each run:

- by default nothing: for the linear models (`QuarterCar`, `HalfCar`, `FullCar`) each run's
  initial state is estimated, eliminated exactly at every iteration by variable projection
  (see `_residuals`); for the nonlinear-geometry half car, whose outputs are not linear in
  the initial state, the first `warmup` seconds (by default the time the slowest mode of its
  linearisation takes to decay to 1 %) are left out of the loss instead;
- `initial_state="equilibrium"`: each run starts in static equilibrium on the road;
- a given state per run.

Uncertainty is the sandwich covariance at the optimum, by default robust to coloured and
cross-correlated residuals (Newey–West, see `_uncertainty`), or the classical Gauss–Newton
`s² (JᵀJ)⁻¹`; 95 % intervals are `p ± 1.96 σ`. Each channel's residual whiteness (lag-1
autocorrelation, Ljung–Box) is reported. Identifiability comes from the singular value
decomposition of the Jacobian with respect to log-parameters: a (near) zero singular value
means the data fix only a combination of the parameters, `Π p_i^{v_i}`, not each of them, and
that combination is reported instead of arbitrary numbers.
"""

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._models import AbstractVehicle, LinearRideModel, NonlinearHalfCar
from .._parameters import ParameterSpace
from .._programs import stored_eval_shape, stored_jit
from .._results import RESULTS, from_optimistix
from .._simulate import linear_model_of
from ._data import RideRun
from ._residuals import (
    FitProblem,
    check_simulate_options,
    evaluate_concrete,
    forward_mode_adjoint,
    least_squares_objective,
    minimiser_loss,
    residual_blocks,
)
from ._uncertainty import WHITENESS_LEVEL, covariance as _covariance, whiteness as _whiteness

__all__ = ["FitResult", "IdentifiabilityWarning", "fit"]

_Z95 = 1.959963984540054
# The nonlinear-geometry half car's default warm-up: the slowest mode decays to this fraction.
_WARMUP_DECAY = 0.01
# Standard errors this many times wider with the initial states unknown than known: the run is
# too short to tell its initial transient from the parameters.
_TRANSIENT_WIDENING = 10.0


class IdentifiabilityWarning(UserWarning):
    """The data cannot separate some parameters; the result names the combination they fix."""


@dataclass(frozen=True)
class FitResult:
    """The outcome of [`bgjax.fit`][].

    - `model`: the vehicle with the fitted parameters.
    - `labels`, `start`, `estimate`, `std`, `lower`, `upper`: per scalar parameter, the start,
      the estimate, its standard error and the 95 % interval.
    - `covariance`, `correlation`: in physical units, by `covariance_method` (`"hac"`:
      robust to coloured residuals; `"classical"`: white residuals); `classical_std` the
      white-residual standard errors beside the robust ones.
    - `residuals`: the normalised residual vector at the optimum (initial states projected
      out); `loss` = ½‖r‖².
    - `history`: the loss after each iteration; `n_steps`; `converged`; `result`, a
      [`bgjax.RESULTS`][] code for programs, and `reason`, the sentence for people.
    - `unidentifiable`: the parameter combinations the data cannot separate, as strings such
      as `"r1^1 · r4^-1"` (a product of powers that stays constant along the weak direction).
    - `initial_states`: per run, the state `x = [q, q̇]` (`state_names`) the fitted model
      starts from: estimated, given or the static equilibrium (`None` for the nonlinear-geometry
      half car's equilibrium, which its simulation solves); `initial_state_method` per run
      (`"estimate"`, `"equilibrium"`, `"given"`); `warmup` per run, the seconds left out of
      the loss.
    - `whiteness`: per run, per channel, the residuals' lag-1 autocorrelation and Ljung–Box
      test (`{"lag1_autocorrelation", "ljung_box_q", "ljung_box_lags", "ljung_box_p"}`).
    - `channels`, `weights`, `band`: what the loss was made of, per run.
    - `road`: `"measured"`, or `"estimated"` for runs without a road (`road_input: "none"`),
      fitted by maximum likelihood with the road latent. Then also: `road_estimates`, per run
      a [`bgjax.RoadEstimateResult`][] (the smoothed road under each wheel with its band, the
      roughness `G_d(n0)` with its interval, the road class, the IRI); `noise_std`, per
      channel the sensor noise's standard deviation with its 95 % interval; `log_likelihood`;
      `predictions`, per run the filter's one-step prediction of each sample; `residuals`
      are then the standardised innovations, `loss` the mean negative log-likelihood per
      measured value, and `covariance_method` `"observed information"`.
    """

    model: object
    labels: tuple[str, ...]
    start: np.ndarray
    estimate: np.ndarray
    std: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    covariance: np.ndarray
    correlation: np.ndarray
    residuals: np.ndarray
    loss: float
    history: list[float]
    n_steps: int
    converged: bool
    reason: str
    result: RESULTS
    unidentifiable: list[str] = field(default_factory=list)
    starts_tried: int = 1
    classical_std: np.ndarray | None = None
    covariance_method: str = "classical"
    initial_states: tuple = ()
    initial_state_method: tuple[str, ...] = ()
    state_names: tuple[str, ...] = ()
    warmup: tuple[float, ...] = ()
    whiteness: tuple[dict, ...] = ()
    run_names: tuple[str, ...] = ()
    channels: tuple[tuple[str, ...], ...] = ()
    weights: dict = field(default_factory=dict)
    band: tuple[float, float] | None = None
    road: str = "measured"
    road_estimates: tuple = ()
    noise_std: dict = field(default_factory=dict)
    log_likelihood: float | None = None
    predictions: tuple = ()

    def intervals(
        self, level: float = 0.95, *, simultaneous: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """`(lower, upper)` normal-approximation intervals at `level`; with `simultaneous`, the
        Bonferroni intervals that cover *all* parameters together with probability ≥ `level`
        (per-parameter 95 % intervals of 8 parameters cover all 8 only with ≈ 0.95⁸ = 0.66)."""
        if not 0.0 < level < 1.0:
            raise ValueError(f"level must be in (0, 1), got {level}")
        tail = (1.0 - level) / (2 * len(self.labels) if simultaneous else 2)
        z = float(jax.scipy.special.ndtri(1.0 - tail))
        return self.estimate - z * self.std, self.estimate + z * self.std

    def simulate(self, runs: RideRun | Sequence[RideRun]) -> list:
        """The fitted model's channels of each run (the runs of the fit, in their order), each
        from the run's initial state as the fit found it, as arrays `(n_times, n_channels)`:
        what the measurements are compared with."""
        from .._simulate import simulate

        runs = [runs] if isinstance(runs, RideRun) else list(runs)
        if len(runs) != len(self.run_names):
            raise ValueError(f"the fit had {len(self.run_names)} runs, got {len(runs)}")
        if self.road == "estimated":
            # Without a measured road: on the smoothed road, from the smoothed first state.
            roads = [e.wheel_inputs for e in self.road_estimates]
        else:
            roads = [r.road for r in runs]
        return [
            simulate(self.model, road, outputs=r.channels, initial_state=x0).outputs
            for r, road, x0 in zip(runs, roads, self.initial_states)
        ]

    def table(self) -> list[dict]:
        """Rows `parameter, start, estimate, lower, upper` for reports."""
        return [
            dict(parameter=n, start=s, estimate=e, lower=lo, upper=hi)
            for n, s, e, lo, hi in zip(
                self.labels, self.start, self.estimate, self.lower, self.upper
            )
        ]


def _check_runs(model, runs: Sequence[RideRun]):
    if not isinstance(model, AbstractVehicle) or isinstance(model, LinearRideModel):
        raise TypeError(
            "fit needs a bgjax vehicle (QuarterCar, HalfCar, FullCar or NonlinearHalfCar), got "
            f"{type(model).__name__}"
        )
    if isinstance(runs, RideRun):
        runs = [runs]
    runs = list(runs)
    if not runs:
        raise ValueError("fit needs at least one run of data")
    names = model.output_names
    n_wheels = len(model.road_inputs)
    for r in runs:
        if r.road.n_wheels != n_wheels:
            raise ValueError(
                f"run {r.name!r}: its road has {r.road.n_wheels} wheels {r.road.wheel_names}, "
                f"but {type(model).__name__} has {n_wheels} road inputs: ride data of another "
                "vehicle layout"
            )
        unknown = [c for c in r.channels if c not in names]
        if unknown:
            raise ValueError(
                f"run {r.name!r}: channels {unknown} are not outputs of "
                f"{type(model).__name__}; its outputs are {names}"
            )
    return runs


def _band_matrix(n, dt, band):
    freqs = np.fft.rfftfreq(n, dt)
    keep = np.nonzero((freqs >= band[0]) & (freqs <= band[1]))[0]
    if keep.size == 0:
        raise ValueError(f"no frequency of the record lies in the band {band} Hz")
    return keep


def _objective(solver, problem: FitProblem, at=None):
    """The function the optimistix solver sees, `fn(θ, args) -> (value, None)`: the
    residuals for a least-squares solver, ½‖r‖² for a minimiser (reverse mode through the
    simulation, traced in the minimiser's step).

    `at = (r, J)`: the residuals and their Jacobian already evaluated at the point where the
    solver evaluates next (see `_evaluates_ahead`), given as the value and linearisation of
    `fn` there. The step is then a program without the simulation and without a host
    callback, which the program store can keep."""
    if at is not None:
        r_at, jac_at = at

        @jax.custom_jvp
        def evaluated(theta):
            return r_at

        @evaluated.defjvp
        def evaluated_jvp(primals, tangents):
            return r_at, jac_at @ tangents[0]

        return lambda theta, args: (evaluated(theta), None)
    if isinstance(solver, optx.AbstractLeastSquaresSolver):
        residuals = least_squares_objective(problem)
        return lambda theta, args: (residuals(theta), None)
    return lambda theta, args: (minimiser_loss(theta, problem), None)


def _evaluates_ahead(solver) -> bool:
    """Whether the solver's step evaluates the residuals at one point only, the `y_eval` its
    state names before the step (optimistix's Gauss–Newton family: Levenberg–Marquardt,
    dogleg, Gauss–Newton), so they can be evaluated before the step, outside its program."""
    return isinstance(solver, optx.AbstractGaussNewton)


def _check_modules(tree) -> None:
    """Run the `__check_init__` of every equinox module in `tree` (which `eqx.tree_at`
    bypasses): start values set by `starts` get the models' own clear errors."""
    if isinstance(tree, eqx.Module):
        for cls in type(tree).__mro__:
            check = cls.__dict__.get("__check_init__")
            if check is not None:
                check(tree)
        for name in getattr(tree, "__dataclass_fields__", {}):
            _check_modules(getattr(tree, name, None))
    elif isinstance(tree, list | tuple):
        for item in tree:
            _check_modules(item)


def fit(
    model,
    runs: RideRun | Sequence[RideRun],
    *,
    free: Sequence[str] | Mapping[str, tuple[float, float] | None],
    initial_state="estimate",
    warmup: float | Sequence[float] | None = None,
    weights: Mapping[str, float] | None = None,
    band: tuple[float, float] | None = None,
    road_band: tuple[float, float | None] | None = None,
    covariance: str = "hac",
    solver: optx.AbstractLeastSquaresSolver | optx.AbstractMinimiser | None = None,
    starts: Sequence[Mapping[str, object]] | None = None,
    n_starts: int = 1,
    spread: float = 0.4,
    key: jax.Array | None = None,
    max_steps: int | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    identifiability_threshold: float = 1e-6,
    simulate_options: Mapping | None = None,
    progress=None,
) -> FitResult:
    """Fit a vehicle's free parameters to measured runs.

    **Arguments:**

    - `model`: the vehicle with the start values of its parameters (`QuarterCar`, `HalfCar`,
      `FullCar`, geometry modules included, or `NonlinearHalfCar`).
    - `runs`: one or more [`bgjax.RideRun`][]s; all are fitted at once.
    - `free`: parameter paths (`"k_s"`, `"alpha"`, `"suspensions[0].geometry.r4"`), or a
      mapping path → `(lo, hi)` bounds (or `None`). Positive parameters are fitted in log space.
    - `initial_state`: what each run starts from. `"estimate"` (default): unknown, one state
      per run; the linear models eliminate it exactly at every iteration (variable projection)
      and report it, the nonlinear-geometry half car leaves a `warmup` out of the loss
      instead. `"equilibrium"`: static equilibrium on the road at `t = 0` (a run that begins
      at rest on a flat road). An array `x0 = [q, q̇]`: given, for every run; or a sequence
      with one of these per run.
    - `warmup`: seconds at the start of each run (one value, or one per run) left out of the
      loss. Default: none, except for the nonlinear-geometry half car with
      `initial_state="estimate"`, where it is the time its linearisation's slowest mode
      takes to decay to 1 %.
    - `weights`: optional per-channel weight on top of the normalisation by the channel's RMS.
    - `band`: optional `(f_lo, f_hi)` [Hz]: fit the residual spectrum in this band only.
    - `road_band`: for runs without a road only, the latent road's band `(n_lo, n_hi)`
      [cycles/m], `n_hi` may be `None`. Default `(0.011, None)`: ISO 8608's white slope above
      0.011 cycles/m, up to what the sampling resolves (real roads); give an upper edge for
      roads synthesised in a band (`iso8608_profile`'s 2.83 cycles/m) and sampled finer.
    - `covariance`: `"hac"` (default): intervals robust to coloured and cross-correlated
      residuals (a sandwich with a Newey–West long-run covariance, bandwidth from the data;
      per frequency bin for band-limited fits); `"classical"`: `s² (JᵀJ)⁻¹`, right only for
      white residuals.
    - `solver`: an optimistix least-squares solver (default `LevenbergMarquardt`), or a
      minimiser such as `optx.OptaxMinimiser(optax.adam(...), ...)` or `optx.BFGS` for larger
      parameter vectors (it minimises ½‖r‖²).
    - `starts`, `n_starts`, `spread`, `key`: multi-start. Explicit start values (mappings
      path → value), or `n_starts` random starts at `p·exp(U(−spread, spread))` around the
      model's values; all starts are solved at once with `vmap` and the best one is kept.
    - `max_steps`, `rtol`, `atol`: the solver's limit (default 100) and tolerances. Runs
      without a road are fitted by Fisher scoring, which stops when its next step would be
      below a hundredth of the estimates' standard errors; `rtol`, `atol` do not apply there.
    - `identifiability_threshold`: relative singular value of the log-parameter Jacobian below
      which a direction counts as not identifiable.
    - `simulate_options`: passed to [`bgjax.simulate`][] (e.g. `method="diffrax"`).
    - `progress`: optional callable `(step, loss)` called after each iteration.

    **Returns:** a [`bgjax.FitResult`][]. An [`IdentifiabilityWarning`][] is issued when the
    data fix only combinations of the free parameters (also when a run is too short to tell
    its initial transient from the parameters), and a `UserWarning` when classical intervals
    rest on residuals that are not white.
    """
    road_free = _road_free_runs(runs)
    if road_free:
        return _fit_without_road(model, runs, free, initial_state, warmup, weights, band,
                                 road_band, covariance, solver, starts, n_starts, max_steps,
                                 rtol, progress)  # fmt: skip
    max_steps = 100 if max_steps is None else max_steps
    if road_band is not None:
        raise ValueError(
            "road_band is the latent road's band of runs without a road; these runs have "
            "their road measured (for a band of the residual spectrum, use band=)"
        )
    runs = _check_runs(model, runs)
    space = ParameterSpace(model, free)
    weights = dict(weights or {})
    options = dict(simulate_options or {})
    options["throw"] = False
    options = forward_mode_adjoint(model, check_simulate_options(model, options))
    if covariance not in ("hac", "classical"):
        raise ValueError(f"covariance must be 'hac' or 'classical', got {covariance!r}")
    problem, methods, given, warmups, skips = _build_problem(
        model, runs, space, weights, options, initial_state, warmup, band
    )

    if solver is None:
        solver = optx.LevenbergMarquardt(rtol=rtol, atol=atol)

    theta_starts = _start_points(model, space, starts, n_starts, spread, key)

    best = theta_starts[0]
    if theta_starts.shape[0] > 1:
        losses = np.asarray(_solve_starts(solver, problem, theta_starts, max_steps))
        losses = np.where(np.isfinite(losses), losses, np.inf)
        best = theta_starts[int(np.argmin(losses))]

    theta, history, n_steps, converged, reason, code, final = _iterate(
        solver,
        problem,
        best,
        max_steps,
        progress,
        lambda theta: _start_failure(model, space, runs, options, theta),
    )
    p_hat, dp_dtheta = (np.asarray(x) for x in _physical(space, theta))
    r = np.asarray(final.residuals)
    # ∂r/∂p from ∂r/∂θ and the (diagonal) reparameterisation dp/dθ.
    jac = np.asarray(final.jacobian) / dp_dtheta
    ranks = [int(k) for k in final.state_ranks]
    cov, corr, unidentifiable, white = _uncertainty(
        problem, final, jac, r, p_hat, dp_dtheta, runs, skips, ranks,
        covariance=covariance, threshold=identifiability_threshold,
    )  # fmt: skip
    labels, std = space.labels, cov.std
    starts_out = tuple(
        None if isinstance(model, NonlinearHalfCar) and given[i] is None else np.asarray(x)
        for i, x in enumerate(final.initial_states)
    )
    model_hat = _apply(space, model, jnp.asarray(p_hat))
    return FitResult(
        model=model_hat,
        labels=labels,
        start=np.asarray(_physical(space, best)[0]),
        estimate=p_hat,
        std=std,
        lower=p_hat - _Z95 * std,
        upper=p_hat + _Z95 * std,
        covariance=cov.matrix,
        correlation=corr,
        residuals=r,
        loss=0.5 * float(r @ r),
        history=history,
        n_steps=n_steps,
        converged=converged,
        reason=reason,
        result=code,
        unidentifiable=unidentifiable,
        starts_tried=int(theta_starts.shape[0]),
        classical_std=cov.classical_std,
        covariance_method=covariance,
        initial_states=starts_out,
        initial_state_method=tuple(
            "estimate (warm-up left out)" if m == "estimate" and not e else m
            for m, e in zip(methods, problem.estimate_initial)
        ),
        state_names=_state_names(model),
        warmup=tuple(float(w) for w in warmups),
        whiteness=tuple(white),
        run_names=tuple(r.name for r in runs),
        channels=tuple(r.channels for r in runs),
        weights={c: float(weights.get(c, 1.0)) for r in runs for c in r.channels},
        band=None if band is None else (float(band[0]), float(band[1])),
    )


def _build_problem(model, runs, space, weights, options, initial_state, warmup, band):
    """The fit as a pure function of θ: initial states, warm-ups, channel scales and bands
    per run. **Returns** `(problem, methods, given, warmups, skips)`."""
    methods, given = _initial_state_spec(model, runs, initial_state)
    warmups = _warmups(model, runs, warmup, methods)
    skips = []
    for r, w in zip(runs, warmups):
        n_t = r.measured.shape[0]
        skip = int(math.ceil(w / float(r.ts[1] - r.ts[0]) - 1e-9))
        if n_t - skip < 10:
            duration = (n_t - 1) * float(r.ts[1] - r.ts[0])
            if skip == 0:
                raise ValueError(f"run {r.name!r} has {n_t} samples; a fit needs at least 10")
            why = (
                ""
                if warmup is not None
                else " (the nonlinear-geometry half car's default "
                "with initial_state='estimate': the time its slowest mode takes to decay "
                "to 1 %)"
            )
            raise ValueError(
                f"run {r.name!r} lasts {duration:g} s, and a warm-up of {w:g} s{why} leaves "
                f"{max(n_t - skip, 0)} of its {n_t} samples in the loss. Pass "
                "initial_state='equilibrium' if the run starts at rest on the road, or a "
                "shorter warmup."
            )
        skips.append(skip)

    # Per-channel scale (RMS of the measurement after the warm-up) and weight.
    scales = []
    for r, skip in zip(runs, skips):
        used = np.asarray(r.measured)[skip:]
        rms = np.sqrt(np.mean(used**2, axis=0))
        if np.any(rms == 0):
            zero = [c for c, v in zip(r.channels, rms) if v == 0]
            raise ValueError(f"run {r.name!r}: channels {zero} are identically zero")
        w = np.array([weights.get(c, 1.0) for c in r.channels])
        scales.append(jnp.asarray(w / (rms * np.sqrt(used.shape[0]))))
    bands = [None] * len(runs)
    if band is not None:
        bands = [tuple(int(i) for i in _band_matrix(r.measured.shape[0] - skip,
                                                    float(r.ts[1] - r.ts[0]), band))
                 for r, skip in zip(runs, skips)]  # fmt: skip
    problem = FitProblem(
        model=model, space=space, roads=tuple(r.road for r in runs),
        measured=tuple(r.measured for r in runs), scales=tuple(scales),
        initial_states=tuple(given), options=options,
        channels=tuple(r.channels for r in runs), bands=tuple(bands),
        estimate_initial=tuple(m == "estimate" and not isinstance(model, NonlinearHalfCar)
                               for m in methods),
        skips=tuple(skips),
    )  # fmt: skip
    return problem, methods, given, warmups, skips


def _start_points(model, space, starts, n_starts, spread, key) -> jax.Array:
    """The starts in θ, `(n, P)`: the model's own values (or the user's `starts`, each
    checked), then `n_starts − 1` random ones around them."""
    p0 = space.initial_physical()
    # θ of the model's own values: 0 for log and linear transforms, the logit for bounded ones.
    theta_starts = [np.asarray(_to_theta(space, p0))]
    if starts is not None:
        theta_starts = []
        for s in starts:
            trial = _with_values(space.apply(model, jnp.asarray(p0)), space, s)
            # The model's own checks on the start values (tree_at bypasses them), then the
            # transforms' ranges: a bad start is a clear error naming the parameter.
            _check_modules(trial)
            values = ParameterSpace(trial, [q.path for q in space.parameters])
            theta = np.asarray(_to_theta(space, values.initial_physical()))
            _check_start_range(space, values.initial_physical(), theta)
            theta_starts.append(theta)
    if n_starts > 1:
        key = jax.random.key(0) if key is None else key
        u = jax.random.uniform(key, (n_starts - 1, space.size), minval=-spread, maxval=spread)
        extra = np.asarray(p0)[None, :] * np.exp(np.asarray(u))
        # Random starts stay inside the bounds of bounded parameters.
        lo, hi = _bounds_arrays(space)
        margin = np.where(np.isfinite(hi - lo), 0.01 * (hi - lo), 0.0)
        extra = np.clip(extra, (lo + margin)[None, :], (hi - margin)[None, :])
        extra_theta = jax.vmap(lambda p: _to_theta(space, p))(jnp.asarray(extra))
        theta_starts += list(np.asarray(extra_theta))
    theta_starts = jnp.asarray(np.stack(theta_starts))
    return theta_starts


def _uncertainty(problem, final, jac, r, p_hat, dp_dtheta, runs, skips, ranks, *,
                 covariance, threshold):  # fmt: skip
    """The covariance at the optimum, the combinations the data cannot separate, and each
    channel's residual whiteness, with the warnings they call for (at the caller of `fit`).
    **Returns** `(cov, correlation, unidentifiable, whiteness)`."""
    cov = _covariance(
        jac,
        r,
        p_hat,
        residual_blocks(problem),
        method=covariance,
        n_nuisance=sum(ranks),
        threshold=threshold,
    )
    labels = problem.space.labels
    std = cov.std
    unidentifiable = [_combination(cov.vt[i], labels) for i in np.nonzero(cov.weak)[0]]
    confounded = []
    if any(problem.estimate_initial):
        # How much wider the intervals are for not knowing the initial states: the same
        # Gauss–Newton information with and without the projection, per parameter.
        log_scale = np.where(p_hat != 0, np.abs(p_hat), 1.0)
        raw = np.asarray(final.raw_jacobian) / dp_dtheta * log_scale
        projected = jac * log_scale
        raw_var = np.diag(np.linalg.pinv(raw.T @ raw))
        proj_var = np.diag(np.linalg.pinv(projected.T @ projected))
        with np.errstate(invalid="ignore", divide="ignore"):
            widening = np.sqrt(proj_var / raw_var)
        confounded = [
            f"{labels[i]} ({widening[i]:.0f}×)"
            for i in range(len(labels))
            if not np.isfinite(std[i]) or widening[i] > _TRANSIENT_WIDENING
        ]
    if unidentifiable:
        message = (
            "the data cannot separate these parameters; only the combination(s) "
            f"{unidentifiable} are identified. Fix all but one of them, or add data "
            "that excites them differently."
        )
        if confounded:
            message += (
                " With the initial states estimated, the runs may be too short to "
                "separate the initial transient from the parameters."
            )
        warnings.warn(message, IdentifiabilityWarning, stacklevel=3)
    elif confounded:
        warnings.warn(
            "the runs are too short to separate the initial transient from the parameters: "
            "with the initial states unknown, the standard errors of "
            f"{confounded} are more than {_TRANSIENT_WIDENING:g} times those with known "
            "initial states. Give longer runs, or pass initial_state='equilibrium' (or the "
            "states) if they are known.",
            IdentifiabilityWarning,
            stacklevel=3,
        )
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov.matrix / np.outer(std, std)

    white = []
    for run, err, skip in zip(runs, final.errors, skips):
        err = np.asarray(err)[skip:]
        white.append({c: _whiteness(err[:, j]) for j, c in enumerate(run.channels)})
    coloured = sorted(
        {
            f"{run.name}:{c}"
            for run, w in zip(runs, white)
            for c, v in w.items()
            if v["ljung_box_p"] < WHITENESS_LEVEL
        }
    )
    if covariance == "classical" and coloured:
        warnings.warn(
            f"classical intervals assume white residuals, but the residuals of {coloured} are "
            f"not white (Ljung–Box p < {WHITENESS_LEVEL}); the intervals are likely too "
            "narrow. Use covariance='hac'.",
            UserWarning,
            stacklevel=3,
        )
    return cov, corr, unidentifiable, white


def _road_free_runs(runs) -> bool:
    """Whether the runs have no measured road (all of them; a mix is an error)."""
    runs = [runs] if isinstance(runs, RideRun) else list(runs)
    without = [getattr(r, "road", None) is None for r in runs if isinstance(r, RideRun)]
    if any(without) and not all(without):
        names = [r.name for r, w in zip(runs, without) if w]
        raise ValueError(
            f"runs {names} have no road and the others do: fit runs with a measured road and "
            "runs without one separately"
        )
    return bool(without) and all(without)


def _fit_without_road(
    model, runs, free, initial_state, warmup, weights, band, road_band, covariance, solver,
    starts, n_starts, max_steps, rtol, progress,
) -> FitResult:  # fmt: skip
    """`fit` for runs without a road: maximum likelihood with the road latent
    (`_road_free_fit`). Options of the least-squares route that have no meaning here are
    refused rather than ignored."""
    from ._road_free_fit import fit_without_road

    runs = [runs] if isinstance(runs, RideRun) else list(runs)
    refused = {
        "initial_state": not (isinstance(initial_state, str) and initial_state == "estimate"),
        "weights": bool(weights),
        "band": band is not None,
        "covariance": covariance != "hac",
        "solver": solver is not None,
        "starts": starts is not None or n_starts != 1,
    }
    bad = [name for name, given in refused.items() if given]
    if bad:
        raise ValueError(
            f"{', '.join(bad)}: not available for runs without a road, which are fitted by "
            "maximum likelihood with the road estimated (the initial state from the filter's "
            "stationary prior, the intervals from the observed information)"
        )
    options = {} if road_band is None else {"road_band": road_band}
    max_steps = 100 if max_steps is None else max_steps
    fields = fit_without_road(model, runs, free=free, warmup=warmup, max_steps=max_steps,
                              progress=progress, **options)  # fmt: skip
    return FitResult(**fields, state_names=_state_names(model))


def _state_names(model) -> tuple[str, ...]:
    if isinstance(model, NonlinearHalfCar):
        coordinates = model.coordinates
    else:
        coordinates = stored_eval_shape(linear_model_of, model).coordinates
    return tuple(coordinates) + tuple(f"{q}_dot" for q in coordinates)


def _initial_state_spec(model, runs, initial_state):
    """Per run, `(method, given x0 or None)` from `fit`'s `initial_state` argument."""
    names = _state_names(model)
    n = len(names)

    def one(spec, run):
        if isinstance(spec, str):
            if spec not in ("estimate", "equilibrium"):
                raise ValueError(
                    f"initial_state must be 'estimate', 'equilibrium' or a state "
                    f"array, got {spec!r}"
                )
            return spec, None
        x0 = np.asarray(spec, dtype=float)
        if x0.shape != (n,):
            raise ValueError(
                f"run {run.name!r}: a given initial state must have shape ({n},), "
                f"the states {names}; got shape {x0.shape}"
            )
        if not np.all(np.isfinite(x0)):
            raise ValueError(f"run {run.name!r}: the given initial state is not finite")
        return "given", jnp.asarray(x0)

    per_run = (
        isinstance(initial_state, list | tuple)
        and len(initial_state) == len(runs)
        and (all(isinstance(s, str) or np.ndim(s) == 1 for s in initial_state))
    )
    if isinstance(initial_state, np.ndarray | jax.Array) and np.ndim(initial_state) == 2:
        per_run = True
    specs = list(initial_state) if per_run else [initial_state] * len(runs)
    if len(specs) != len(runs):
        raise ValueError(f"initial_state has {len(specs)} entries for {len(runs)} runs")
    out = [one(s, r) for s, r in zip(specs, runs)]
    return [m for m, _ in out], [g for _, g in out]


def _warmups(model, runs, warmup, methods) -> list[float]:
    """Per run, the seconds left out of the loss."""
    if warmup is None:
        if isinstance(model, NonlinearHalfCar) and "estimate" in methods:
            default = _decay_time(model)
            return [default if m == "estimate" else 0.0 for m in methods]
        return [0.0] * len(runs)
    values = (
        list(warmup) if isinstance(warmup, list | tuple | np.ndarray) else ([warmup] * len(runs))
    )
    if len(values) != len(runs):
        raise ValueError(f"warmup has {len(values)} values for {len(runs)} runs")
    values = [float(v) for v in values]
    if any(not (math.isfinite(v) and v >= 0) for v in values):
        raise ValueError(f"warmup must be non-negative seconds, got {values}")
    return values


def _decay_time(model: NonlinearHalfCar) -> float:
    """Seconds for the slowest mode of the model's linearisation to decay to 1 %."""
    a, _ = model.tangent_state_space()
    rate = float(np.min(-np.linalg.eigvals(np.asarray(a)).real))
    if not rate > 0:
        raise ValueError(
            "the start model's linearisation is not damped (an eigenvalue with "
            "non-negative real part): give warmup explicitly"
        )
    return math.log(1.0 / _WARMUP_DECAY) / rate


def _with_values(model, space, values: Mapping[str, object]):
    unknown = [k for k in values if k not in [p.path for p in space.parameters]]
    if unknown:
        raise ValueError(f"start values for {unknown}, which are not free parameters")
    from .._parameters import resolve_path

    for path, v in values.items():
        getter = resolve_path(path)
        old = np.asarray(getter(model))
        new = jnp.broadcast_to(jnp.asarray(v, dtype=float), old.shape)
        model = eqx.tree_at(getter, model, new)
    return model


def _bounds_arrays(space: ParameterSpace) -> tuple[np.ndarray, np.ndarray]:
    """Per scalar parameter `(lo, hi)`, infinite where a parameter has no bounds."""
    lo, hi = [], []
    for p, n in zip(space.parameters, space.sizes):
        b = p.bounds if p.bounds is not None else (-np.inf, np.inf)
        lo += [b[0]] * n
        hi += [b[1]] * n
    return np.array(lo, dtype=float), np.array(hi, dtype=float)


def _check_start_range(space: ParameterSpace, physical, theta) -> None:
    """A start value outside its transform's range (bounds, or ≤ 0 for a positive parameter)
    is a clear error naming the parameter."""
    physical = np.asarray(physical)
    for i in np.nonzero(~np.isfinite(np.asarray(theta)))[0]:
        label = space.labels[i]
        p = next(q for q in space.parameters if label.split("[")[0] == q.path)
        need = p.transform.requirement
        raise ValueError(f"start value of {label!r} ({physical[i]}) must be {need}")


def _start_failure(model, space, runs, options, theta) -> str:
    """The message for a start point whose simulation fails: the parameters, and for the
    nonlinear-geometry half car the checked simulation's own reason."""
    p = np.asarray(space.to_physical(theta))
    values = ", ".join(f"{n} = {v:.6g}" for n, v in zip(space.labels, p))
    reason = "the solver failed or the outputs are not finite"
    if isinstance(model, NonlinearHalfCar):
        from .._simulate._nonlinear import simulate_nonlinear

        vehicle = space.apply(model, jnp.asarray(p))
        opts = {k: v for k, v in options.items() if k != "throw"}
        for r in runs:
            try:
                simulate_nonlinear(vehicle, r.road, throw=True, **opts).outputs.block_until_ready()
            except Exception as e:  # the checked simulation's own message
                reason = _error_message(e)
                break
    return (
        f"the simulation fails at the start values ({values}): {reason}. Start the fit "
        "from values at which the model can be simulated"
    )


def _error_message(error: Exception) -> str:
    """The message of a (run-time) error, without equinox's stack and debugging advice."""
    lines = str(error).strip().splitlines()
    marker = "EquinoxRuntimeError: "
    for line in lines:
        if marker in line:
            return line.split(marker, 1)[1]
    return lines[0] if lines else type(error).__name__


@stored_jit
def _solve_starts(solver, problem: FitProblem, theta_starts, max_steps):
    """Every start solved at once (`vmap`): the final loss of each."""
    fn = _objective(solver, problem)

    def solve_one(theta0):
        if isinstance(solver, optx.AbstractLeastSquaresSolver):
            sol = optx.least_squares(fn, solver, theta0, has_aux=True, max_steps=max_steps,
                                     throw=False)  # fmt: skip
        else:
            sol = optx.minimise(fn, solver, theta0, has_aux=True, max_steps=max_steps,
                                throw=False)  # fmt: skip
        return _loss_of(sol.value, sol.state, problem)

    return jax.vmap(solve_one)(theta_starts)


_OPTIONS, _TAGS = {}, frozenset()


# The parameter transforms, compiled: run eagerly, each of their operations would compile on
# its own on first use (a few dozen small compilations per fit).
@stored_jit
def _to_theta(space: ParameterSpace, p):
    return space.to_theta(p)


@stored_jit
def _physical(space: ParameterSpace, theta):
    """`(p(θ), dp/dθ)`: each parameter's transform acts on it alone, so one JVP along ones
    gives the (diagonal) Jacobian."""
    return jax.jvp(space.to_physical, (theta,), (jnp.ones_like(theta),))


@stored_jit
def _apply(space: ParameterSpace, model, p):
    return space.apply(model, p)


def _structs(fn, theta):
    return jax.eval_shape(lambda: fn(theta, None))


def _init_state(solver, problem: FitProblem, theta, at=None):
    """The solver's state at θ."""
    fn = _objective(solver, problem, at)
    f_struct, aux_struct = _structs(fn, theta)
    return solver.init(fn, theta, None, _OPTIONS, f_struct, aux_struct, _TAGS)


# Between iterations the solver state travels as its arrays alone. Its static part holds a
# traced function (the Jacobian operator's jaxpr, which optimistix keeps from `init` through
# every step), which no file can hold: each compiled step rebuilds it from the same abstract
# `init`, so every iteration's program can be kept between processes.
def _state_arrays(state) -> list:
    # Strongly typed: the first step's state comes from `_init`, later ones from `_step`, and
    # a weak type on one route only would compile the step twice.
    return [jnp.asarray(x, dtype=x.dtype) for x in jax.tree.leaves(eqx.filter(state, eqx.is_array))]


def _state(solver, problem: FitProblem, theta, arrays, at=None):
    """The solver state whose arrays are `arrays` (from `_state_arrays`)."""
    template = eqx.filter_eval_shape(_init_state, solver, problem, theta, at)
    dynamic, static = eqx.partition(template, lambda x: isinstance(x, jax.ShapeDtypeStruct))
    return eqx.combine(jax.tree.unflatten(jax.tree.structure(dynamic), arrays), static)


def _next_evaluation(state, theta):
    """Where the solver evaluates the residuals in its next step."""
    return jnp.asarray(getattr(state, "y_eval", theta), dtype=theta.dtype)


@stored_jit
def _init(solver, problem: FitProblem, theta, at=None):
    """`(θ, the arrays of the solver's state at θ, where it evaluates next)`. θ comes out of
    the same program as the state, so that the first step's arguments are placed as every
    later step's are (an uncommitted θ beside committed state arrays would compile the step
    once more)."""
    state = _init_state(solver, problem, theta, at)
    return theta, _state_arrays(state), _next_evaluation(state, theta)


def _loss_of(theta, state, problem):
    # The solvers keep the function value at their accepted point; reuse it rather than
    # paying for one more simulation per iteration.
    info = getattr(state, "f_info", None)
    if hasattr(info, "residual"):
        return 0.5 * jnp.sum(info.residual**2)
    if hasattr(info, "f"):
        return info.f
    return minimiser_loss(theta, problem)


@stored_jit
def _step(solver, problem: FitProblem, theta, state_arrays, at=None):
    fn = _objective(solver, problem, at)
    state = _state(solver, problem, theta, state_arrays, at)
    theta, state, _ = solver.step(fn, theta, None, _OPTIONS, state, _TAGS)
    done, result = solver.terminate(fn, theta, None, _OPTIONS, state, _TAGS)
    ok = result == optx.RESULTS.successful
    loss = _loss_of(theta, state, problem)
    return theta, _state_arrays(state), done, result, ok, loss, _next_evaluation(state, theta)


@stored_jit
def _finish(solver, problem: FitProblem, theta, state_arrays, result, at=None):
    fn = _objective(solver, problem, at)
    state = _state(solver, problem, theta, state_arrays, at)
    return solver.postprocess(fn, theta, None, None, _OPTIONS, state, _TAGS, result)[0]


def _iterate(solver, problem, theta0, max_steps, progress, start_failure):
    """Step the solver by hand, recording the loss after each iteration (a Python loop over
    iterations, each one compiled once). A start whose simulation fails raises
    `ValueError(start_failure(θ))`. Returns `(θ, history, n, converged, reason, code,
    evaluation)`, `code` a `RESULTS`, the last the residuals and Jacobian at the optimum.

    For the Gauss–Newton family each iteration evaluates the residuals and their Jacobian
    (one compiled simulation, [`evaluate`][]) where the solver asks for them, then steps; for
    other solvers the step evaluates them itself."""
    theta = theta0
    # Residuals and Jacobian at the start (the same compiled function gives the covariance's
    # Jacobian at the optimum).
    first = evaluate_concrete(problem, theta, True)
    if not bool(first.success):
        raise ValueError(start_failure(theta))
    ahead = _evaluates_ahead(solver)
    at = (first.residuals, first.jacobian) if ahead else None
    theta, state, y_eval = _init(solver, problem, theta, at)
    history = [0.5 * float(np.sum(np.asarray(first.residuals) ** 2))]
    reason, converged, n = "maximum number of steps reached", False, 0
    code = RESULTS.max_steps_reached
    result = optx.RESULTS.successful
    for n in range(1, max_steps + 1):
        if ahead and n > 1:  # the first step evaluates at θ₀, where `first` is
            ev = evaluate_concrete(problem, y_eval, True)
            at = (ev.residuals, ev.jacobian)
        theta, state, done, result, ok, loss, y_eval = _step(solver, problem, theta, state, at)
        history.append(float(loss))
        if progress is not None:
            progress(n, float(loss))
        if not np.isfinite(float(loss)):
            reason = "the loss became non-finite (a simulation failed at these parameters)"
            code = RESULTS.nonfinite
            break
        if bool(done):
            converged = bool(ok)
            reason = (
                "converged (relative and absolute tolerances met)" if converged else str(result)
            )
            code = RESULTS.successful if converged else from_optimistix(result)
            break
    theta = _finish(solver, problem, theta, state, result, at)
    final = evaluate_concrete(problem, theta, True)
    return theta, history, n, bool(converged), reason, code, final


def _combination(v: np.ndarray, labels: Sequence[str]) -> str:
    """Describe a weak direction `v` of the log-parameter Jacobian.

    Along `v` the fit does not change. With two parameters involved, the one combination the data
    do fix is the orthogonal one, `a^{v_b} · b^{−v_a}` (e.g. `l^1 · l_m^-1`, the ratio); with
    more, the weak direction itself is reported as the scaling that leaves the fit unchanged."""
    v = v / v[np.argmax(np.abs(v))]
    support = [i for i, e in enumerate(v) if abs(e) > 1e-3]
    if len(support) == 2:
        a, b = support
        w = np.array([v[b], -v[a]])
        w = w / w[np.argmax(np.abs(w))]
        return f"{labels[a]}^{w[0]:.3g} · {labels[b]}^{w[1]:.3g}"
    if len(support) == 1:
        return f"{labels[support[0]]} (no effect on the measured channels)"
    terms = " · ".join(f"{labels[i]}^{v[i]:.3g}" for i in support)
    return f"any scaling along {terms} (the fit does not change)"
