"""The steady-state Kalman filter and smoother of a stationary road-free model.

With a road band (`road_state_space(..., band=(n_lo, n_hi))`, `n_lo > 0`) the vehicle on
the road is a stationary linear Gaussian system: the filter's covariance converges to the
solution `P` of the discrete algebraic Riccati equation (DARE)

    P = Φ̃ P Φ̃ᵀ − Φ̃ P Cᵀ (C P Cᵀ + R_η)⁻¹ C P Φ̃ᵀ + Q̃

(of the decorrelated model, [`bgjax._identify._road_free`]). Started from that covariance
the filter stays there: it is one linear time-invariant recursion, `n²` operations per sample
instead of the `n³` of a covariance update, and the log-likelihood it gives is *exact* for a
first state drawn with that covariance. A run that starts from another state (the car at
rest) differs in its first samples only, by the filter's start-up `S^{-1/2} C F^k Σ₀^{1/2}`
(`Σ₀` the start's covariance, of the order of the state's unconditional one), which decays
with the closed-loop filter `F`: those samples are left out of the likelihood
(`warmup_samples`), which makes it the likelihood of the rest given them.

**The DARE** is solved by the structure-preserving doubling algorithm (Chu, Fan, Lin 2005):
with `A₀ = Φ̃ᵀ`, `G₀ = Cᵀ R_η⁻¹ C`, `H₀ = Q̃`,

    A' = A (I + G H)⁻¹ A,   G' = G + A (I + G H)⁻¹ G Aᵀ,   H' = H + Aᵀ H (I + G H)⁻¹ A,

`H` after `j` steps is the Riccati recursion's covariance after `2^j` samples from zero: the
convergence is quadratic, and a fixed number of doublings (default 30: 10⁹ samples) makes
the solve one differentiable program of fixed shape. The smoother's steady covariance solves
the Stein equation `X = J X Jᵀ + (P_f − J P Jᵀ)` by the same doubling, `X' = X + A X Aᵀ`,
`A' = A²`.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np

from .._types import Array, Float
from ._road_free import RoadStateSpace, _decorrelated, _symmetric

__all__ = [
    "SteadyFilter",
    "steady_filter",
    "steady_innovations",
    "steady_log_likelihood",
    "stationary_covariance",
    "steady_smoother",
    "warmup_samples",
]

DOUBLINGS = 30


class SteadyFilter(NamedTuple):
    """The steady-state filter of a [`RoadStateSpace`][] with diagonal sensor noise.

    `predicted` `P` (the DARE's solution) and `filtered` `P_f` covariances, the filter gain
    `gain` `K = P Cᵀ S⁻¹`, the innovation covariance's Cholesky factor `innovation_factor`
    (`S = L Lᵀ`), and the recursion of the predicted state `ŝ_{k+1} = closed_loop ŝ_k +
    data_input y_k`, with `transition` `Φ̃` and `output` `C` of the decorrelated model."""

    predicted: Array
    filtered: Array
    gain: Array
    innovation_factor: Array
    closed_loop: Array
    data_input: Array
    transition: Array
    output: Array


def _riccati_map(p, transition, output, process, measurement):
    """One step of the filter's Riccati recursion, `Φ P Φᵀ − Φ P Cᵀ S⁻¹ C P Φᵀ + Q`."""
    factor = jsl.cho_factor(_symmetric(output @ p @ output.T + measurement))
    pc = output @ p
    posterior = p - pc.T @ jsl.cho_solve(factor, pc)
    return _symmetric(transition @ posterior @ transition.T + process)


@functools.partial(jax.custom_jvp, nondiff_argnums=(4,))
def _dare(transition, output, process, measurement, n_doublings):
    """The filter DARE's stabilising solution by doubling (module docstring).

    Differentiated implicitly (a custom JVP), not through the doublings: at the fixed point
    `P = g(P, θ)` the Riccati map's derivative in `P` is the congruence `dP ↦ F dP Fᵀ` with
    the closed-loop filter `F`, so `dP = Σ_i Fⁱ (∂g/∂θ · dθ) Fⁱᵀ`, one Stein equation solved
    by the same doubling. The rule is linear in the tangents, so reverse mode (its transpose)
    and forward-over-reverse Hessians follow from it."""
    n = transition.shape[0]
    eye = jnp.eye(n, dtype=transition.dtype)
    a = transition.T
    g = _symmetric(output.T @ jsl.cho_solve(jsl.cho_factor(measurement), output))
    h = _symmetric(process)

    def double(carry, _):
        a, g, h = carry
        solved = jnp.linalg.solve(eye + g @ h, jnp.concatenate([a, g], axis=1))
        wa, wg = solved[:, :n], solved[:, n:]
        return (a @ wa, _symmetric(g + a @ wg @ a.T), _symmetric(h + a.T @ h @ wa)), None

    (_, _, h), _ = jax.lax.scan(double, (a, g, h), None, length=n_doublings)
    return h


@_dare.defjvp
def _dare_jvp(n_doublings, primals, tangents):
    transition, output, process, measurement = primals
    p = _dare(transition, output, process, measurement, n_doublings)
    _, source = jax.jvp(lambda *args: _riccati_map(p, *args), primals, tangents)
    return p, _stein(_closed_loop(p, transition, output, measurement), source, n_doublings)


def _closed_loop(p, transition, output, measurement):
    """`F = Φ (I − K C)`, `K = P Cᵀ S⁻¹`."""
    factor = jsl.cho_factor(_symmetric(output @ p @ output.T + measurement))
    gain = jsl.cho_solve(factor, output @ p).T
    return transition @ (jnp.eye(p.shape[0], dtype=p.dtype) - gain @ output)


def steady_filter(
    system: RoadStateSpace,
    noise_variance: Float[Array, " n_y"],
    n_doublings: int = DOUBLINGS,
) -> SteadyFilter:
    """The steady-state filter of `system` with the sensor noise variances `noise_variance`
    (one per channel). `system` must be stationary (`band` with `n_lo > 0`): with a
    random-walk road the filter's covariance grows without bound along the road's level."""
    phi_t, m, q_t, r_eta = _decorrelated(system, noise_variance)
    c = system.output
    p = _dare(phi_t, c, q_t, r_eta, n_doublings)
    factor = jnp.linalg.cholesky(_symmetric(c @ p @ c.T + r_eta))
    gain = jsl.cho_solve((factor, True), c @ p).T
    eye = jnp.eye(p.shape[0], dtype=p.dtype)
    residual = eye - gain @ c
    filtered = _symmetric(residual @ p @ residual.T + gain @ r_eta @ gain.T)
    return SteadyFilter(
        predicted=p,
        filtered=filtered,
        gain=gain,
        innovation_factor=factor,
        closed_loop=phi_t @ residual,
        data_input=phi_t @ gain + m,
        transition=phi_t,
        output=c,
    )


def steady_innovations(kf: SteadyFilter, measured: Float[Array, "n_times n_y"]) -> Array:
    """The innovations `ν_k = y_k − C ŝ_k` of the steady filter, from `ŝ_0 = 0`."""
    return _innovations(kf, measured)[0]


def _innovations(kf: SteadyFilter, measured):
    """Innovations `ν_k = y_k − C ŝ_k` and predicted states `ŝ_k`, from `ŝ_0 = 0`."""
    return _filter_recursion(kf.closed_loop, kf.data_input, kf.output, measured)


def _linear_recursion(transfer, inputs):
    """`x_k` for `k = 0..n−1` of `x_{k+1} = A x_k + u_k`, `x_0 = 0` (rows of `inputs`)."""

    def step(x, u):
        return transfer @ x + u, x

    zero = jnp.zeros(transfer.shape[0], inputs.dtype)
    return jax.lax.scan(step, zero, inputs)[1]


@jax.custom_jvp
def _filter_recursion(closed_loop, data_input, output, measured):
    """`(ν, Ŝ)` of the steady filter `ŝ_{k+1} = F ŝ_k + G y_k`, `ν_k = y_k − C ŝ_k`.

    Its derivative (`_filter_recursion_jvp`) is the same recursion driven by
    `dF ŝ_k + dG y_k + G dy_k`, formed for all samples at once as matrix products: the
    recursion's own derivative would form `dF ŝ_k` sample by sample, and its transpose
    (reverse mode) would accumulate the outer products `λ_{k+1} ŝ_kᵀ` into `dF` one sample at
    a time, a memory-bound update of the whole matrix per sample."""
    predicted = _linear_recursion(closed_loop, measured @ data_input.T)
    return measured - predicted @ output.T, predicted


@_filter_recursion.defjvp
def _filter_recursion_jvp(primals, tangents):
    closed_loop, data_input, output, measured = primals
    d_closed, d_input, d_output, d_measured = tangents
    innovations, predicted = _filter_recursion(*primals)
    drive = predicted @ d_closed.T + measured @ d_input.T + d_measured @ data_input.T
    d_predicted = _linear_recursion(closed_loop, drive)
    d_innovations = d_measured - predicted @ d_output.T - d_predicted @ output.T
    return (innovations, predicted), (d_innovations, d_predicted)


def steady_log_likelihood(
    kf: SteadyFilter, measured: Float[Array, "n_times n_y"], skip: int | Array = 0
) -> tuple[Float[Array, ""], Float[Array, "n_times n_y"]]:
    """The log-likelihood of `measured[skip:]` given `measured[:skip]` under the stationary
    prior, and the standardised innovations `L⁻¹ ν_k` of every sample (white, unit variance
    when the model is right)."""
    innovations, _ = _innovations(kf, measured)
    factor = kf.innovation_factor
    standardised = jsl.solve_triangular(factor, innovations.T, lower=True).T
    n_t, n_y = measured.shape
    used = (jnp.arange(n_t) >= skip).astype(measured.dtype)
    per_sample = -0.5 * jnp.sum(standardised**2, axis=1)
    constant = -jnp.sum(jnp.log(jnp.diagonal(factor))) - 0.5 * n_y * math.log(2.0 * math.pi)
    return jnp.sum(used * (per_sample + constant)), standardised


def _stein(transfer, source, n_doublings):
    """`X = Σ_i Aⁱ W Aⁱᵀ`, the solution of `X = A X Aᵀ + W`, by doubling."""

    def double(carry, _):
        x, a = carry
        return (_symmetric(x + a @ x @ a.T), a @ a), None

    (x, _), _ = jax.lax.scan(double, (_symmetric(source), transfer), None, length=n_doublings)
    return x


class SteadySmoothed(NamedTuple):
    states: Array  # (n_times, n_s) smoothed means
    covariance: Array  # (n_s, n_s) the steady smoothed covariance
    predicted: Array  # (n_times, n_s) one-step predicted means ŝ_{k|k−1}
    innovations: Array  # (n_times, n_y) raw innovations ν_k


def steady_smoother(
    kf: SteadyFilter, measured: Float[Array, "n_times n_y"], n_doublings: int = DOUBLINGS
) -> SteadySmoothed:
    """Rauch–Tung–Striebel with the steady gain `J = P_f Φ̃ᵀ P⁻¹`, backwards as one scan; the
    smoothed covariance is the steady one, `X = P_f + J (X − P) Jᵀ` (exact away from the
    record's ends, where less data are on one side)."""
    innovations, predicted = _innovations(kf, measured)
    filtered = predicted + innovations @ kf.gain.T
    # J = P_f Φ̃ᵀ P⁻¹ through the symmetric P.
    smoother_gain = jnp.linalg.solve(kf.predicted, kf.transition @ kf.filtered).T

    def step(next_smoothed, inputs):
        filtered_k, predicted_next = inputs
        smoothed = filtered_k + smoother_gain @ (next_smoothed - predicted_next)
        return smoothed, smoothed

    _, states = jax.lax.scan(step, filtered[-1], (filtered[:-1], predicted[1:]), reverse=True)
    states = jnp.concatenate([states, filtered[-1:]], axis=0)
    source = kf.filtered - smoother_gain @ kf.predicted @ smoother_gain.T
    covariance = _stein(smoother_gain, source, n_doublings)
    return SteadySmoothed(states, covariance, predicted, innovations)


def stationary_covariance(system: RoadStateSpace, max_doublings: int = 60) -> np.ndarray:
    """The state's unconditional covariance `Σ = Φ Σ Φᵀ + G Q Gᵀ` of a stationary
    `system` (its road band's lower edge above zero), host-side numpy, by doubling until the
    added term is below 1e-14 of the sum."""
    a = np.asarray(system.transition)
    g = np.asarray(system.noise_input)
    x = g @ np.asarray(system.noise_covariance) @ g.T
    for _ in range(max_doublings):
        added = a @ x @ a.T
        x = 0.5 * ((x + added) + (x + added).T)
        a = a @ a
        if np.max(np.abs(added)) <= 1e-14 * np.max(np.abs(x)):
            return x
    raise ValueError("the road-free model is not stationary: its state covariance diverges")


def warmup_samples(
    kf: SteadyFilter,
    n_times: int,
    tolerance: float = 1e-2,
    start_covariance: Array | np.ndarray | None = None,
) -> int:
    """How many samples the filter's start-up needs: the first `k` with
    `‖S^{-1/2} C F^k Σ₀^{1/2}‖₂ ≤ tolerance`, the effect on the standardised innovations of
    a start one standard deviation off, `Σ₀` the start's covariance (`start_covariance`;
    default the filter's own `P`, for a start drawn as the steady filter assumes), at most
    `n_times`. A run that begins at an arbitrary state (the car at rest where the road-free
    model expects it moving) is off by the order of the state's unconditional covariance
    (`stationary_covariance`), which in the directions the data see well is far larger than
    `P`. Host-side numpy: the norm is found at `k = 1, 2, 4, ...` by squaring `F`, then
    bisected between the last two powers (the start-up decays with `F`, so a few matrix
    powers, not one step per sample)."""
    f = np.asarray(kf.closed_loop)
    p = np.asarray(kf.predicted if start_covariance is None else start_covariance)
    vals, vecs = np.linalg.eigh(0.5 * (p + p.T))
    root = vecs * np.sqrt(np.clip(vals, 0.0, None))
    influence = np.linalg.solve(np.asarray(kf.innovation_factor), np.asarray(kf.output))

    def small(k):
        return np.linalg.norm(influence @ np.linalg.matrix_power(f, k) @ root, 2) <= tolerance

    if small(0):
        return 0
    hi = 1
    while hi < n_times and not small(hi):
        hi *= 2
    if hi >= n_times and not small(n_times):
        return n_times
    lo = hi // 2  # not small at lo (or lo = 0)
    hi = min(hi, n_times)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if small(mid) else (mid, hi)
    return hi
