"""Ride analysis in the frequency domain: frequency responses and ISO 8608 spectral metrics.

A linear ride model driven by a stationary random road is a linear filter of a Gaussian
process, so its ride metrics follow from the road's power spectral density and the model's
frequency response alone, with no simulation and no statistical error:

    E[y²] = ∫ G_d(n) · Σ_{a,b} Y_a(n) S_ab(n) Y_b(n)* dn,

over the spatial frequencies `n` [cycles/m] of the road band, where `G_d(n)` is the ISO 8608
displacement PSD, `Y_a` the response of output `y` to track `a` (left or right) and `S_ab`
the tracks' normalised cross-spectrum (1 on the diagonal, the coherence `γ(n)` off it).

**Frequency response.** At `ω = 2π·v·n` the coordinates solve the second-order system
`(K − ω² M + jω B) Q = R(ω)`, one complex `n_q × n_q` solve (seven unknowns for the full car,
not the fourteen of the state space), and each output channel reads
`y = (c_q − ω² c_a + jω c_v)·Q + (d_z + jω d_ż)·Z0` from its
[`bgjax.OutputCoefficients`][]. A wheel that runs on a track a distance `x` behind the front
axle sees that track's profile `x/v` later, exactly: its column enters `R(ω)` with
`e^{−jωx/v} = e^{−j2πnx}`, so in spatial frequency the delay does not depend on the speed.
The vehicles' wheel coordinates couple to the body only (their
suspension and their tyre), so their block of `Z(ω)` is diagonal: they are eliminated first,
one complex division each, and the body's Schur complement (at most 3 × 3) is solved by its
adjugate; a bare [`bgjax.LinearRideModel`][] gets Gauss–Jordan elimination of the whole of
`Z(ω)`. Neither pivots: `−j·Z(ω)` has the positive semi-definite Hermitian part `ω B`, so a
leading block can only be singular at an undamped mode of that block. All in real arithmetic
(real and imaginary parts apart), with the frequencies as the contiguous axis.

**Quadrature (the grid, and why).** The integrand has resonances of relative width about
twice the damping ratio of each mode, and above them, for the full car, the delay makes it
oscillate with period `1/wheelbase` in `n`. The band is cut into `panels` panels, each
integrated by `order`-point Gauss–Legendre in `ln n`; the panel breakpoints are equally spaced
in the cumulative density

    Φ(n) = α·ln n + β·x·n + γ·Σ_k [asinh((n − n_k)/s_k) − asinh((n − n_k)/S_k)],

a logarithmic base grid (`α`), a uniform one at the delay's oscillation (`β`, the wheelbase
`x`; absent without a delay) and, around each mode `k` at `n_k = ω_k/(2πv)` with half width
`s_k = σ_k/(2πv)`, panels graded geometrically in the distance to the peak, from `s_k` near
it out to `S_k = n_k` (the density `1/√(s_k² + (n − n_k)²)` is what keeps a Lorentzian
`1/(s_k² + (n − n_k)²)` smooth on every panel: a panel's width is proportional to its distance
to the pole). The modes come from the undamped eigenproblem `K φ = ω² M φ` with the modal
damping `σ_k = φ_kᵀ B φ_k / 2` (one small symmetric eigendecomposition, not the
non-symmetric one of the state matrix), and the grid is held fixed under differentiation
(`stop_gradient`) in a coordinate whose ends follow the band, so gradients are the same
quadrature applied to the derivative of the integrand, band ends included. The defaults
(`panels=16`, `order=4`: 64 frequencies) are accurate to about 2e-4 relative on the example
vehicles (damping ratios 0.2 to 0.4) and to 0.1 % down to about 0.05 (`tests/test_spectral.py`);
`panels=24` gains about an order of magnitude; a lighter-damped vehicle needs more panels.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Complex

from .._models import (
    AbstractLinearVehicle,
    FullCar,
    HalfCar,
    LinearRideModel,
    QuarterCar,
    static_tyre_loads,
)
from .._roads import (
    AbstractTrackCoherence,
    IdenticalTracks,
    RoadProfile,
    iso8608_profile,
    iso8608_roughness,
)
from .._roads._iso8608 import (
    ISO8608_MAX_SPATIAL_FREQUENCY,
    ISO8608_MIN_SPATIAL_FREQUENCY,
    REFERENCE_SPATIAL_FREQUENCY,
)
from .._roads._profile import _LAYOUTS
from .._types import Array, ArrayLike, Float, as_float, is_concrete
from ._weighting import weighting_response

__all__ = [
    "ISO8608Road",
    "RideSpectra",
    "SpectralQuadrature",
    "frequency_response",
    "spectral_ride_metrics",
]

# The wheel layout of each vehicle class, as `wheel_inputs` lays its wheels on the tracks.
_VEHICLE_LAYOUTS = {QuarterCar: "quarter_car", HalfCar: "roll_half_car", FullCar: "full_car"}


# ----------------------------------------------------------------------------------------
# The frequency response.


def _linear_model(vehicle) -> LinearRideModel:
    if isinstance(vehicle, LinearRideModel):
        return vehicle
    if isinstance(vehicle, AbstractLinearVehicle):
        return vehicle.linear_model()
    raise TypeError(
        f"expected a QuarterCar, HalfCar, FullCar or LinearRideModel, got {type(vehicle).__name__}"
    )


def _complex_solve(zr, zi, rr, ri):
    """Solve `(zr + j·zi) X = rr + j·ri` by Gauss–Jordan elimination without pivoting.

    `z*`: `(..., n, n)`, `r*`: `(..., n, m)`; real arithmetic. One loop step per pivot, each
    a rank-one update of the whole augmented matrix over every frequency and batch member at
    once. (Unrolled into one expression per entry, the elimination is a deep graph of small
    elementwise operations that XLA's CPU backend fuses and then evaluates in time
    exponential in `n`.)
    """
    n = zr.shape[-1]
    ar = jnp.concatenate([zr, rr], axis=-1)
    ai = jnp.concatenate([zi, ri], axis=-1)
    rows = jnp.arange(n)

    def step(k, state):
        ar, ai = state
        row_r = jax.lax.dynamic_index_in_dim(ar, k, axis=-2, keepdims=False)
        row_i = jax.lax.dynamic_index_in_dim(ai, k, axis=-2, keepdims=False)
        col_r = jax.lax.dynamic_index_in_dim(ar, k, axis=-1, keepdims=False)
        col_i = jax.lax.dynamic_index_in_dim(ai, k, axis=-1, keepdims=False)
        pr = jax.lax.dynamic_index_in_dim(col_r, k, axis=-1, keepdims=True)
        pi = jax.lax.dynamic_index_in_dim(col_i, k, axis=-1, keepdims=True)
        scale = 1.0 / (pr * pr + pi * pi)
        qr, qi = pr * scale, -pi * scale  # 1 / pivot
        # The pivot row over the pivot, and the multipliers (zero on the pivot row).
        ur, ui = row_r * qr - row_i * qi, row_r * qi + row_i * qr
        is_pivot = (rows == k)[:, None]
        lr = jnp.where(is_pivot, 0.0, col_r[..., None])
        li = jnp.where(is_pivot, 0.0, col_i[..., None])
        ur, ui = ur[..., None, :], ui[..., None, :]
        ar = jnp.where(is_pivot, ur, ar - (lr * ur - li * ui))
        ai = jnp.where(is_pivot, ui, ai - (lr * ui + li * ur))
        return ar, ai

    ar, ai = jax.lax.fori_loop(0, n, step, (ar, ai))
    return ar[..., n:], ai[..., n:]


def _cmul(ar, ai, br, bi):
    return ar * br - ai * bi, ar * bi + ai * br


def _small_solve(sr, si, rr, ri):
    """Solve `S X = R` for a complex `S` of size 1, 2 or 3 by its adjugate (Cramer's rule).

    Frequencies last: `s*` `(n, n, n_w)`, `r*` `(n, m, n_w)`.
    """
    n = sr.shape[0]
    e = lambda i, j: (sr[i, j], si[i, j])  # noqa: E731

    def det2(a, b, c, d):  # a d − b c
        p, q = _cmul(*a, *d), _cmul(*b, *c)
        return p[0] - q[0], p[1] - q[1]

    def neg(x):
        return -x[0], -x[1]

    if n == 1:
        adjugate = [[(jnp.ones_like(sr[0, 0]), jnp.zeros_like(sr[0, 0]))]]
        det = e(0, 0)
    elif n == 2:
        adjugate = [[e(1, 1), neg(e(0, 1))], [neg(e(1, 0)), e(0, 0)]]
        det = det2(e(0, 0), e(0, 1), e(1, 0), e(1, 1))
    elif n == 3:

        def cofactor(r, c):  # (−1)^{r+c} · minor(r, c)
            rows = [i for i in range(3) if i != r]
            cols = [j for j in range(3) if j != c]
            minor = det2(*(e(i, j) for i in rows for j in cols))
            return minor if (r + c) % 2 == 0 else neg(minor)

        adjugate = [[cofactor(j, i) for j in range(3)] for i in range(3)]
        det = (0.0, 0.0)
        for c in range(3):
            term = _cmul(*e(0, c), *adjugate[c][0])
            det = (det[0] + term[0], det[1] + term[1])
    else:  # pragma: no cover - the vehicles have at most three body coordinates
        raise ValueError(f"the adjugate solve is for 1 to 3 unknowns, got {n}")
    scale = 1.0 / (det[0] ** 2 + det[1] ** 2)
    inv_det = (det[0] * scale, -det[1] * scale)
    xr, xi = [], []
    for i in range(n):
        accumulated = (0.0, 0.0)
        for j in range(n):
            term = _cmul(adjugate[i][j][0][None], adjugate[i][j][1][None], rr[j], ri[j])
            accumulated = (accumulated[0] + term[0], accumulated[1] + term[1])
        x = _cmul(*accumulated, inv_det[0][None], inv_det[1][None])
        xr.append(x[0])
        xi.append(x[1])
    return jnp.stack(xr), jnp.stack(xi)


class _Frf(eqx.Module):
    """The pieces of `Y(ω) = C(ω) Z(ω)⁻¹ R(ω) + D(ω)` for chosen outputs and inputs.

    Inputs are road heights (`z0`, with `ż0 = jω z0`) and generalised forces. With `body`
    set, the coordinates after the first `body` ones (the wheels) are coupled to the body
    only, so that their block of `Z(ω) = K − ω² M + jω B` is diagonal: they are eliminated
    first (one complex division each) and the body's Schur complement, at most 3 × 3, is
    solved by its adjugate. Without it, Gauss–Jordan elimination of the whole of `Z`.
    """

    mass: Array
    damping: Array
    stiffness: Array
    rhs_stiffness: Array  # (n_q, n_in): K̄_p columns for road inputs, E columns for forces
    rhs_damping: Array  # (n_q, n_in): B̄_p columns for road inputs, 0 for forces
    out_position: Array  # (n_out, n_q)
    out_velocity: Array
    out_acceleration: Array
    feed_displacement: Array  # (n_out, n_in)
    feed_velocity: Array
    body: int | None = eqx.field(static=True)

    def __call__(self, omega, combine_r=None, combine_i=None):
        """`(Re Y, Im Y)` at `omega` `(n_w,)`, shape `(n_w, n_out, n_cols)`.

        `combine_*` `(n_w, n_in, n_cols)`: complex combinations of the inputs (delays,
        tracks); `None` for the inputs themselves.
        """
        # Frequencies last, contiguous in memory. The input and output sums are products of
        # the small coefficient matrices with `(n, n_cols, n_w)` arrays (their transposes are
        # products too): written as elementwise sums, XLA's CPU backend evaluated their
        # transposes in fusions that each recomputed the forward sums (the gradient cost
        # 3.9 forward calls; as products 2.2).
        w = omega
        n_in = self.rhs_stiffness.shape[1]
        if combine_r is None:
            eye = jnp.eye(n_in, dtype=w.dtype)[:, :, None]
            combine_r = jnp.broadcast_to(eye, (n_in, n_in, w.shape[0]))
            combine_i = jnp.zeros_like(combine_r)
        else:
            combine_r = jnp.moveaxis(combine_r, 0, -1)
            combine_i = jnp.moveaxis(combine_i, 0, -1)
        w, w2 = w[None, None, :], (w**2)[None, None, :]  # explicit ranks
        # R = (K̄ + jω B̄) C and the feed-through F = (D_z + jω D_ż) C, C the combinations.
        cr, ci = combine_r, combine_i
        rr = _times(self.rhs_stiffness, cr) - w * _times(self.rhs_damping, ci)
        ri = _times(self.rhs_stiffness, ci) + w * _times(self.rhs_damping, cr)
        fr = _times(self.feed_displacement, cr) - w * _times(self.feed_velocity, ci)
        fi = _times(self.feed_displacement, ci) + w * _times(self.feed_velocity, cr)
        if self.body is None:
            zr = self.stiffness[..., None] - w2 * self.mass[..., None]
            zi = w * self.damping[..., None]
            qr, qi = _complex_solve(
                jnp.moveaxis(zr, -1, 0), jnp.moveaxis(zi, -1, 0),
                jnp.moveaxis(rr, -1, 0), jnp.moveaxis(ri, -1, 0),
            )  # fmt: skip
            qr, qi = jnp.moveaxis(qr, 0, -1), jnp.moveaxis(qi, 0, -1)
        else:
            qr, qi = _body_wheel_solve(
                self.mass, self.damping, self.stiffness, omega, rr, ri, self.body
            )
        # Y = F + (c_q − ω² c_a + jω c_v) Q
        pr, pi = _times(self.out_position, qr), _times(self.out_position, qi)
        ar, ai = _times(self.out_acceleration, qr), _times(self.out_acceleration, qi)
        vr, vi = _times(self.out_velocity, qr), _times(self.out_velocity, qi)
        yr = fr + pr - w2 * ar - w * vi
        yi = fi + pi - w2 * ai + w * vr
        return jnp.moveaxis(yr, -1, 0), jnp.moveaxis(yi, -1, 0)


def _dynamic_stiffness(mass, damping, stiffness, omega):
    w = omega[None, None, :]
    return stiffness[..., None] - w**2 * mass[..., None], w * damping[..., None]


def _times(a, x):  # (p, n) · (n, m, n_w), per frequency
    return jnp.einsum("ab,bmw->amw", a, x)


@functools.partial(jax.custom_jvp, nondiff_argnums=(6,))
def _body_wheel_solve(mass, damping, stiffness, omega, rr, ri, body: int):
    """`Z(ω) X = R` with `Z = K − ω² M + jω B` `(n, n)` whose last `n − body` coordinates (the
    wheels) couple to the first `body` only, so that their block is diagonal.

    Frequencies last: `omega` `(n_w,)`, `r*` `(n, m, n_w)`. Differentiated as a linear solve
    (`dX = Z⁻¹(dR − dZ X)`, `jax.lax.custom_linear_solve`), so that reverse mode is one solve
    with `Zᴴ`: through the elimination's expressions it would keep `(n, n, n_w)` cotangents of
    `Z` in memory, many times the forward's traffic.
    """
    zr, zi = _dynamic_stiffness(mass, damping, stiffness, omega)
    # A barrier: fused into its consumers, the elimination's expressions are evaluated once
    # per consumer (six times the cost of the solve itself).
    return jax.lax.optimization_barrier(_body_wheel_elimination(zr, zi, rr, ri, body))


@_body_wheel_solve.defjvp
def _body_wheel_solve_jvp(body, primals, tangents):
    mass, damping, stiffness, omega, rr, ri = primals
    d_mass, d_damping, d_stiffness, d_omega, d_rr, d_ri = tangents
    xr, xi = _body_wheel_solve(*primals, body)
    zr, zi = _dynamic_stiffness(mass, damping, stiffness, omega)
    w, dw = omega[None, None, :], d_omega[None, None, :]
    # dZ X with dZ = dK − ω² dM − 2ω dω M + j(ω dB + dω B), as products of the (n, n)
    # tangents: their transposes are contractions, with no (n, n, n_w) array between.

    def dz_times(yr, yi):
        re = _times(d_stiffness, yr) - _times(d_mass, w**2 * yr) - 2.0 * _times(mass, w * dw * yr)
        im = _times(d_damping, w * yi) + _times(damping, dw * yi)
        return re, im

    a_r, a_i = dz_times(xr, xi)  # (dZr Xr, dZi Xi)
    b_r, b_i = dz_times(xi, xr)  # (dZr Xi, dZi Xr)
    rhs = (d_rr - (a_r - a_i), d_ri - (b_r + b_i))

    def matvec(x):
        return (
            jnp.einsum("abw,bmw->amw", zr, x[0]) - jnp.einsum("abw,bmw->amw", zi, x[1]),
            jnp.einsum("abw,bmw->amw", zr, x[1]) + jnp.einsum("abw,bmw->amw", zi, x[0]),
        )

    def solve(_, b):
        return _body_wheel_elimination(zr, zi, b[0], b[1], body)

    def transpose_solve(_, b):  # the real transpose of Z is Zᴴ, whose wheel block is diagonal
        return _body_wheel_elimination(zr.swapaxes(0, 1), -zi.swapaxes(0, 1), b[0], b[1], body)

    dx = jax.lax.custom_linear_solve(matvec, rhs, solve, transpose_solve)
    return (xr, xi), dx


def _body_wheel_elimination(zr, zi, rr, ri, body: int):
    """The solve of `_body_wheel_solve`, `Z` given. Each entry is read many times: fused into
    the elimination, an input that is an expression (a cotangent, in reverse mode) would be
    evaluated at every read, so the inputs and the body's solution are materialised first
    (barriers)."""
    zr, zi, rr, ri = jax.lax.optimization_barrier((zr, zi, rr, ri))
    b, n = body, zr.shape[0]
    scale = 1.0 / (zr[b:, b:].diagonal().T ** 2 + zi[b:, b:].diagonal().T ** 2)
    inv_r = jnp.stack([zr[c, c] for c in range(b, n)]) * scale  # 1 / d, (n_w_heels, n_w)
    inv_i = -jnp.stack([zi[c, c] for c in range(b, n)]) * scale
    # S = Z_bb − Σ_c Z_bc Z_cb / d_c,   r_b = R_b − Σ_c Z_bc R_c / d_c
    sr, si = zr[:b, :b], zi[:b, :b]
    ur, ui = rr[:b], ri[:b]
    for c in range(b, n):
        gr, gi = _cmul(zr[:b, c], zi[:b, c], inv_r[None, c - b], inv_i[None, c - b])
        tr, ti = _cmul(gr[:, None], gi[:, None], zr[None, c, :b], zi[None, c, :b])
        sr, si = sr - tr, si - ti
        tr, ti = _cmul(gr[:, None], gi[:, None], rr[None, c], ri[None, c])
        ur, ui = ur - tr, ui - ti
    xb_r, xb_i = jax.lax.optimization_barrier(_small_solve(sr, si, ur, ui))
    xw_r, xw_i = [], []
    for c in range(b, n):
        vr, vi = rr[c], ri[c]
        for i in range(b):
            tr, ti = _cmul(zr[None, c, i], zi[None, c, i], xb_r[i], xb_i[i])
            vr, vi = vr - tr, vi - ti
        vr, vi = _cmul(vr, vi, inv_r[None, c - b], inv_i[None, c - b])
        xw_r.append(vr)
        xw_i.append(vi)
    return (
        jnp.concatenate([xb_r, jnp.stack(xw_r)], axis=0),
        jnp.concatenate([xb_i, jnp.stack(xw_i)], axis=0),
    )


# The coordinates of each vehicle's body; the rest are its wheels, each coupled to the body
# only (its suspension and its tyre), so that their block of `Z(ω)` is diagonal.
_BODY_COORDINATES = {QuarterCar: 1, HalfCar: 2, FullCar: 3}


def _frf(
    model: LinearRideModel,
    inputs: Sequence[str],
    outputs: Sequence[str],
    body: int | None = None,
) -> _Frf:
    n_q, _, _, _ = model.sizes
    mass, damping, stiffness = model.mbk()
    force, road_stiffness, road_damping = model.input_matrices()
    cols_k, cols_b, feed_z, feed_v = [], [], [], []
    coefficients = model._output_matrices()
    chosen = [model.output_names.index(name) for name in outputs]
    coefficients = type(coefficients)(*(c[np.asarray(chosen, dtype=int)] for c in coefficients))
    T, T_road = model.transformer, model.road_transformer
    feed_road_z = coefficients.road_displacement - coefficients.deflection @ T_road
    for name in inputs:
        if name in model.road_inputs:
            i = model.road_inputs.index(name)
            cols_k.append(road_stiffness[:, i])
            cols_b.append(road_damping[:, i])
            feed_z.append(feed_road_z[:, i])
            feed_v.append(coefficients.road_velocity[:, i])
        else:
            i = model.force_inputs.index(name)
            cols_k.append(force[:, i])
            cols_b.append(jnp.zeros(n_q, force.dtype))
            feed_z.append(coefficients.force[:, i])
            feed_v.append(jnp.zeros(len(outputs), force.dtype))
    return _Frf(
        mass=mass,
        damping=damping,
        stiffness=stiffness,
        rhs_stiffness=jnp.stack(cols_k, axis=1),
        rhs_damping=jnp.stack(cols_b, axis=1),
        out_position=coefficients.position + coefficients.deflection @ T,
        out_velocity=coefficients.velocity,
        out_acceleration=coefficients.acceleration,
        feed_displacement=jnp.stack(feed_z, axis=1),
        feed_velocity=jnp.stack(feed_v, axis=1),
        body=body,
    )


def _check_names(given, known, what, model) -> tuple[str, ...]:
    given = tuple(given)
    unknown = [name for name in given if name not in known]
    if unknown:
        raise ValueError(f"unknown {what} {unknown}; the model has {known}")
    if not given:
        raise ValueError(f"no {what} chosen")
    if len(set(given)) != len(given):
        raise ValueError(f"{what} must be unique, got {given}")
    return given


def frequency_response(
    vehicle,
    frequencies: Float[ArrayLike, "*shape"],
    *,
    inputs: Sequence[str] | None = None,
    outputs: Sequence[str] | None = None,
) -> Complex[Array, "*shape n_outputs n_inputs"]:
    """The complex frequency response from named inputs to named output channels.

    `H(f)[o, i]` is the steady-state complex amplitude of output `o` for a unit harmonic
    input `i`, `e^{j2πft}`: a road height under one wheel (its rate `ż0 = j2πf·z0` goes with
    it, as it does on a real road) or a generalised force. It is computed from the
    second-order equations `(K − ω² M + jω B) Q = R(ω)` (see the module notes), with no
    eigendecomposition; `jit`, `vmap` and both modes of differentiation apply.

    **Arguments:**

    - `vehicle`: a [`bgjax.QuarterCar`][], [`bgjax.HalfCar`][], [`bgjax.FullCar`][] (corner
      geometry modules included) or a [`bgjax.LinearRideModel`][].
    - `frequencies`: frequencies `f` [Hz], any shape.
    - `inputs`: input names, from the model's `road_inputs` (e.g. `"road_FL"`, a road height
      [m]) and `force_inputs` (e.g. `"heave_force"` [N] or a moment [N m]); default: all road
      inputs, then all force inputs.
    - `outputs`: output channel names (the model's `output_names`); default: all.

    **Returns:** a complex array of shape `frequencies.shape + (n_outputs, n_inputs)`, in the
    output unit per input unit (e.g. (m/s²)/m, N/m).
    """
    model = _linear_model(vehicle)
    inputs = _check_names(
        model.road_inputs + model.force_inputs if inputs is None else inputs,
        model.road_inputs + model.force_inputs,
        "inputs",
        model,
    )
    outputs = _check_names(
        model.output_names if outputs is None else outputs, model.output_names, "outputs", model
    )
    body = _BODY_COORDINATES.get(type(vehicle))
    return _frequency_response(model, as_float(frequencies), inputs, outputs, body)


@eqx.filter_jit
def _frequency_response(model, frequencies, inputs, outputs, body):
    shape = frequencies.shape
    omega = 2.0 * jnp.pi * frequencies.reshape(-1)
    yr, yi = _frf(model, inputs, outputs, body)(omega)
    return (yr + 1j * yi).reshape(shape + yr.shape[1:])


# ----------------------------------------------------------------------------------------
# The quadrature.


class SpectralQuadrature(eqx.Module):
    """How [`bgjax.spectral_ride_metrics`][] integrates over the road band.

    `panels` panels of `order`-point Gauss–Legendre in `ln n` (so `panels·order`
    frequencies), with breakpoints equally spaced in a density that grades them around the
    vehicle's modes (module notes of `bgjax._metrics._spectral`). All fields are static.

    **Arguments:**

    - `panels`: the number of panels (default 16).
    - `order`: Gauss–Legendre points per panel (default 4).
    - `log_density`: `α`, the base grid's panels per e-fold of `n` before normalisation.
    - `delay_density`: `β`, panels per oscillation of the wheelbase delay.
    - `mode_density`: `γ`, the weight of each mode's graded panels.
    """

    panels: int = eqx.field(default=16, static=True)
    order: int = eqx.field(default=4, static=True)
    log_density: float = eqx.field(default=1.0, static=True)
    delay_density: float = eqx.field(default=1.0, static=True)
    mode_density: float = eqx.field(default=1.0, static=True)

    def __check_init__(self):
        if not (isinstance(self.panels, int) and self.panels >= 1):
            raise ValueError(f"panels must be a positive int, got {self.panels!r}")
        if not (isinstance(self.order, int) and 1 <= self.order <= 32):
            raise ValueError(f"order must be an int from 1 to 32, got {self.order!r}")
        for name in ("log_density", "delay_density", "mode_density"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and non-negative, got {value!r}")
        if self.log_density <= 0:
            raise ValueError("log_density must be positive (the base grid spans the band)")


def _modes(mass, damping, stiffness):
    """Undamped natural frequencies `ω_k` [rad/s] and modal decay rates `σ_k` [1/s]."""
    chol = jnp.linalg.cholesky(mass)
    solve = jax.scipy.linalg.solve_triangular
    left = solve(chol, stiffness, lower=True)
    scaled = solve(chol, left.T, lower=True)  # L⁻¹ K L⁻ᵀ
    omega2, vectors = jnp.linalg.eigh(0.5 * (scaled + scaled.T))
    shapes = solve(chol.T, vectors, lower=False)  # mass-normalised mode shapes
    sigma = 0.5 * jnp.einsum("ik,ij,jk->k", shapes, damping, shapes)
    return jnp.sqrt(jnp.maximum(omega2, 0.0)), sigma, omega2


def _cumulative(u, centres, widths, outer, delay, quadrature: SpectralQuadrature):
    """`Φ` at `u = ln n` (the grading density's integral), `centres` etc. in cycles/m."""
    n = jnp.exp(u)[..., None]
    lead = (None,) * jnp.ndim(u)
    centres, widths, outer = centres[lead], widths[lead], outer[lead]
    # asinh(d/s) − asinh(d/S) as one asinh, asinh(x) − asinh(y) = asinh(x√(1+y²) − y√(1+x²)),
    # its argument in a form without cancellation; asinh by its logarithm (the grid needs no
    # more accuracy, and this is a third of the cost of two `arcsinh`s over the table).
    d = n - centres
    z = (
        d
        * (outer - widths)
        * (outer + widths)
        / (widths * outer * (jnp.sqrt(outer**2 + d**2) + jnp.sqrt(widths**2 + d**2)))
    )
    modes = jnp.sign(z) * jnp.log(jnp.abs(z) + jnp.sqrt(z * z + 1.0))
    return (
        quadrature.log_density * u
        + quadrature.delay_density * delay * n[..., 0]
        + quadrature.mode_density * jnp.sum(modes, axis=-1)
    )


_TABLE = 128


def _nodes(u_low, u_high, centres, widths, outer, delay, quadrature: SpectralQuadrature):
    """Gauss–Legendre nodes and weights in `ξ ∈ [0, 1]` (`u = u_low + (u_high − u_low)·ξ`)."""
    phi = lambda u: _cumulative(u, centres, widths, outer, delay, quadrature)  # noqa: E731
    p_low, p_high = phi(u_low), phi(u_high)
    targets = p_low + (p_high - p_low) * jnp.arange(1, quadrature.panels) / quadrature.panels
    # Φ⁻¹ by interpolation in a table of Φ on a fine logarithmic grid: a handful of
    # vectorised operations (a bisection loop costs more, in XLA's per-operation overhead,
    # than the whole frequency response). Its cells are ln(n_high/n_low)/_TABLE wide in
    # ln n, 4.3 % for the ISO band (512 cells gave the same accuracy on the test vehicles
    # at three times the cost); within a cell the breakpoints are spread linearly, which
    # is all the grading a resonance narrower than that gets.
    table_u = u_low + (u_high - u_low) * jnp.linspace(0.0, 1.0, _TABLE)
    table_phi = phi(table_u)
    span = u_high - u_low
    inner = (jnp.interp(targets, table_phi, table_u) - u_low) / span
    breaks = jnp.concatenate([jnp.zeros(1), inner, jnp.ones(1)])
    x, w = np.polynomial.legendre.leggauss(quadrature.order)
    left, width = breaks[:-1, None], jnp.diff(breaks)[:, None]
    nodes = left + 0.5 * width * (1.0 + x[None, :])
    weights = 0.5 * width * w[None, :]
    return nodes.reshape(-1), weights.reshape(-1)


# ----------------------------------------------------------------------------------------
# Spectral ride metrics.


class RideSpectra(eqx.Module):
    """The output PSDs on the quadrature nodes of [`bgjax.spectral_ride_metrics`][].

    `Σ weights · psd[:, o]` is the mean square of output `o` (the RMS², before the metric's
    own scaling); `psd` is one-sided, per Hz.

    **Fields:**

    - `frequencies`: the nodes' temporal frequencies `f = v·n` [Hz], `(n_nodes,)`.
    - `spatial_frequencies`: the nodes' spatial frequencies `n` [cycles/m].
    - `weights`: quadrature weights in Hz, `(n_nodes,)`.
    - `psd`: the output PSDs [unit²/Hz], `(n_nodes, n_outputs)`; `comfort_wk` is the
      Wk-weighted body acceleration.
    - `output_names`: the columns of `psd`.
    """

    frequencies: Float[Array, " n_nodes"]
    spatial_frequencies: Float[Array, " n_nodes"]
    weights: Float[Array, " n_nodes"]
    psd: Float[Array, "n_nodes n_outputs"]
    output_names: tuple[str, ...] = eqx.field(static=True)


def spectral_ride_metrics(
    vehicle,
    speed: Float[ArrayLike, ""],
    *,
    road_class: str | None = None,
    roughness: Float[ArrayLike, ""] | None = None,
    waviness: Float[ArrayLike, ""] = 2.0,
    min_spatial_frequency: Float[ArrayLike, ""] = ISO8608_MIN_SPATIAL_FREQUENCY,
    max_spatial_frequency: Float[ArrayLike, ""] = ISO8608_MAX_SPATIAL_FREQUENCY,
    tracks: AbstractTrackCoherence | None = None,
    wheelbase: Float[ArrayLike, ""] | None = None,
    quadrature: SpectralQuadrature = SpectralQuadrature(),
    return_psd: bool = False,
) -> dict[str, Array] | tuple[dict[str, Array], RideSpectra]:
    """Ride metrics on a random ISO 8608 road at constant speed, exactly in expectation.

    The stationary response of the linear model to the road of
    [`bgjax.iso8608_profile`][] (the same PSD `G_d(n) = G_d(n0)·(n/n0)^(−w)` on the same
    band, the same track models) driven at `speed` as [`bgjax.wheel_inputs`][] lays it under
    the wheels, integrated over the band (module notes): the limit that
    [`bgjax.ride_metrics`][] of ever longer simulations tends to, at a fraction of the cost
    and without its statistical error. `jit`, `vmap` and `grad` apply, through the vehicle's
    parameters, the speed, the roughness and the waviness.

    **Arguments:**

    - `vehicle`: a [`bgjax.QuarterCar`][], [`bgjax.HalfCar`][] or [`bgjax.FullCar`][]
      (corner geometry modules included).
    - `speed`: forward speed [m/s], positive.
    - `road_class`, `roughness`, `waviness`, `min_spatial_frequency`,
      `max_spatial_frequency`: the road's PSD and band, as for [`bgjax.iso8608_profile`][]
      (exactly one of `road_class` and `roughness`; band default ISO 8608's 0.011 to 2.83
      cycles/m).
    - `tracks`: `None` (one track under both sides), or [`bgjax.IdenticalTracks`][],
      [`bgjax.IndependentTracks`][], [`bgjax.ExponentialCoherence`][] for two.
    - `wheelbase`: front to rear axle [m], whose track the rear wheels see
      `wheelbase/speed` later (`e^{−jω·wheelbase/speed}`); default the full car's `a + b`.
      The quarter and the roll-plane half car have none: giving one raises.
    - `quadrature`: a [`bgjax.SpectralQuadrature`][] (the grid).
    - `return_psd`: also return the output PSDs on the quadrature nodes.

    **Returns:** a dict with the keys of [`bgjax.ride_metrics`][] that a spectrum defines,
    `comfort_wk` (Wk-weighted RMS of the body's vertical acceleration [m/s²]),
    `working_space_rms_<c>` [m] and `tyre_load_ratio_<c>` (dynamic tyre load RMS over the
    static load), plus `<channel>_rms` for the body's accelerations (`heave_acceleration`,
    `roll_acceleration`, `pitch_acceleration`, or the quarter car's `sprung_acceleration`;
    unweighted, m/s² or rad/s²); each a scalar. Peaks (`working_space_peak_<c>`) have no
    spectral counterpart. With `return_psd`, `(metrics, spectra)`, spectra a
    [`bgjax.RideSpectra`][].

    Bad input raises `ValueError` when it is concrete: a non-positive speed, a band that is
    not `0 < min < max` (the PSD is not defined at `n = 0`), a vehicle that is not
    asymptotically stable (an undamped or a rigid-body mode), a `wheelbase` for a layout that
    has none. Traced (under `jit` or `vmap`), the same faults give NaN metrics for that member
    only.
    """
    layout = _VEHICLE_LAYOUTS.get(type(vehicle))
    if layout is None:
        raise TypeError(
            "spectral_ride_metrics needs a QuarterCar, HalfCar or FullCar (it lays the road "
            f"under the wheels by the vehicle's layout), got {type(vehicle).__name__}"
        )
    if (road_class is None) == (roughness is None):
        raise ValueError("Give exactly one of `road_class` (a letter A to H) or `roughness`.")
    if road_class is not None:
        roughness = iso8608_roughness(road_class)
    if tracks is not None and not isinstance(tracks, AbstractTrackCoherence):
        raise ValueError(
            "`tracks` must be None (one track) or an AbstractTrackCoherence such as "
            f"IdenticalTracks(); got {tracks!r}."
        )
    if not isinstance(quadrature, SpectralQuadrature):
        raise ValueError(f"quadrature must be a SpectralQuadrature, got {quadrature!r}")
    wheels = _LAYOUTS[layout]
    has_wheelbase = any(behind > 0 for _, _, behind in wheels)
    if wheelbase is not None and not has_wheelbase:
        raise ValueError(
            f"a {type(vehicle).__name__} has no wheelbase (all its wheels are on one axle); "
            "do not pass `wheelbase`"
        )
    if has_wheelbase and wheelbase is None:
        wheelbase = vehicle.a + vehicle.b
    scalars = {
        "speed": speed,
        "roughness": roughness,
        "waviness": waviness,
        "min_spatial_frequency": min_spatial_frequency,
        "max_spatial_frequency": max_spatial_frequency,
        "wheelbase": 0.0 if wheelbase is None else wheelbase,
    }
    for name, value in scalars.items():
        scalars[name] = as_float(value)
        if scalars[name].shape != ():
            raise ValueError(f"`{name}` must be a scalar, got shape {scalars[name].shape}")
    metrics, spectra, faults = _spectral_metrics(
        vehicle,
        tracks,
        quadrature,
        layout=layout,
        **scalars,
    )
    if is_concrete(vehicle, scalars, tracks):  # traced: NaN for the faulty members instead
        for message, bad in faults.items():
            if bool(np.any(np.asarray(bad))):
                raise ValueError(message)
    if return_psd:
        return metrics, spectra
    return metrics


_FAULTS = {
    "speed": "`speed` must be finite and positive",
    "band": (
        "the band must satisfy 0 < min_spatial_frequency < max_spatial_frequency < inf (the "
        "ISO 8608 PSD is not defined at n = 0)"
    ),
    "roughness": "`roughness` must be finite and positive, and `waviness` finite and >= 0",
    "wheelbase": "`wheelbase` must be finite and positive",
    "stability": (
        "the vehicle is not asymptotically stable (an undamped or rigid-body mode, or an "
        "eigenvalue in the right half-plane): its response to a random road is unbounded"
    ),
}


@eqx.filter_jit
def _spectral_metrics(
    vehicle,
    tracks,
    quadrature: SpectralQuadrature,
    *,
    layout: str,
    speed,
    roughness,
    waviness,
    min_spatial_frequency,
    max_spatial_frequency,
    wheelbase,
):
    model = vehicle.linear_model()
    names = model.output_names
    body = "heave_acceleration" if "heave_acceleration" in names else "sprung_acceleration"
    accelerations = [
        n for n in ("heave_acceleration", "roll_acceleration", "pitch_acceleration") if n in names
    ] or ["sprung_acceleration"]
    deflections = [n for n in names if n.startswith("suspension_deflection")]
    tyres = [n for n in names if n.startswith("tyre_load")]
    outputs = tuple(accelerations + deflections + tyres)
    frf = _frf(model, model.road_inputs, outputs, _BODY_COORDINATES[type(vehicle)])

    faults = {
        _FAULTS["speed"]: ~(jnp.isfinite(speed) & (speed > 0)),
        _FAULTS["band"]: ~(
            (min_spatial_frequency > 0)
            & (max_spatial_frequency > min_spatial_frequency)
            & jnp.isfinite(max_spatial_frequency)
        ),
        _FAULTS["roughness"]: ~(
            jnp.isfinite(roughness) & (roughness > 0) & jnp.isfinite(waviness) & (waviness >= 0)
        ),
    }
    wheels = _LAYOUTS[layout]
    delayed = any(behind > 0 for _, _, behind in wheels)
    if delayed:
        faults[_FAULTS["wheelbase"]] = ~(jnp.isfinite(wheelbase) & (wheelbase > 0))
    omega_modes, sigma, omega2 = _modes(
        *(jax.lax.stop_gradient(x) for x in (frf.mass, frf.damping, frf.stiffness))
    )
    scale = jnp.max(omega2)
    faults[_FAULTS["stability"]] = ~jnp.all(
        (omega2 > 1e-12 * scale) & (sigma > 1e-9 * jnp.sqrt(scale))
    )
    bad = jnp.any(jnp.stack(list(faults.values())))

    # Safe stand-ins where the input is bad, so that the grid stays finite; NaN at the end.
    safe = lambda x, good: jnp.where(bad, good, x)  # noqa: E731
    speed_s = safe(speed, 1.0)
    n_low = safe(min_spatial_frequency, ISO8608_MIN_SPATIAL_FREQUENCY)
    n_high = safe(max_spatial_frequency, ISO8608_MAX_SPATIAL_FREQUENCY)
    wheelbase_s = safe(wheelbase, 1.0)
    u_low, u_high = jnp.log(n_low), jnp.log(n_high)

    # The grid, fixed under differentiation in ξ.
    stop = jax.lax.stop_gradient
    speed_g = stop(speed_s)
    centres = stop(omega_modes) / (2 * jnp.pi * speed_g)
    widths = jnp.clip(stop(jnp.where(bad, 1.0, sigma)), 1e-6 * stop(omega_modes), None) / (
        2 * jnp.pi * speed_g
    )
    widths = jnp.maximum(widths, 1e-12)
    outer = jnp.maximum(centres, 2.0 * widths)
    xi, xi_weights = _nodes(
        stop(u_low),
        stop(u_high),
        centres,
        widths,
        outer,
        stop(wheelbase_s) if delayed else 0.0,
        quadrature,
    )
    span = u_high - u_low
    n = jnp.exp(u_low + span * xi)
    dn = span * n * xi_weights  # dn = n du, du = span dξ
    omega = 2 * jnp.pi * speed_s * n

    # Wheel columns combined per track: delay phase e^{−j2πn·x} for a wheel x behind.
    # One column per track; identical tracks are one (their wheels' columns add up).
    n_cols = 1 if tracks is None or isinstance(tracks, IdenticalTracks) else 2
    behind = np.array([b for _, _, b in wheels])
    column_of = [min(t, n_cols - 1) for _, t, _ in wheels]
    selection = np.zeros((len(wheels), n_cols))
    selection[np.arange(len(wheels)), column_of] = 1.0

    # |Y|² summed over the tracks with their coherence, at every node at once (with the
    # solve's barriers, a loop over the panels only adds its per-step cost: measured, the
    # frequency response 60 µs per member of a batch of 256 at once, 113 µs as a loop).
    # e^{−j2πn·x} for a wheel x behind the front axle, in its track's column:
    phase = -2 * jnp.pi * n[:, None] * (behind[None, :] * wheelbase_s)
    cr = jnp.cos(phase)[..., None] * selection[None]
    ci = jnp.sin(phase)[..., None] * selection[None]
    yr, yi = frf(omega, cr, ci)  # (n_nodes, n_out, n_cols)
    power = jnp.sum(yr**2 + yi**2, axis=-1)
    if n_cols == 2:
        cross = yr[..., 0] * yr[..., 1] + yi[..., 0] * yi[..., 1]
        power = power + 2.0 * tracks(n)[:, None] * cross
    road_psd = roughness * (n / REFERENCE_SPATIAL_FREQUENCY) ** (-waviness)
    # G_z(f) df = G_d(n) dn: the PSD per Hz is G_d(n)/v.
    psd = road_psd[:, None] * power / speed_s
    weighted = psd[:, outputs.index(body)] * jnp.abs(weighting_response(speed_s * n, "Wk")) ** 2
    weights_hz = speed_s * dn
    mean_square = weights_hz @ psd

    def root(x):
        positive = x > 0
        return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)

    nan = jnp.asarray(jnp.nan, psd.dtype)
    guard = lambda x: jnp.where(bad, nan, x)  # noqa: E731
    metrics = {"comfort_wk": guard(root(weights_hz @ weighted))}
    for name in deflections:
        suffix = name[len("suspension_deflection") :]
        metrics[f"working_space_rms{suffix}"] = guard(root(mean_square[outputs.index(name)]))
    static = static_tyre_loads(vehicle)
    for i, name in enumerate(tyres):
        suffix = name[len("tyre_load") :]
        metrics[f"tyre_load_ratio{suffix}"] = guard(
            root(mean_square[outputs.index(name)]) / static[i]
        )
    for name in accelerations:
        metrics[f"{name}_rms"] = guard(root(mean_square[outputs.index(name)]))
    spectra = RideSpectra(
        frequencies=speed_s * n,
        spatial_frequencies=n,
        weights=weights_hz,
        psd=guard(jnp.concatenate([weighted[:, None], psd], axis=1)),
        output_names=("comfort_wk",) + outputs,
    )
    return metrics, spectra, faults


# ----------------------------------------------------------------------------------------
# A stationary road as a spectrum.


class ISO8608Road(eqx.Module):
    """A stationary random ISO 8608 road described by its spectrum, not by a realisation.

    What [`bgjax.iso8608_profile`][] draws one profile of (the same arguments, the same PSD
    `G_d(n) = G_d(n0)·(n/n0)^(−w)` on the same band, the same track models), kept as the
    spectrum itself: [`bgjax.design`][] and [`bgjax.pareto_front`][] evaluate such a road by
    [`bgjax.spectral_ride_metrics`][], exactly and without a simulation, and [`profile`][]
    draws a realisation for the time domain.

    **Arguments:**

    - `road_class`: an ISO 8608 class letter `"A"` to `"H"`; or give `roughness`.
    - `roughness`: `G_d(n0)` [m³], positive.
    - `waviness`: the PSD exponent `w` (2 in ISO 8608).
    - `min_spatial_frequency`, `max_spatial_frequency`: the band [cycles/m] (ISO 8608's 0.011
      to 2.83 by default).
    - `tracks`: `None` (one track under both sides), or [`bgjax.IdenticalTracks`][],
      [`bgjax.IndependentTracks`][], [`bgjax.ExponentialCoherence`][] for two.
    - `quadrature`: the [`bgjax.SpectralQuadrature`][] of its spectral metrics.

    The numbers are array leaves (differentiable; another roughness does not recompile a
    design); `road_class` is a label, `tracks`' type and `quadrature` are structure.
    """

    roughness: Float[Array, ""]
    waviness: Float[Array, ""]
    min_spatial_frequency: Float[Array, ""]
    max_spatial_frequency: Float[Array, ""]
    tracks: AbstractTrackCoherence | None
    quadrature: SpectralQuadrature = eqx.field(static=True)
    road_class: str | None = eqx.field(static=True)

    def __init__(
        self,
        road_class: str | None = None,
        *,
        roughness: Float[ArrayLike, ""] | None = None,
        waviness: Float[ArrayLike, ""] = 2.0,
        min_spatial_frequency: Float[ArrayLike, ""] = ISO8608_MIN_SPATIAL_FREQUENCY,
        max_spatial_frequency: Float[ArrayLike, ""] = ISO8608_MAX_SPATIAL_FREQUENCY,
        tracks: AbstractTrackCoherence | None = None,
        quadrature: SpectralQuadrature = SpectralQuadrature(),
    ):
        if (road_class is None) == (roughness is None):
            raise ValueError("Give exactly one of `road_class` (a letter A to H) or `roughness`.")
        if road_class is not None:
            roughness = iso8608_roughness(road_class)  # raises for an unknown class
            road_class = str(road_class).upper()
        if tracks is not None and not isinstance(tracks, AbstractTrackCoherence):
            raise ValueError(
                "`tracks` must be None (one track) or an AbstractTrackCoherence such as "
                f"IdenticalTracks(); got {tracks!r}."
            )
        if not isinstance(quadrature, SpectralQuadrature):
            raise ValueError(f"quadrature must be a SpectralQuadrature, got {quadrature!r}")
        self.roughness = as_float(roughness)
        self.waviness = as_float(waviness)
        self.min_spatial_frequency = as_float(min_spatial_frequency)
        self.max_spatial_frequency = as_float(max_spatial_frequency)
        self.tracks = tracks
        self.quadrature = quadrature
        self.road_class = road_class
        for name in ("roughness", "waviness", "min_spatial_frequency", "max_spatial_frequency"):
            value = getattr(self, name)
            if value.shape != ():
                raise ValueError(f"ISO8608Road `{name}` must be a scalar, got shape {value.shape}")
        if is_concrete(self.roughness, self.waviness):
            if not (np.isfinite(float(self.roughness)) and float(self.roughness) > 0):
                raise ValueError(_FAULTS["roughness"])
            if not (np.isfinite(float(self.waviness)) and float(self.waviness) >= 0):
                raise ValueError(_FAULTS["roughness"])
        if is_concrete(self.min_spatial_frequency, self.max_spatial_frequency):
            low, high = float(self.min_spatial_frequency), float(self.max_spatial_frequency)
            if not (0 < low < high < np.inf):
                raise ValueError(_FAULTS["band"])

    @property
    def label(self) -> str:
        """`"class C"`, or the roughness for a road given by `roughness`."""
        if self.road_class is not None:
            return f"class {self.road_class}"
        return f"G_d(n0) = {float(self.roughness):.3g} m^3"

    def ride_metrics(
        self, vehicle, speed: Float[ArrayLike, ""], *, wheelbase=None, return_psd: bool = False
    ):
        """[`bgjax.spectral_ride_metrics`][] of `vehicle` on this road at `speed` [m/s]."""
        return spectral_ride_metrics(
            vehicle,
            speed,
            roughness=self.roughness,
            waviness=self.waviness,
            min_spatial_frequency=self.min_spatial_frequency,
            max_spatial_frequency=self.max_spatial_frequency,
            tracks=self.tracks,
            wheelbase=wheelbase,
            quadrature=self.quadrature,
            return_psd=return_psd,
        )

    def profile(self, key, *, length: float, spacing: float) -> RoadProfile:
        """One realisation of this road, [`bgjax.iso8608_profile`][] with its spectrum: for a
        time-domain evaluation. ISO 8608's default band is narrowed to what the record
        resolves, as `iso8608_profile` does; another band must be resolved by the record."""
        return iso8608_profile(
            key,
            length=length,
            spacing=spacing,
            roughness=self.roughness,
            waviness=self.waviness,
            min_spatial_frequency=_unless(
                self.min_spatial_frequency, ISO8608_MIN_SPATIAL_FREQUENCY
            ),
            max_spatial_frequency=_unless(
                self.max_spatial_frequency, ISO8608_MAX_SPATIAL_FREQUENCY
            ),
            tracks=self.tracks,
        )


def _unless(value, default):
    """`None` for ISO 8608's own band end (`iso8608_profile` narrows it to what the record
    resolves), else the value."""
    value = float(value)
    return None if value == default else value
