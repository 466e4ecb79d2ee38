"""`fit`: suspension parameters from measured ride data, with honest uncertainty.

The loss is a weighted least squares over the measured channels of one or more runs, each
channel normalised by its own scale (its RMS), optionally restricted to a frequency band.
Gradients flow through the closed model and the simulation — and, for geometry parameters,
through the suspension's Kinematic Constraint Matrix — so stiffness, damping, link lengths and
angles are fitted together.

Uncertainty is the Gauss–Newton covariance at the optimum, `s² (JᵀJ)⁻¹` with
`s² = ‖r‖² / (N − P)` and `J = ∂r/∂p` in physical units; 95 % intervals are `p ± 1.96 σ`.
Identifiability comes from the singular value decomposition of the Jacobian with respect to
log-parameters: a (near) zero singular value means the data fix only a combination of the
parameters, `Π p_i^{v_i}`, not each of them, and that combination is reported instead of
arbitrary numbers.
"""

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._models import NonlinearHalfCar
from .._simulate import simulate
from .._simulate._nonlinear import simulate_nonlinear
from ._data import RideRun
from ._parameters import ParameterSpace

__all__ = ["FitResult", "IdentifiabilityWarning", "fit"]

_Z95 = 1.959963984540054
# Per-sample residual of a failed simulation; good fits have O(1/sqrt(n)) per sample.
_FAILED_RESIDUAL = 10.0


class IdentifiabilityWarning(UserWarning):
    """The data cannot separate some parameters; the result names the combination they fix."""


@dataclass
class FitResult:
    """The outcome of [`bgjax.fit`][].

    - `model`: the vehicle with the fitted parameters.
    - `labels`, `start`, `estimate`, `std`, `lower`, `upper`: per scalar parameter, the start,
      the estimate, its standard error and the 95 % interval.
    - `covariance`, `correlation`: Gauss–Newton, in physical units.
    - `residuals`: the normalised residual vector at the optimum; `loss` = ½‖r‖².
    - `history`: the loss after each iteration; `n_steps`; `converged` and `reason`.
    - `unidentifiable`: the parameter combinations the data cannot separate, as strings such
      as `"r1^1 · r4^-1"` (a product of powers that stays constant along the weak direction).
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
    unidentifiable: list[str] = field(default_factory=list)
    starts_tried: int = 1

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

    def table(self) -> list[dict]:
        """Rows `parameter, start, estimate, lower, upper` for reports."""
        return [
            dict(parameter=n, start=s, estimate=e, lower=lo, upper=hi)
            for n, s, e, lo, hi in zip(
                self.labels, self.start, self.estimate, self.lower, self.upper
            )
        ]


def _check_runs(model, runs: Sequence[RideRun]):
    if isinstance(runs, RideRun):
        runs = [runs]
    runs = list(runs)
    if not runs:
        raise ValueError("fit needs at least one run of data")
    names = _output_names(model)
    for r in runs:
        unknown = [c for c in r.channels if c not in names]
        if unknown:
            raise ValueError(
                f"run {r.name!r}: channels {unknown} are not outputs of "
                f"{type(model).__name__}; its outputs are {names}"
            )
    return runs


def _output_names(model):
    if not hasattr(model, "linear_model"):
        return model.output_names
    # Abstractly: the names are static, and building the model here would cost a compilation
    # of its own (the parameters' run-time checks come with the first simulation).
    return eqx.filter_eval_shape(lambda m: m.linear_model(), model).output_names


def _band_matrix(n, dt, band):
    freqs = np.fft.rfftfreq(n, dt)
    keep = np.nonzero((freqs >= band[0]) & (freqs <= band[1]))[0]
    if keep.size == 0:
        raise ValueError(f"no frequency of the record lies in the band {band} Hz")
    return keep


# simulate() options that the nonlinear-geometry half car's path takes (fit calls it directly,
# with checks=False, so that invalid trial parameters are failed evaluations, not errors).
_NONLINEAR_OPTIONS = ("forces", "initial_state", "solver", "rtol", "atol", "max_steps",
                      "adjoint", "throw")  # fmt: skip


def _check_simulate_options(model, options: dict) -> dict:
    """The simulate options for the model's simulation path, checked. The nonlinear-geometry
    half car takes [`bgjax.simulate_nonlinear`][]'s options (diffrax only)."""
    if not isinstance(model, NonlinearHalfCar):
        return options
    options = dict(options)
    method = options.pop("method", "auto")
    if method not in ("auto", "diffrax"):
        raise ValueError(f"the nonlinear-geometry half car is simulated with diffrax; "
                         f"simulate_options method={method!r} does not apply")
    options.pop("scan", None)  # simulate() ignores it for this model too
    unknown = sorted(set(options) - set(_NONLINEAR_OPTIONS))
    if unknown:
        raise ValueError(f"simulate_options {unknown} do not apply to the nonlinear-geometry "
                         f"half car; it takes {list(_NONLINEAR_OPTIONS)}")
    return options


def _simulate_channels(vehicle, road, channels, options):
    """`(outputs, success)` of the named channels over the road.

    The nonlinear-geometry half car is simulated with `checks=False`: a trial point whose
    parameters are invalid (a non-positive length, a geometry whose springs cannot carry the
    body) reports `success = False` instead of raising inside the optimiser's loop."""
    if not isinstance(vehicle, NonlinearHalfCar):
        res = simulate(vehicle, road, outputs=channels, **options)
        return res.outputs, res.success
    res = simulate_nonlinear(vehicle, road, checks=False, **options)
    rows = np.array([res.output_names.index(c) for c in channels], dtype=int)
    return res.outputs[:, rows], res.success


class _Problem(eqx.Module):
    """Everything a fit's compiled functions need, as one pytree: arrays (the start vehicle,
    the reference values, the roads, the measurements, the scales) are traced, the rest is
    static. The compiled functions are module-level, so a second fit of the same structure
    (another dataset, other start values) reuses them instead of compiling again."""

    model: object
    space: ParameterSpace
    roads: tuple
    measured: tuple
    scales: tuple
    options: dict
    channels: tuple[tuple[str, ...], ...] = eqx.field(static=True)
    bands: tuple[tuple[int, ...] | None, ...] = eqx.field(static=True)


def _residuals_and_success(theta, problem: _Problem):
    """The normalised residual vector at θ, and whether every run's simulation succeeded."""
    vehicle = problem.space.apply(problem.model, problem.space.to_physical(theta))
    out, success = [], []
    for road, measured, scale, channels, band in zip(
        problem.roads, problem.measured, problem.scales, problem.channels, problem.bands
    ):
        outputs, ok = _simulate_channels(vehicle, road, channels, problem.options)
        err = (outputs - measured) * scale[None, :]
        # A failed simulation (invalid trial parameters, a geometry that cannot assemble
        # along the record, a solver that gave up) gets a large finite residual: the solver
        # rejects the step instead of carrying NaN into the next one.
        failed = ~ok | ~jnp.all(jnp.isfinite(err))
        err = jnp.where(failed, _FAILED_RESIDUAL, jnp.where(jnp.isfinite(err), err, 0.0))
        if band is not None:
            spec = jnp.fft.rfft(err, axis=0)[np.asarray(band)] * np.sqrt(2.0)
            err = jnp.concatenate([spec.real, spec.imag], axis=0)
        out.append(err.reshape(-1))
        success.append(~failed)
    return jnp.concatenate(out), jnp.all(jnp.stack(success))


def _value_and_jacobian(f, theta):
    """`(f(θ), aux, ∂f/∂θ)` of `f(θ) -> (r, aux)` by forward mode, the primal computed once."""

    def with_value(t):
        r, aux = f(t)
        return r, (r, aux)

    jac, (r, aux) = jax.jacfwd(with_value, has_aux=True)(theta)
    return r, aux, jac


@eqx.filter_jit
def _evaluate(problem: _Problem, theta, with_jacobian: bool):
    """`(r, success, J)` at θ (`J = ∂r/∂θ` by forward mode, or `None`): the one compiled
    function that holds the simulation in a least-squares fit."""
    if not with_jacobian:
        r, success = _residuals_and_success(theta, problem)
        return r, success, None
    return _value_and_jacobian(lambda t: _residuals_and_success(t, problem), theta)


def _evaluate_concrete(problem: _Problem, theta, with_jacobian: bool):
    """[`_evaluate`][] on host (numpy) copies of the arrays: the solver's callback and the
    direct calls then present the same types (no weak types) and share one compilation."""
    dynamic, static = eqx.partition(problem, eqx.is_array)
    dynamic = jax.tree.map(np.asarray, dynamic)
    return _evaluate(eqx.combine(dynamic, static), np.asarray(theta), with_jacobian)


def _n_residuals(problem: _Problem) -> int:
    n = 0
    for measured, channels, band in zip(problem.measured, problem.channels, problem.bands):
        n += len(channels) * (measured.shape[0] if band is None else 2 * len(band))
    return n


def _least_squares_residuals(problem: _Problem):
    """`r(θ)` for the least-squares solvers, with a JVP that materialises `J = ∂r/∂θ` once per
    evaluation.

    Least-squares solvers linearise the residuals (`jax.linearize`) and apply the
    linearisation several times per step (the Jacobian's columns, the predicted reduction);
    through a simulation's while loop each application would re-run the simulation. With this
    rule the linearisation is the matrix `J`: one simulation with its tangents per evaluation,
    and `J t` after that. The evaluation itself is a host callback into [`_evaluate`][], so
    the simulation is compiled once, outside the solver's step, instead of once more inside
    it (that halves a fit's compile time)."""
    dynamic, static = eqx.partition(problem, eqx.is_array)
    n_res = _n_residuals(problem)

    def call(theta, with_jacobian):
        def host(dynamic, theta):
            # JAX runs callbacks with the CPU as default device; the caller's (unset) default
            # restores the same compiled function, on the same backend, as the direct calls.
            with jax.default_device(None):
                r, success, jac = _evaluate_concrete(eqx.combine(dynamic, static), theta,
                                                     with_jacobian)  # fmt: skip
            return (r, success) if jac is None else (r, success, jac)

        shapes = (jax.ShapeDtypeStruct((n_res,), theta.dtype), jax.ShapeDtypeStruct((), bool))
        if with_jacobian:
            shapes += (jax.ShapeDtypeStruct((n_res, theta.shape[0]), theta.dtype),)
        return jax.pure_callback(host, shapes, dynamic, theta, vmap_method="sequential")

    @jax.custom_jvp
    def residuals(theta):
        return call(theta, False)[0]

    @residuals.defjvp
    def residuals_jvp(primals, tangents):
        (theta,), (t,) = primals, tangents
        r, _, jac = call(theta, True)
        return r, jac @ t

    return residuals


def _objective(solver, problem: _Problem):
    """The function the optimistix solver sees, `fn(θ, args) -> (value, None)`: the
    residuals for a least-squares solver, ½‖r‖² for a minimiser (reverse mode through the
    simulation, traced in the minimiser's step)."""
    if isinstance(solver, optx.AbstractLeastSquaresSolver):
        residuals = _least_squares_residuals(problem)
        return lambda theta, args: (residuals(theta), None)
    return lambda theta, args: (
        0.5 * jnp.sum(_residuals_and_success(theta, problem)[0] ** 2), None)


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
    weights: Mapping[str, float] | None = None,
    band: tuple[float, float] | None = None,
    solver: optx.AbstractLeastSquaresSolver | optx.AbstractMinimiser | None = None,
    starts: Sequence[Mapping[str, object]] | None = None,
    n_starts: int = 1,
    spread: float = 0.4,
    key: jax.Array | None = None,
    max_steps: int = 100,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    identifiability_threshold: float = 1e-6,
    simulate_options: Mapping | None = None,
    progress=None,
) -> FitResult:
    """Fit a vehicle's free parameters to measured runs.

    **Arguments:**

    - `model`: the vehicle with the start values of its parameters (`QuarterCar`, `HalfCar`,
      `FullCar`, geometry modules included).
    - `runs`: one or more [`bgjax.RideRun`][]s; all are fitted at once.
    - `free`: parameter paths (`"k_s"`, `"alpha"`, `"suspensions[0].geometry.r4"`), or a
      mapping path → `(lo, hi)` bounds (or `None`). Positive parameters are fitted in log space.
    - `weights`: optional per-channel weight on top of the normalisation by the channel's RMS.
    - `band`: optional `(f_lo, f_hi)` [Hz]: fit the residual spectrum in this band only.
    - `solver`: an optimistix least-squares solver (default `LevenbergMarquardt`), or a
      minimiser such as `optx.OptaxMinimiser(optax.adam(...), ...)` or `optx.BFGS` for larger
      parameter vectors (it minimises ½‖r‖²).
    - `starts`, `n_starts`, `spread`, `key`: multi-start. Explicit start values (mappings
      path → value), or `n_starts` random starts at `p·exp(U(−spread, spread))` around the
      model's values; all starts are solved at once with `vmap` and the best one is kept.
    - `max_steps`, `rtol`, `atol`: the solver's limits and tolerances.
    - `identifiability_threshold`: relative singular value of the log-parameter Jacobian below
      which a direction counts as not identifiable.
    - `simulate_options`: passed to [`bgjax.simulate`][] (e.g. `method="diffrax"`).
    - `progress`: optional callable `(step, loss)` called after each iteration.

    **Returns:** a [`bgjax.FitResult`][]; an [`IdentifiabilityWarning`][] is issued when the
    data fix only combinations of the free parameters.
    """
    runs = _check_runs(model, runs)
    space = ParameterSpace(model, free)
    weights = dict(weights or {})
    options = dict(simulate_options or {})
    options["throw"] = False
    # Least squares builds forward-mode Jacobians; diffrax's default adjoint is reverse-only.
    options.setdefault("adjoint", diffrax.ForwardMode())
    options = _check_simulate_options(model, options)

    # Per-channel scale (RMS of the measurement) and weight, fixed before fitting.
    scales = []
    for r in runs:
        rms = np.sqrt(np.mean(np.asarray(r.measured) ** 2, axis=0))
        if np.any(rms == 0):
            zero = [c for c, v in zip(r.channels, rms) if v == 0]
            raise ValueError(f"run {r.name!r}: channels {zero} are identically zero")
        w = np.array([weights.get(c, 1.0) for c in r.channels])
        n = r.measured.shape[0]
        scales.append(jnp.asarray(w / (rms * np.sqrt(n))))
    bands = [None] * len(runs)
    if band is not None:
        bands = [tuple(int(i) for i in _band_matrix(r.measured.shape[0],
                                                    float(r.ts[1] - r.ts[0]), band))
                 for r in runs]  # fmt: skip
    problem = _Problem(
        model=model, space=space, roads=tuple(r.road for r in runs),
        measured=tuple(r.measured for r in runs), scales=tuple(scales), options=options,
        channels=tuple(r.channels for r in runs), bands=tuple(bands),
    )  # fmt: skip

    if solver is None:
        solver = optx.LevenbergMarquardt(rtol=rtol, atol=atol)

    # Start values.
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

    best = theta_starts[0]
    if theta_starts.shape[0] > 1:
        losses = np.asarray(_solve_starts(solver, problem, theta_starts, max_steps))
        losses = np.where(np.isfinite(losses), losses, np.inf)
        best = theta_starts[int(np.argmin(losses))]

    theta, history, n_steps, converged, reason, r, jac_theta = _iterate(
        solver, problem, best, max_steps, progress,
        lambda theta: _start_failure(model, space, runs, options, theta),
    )
    p_hat, dp_dtheta = (np.asarray(x) for x in _physical(space, theta))
    r = np.asarray(r)
    # ∂r/∂p from ∂r/∂θ and the (diagonal) reparameterisation dp/dθ.
    jac = np.asarray(jac_theta) / dp_dtheta
    n_res, n_par = jac.shape
    dof = max(n_res - n_par, 1)
    s2 = float(r @ r) / dof
    # Scale columns to log-parameters for a well-conditioned SVD (and the identifiability test).
    scale = np.where(p_hat != 0, np.abs(p_hat), 1.0)
    j_scaled = jac * scale
    u_, sv, vt = np.linalg.svd(j_scaled, full_matrices=False)
    weak = sv < identifiability_threshold * sv[0]
    inv_sv2 = np.where(weak, 0.0, 1.0 / np.where(sv > 0, sv, 1.0) ** 2)
    cov_scaled = (vt.T * inv_sv2) @ vt * s2
    cov = cov_scaled * np.outer(scale, scale)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    labels = space.labels
    unidentifiable = [_combination(vt[i], labels) for i in np.nonzero(weak)[0]]
    if unidentifiable:
        # Parameters in a weak direction have no finite standard error.
        for i in np.nonzero(weak)[0]:
            std = np.where(np.abs(vt[i]) > 1e-3, np.inf, std)
        warnings.warn(
            "the data cannot separate these parameters; only the combination(s) "
            f"{unidentifiable} are identified. Fix all but one of them, or add data that "
            "excites them differently.",
            IdentifiabilityWarning,
            stacklevel=2,
        )
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    model_hat = _apply(space, model, jnp.asarray(p_hat))
    return FitResult(
        model=model_hat,
        labels=labels,
        start=np.asarray(_physical(space, best)[0]),
        estimate=p_hat,
        std=std,
        lower=p_hat - _Z95 * std,
        upper=p_hat + _Z95 * std,
        covariance=cov,
        correlation=corr,
        residuals=r,
        loss=0.5 * float(r @ r),
        history=history,
        n_steps=n_steps,
        converged=converged,
        reason=reason,
        unidentifiable=unidentifiable,
        starts_tried=int(theta_starts.shape[0]),
    )


def _with_values(model, space, values: Mapping[str, object]):
    unknown = [k for k in values if k not in [p.path for p in space.parameters]]
    if unknown:
        raise ValueError(f"start values for {unknown}, which are not free parameters")
    from ._parameters import resolve_path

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
        need = f"inside the bounds {p.bounds}" if p.bounds is not None else (
            "positive (it is fitted in log space)")
        raise ValueError(f"start value of {label!r} ({physical[i]}) must be {need}")


def _start_failure(model, space, runs, options, theta) -> str:
    """The message for a start point whose simulation fails: the parameters, and for the
    nonlinear-geometry half car the checked simulation's own reason."""
    p = np.asarray(space.to_physical(theta))
    values = ", ".join(f"{n} = {v:.6g}" for n, v in zip(space.labels, p))
    reason = "the solver failed or the outputs are not finite"
    if isinstance(model, NonlinearHalfCar):
        vehicle = space.apply(model, jnp.asarray(p))
        opts = {k: v for k, v in options.items() if k != "throw"}
        for r in runs:
            try:
                simulate_nonlinear(vehicle, r.road, throw=True, **opts).outputs.block_until_ready()
            except Exception as e:  # the checked simulation's own message
                reason = _error_message(e)
                break
    return (f"the simulation fails at the start values ({values}): {reason}. Start the fit "
            "from values at which the model can be simulated")


def _error_message(error: Exception) -> str:
    """The message of a (run-time) error, without equinox's stack and debugging advice."""
    lines = str(error).strip().splitlines()
    marker = "EquinoxRuntimeError: "
    for line in lines:
        if marker in line:
            return line.split(marker, 1)[1]
    return lines[0] if lines else type(error).__name__


@eqx.filter_jit
def _solve_starts(solver, problem: _Problem, theta_starts, max_steps):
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
@eqx.filter_jit
def _to_theta(space: ParameterSpace, p):
    return space.to_theta(p)


@eqx.filter_jit
def _physical(space: ParameterSpace, theta):
    """`(p(θ), dp/dθ)`: each parameter's transform acts on it alone, so one JVP along ones
    gives the (diagonal) Jacobian."""
    return jax.jvp(space.to_physical, (theta,), (jnp.ones_like(theta),))


@eqx.filter_jit
def _apply(space: ParameterSpace, model, p):
    return space.apply(model, p)


def _structs(fn, theta):
    return jax.eval_shape(lambda: fn(theta, None))


@eqx.filter_jit
def _init(solver, problem: _Problem, theta):
    """The solver's state at θ."""
    fn = _objective(solver, problem)
    f_struct, aux_struct = _structs(fn, theta)
    return solver.init(fn, theta, None, _OPTIONS, f_struct, aux_struct, _TAGS)


def _loss_of(theta, state, problem):
    # The solvers keep the function value at their accepted point; reuse it rather than
    # paying for one more simulation per iteration.
    info = getattr(state, "f_info", None)
    if hasattr(info, "residual"):
        return 0.5 * jnp.sum(info.residual**2)
    if hasattr(info, "f"):
        return info.f
    return 0.5 * jnp.sum(_residuals_and_success(theta, problem)[0] ** 2)


@eqx.filter_jit
def _step(solver, problem: _Problem, theta, state):
    fn = _objective(solver, problem)
    theta, state, _ = solver.step(fn, theta, None, _OPTIONS, state, _TAGS)
    done, result = solver.terminate(fn, theta, None, _OPTIONS, state, _TAGS)
    ok = result == optx.RESULTS.successful
    return theta, state, done, result, ok, _loss_of(theta, state, problem)


@eqx.filter_jit
def _finish(solver, problem: _Problem, theta, state, result):
    fn = _objective(solver, problem)
    return solver.postprocess(fn, theta, None, None, _OPTIONS, state, _TAGS, result)[0]


def _iterate(solver, problem, theta0, max_steps, progress, start_failure):
    """Step the solver by hand, recording the loss after each iteration (a Python loop over
    iterations, each one compiled once). A start whose simulation fails raises
    `ValueError(start_failure(θ))`. Returns `(θ, history, n, converged, reason, r, J)`."""
    theta = theta0
    # Residuals and Jacobian at the start (the same compiled function gives the covariance's
    # Jacobian at the optimum).
    r, success, _ = _evaluate_concrete(problem, theta, True)
    if not bool(success):
        raise ValueError(start_failure(theta))
    state = _init(solver, problem, theta)
    history = [0.5 * float(np.sum(np.asarray(r) ** 2))]
    reason, converged, n = "maximum number of steps reached", False, 0
    result = optx.RESULTS.successful
    for n in range(1, max_steps + 1):
        theta, state, done, result, ok, loss = _step(solver, problem, theta, state)
        history.append(float(loss))
        if progress is not None:
            progress(n, float(loss))
        if not np.isfinite(float(loss)):
            reason = "the loss became non-finite (a simulation failed at these parameters)"
            break
        if bool(done):
            converged = bool(ok)
            reason = "converged (relative and absolute tolerances met)" if converged else str(
                result)
            break
    theta = _finish(solver, problem, theta, state, result)
    r, _, jac = _evaluate_concrete(problem, theta, True)
    return theta, history, n, bool(converged), reason, r, jac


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
