"""ISO 2631-1:1997 frequency weightings (Annex A) and their exact sampled form.

Every weighting of ISO 2631-1 Annex A (and of ISO 8041, which repeats them) is a cascade of
second-order analog sections in `s = j·2πf`:

- band limiting, 2nd-order Butterworth high pass at `f1` and low pass at `f2`
  (`Q1 = Q2 = 1/√2`): `Hh = 1 / (1 + √2·ω1/s + (ω1/s)²)`, `Hl = 1 / (1 + √2·s/ω2 + (s/ω2)²)`;
- acceleration–velocity transition: `Ht = (1 + s/ω3) / (1 + s/(Q4·ω4) + (s/ω4)²)`;
- upward step: `Hs = (1 + s/(Q5·ω5) + (s/ω5)²) / (1 + s/(Q6·ω6) + (s/ω6)²) · (ω5/ω6)²`;

and `W = K · Hh · Hl · Ht · Hs`, with `ωi = 2π·fi`. A frequency given as infinite in the
standard's table drops its factor; here that is `None`.

**Sampled signals.** [`frequency_weighted_acceleration`][] applies the analog filter *exactly*
to the signal that is linear between samples (first-order hold), from rest: it is what
`scipy.signal.lsim(..., interp=True)` computes, to round-off. The filter is split into its
modes `W(s) = Σ rᵢ / (s − pᵢ)` (all poles are simple), each mode's first-order-hold recursion
is summed in closed form into the discrete impulse response of the whole record, and that is
applied by one FFT convolution: no loop over time, `O(N log N)`, and `jit`/`vmap`/`grad` work.

**State space.** [`FrequencyWeighting.state_space`][] gives the same analog filter as a real
state-space system (the sections in series, 2 states each), for recursions that weight as
they go: discretised with [`bgjax.foh_discretisation`][] and started at rest, its recursion
over the samples computes what the FFT route computes, to round-off, start transient
included (both routes are causal, from rest at the first sample). [`bgjax.sweep`][] carries
the Wk filter's states beside the car's this way, so that its comfort metric costs 8 states
per step instead of an FFT of the record.

Accuracy against the analog weighting for a sampled sine at `f` with sample interval `dt`: the
linear interpolation between samples scales the magnitude by about `sinc²(f·dt)`, a relative
error of about `(π·f·dt)²/3`: below 0.1 % for `f·dt < 0.017` (e.g. 17 Hz at 1 kHz), 1 % at
`f·dt = 0.055`. For 1 % up to a frequency `f`, sample at `1/dt ≥ 18·f` (the weightings
extend to their 100 Hz band limit; ride content is mostly below 20 Hz).
"""

import math
from types import MappingProxyType

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Complex

from .._types import Array, ArrayLike, Float, as_float, is_concrete
from ._signals import as_signal, check_finite, check_sample_interval, from_last_axis

__all__ = [
    "ISO2631_WEIGHTINGS",
    "FrequencyWeighting",
    "frequency_weighted_acceleration",
    "iso2631_weighting",
    "weighting_response",
]

_BUTTERWORTH_Q = 1.0 / math.sqrt(2.0)

# ISO 2631-1:1997 Table A.1 (repeated in ISO 8041): f1, f2, f3, f4, Q4, f5, Q5, f6, Q6, K.
# None stands for the table's infinity (that factor is absent).
ISO2631_WEIGHTINGS: MappingProxyType[str, tuple[float | None, ...]] = MappingProxyType(
    {
        # vertical (z) seat, standing and recumbent: health, comfort, perception
        "Wk": (0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91, 1.0),
        # horizontal (x, y) seat and standing, and recumbent horizontal
        "Wd": (0.4, 100.0, 2.0, 2.0, 0.63, None, None, None, None, 1.0),
        # motion sickness, vertical
        "Wf": (0.08, 0.63, None, 0.25, 0.86, 0.0625, 0.80, 0.10, 0.80, 1.0),
        # seat back, x direction
        "Wc": (0.4, 100.0, 8.0, 8.0, 0.63, None, None, None, None, 1.0),
        # rotational vibration (roll, pitch, yaw) on a seat; input in rad/s²
        "We": (0.4, 100.0, 1.0, 1.0, 0.63, None, None, None, None, 1.0),
        # head of a recumbent person, vertical
        "Wj": (0.4, 100.0, None, None, None, 3.75, 0.91, 5.32, 0.91, 1.0),
    }
)
"""The ISO 2631-1:1997 frequency weightings (Table A.1), by name (`"Wk"`, `"Wd"`, `"Wf"`,
`"Wc"`, `"We"`, `"Wj"`): the parameters `(f1, f2, f3, f4, Q4, f5, Q5, f6, Q6, K)`,
frequencies in Hz, `None` where the table has infinity (that factor is absent)."""


def _optional_float(x: ArrayLike | None) -> Float[Array, ""] | None:
    return None if x is None else as_float(x)


def _quadratic_poles(frequency_hz: Float[Array, ""], q: Float[Array, ""], xp=jnp):
    """Roots of `s² + (ω/Q)·s + ω²`, a complex pair for `Q > 1/2` (`xp`: jnp or numpy)."""
    omega = 2.0 * np.pi * frequency_hz
    half_damping = 1.0 / (2.0 * q)
    root = xp.sqrt(half_damping**2 - 1.0 + 0j)
    return omega * xp.stack([-half_damping + root, -half_damping - root])


class FrequencyWeighting(eqx.Module):
    """One frequency weighting of ISO 2631-1 Annex A, as an analog filter.

    Build the standard ones with [`iso2631_weighting`][]; every function here that takes a
    `weighting` also takes the name (`"Wk"`, `"Wd"`, ...) directly.

    **Arguments:**

    - `name`: label of the weighting, e.g. `"Wk"`.
    - `high_pass_hz`, `low_pass_hz`: band-limiting corner frequencies `f1`, `f2` (Hz).
    - `transition_zero_hz`: `f3` of the acceleration–velocity transition (Hz); `None` for
      infinity (no numerator factor).
    - `transition_hz`, `transition_q`: `f4` (Hz) and `Q4` of the transition; `None` when the
      weighting has no transition.
    - `step_zero_hz`, `step_zero_q`, `step_pole_hz`, `step_pole_q`: `f5`, `Q5`, `f6`, `Q6` of
      the upward step (Hz); all `None` when it has none.
    - `gain`: the overall factor `K`.
    """

    name: str = eqx.field(static=True)
    high_pass_hz: Float[Array, ""] = eqx.field(converter=as_float)
    low_pass_hz: Float[Array, ""] = eqx.field(converter=as_float)
    transition_zero_hz: Float[Array, ""] | None = eqx.field(converter=_optional_float)
    transition_hz: Float[Array, ""] | None = eqx.field(converter=_optional_float)
    transition_q: Float[Array, ""] | None = eqx.field(converter=_optional_float)
    step_zero_hz: Float[Array, ""] | None = eqx.field(converter=_optional_float)
    step_zero_q: Float[Array, ""] | None = eqx.field(converter=_optional_float)
    step_pole_hz: Float[Array, ""] | None = eqx.field(converter=_optional_float)
    step_pole_q: Float[Array, ""] | None = eqx.field(converter=_optional_float)
    gain: Float[Array, ""] = eqx.field(converter=as_float)

    def __check_init__(self):
        if (self.transition_hz is None) != (self.transition_q is None):
            raise ValueError(f"{self.name}: transition_hz and transition_q go together")
        if self.transition_hz is None and self.transition_zero_hz is not None:
            raise ValueError(f"{self.name}: transition_zero_hz needs transition_hz")
        step = (self.step_zero_hz, self.step_zero_q, self.step_pole_hz, self.step_pole_q)
        if any(x is None for x in step) and not all(x is None for x in step):
            raise ValueError(
                f"{self.name}: step_zero_hz, step_zero_q, step_pole_hz and step_pole_q are "
                "all given or all None"
            )
        for field in (
            "high_pass_hz", "low_pass_hz", "transition_zero_hz", "transition_hz",
            "transition_q", "step_zero_hz", "step_zero_q", "step_pole_hz", "step_pole_q",
        ):  # fmt: skip
            value = getattr(self, field)
            if value is None:
                continue
            if value.shape != ():
                raise ValueError(f"{self.name}: {field} must be a scalar, got {value.shape}")
            if is_concrete(value) and not (np.isfinite(value) and value > 0):
                raise ValueError(f"{self.name}: {field} must be positive and finite, got {value}")
        if self.gain.shape != ():
            raise ValueError(f"{self.name}: gain must be a scalar, got shape {self.gain.shape}")
        if is_concrete(self.gain) and not np.isfinite(self.gain):
            raise ValueError(f"{self.name}: gain must be finite, got {self.gain}")
        if is_concrete(self):
            # The modal (partial-fraction) form needs simple poles (checked in numpy: cheap).
            poles = np.concatenate(
                [_quadratic_poles(np.asarray(f), np.asarray(q), np) for f, q in self._pole_pairs()]
            )
            gaps = np.abs(poles[:, None] - poles[None, :])
            np.fill_diagonal(gaps, np.inf)
            if np.min(gaps) <= 1e-8 * np.max(np.abs(poles)):
                raise ValueError(
                    f"{self.name}: repeated poles (a Q of exactly 1/2, or two equal sections) "
                    "are not supported"
                )

    def _pole_pairs(self):
        """(frequency, Q) of each quadratic denominator, in cascade order."""
        pairs = [(self.high_pass_hz, _BUTTERWORTH_Q), (self.low_pass_hz, _BUTTERWORTH_Q)]
        if self.transition_hz is not None:
            pairs.append((self.transition_hz, self.transition_q))
        if self.step_pole_hz is not None:
            pairs.append((self.step_pole_hz, self.step_pole_q))
        return pairs

    def zeros_poles_gain(self):
        """Zeros and poles (rad/s, complex) and gain of `W(s) = k·Π(s − z)/Π(s − p)`.

        **Returns:** `(zeros, poles, gain)`.
        """
        w2 = 2.0 * jnp.pi * self.low_pass_hz
        zeros = [jnp.zeros(2, dtype=complex)]  # high pass: s² / (s² + √2 ω1 s + ω1²)
        poles = [_quadratic_poles(f, q) for f, q in self._pole_pairs()]
        gain = self.gain * w2**2  # low pass: ω2² / (s² + √2 ω2 s + ω2²)
        if self.transition_hz is not None:
            w4 = 2.0 * jnp.pi * self.transition_hz
            if self.transition_zero_hz is None:
                gain = gain * w4**2
            else:  # (1 + s/ω3)·ω4² / (...) = (ω4²/ω3)·(s + ω3) / (...)
                w3 = 2.0 * jnp.pi * self.transition_zero_hz
                zeros.append(-w3[None] + 0j)
                gain = gain * w4**2 / w3
        if self.step_zero_hz is not None:
            # (ω5/ω6)²·(1 + s/(Q5 ω5) + (s/ω5)²)/(1 + ...) is monic over monic: gain 1.
            zeros.append(_quadratic_poles(self.step_zero_hz, self.step_zero_q))
        return jnp.concatenate(zeros), jnp.concatenate(poles), gain

    def modal_form(self):
        """Poles `pᵢ` (rad/s) and residues `rᵢ` of `W(s) = Σ rᵢ / (s − pᵢ)`.

        Every ISO weighting is strictly proper (the band-limiting low pass), so there is no
        direct term.
        """
        zeros, poles, gain = self.zeros_poles_gain()
        n = poles.shape[0]
        numerator = gain * jnp.prod(poles[:, None] - zeros[None, :], axis=1)
        others = poles[:, None] - poles[None, :] + jnp.eye(n)
        return poles, numerator / jnp.prod(others, axis=1)

    def sections(self):
        """The cascade as second-order sections `(b2, b1, b0, ω, Q)`, each
        `(b2 s² + b1 s + b0) / (s² + (ω/Q) s + ω²)`, in cascade order (high pass, low pass,
        transition, step); the gain `K` is not in them."""
        w1 = 2.0 * jnp.pi * self.high_pass_hz
        w2 = 2.0 * jnp.pi * self.low_pass_hz
        q = jnp.asarray(_BUTTERWORTH_Q)
        one, zero = jnp.ones_like(w1), jnp.zeros_like(w1)
        out = [(one, zero, zero, w1, q), (zero, zero, w2**2, w2, q)]
        if self.transition_hz is not None:
            w4 = 2.0 * jnp.pi * self.transition_hz
            # (1 + s/ω3)·ω4² / (s² + (ω4/Q4) s + ω4²); no zero: ω4² / (...)
            b1 = (
                zero
                if self.transition_zero_hz is None
                else w4**2 / (2.0 * jnp.pi * self.transition_zero_hz)
            )
            out.append((zero, b1, w4**2, w4, self.transition_q))
        if self.step_zero_hz is not None:
            w5 = 2.0 * jnp.pi * self.step_zero_hz
            w6 = 2.0 * jnp.pi * self.step_pole_hz
            # (ω5/ω6)²·(1 + s/(Q5 ω5) + (s/ω5)²)/(1 + s/(Q6 ω6) + (s/ω6)²), monic over monic
            out.append((one, w5 / self.step_zero_q, w5**2, w6, self.step_pole_q))
        return out

    def state_space(self):
        """The analog weighting as a real state-space system `(A, B, C, D)`,
        `ẇ = A w + B a`, `a_w = C w + D a`: the second-order sections in series, each in
        states scaled by its own frequency (`ξ`, `ξ̇/ω` for `ξ = ω²/(s² + (ω/Q)s + ω²)·input`),
        so that every entry is of the order of the section's `ω` and the matrices stay well
        conditioned across the weighting's 0.08–100 Hz. Exact (no approximation): the
        transfer function `C (sI − A)⁻¹ B + D` is `W(s)` of [`weighting_response`][].

        Discretise it with [`bgjax.foh_discretisation`][] for a record that is linear between
        samples: the recursion then computes what [`frequency_weighted_acceleration`][]
        computes by FFT, to round-off (both start at rest at the first sample).

        **Returns:** `(A, B, C, D)` of shapes `(n, n)`, `(n, 1)`, `(1, n)`, `(1, 1)`, with
        `n = 2·(number of sections)` (8 for `"Wk"`, 6 for `"Wd"`).
        """
        a = b = c = d = None
        for b2, b1, b0, w, q in self.sections():
            # x1 = ξ, x2 = ξ̇/ω: ẋ1 = ω x2, ẋ2 = −ω x1 − (ω/Q) x2 + ω u;
            # y = (N(s)/ω²) ξ = (b0/ω² − b2) x1 + (b1/ω − b2/Q) x2 + b2 u.
            a_s = jnp.stack([jnp.stack([0.0 * w, w]), jnp.stack([-w, -w / q])])
            b_s = jnp.stack([0.0 * w, w])[:, None]
            c_s = jnp.stack([b0 / w**2 - b2, b1 / w - b2 / q])[None, :]
            d_s = b2.reshape(1, 1)
            if a is None:
                a, b, c, d = a_s, b_s, c_s, d_s
                continue
            # this section after the cascade so far: its input is the cascade's output
            n, m = a.shape[0], a_s.shape[0]
            a = jnp.block([[a, jnp.zeros((n, m), a.dtype)], [b_s @ c, a_s]])
            b = jnp.concatenate([b, b_s @ d])
            c = jnp.concatenate([d_s @ c, c_s], axis=1)
            d = d_s @ d
        return a, b, self.gain * c, self.gain * d


def iso2631_weighting(name: str) -> FrequencyWeighting:
    """The ISO 2631-1:1997 frequency weighting `name`, with the constants of Table A.1.

    **Arguments:**

    - `name`: one of `"Wk"` (vertical, seated), `"Wd"` (horizontal), `"Wf"` (motion sickness),
      `"Wc"` (seat back, x), `"We"` (rotational), `"Wj"` (head, recumbent).

    **Returns:** the [`FrequencyWeighting`][].
    """
    if not isinstance(name, str) or name not in ISO2631_WEIGHTINGS:
        raise ValueError(
            f"unknown frequency weighting {name!r}; expected one of "
            f"{sorted(ISO2631_WEIGHTINGS)} or a FrequencyWeighting"
        )
    f1, f2, f3, f4, q4, f5, q5, f6, q6, k = ISO2631_WEIGHTINGS[name]
    return FrequencyWeighting(name, f1, f2, f3, f4, q4, f5, q5, f6, q6, k)


def resolve_weighting(weighting: "str | FrequencyWeighting") -> FrequencyWeighting:
    if isinstance(weighting, FrequencyWeighting):
        return weighting
    return iso2631_weighting(weighting)


def weighting_response(
    frequency: Float[ArrayLike, "*shape"], weighting: "str | FrequencyWeighting" = "Wk"
) -> Complex[Array, "*shape"]:
    """Complex response `W(j·2πf)` of an analog frequency weighting (ISO 2631-1 Annex A).

    **Arguments:**

    - `frequency`: frequencies in Hz, any shape.
    - `weighting`: `"Wk"`, `"Wd"`, ... or a [`FrequencyWeighting`][].

    **Returns:** complex array of the shape of `frequency`; its modulus is the weighting factor
    of ISO 2631-1 Table 3.
    """
    return _response(as_float(frequency), resolve_weighting(weighting))


@eqx.filter_jit
def _response(frequency, weighting: FrequencyWeighting):
    zeros, poles, gain = weighting.zeros_poles_gain()
    s = 2j * jnp.pi * frequency[..., None]
    expand = (None,) * (s.ndim - 1)
    numerator = jnp.prod(s - zeros[expand], axis=-1)
    return gain * numerator / jnp.prod(s - poles[expand], axis=-1)


def _series(x, first_factorial: int):
    """`Σₖ xᵏ/(k + first_factorial)!` to 7 terms (Horner), error below 1e-10 for |x| ≤ 0.1."""
    total = jnp.zeros_like(x)
    for k in reversed(range(7)):
        total = total * x + 1.0 / math.factorial(k + first_factorial)
    return total


def _hold_coefficients(poles_times_dt):
    """`expm1(x)/x` and `(expm1(x) − x)/x²` for `x = p·dt`, without cancellation near 0."""
    x = poles_times_dt
    small = jnp.abs(x) < 0.1
    x_safe = jnp.where(small, 1.0, x)
    expm1 = jnp.expm1(x_safe)
    step = jnp.where(small, _series(x, 1), expm1 / x_safe)
    ramp = jnp.where(small, _series(x, 2), (expm1 - x_safe) / x_safe**2)
    return step, ramp


def _sampled_responses(weighting: FrequencyWeighting, dt, n: int):
    """Discrete impulse response `g` and start correction `c` of the first-order-hold filter.

    Mode `i` obeys `zᵢ[k+1] = λᵢ zᵢ[k] + βᵢ u[k] + γᵢ (u[k+1] − u[k])` with `λ = e^{p·dt}`,
    `β = ∫₀^dt e^{p(dt−t)} dt` and `γ = ∫₀^dt e^{p(dt−t)} t/dt dt` (exact for `u` linear
    between samples), `zᵢ[0] = 0`, and `y = Re Σ rᵢ zᵢ`. Unrolled, `y = g ⊛ u − u[0]·c`.
    """
    poles, residues = weighting.modal_form()
    step, ramp = _hold_coefficients(poles * dt)
    beta, gamma = dt * step, dt * ramp
    lag = jnp.arange(n)
    decay = jnp.exp(poles[:, None] * (dt * lag[None, :]))  # λᵢᵏ without a recursion
    # g[0] = Σ r γ; g[k ≥ 1] = Σ r λ^{k−1} (β − γ + λ γ)
    later = decay * (residues * (beta - gamma + jnp.exp(poles * dt) * gamma))[:, None]
    impulse = jnp.concatenate(
        [jnp.sum(residues * gamma)[None], jnp.sum(later[:, : n - 1], axis=0)]
    ).real
    correction = jnp.sum(decay * (residues * gamma)[:, None], axis=0).real
    return impulse, correction


@eqx.filter_jit  # one compiled kernel per record shape, rather than op-by-op dispatch
def weight_last_axis(signal, dt, weighting: FrequencyWeighting):
    """The weighted signal along the last axis (inputs already validated)."""
    impulse, correction = _sampled_responses(weighting, dt, signal.shape[-1])
    expand = (None,) * (signal.ndim - 1)
    return causal_convolution(signal, impulse) - signal[..., :1] * correction[expand]


def causal_convolution(signal, kernel):
    """`y[k] = Σ_{m ≤ k} kernel[k − m]·signal[m]` along the last axis, by FFT."""
    n = signal.shape[-1]
    n_fft = 1 << (2 * n - 1).bit_length()  # ≥ 2n − 1: linear, not circular, convolution
    expand = (None,) * (signal.ndim - 1)
    spectrum = jnp.fft.rfft(signal, n=n_fft, axis=-1) * jnp.fft.rfft(kernel, n=n_fft)[expand]
    return jnp.fft.irfft(spectrum, n=n_fft, axis=-1)[..., :n]


def frequency_weighted_acceleration(
    acceleration: Float[ArrayLike, "*batch n_samples"],
    dt: Float[ArrayLike, ""],
    weighting: "str | FrequencyWeighting" = "Wk",
    axis: int = -1,
) -> Float[Array, "*batch n_samples"]:
    """Frequency-weighted acceleration `a_w(t)` of a sampled record (ISO 2631-1 §6, Annex A).

    The analog weighting filter, at rest before the first sample, is applied exactly to the
    record interpolated linearly between samples (see the module notes for the accuracy
    against the analog weighting, about `(π·f·dt)²/3` relative at frequency `f`).

    **Arguments:**

    - `acceleration`: the record, samples along `axis` (m/s², or rad/s² for `"We"`).
    - `dt`: sample interval (s), positive.
    - `weighting`: `"Wk"` (vertical), `"Wd"` (horizontal), ... or a [`FrequencyWeighting`][].
    - `axis`: the time axis.

    **Returns:** `a_w`, the same shape as `acceleration`.
    """
    weighting = resolve_weighting(weighting)
    signal = check_finite(as_signal(acceleration, "acceleration", axis), "acceleration")
    dt = check_sample_interval(dt)
    return from_last_axis(weight_last_axis(signal, dt, weighting), axis)
