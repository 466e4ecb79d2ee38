"""The optimisation: one jitted (and vmapped over designs) step, a Python loop over steps."""

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._results import RESULTS
from .._types import Array, Float
from ._assembly import AssemblyGuard, _all_positive, _barrier, _lowest
from ._problem import DesignProblem

_METHODS = ("augmented_lagrangian", "penalty")


def _check_options(method, steps, penalty, penalty_growth, multiplier_every, optimiser):
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    if not (isinstance(steps, int) and not isinstance(steps, bool) and steps >= 1):
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    if not (math.isfinite(penalty) and penalty > 0):
        raise ValueError(f"penalty must be finite and positive, got {penalty}")
    if not (math.isfinite(penalty_growth) and penalty_growth >= 1):
        raise ValueError(f"penalty_growth must be >= 1, got {penalty_growth}")
    if not (isinstance(multiplier_every, int) and multiplier_every >= 1):
        raise ValueError(f"multiplier_every must be a positive integer, got {multiplier_every!r}")
    if optimiser is not None and not isinstance(optimiser, optax.GradientTransformation):
        raise ValueError(
            f"optimiser must be an optax.GradientTransformation (e.g. "
            f"optax.adam(0.05)), got {type(optimiser).__name__}"
        )


@functools.lru_cache(maxsize=64)
def _default_optimiser(steps: int) -> optax.GradientTransformation:
    # Adam whose step decays (cosine) to 1 % over the run: early steps move fast, late ones
    # settle on an active limit instead of bouncing across it. Cached: the compiled step is
    # keyed on the optimiser object, so one object per `steps` lets later runs reuse it.
    return optax.adam(optax.cosine_decay_schedule(0.05, steps, alpha=0.01))


class _StepSettings(eqx.Module):
    """The optimiser's options that shape the compiled step (static) and the penalty
    schedule's numbers (leaves)."""

    optimiser: optax.GradientTransformation = eqx.field(static=True)
    guard: AssemblyGuard = eqx.field(static=True)
    augmented_lagrangian: bool = eqx.field(static=True)
    multiplier_every: int = eqx.field(static=True)
    penalty_growth: Float[Array, ""]
    max_penalty: Float[Array, ""]


# The temperature of the smooth maximum `t·log Σ exp(r/t)` over a limit's normalised values
# `r = m / m_max` when a design minimises a limit's worst value (its best achievable value).
_SOFTMAX_TEMPERATURE = 0.01


def design_row(problem: DesignProblem, comfort_weight, road_holding_weight, limit=None):
    """One design's row of weights: `(w_c, w_r)`, a weight per limit block on its smooth
    worst value, and a mask per constraint entry (1: enforced). With `limit` (a key): that
    limit's worst value is minimised alone, under the physical limits other than itself."""
    blocks = problem.constraint_blocks()
    physical = {k for k, _ in problem.physical_limit_metrics}
    block_weights = np.array([1.0 if key == limit else 0.0 for key, _, _ in blocks])
    mask = np.ones(problem.n_constraints)
    if limit is not None:
        for key, start, stop in blocks:
            if key == limit or key not in physical:
                mask[start:stop] = 0.0
    return np.concatenate([[comfort_weight, road_holding_weight], block_weights, mask])


def _lagrangian(problem: DesignProblem, settings: _StepSettings, theta, w, lam, mu, scales):
    guard = settings.guard
    vehicle = problem.vehicle_at(theta)
    objective, metrics = problem.objective(theta, w[0], w[1], scales[0], scales[1])
    comfort, road = problem.comfort_and_road_holding(metrics)
    vehicle_metrics = problem.vehicle_metrics(theta)
    g = problem.constraint_vector(metrics, vehicle_metrics)
    blocks = problem.constraint_blocks()
    block_weights, mask = w[2 : 2 + len(blocks)], w[2 + len(blocks) :]
    for weight, (_, start, stop) in zip(block_weights, blocks):
        r = (g[start:stop] + 1.0) / _SOFTMAX_TEMPERATURE
        objective = objective + weight * _SOFTMAX_TEMPERATURE * jax.nn.logsumexp(r)
    if settings.augmented_lagrangian:
        penalty_term = jnp.sum(mask * (jnp.maximum(lam + mu * g, 0.0) ** 2 - lam**2)) / (2 * mu)
    else:
        penalty_term = 0.5 * mu * jnp.sum(mask * jnp.maximum(g, 0.0) ** 2)
    margins = guard.margins(vehicle)
    total = objective + penalty_term
    if guard.barrier_weight > 0:
        total = total + guard.barrier_weight * _barrier(margins, guard.barrier_width)
    violation = jnp.max(mask * jnp.maximum(g, 0.0)) if g.shape[0] else jnp.zeros(())
    aux = dict(
        objective=objective,
        comfort=comfort,
        road_holding=road,
        max_violation=violation,
        lowest_margin=_lowest(margins),
        constraints=g,
        detail=dict(
            metrics=metrics,
            vehicle_metrics=vehicle_metrics,
            margins=margins,
            limits=problem.constraint_values(metrics, vehicle_metrics),
        ),
    )
    return total, aux


def _step(problem: DesignProblem, settings: _StepSettings, carry, w, scales):
    """One optimiser step of one design: `(carry, record)`."""
    theta, opt_state, lam, mu, count, last_violation = carry
    guard = settings.guard
    (total, aux), grad = jax.value_and_grad(_lagrangian, argnums=2, has_aux=True)(
        problem, settings, theta, w, lam, mu, scales
    )
    finite = jnp.isfinite(total) & jnp.all(jnp.isfinite(grad))
    grad = jnp.where(finite, grad, 0.0)
    updates, new_state = settings.optimiser.update(grad, opt_state, theta)
    halvings = 0.5 ** jnp.arange(guard.backtracking)
    ok = jax.vmap(lambda c: _all_positive(guard.margins(problem.vehicle_at(theta + c * updates))))(
        halvings
    )
    accepted = finite & jnp.any(ok)
    scale = jnp.where(accepted, halvings[jnp.argmax(ok)], 0.0)
    new_theta = theta + scale * updates
    new_state = jax.tree.map(lambda a, b: jnp.where(finite, a, b), new_state, opt_state)
    g = aux.pop("constraints")
    violation = aux["max_violation"]
    if settings.augmented_lagrangian and g.shape[0]:
        outer = (count + 1) % settings.multiplier_every == 0
        mask = w[w.shape[0] - g.shape[0] :]
        lam = jnp.where(outer & finite, mask * jnp.maximum(lam + mu * g, 0.0), lam)
        grow = outer & (violation > 0.25 * last_violation)
        new_mu = jnp.where(
            grow, jnp.minimum(mu * settings.penalty_growth, settings.max_penalty), mu
        )
        last_violation = jnp.where(outer, violation, last_violation)
    else:
        new_mu = mu
    record = dict(aux, lagrangian=total, step_scale=scale, finite=finite, penalty=mu)
    return (new_theta, new_state, lam, new_mu, count + 1, last_violation), record


# How often `_design_step` has been traced (each trace is a compilation), for the results'
# `n_traces`.
_STEP_TRACES = [0]


@eqx.filter_jit
def _design_step(problem: DesignProblem, settings: _StepSettings, carry, w, scales):
    """One step of every design at once (`vmap` over the designs' carries and weights)."""
    _STEP_TRACES[0] += 1
    return jax.vmap(lambda c, ww: _step(problem, settings, c, ww, scales))(carry, w)


def _optimise(
    problem: DesignProblem,
    weights: np.ndarray,
    *,
    method,
    optimiser,
    steps,
    penalty,
    penalty_growth,
    max_penalty,
    multiplier_every,
    guard: AssemblyGuard,
    progress,
):
    """Optimise `len(weights)` designs at once, all from the problem's start design
    (`weights`: one [`design_row`][] per design: comfort and road-holding weights, a weight
    per limit on its smooth worst value, and the mask of enforced constraints).

    One compiled function does everything: the step, and (called once more at the start and
    at the end, its update discarded) the evaluation of the start and the final designs. It
    is compiled once per problem structure, number of designs and options, not per call; a
    custom optimiser is part of that key by identity (one object reused across calls shares
    the compilation, a new `optax.adam(...)` per call compiles each time).
    """
    n = weights.shape[0]
    optimiser = _default_optimiser(steps) if optimiser is None else optimiser
    n_free = problem.space.size
    settings = _StepSettings(
        optimiser=optimiser, guard=guard, augmented_lagrangian=method == "augmented_lagrangian",
        multiplier_every=int(multiplier_every), penalty_growth=jnp.asarray(penalty_growth,
                                                                           dtype=float),
        max_penalty=jnp.asarray(max_penalty, dtype=float),
    )  # fmt: skip
    traces_before = _STEP_TRACES[0]

    start_margins = guard.margins(problem.vehicle)
    failing = [k for k, v in start_margins.items() if not bool(jnp.asarray(v) > 0)]
    if failing:
        raise ValueError(
            f"the start design is not assemblable with the required margin "
            f"(AssemblyGuard): {failing}"
        )

    # Without its labels: a design on other road classes is the same program.
    unlabelled = problem.without_labels()

    def run_step(carry, w, scales):
        return _design_step(unlabelled, settings, carry, w, scales)

    theta0 = jnp.broadcast_to(jnp.asarray(problem.theta_start), (n, n_free))
    carry = (
        theta0,
        jax.vmap(optimiser.init)(theta0),
        jnp.zeros((n, problem.n_constraints)),
        jnp.full((n,), penalty, dtype=float),
        jnp.zeros((n,), jnp.int32),
        jnp.full((n,), jnp.inf, dtype=float),
    )
    w = jnp.asarray(weights, dtype=float)
    _, start = run_step(carry, w, jnp.ones(2))  # evaluation only: the update is discarded
    start = jax.device_get(start)
    comfort_ref = float(start["comfort"][0])
    road_ref = float(start["road_holding"][0])
    if not (np.all(start["finite"]) and math.isfinite(comfort_ref) and math.isfinite(road_ref)):
        raise ValueError(
            "the start design's simulation fails on some road or speed; check the "
            "vehicle and the roads"
        )
    if not (comfort_ref > 0 and road_ref > 0):
        raise ValueError(
            "the start design has a zero comfort or road-holding metric (a flat "
            "road?); the objective cannot be normalised"
        )
    scales = jnp.array([comfort_ref, road_ref])

    records = []
    bar = None
    if progress is True:
        from tqdm.auto import tqdm

        bar = tqdm(total=steps, desc="design", unit="step", leave=False)
    reason, code = f"ran all {steps} steps", RESULTS.successful
    for i in range(steps):
        carry, record = run_step(carry, w, scales)
        record = jax.device_get(record)
        record.pop("detail")
        records.append(record)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(
                objective=f"{float(np.mean(record['objective'])):.4g}",
                violation=f"{float(np.max(record['max_violation'])):.2g}",
            )
        elif callable(progress):
            progress(i, {k: (v[0] if n == 1 else v) for k, v in record.items()})
        if not np.all(record["finite"]):
            reason = (
                f"stopped at step {i}: the objective or its gradient is not finite (a "
                "simulation failed)"
            )
            code = RESULTS.nonfinite
            break
    if bar is not None:
        bar.close()
    history = {k: np.stack([np.asarray(r[k]) for r in records]) for k in records[0]}
    theta = carry[0]
    _, final = run_step(carry, w, scales)  # evaluation of the final designs
    final = jax.device_get(final)
    physical = np.asarray(jax.vmap(problem.space.to_physical)(theta))
    return dict(
        start=start["detail"],
        final=final["detail"],
        start_summary=start,
        final_summary=final,
        physical=physical,
        history=history,
        comfort_ref=comfort_ref,
        road_ref=road_ref,
        reason=reason,
        result=code,
        n_steps=len(records),
        n_traces=_STEP_TRACES[0] - traces_before,
    )
