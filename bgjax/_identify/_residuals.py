"""The residuals of a fit, and the initial state eliminated from them.

A run's residual is its simulated channels minus the measured ones, each channel scaled by
its weight over its RMS, from the first sample after the run's warm-up, optionally moved to
the frequency band of the fit.

**Unknown initial state (variable projection).** The outputs of a linear model are affine in
its initial state `x0`: with `x0 = x_eq + δ` (`x_eq` the static equilibrium on the road at
`t = 0`), `r(θ, δ) = b(θ) + A(θ) δ`, where `b` is the residual from equilibrium and the
columns of `A` are the scaled free responses `C Φᵏ` of the exact discretisation (`Φ = e^{Ah}`).
For each θ the best `δ` is a linear least-squares solution, so it is eliminated exactly and
the solver sees the projected residual `P⊥(θ) b(θ)` (Golub & Pereyra, 1973), one `δ` per run.
Its Jacobian is Kaufman's (1975) `P⊥ ∂r/∂θ|_δ`: the simulation's own forward-mode tangents
from `x_eq + δ̂`, projected. At the optimum this is the exact Jacobian of the reduced problem
for the covariance, `(JᵀP⊥J)⁻¹` being the parameters' block of the joint covariance with δ.
`A` is factorised by a column-scaled QR and an SVD of its triangle, so states the channels do
not see (e.g. roll without a roll channel) get no value rather than an arbitrary one.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._models import NonlinearHalfCar
from .._parameters import ParameterSpace
from .._programs import stored_jit
from .._simulate import linear_model_of, simulate

__all__ = [
    "FitProblem",
    "check_simulate_options",
    "evaluate",
    "evaluate_concrete",
    "least_squares_objective",
    "minimiser_loss",
    "n_residuals",
    "residual_blocks",
]

# Per-sample residual of a failed simulation; good fits have O(1/sqrt(n)) per sample.
_FAILED_RESIDUAL = 10.0
# Relative singular value of the scaled free-response basis below which a direction of the
# initial state counts as unseen by the channels (and is not estimated).
_STATE_RANK_RTOL = 1e-6

# simulate() options that the nonlinear-geometry half car's path takes (fit calls it directly,
# with checks=False, so that invalid trial parameters are failed evaluations, not errors).
_NONLINEAR_OPTIONS = ("forces", "initial_state", "solver", "rtol", "atol", "max_steps",
                      "adjoint", "throw")  # fmt: skip


def check_simulate_options(model, options: dict) -> dict:
    """The simulate options for the model's simulation path, checked. The nonlinear-geometry
    half car takes [`bgjax.simulate_nonlinear`][]'s options (diffrax only)."""
    if "initial_state" in options:
        raise ValueError(
            "pass the initial state as fit(..., initial_state=...), not in simulate_options"
        )
    if not isinstance(model, NonlinearHalfCar):
        return options
    options = dict(options)
    method = options.pop("method", "auto")
    if method not in ("auto", "diffrax"):
        raise ValueError(
            f"the nonlinear-geometry half car is simulated with diffrax; "
            f"simulate_options method={method!r} does not apply"
        )
    options.pop("scan", None)  # simulate() ignores it for this model too
    unknown = sorted(set(options) - set(_NONLINEAR_OPTIONS))
    if unknown:
        raise ValueError(
            f"simulate_options {unknown} do not apply to the nonlinear-geometry "
            f"half car; it takes {list(_NONLINEAR_OPTIONS)}"
        )
    return options


class FitProblem(eqx.Module):
    """Everything a fit's compiled functions need, as one pytree: arrays (the start vehicle,
    the reference values, the roads, the measurements, the scales, given initial states) are
    traced, the rest is static. The compiled functions are module-level, so a second fit of
    the same structure (another dataset, other start values) reuses them.

    Per run: `initial_states[i]` is a given `x0` or `None` (static equilibrium, or the base
    of the estimate), `estimate_initial[i]` whether `x0` is eliminated, `skips[i]` the
    warm-up samples left out of the loss, `bands[i]` the kept FFT bins or `None`."""

    model: object
    space: ParameterSpace
    roads: tuple
    measured: tuple
    scales: tuple
    initial_states: tuple
    options: dict
    channels: tuple[tuple[str, ...], ...] = eqx.field(static=True)
    bands: tuple[tuple[int, ...] | None, ...] = eqx.field(static=True)
    estimate_initial: tuple[bool, ...] = eqx.field(static=True)
    skips: tuple[int, ...] = eqx.field(static=True)


def residual_blocks(problem: FitProblem) -> list[tuple[int, int, bool]]:
    """Per run `(n_rows, n_channels, frequency_domain)` of its block of the residual vector."""
    out = []
    for measured, channels, band, skip in zip(problem.measured, problem.channels,
                                              problem.bands, problem.skips):  # fmt: skip
        n_t = measured.shape[0] - skip
        rows = n_t if band is None else 2 * len(band)
        out.append((rows * len(channels), len(channels), band is not None))
    return out


def n_residuals(problem: FitProblem) -> int:
    return sum(rows for rows, _, _ in residual_blocks(problem))


def _to_loss_space(err, skip, band):
    """Samples after the warm-up, optionally as the band's scaled FFT bins (real parts, then
    imaginary), flattened by sample then channel; trailing axes (basis columns) are kept."""
    err = err[skip:]
    if band is not None:
        spec = jnp.fft.rfft(err, axis=0)[np.asarray(band)] * np.sqrt(2.0)
        err = jnp.concatenate([spec.real, spec.imag], axis=0)
    return err.reshape((-1,) + err.shape[2:])


def _equilibrium_state(lm, road):
    """The static equilibrium `[q0, 0]` on the road at `t = 0` (as `simulate` starts)."""
    _, _, k = lm.mbk()
    _, k_road, _ = lm.input_matrices()
    q0 = jnp.linalg.solve(k, k_road @ road.elevation[0])
    return jnp.concatenate([q0, jnp.zeros_like(q0)])


def _simulate_channels(vehicle, road, channels, options, initial_state):
    """`(outputs, success)` of the named channels over the road.

    The nonlinear-geometry half car is simulated with `checks=False`: a trial point whose
    parameters are invalid (a non-positive length, a geometry whose springs cannot carry the
    body) reports `success = False` instead of raising inside the optimiser's loop."""
    if not isinstance(vehicle, NonlinearHalfCar):
        res = simulate(vehicle, road, outputs=channels, initial_state=initial_state, **options)
        return res.outputs, res.success
    from .._simulate._nonlinear import simulate_nonlinear  # with diffrax, which only it needs

    res = simulate_nonlinear(vehicle, road, checks=False, initial_state=initial_state,
                             **options)  # fmt: skip
    rows = np.array([res.output_names.index(c) for c in channels], dtype=int)
    return res.outputs[:, rows], res.success


def _run_residual(vehicle, problem: FitProblem, i, initial_state):
    """`(r_i, time-domain scaled error, success)` of run `i` from `initial_state`."""
    road, measured, scale = problem.roads[i], problem.measured[i], problem.scales[i]
    outputs, ok = _simulate_channels(vehicle, road, problem.channels[i], problem.options,
                                     initial_state)  # fmt: skip
    err = (outputs - measured) * scale[None, :]
    # A failed simulation (invalid trial parameters, a geometry that cannot assemble along
    # the record, a solver that gave up) gets a large finite residual: the solver rejects the
    # step instead of carrying NaN into the next one.
    failed = ~ok | ~jnp.all(jnp.isfinite(err))
    err = jnp.where(failed, _FAILED_RESIDUAL, jnp.where(jnp.isfinite(err), err, 0.0))
    return _to_loss_space(err, problem.skips[i], problem.bands[i]), err, ~failed


class _Projection(eqx.Module):
    """A run's eliminated initial state: the scaled free responses `A` (warm-up dropped, in
    the loss's space, columns scaled to unit norm) and `W` with `A W` an orthonormal basis of
    their range (`P⊥ = I − A W Wᵀ Aᵀ`), the offset `δ` from equilibrium that the fit
    estimates, and its rank (the states the channels see)."""

    basis: jax.Array
    whitening: jax.Array
    offset: jax.Array
    rank: jax.Array


def _projection(lm, problem: FitProblem, i, base_residual) -> _Projection:
    """Eliminate run `i`'s initial-state offset `δ` from `r = b + A δ` (`b` the residual from
    equilibrium): `δ̂ = −A⁺ b`, and what projects it out.

    By the Gram matrix `AᵀA = V Λ Vᵀ` of the column-scaled `A` (`W = V Λ^{-1/2}` over the
    kept directions): its products with `A` are the only ones over the whole record, and each
    costs about as much as the simulation's own pass, where a Householder QR of the same
    tall matrix is an order of magnitude slower on a CPU. The normal equations square the
    condition number, at most `1 / _STATE_RANK_RTOL` after the scaling: the projection is
    then orthogonal to about `1e-4` in the weakest kept direction and to rounding in the
    rest, which moves neither the residual nor the fit."""
    a, _, c, _ = lm.state_space()
    names = lm.output_names
    c = c[np.array([names.index(ch) for ch in problem.channels[i]], dtype=int)]
    road = problem.roads[i]
    phi = jax.scipy.linalg.expm(a * (road.ts[1] - road.ts[0]))
    # C Φᵏ for k = 0..T−1: the response of every output to every initial state, `(T, p, n)`.
    free = _free_responses(phi, c, road.ts.shape[0])
    basis = _to_loss_space(free * problem.scales[i][None, :, None], problem.skips[i],
                           problem.bands[i])  # fmt: skip
    basis = jnp.where(jnp.isfinite(basis), basis, 0.0)
    norms = jnp.sqrt(jnp.sum(basis**2, axis=0))
    norms = jnp.where(norms > 0, norms, 1.0)
    basis = basis / norms[None, :]
    lam, v = jnp.linalg.eigh(basis.T @ basis)
    keep = lam > (_STATE_RANK_RTOL**2) * lam[-1]
    whitening = v * jnp.where(keep, 1.0 / jnp.sqrt(jnp.where(keep, lam, 1.0)), 0.0)[None, :]
    offset = -(whitening @ (whitening.T @ (basis.T @ base_residual))) / norms
    return _Projection(basis, whitening, offset, jnp.sum(keep))


def _free_responses(phi, c, n_times: int):
    """`C Φᵏ` for `k = 0..n_times−1`, shape `(n_times, p, n)`, in blocks of `L ≈ √T`:
    `C Φ^{jL+k} = (C Φᵏ) Φ^{jL}` from two short scans of powers (`k < L`, `j < T/L`) and one
    batched product, instead of a scan of `T` tiny products (each step's overhead, not its
    arithmetic, is what a scan over the record would cost)."""
    n = phi.shape[0]
    block = max(1, math.isqrt(n_times - 1) + 1)
    n_blocks = -(-n_times // block)
    eye = jnp.eye(n, dtype=phi.dtype)
    phi_block, head = jax.lax.scan(lambda m, _: (m @ phi, m), eye, None, length=block)
    _, powers = jax.lax.scan(lambda m, _: (m @ phi_block, m), eye, None, length=n_blocks)
    rows = jnp.einsum("pn,knm->kpm", c, head)
    out = jnp.einsum("kpn,jnm->jkpm", rows, powers)
    return out.reshape(n_blocks * block, c.shape[0], n)[:n_times]


def _project(proj: _Projection, r):
    """`P⊥ r = r − A W Wᵀ Aᵀ r` (columns of `r` too)."""
    w = proj.whitening
    return r - proj.basis @ (w @ (w.T @ (proj.basis.T @ r)))


def _vehicle_at(problem: FitProblem, theta):
    return problem.space.apply(problem.model, problem.space.to_physical(theta))


def _projections(vehicle, problem: FitProblem):
    """Per run: `(_Projection | None, base residual, success)` at the vehicle; `None` where
    the initial state is not estimated. The base residual starts from equilibrium."""
    out = []
    lm = linear_model_of(vehicle) if any(problem.estimate_initial) else None
    for i, estimate in enumerate(problem.estimate_initial):
        if not estimate:
            out.append(None)
            continue
        x_eq = _equilibrium_state(lm, problem.roads[i])
        r, _, ok = _run_residual(vehicle, problem, i, x_eq)
        proj = _projection(lm, problem, i, r)
        ok = ok & jnp.all(jnp.isfinite(proj.offset))
        proj = eqx.tree_at(lambda p: p.offset, proj,
                           jnp.where(ok, proj.offset, 0.0))  # fmt: skip
        out.append((proj, r, ok))
    return out


def _start_of(vehicle, problem: FitProblem, i, proj):
    """The initial state run `i` is simulated from: given, equilibrium + δ̂, or default."""
    if proj is not None:
        return _equilibrium_state(linear_model_of(vehicle), problem.roads[i]) + proj.offset
    return problem.initial_states[i]


def _raw_residuals(theta, problem: FitProblem, projections):
    """Every run's residual at θ from its initial state (the offsets `δ̂` held fixed), their
    time-domain errors and whether every simulation succeeded."""
    vehicle = _vehicle_at(problem, theta)
    out, errs, success = [], [], []
    for i in range(len(problem.roads)):
        p = projections[i]
        x0 = _start_of(vehicle, problem, i, None if p is None else p[0])
        r, err, ok = _run_residual(vehicle, problem, i, x0)
        out.append(r)
        errs.append(err)
        success.append(ok if p is None else ok & p[2])
    return jnp.concatenate(out), (jnp.all(jnp.stack(success)), tuple(errs))


def _split(problem: FitProblem, r):
    sizes = [rows for rows, _, _ in residual_blocks(problem)]
    return jnp.split(r, np.cumsum(sizes)[:-1])


def _project_blocks(problem: FitProblem, projections, r):
    """Each run's block of `r` (a vector or the rows of a Jacobian) with its initial-state
    directions projected out."""
    blocks = _split(problem, r)
    return jnp.concatenate([b if p is None else _project(p[0], b)
                            for b, p in zip(blocks, projections)])  # fmt: skip


def _frozen(projections):
    return jax.lax.stop_gradient(projections)


def minimiser_loss(theta, problem: FitProblem):
    """½‖P⊥ r‖² for minimisers: the initial-state offsets are solved at θ and held fixed, so
    reverse mode gives the exact gradient of the projected loss (the offsets are optimal,
    their own derivative drops out)."""
    projections = _frozen(_projections(_vehicle_at(problem, theta), problem))
    r, _ = _raw_residuals(theta, problem, projections)
    return 0.5 * jnp.sum(r**2)


class Evaluation(eqx.Module):
    """What one evaluation of the residuals returns: `residuals` (projected), `success`,
    `jacobian` (projected, or `None`), and for reports `raw_jacobian` (before the projection),
    the runs' time-domain scaled errors `errors`, initial states `initial_states` (estimated,
    given or equilibrium) and the ranks of the estimated ones (`state_ranks`, 0 if given)."""

    residuals: jax.Array
    success: jax.Array
    jacobian: jax.Array | None
    raw_jacobian: jax.Array | None = None
    errors: tuple | None = None
    initial_states: tuple | None = None
    state_ranks: tuple | None = None


@stored_jit
def evaluate(problem: FitProblem, theta, with_jacobian: bool) -> Evaluation:
    """The one compiled function that holds the simulation in a least-squares fit: the
    projected residual at θ, and with `with_jacobian` its Jacobian by forward mode."""
    vehicle = _vehicle_at(problem, theta)
    projections = _frozen(_projections(vehicle, problem))
    if not with_jacobian:
        if all(p is not None for p in projections):
            # From equilibrium, projected: no simulation from δ̂ is needed.
            r = jnp.concatenate([_project(p[0], p[1]) for p in projections])
            ok = jnp.all(jnp.stack([p[2] for p in projections]))
            return Evaluation(r, ok, None)
        r, (ok, _) = _raw_residuals(theta, problem, projections)
        return Evaluation(_project_blocks(problem, projections, r), ok, None)

    def with_value(t):
        r, aux = _raw_residuals(t, problem, projections)
        return r, (r, aux)

    raw_jac, (r, (ok, errors)) = jax.jacfwd(with_value, has_aux=True)(theta)
    jac = _project_blocks(problem, projections, raw_jac)
    r = _project_blocks(problem, projections, r)
    starts, ranks = [], []
    for i, p in enumerate(projections):
        x0 = _start_of(vehicle, problem, i, None if p is None else p[0])
        if x0 is None:
            x0 = _default_start(vehicle, problem.roads[i])
        starts.append(x0)
        ranks.append(jnp.asarray(0) if p is None else p[0].rank)
    return Evaluation(r, ok, jac, raw_jac, errors, tuple(starts), tuple(ranks))


def _default_start(vehicle, road):
    """The state a simulation without `initial_state` starts from (for the report): the
    static equilibrium; NaN for the nonlinear-geometry half car, whose Newton solve is the
    simulation's own (the result reports `None` there)."""
    if isinstance(vehicle, NonlinearHalfCar):
        return jnp.full((8,), jnp.nan)
    return _equilibrium_state(linear_model_of(vehicle), road)


def evaluate_concrete(problem: FitProblem, theta, with_jacobian: bool) -> Evaluation:
    """[`evaluate`][] on host (numpy) copies of the arrays: the solver's callback and the
    direct calls then present the same types (no weak types) and share one compilation."""
    dynamic, static = eqx.partition(problem, eqx.is_array)
    dynamic = jax.tree.map(np.asarray, dynamic)
    return evaluate(eqx.combine(dynamic, static), np.asarray(theta), with_jacobian)


def least_squares_objective(problem: FitProblem):
    """`r(θ)` for the least-squares solvers, with a JVP that materialises `J = ∂r/∂θ` once per
    evaluation.

    Least-squares solvers linearise the residuals (`jax.linearize`) and apply the
    linearisation several times per step (the Jacobian's columns, the predicted reduction);
    through a simulation's while loop each application would re-run the simulation. With this
    rule the linearisation is the matrix `J`: one simulation with its tangents per evaluation,
    and `J t` after that. The evaluation itself is a host callback into [`evaluate`][], so
    the simulation is compiled once, outside the solver's step, instead of once more inside
    it (that halves a fit's compile time)."""
    dynamic, static = eqx.partition(problem, eqx.is_array)
    n_res = n_residuals(problem)

    def call(theta, with_jacobian):
        def host(dynamic, theta):
            # JAX runs callbacks with the CPU as default device; the caller's (unset) default
            # restores the same compiled function, on the same backend, as the direct calls.
            with jax.default_device(None):
                ev = evaluate_concrete(eqx.combine(dynamic, static), theta, with_jacobian)
            out = (ev.residuals, ev.success)
            return out if ev.jacobian is None else out + (ev.jacobian,)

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


def forward_mode_adjoint(model, options: dict) -> dict:
    """Least squares builds forward-mode Jacobians; diffrax's default adjoint is reverse-only.
    Set where diffrax integrates (the nonlinear-geometry half car, `method="diffrax"`); the
    exact path neither uses an adjoint nor imports diffrax."""
    if not (isinstance(model, NonlinearHalfCar) or options.get("method") == "diffrax"):
        return options
    import diffrax

    options = dict(options)
    options.setdefault("adjoint", diffrax.ForwardMode())
    return options
