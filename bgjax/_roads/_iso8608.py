"""ISO 8608 random road profiles by spectral synthesis, one track or two with a coherence model.

ISO 8608 describes road roughness by the displacement power spectral density (one-sided, in
spatial frequency `n` [cycles/m]) `G_d(n) = G_d(n0)·(n/n0)^(-w)`, `n0 = 0.1` cycles/m, waviness
`w = 2`; the road classes A to H are the geometric means of the class bands, `G_d(n0)` from
16e-6 m³ (A) up by a factor of 4 per class.

Synthesis (why this method): a profile is the sum of harmonics at the frequencies `n_k = k/L`
of a record of length `L`, with amplitudes `sqrt(2·G_d(n_k)·Δn)` and independent uniform random
phases, summed with one inverse real FFT. It is exact on the grid, costs O(N log N), has no
transient (unlike filtered white noise) and its variance is that of the PSD over the band.
The record is periodic with period `L`: for a longer road generate a longer record.
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, PRNGKeyArray

from ._checks import check_non_negative, check_positive, is_concrete, scalar
from ._profile import RoadProfile

REFERENCE_SPATIAL_FREQUENCY = 0.1  # n0 [cycles/m], ISO 8608
"""ISO 8608 reference spatial frequency `n0` [cycles/m]."""

ISO8608_ROUGHNESS = {letter: 16e-6 * 4.0**i for i, letter in enumerate("ABCDEFGH")}
"""ISO 8608 class roughness `G_d(n0)` [m³]: the geometric mean of each class, A = 16e-6 m³."""

# ISO 8608's tabulated band; used as the default band where the record resolves it.
ISO8608_MIN_SPATIAL_FREQUENCY = 0.011
ISO8608_MAX_SPATIAL_FREQUENCY = 2.83


def iso8608_roughness(road_class: str) -> float:
    """The ISO 8608 displacement PSD `G_d(n0)` [m³] of a road class.

    **Arguments:**

    - `road_class`: one of the letters `"A"` (very good) to `"H"` (very poor).

    **Returns:**

    `G_d(n0)` [m³], the geometric mean of the class band.
    """
    if not isinstance(road_class, str) or road_class.upper() not in ISO8608_ROUGHNESS:
        raise ValueError(
            f"Unknown ISO 8608 road class {road_class!r}; use one of the letters A to H."
        )
    return ISO8608_ROUGHNESS[road_class.upper()]


def iso8608_displacement_psd(
    spatial_frequency: Float[ArrayLike, "*shape"],
    roughness: Float[ArrayLike, ""],
    waviness: Float[ArrayLike, ""] = 2.0,
) -> Float[Array, "*shape"]:
    """ISO 8608 one-sided displacement PSD `G_d(n) = G_d(n0)·(n/n0)^(-w)` [m³].

    **Arguments:**

    - `spatial_frequency`: `n` [cycles/m], positive.
    - `roughness`: `G_d(n0)` [m³] at `n0 = 0.1` cycles/m (see `iso8608_roughness`).
    - `waviness`: the exponent `w`, 2 in ISO 8608.

    **Returns:**

    `G_d(n)` [m³] with the shape of `spatial_frequency`.
    """
    n = jnp.asarray(spatial_frequency, dtype=float)
    return jnp.asarray(roughness) * (n / REFERENCE_SPATIAL_FREQUENCY) ** (-jnp.asarray(waviness))


class AbstractTrackCoherence(eqx.Module):
    """How the right track's profile relates to the left one's, per spatial frequency.

    A model gives the coherence `γ(n)` in `[0, 1]` (the magnitude of the normalised
    cross-spectrum; `scipy.signal.coherence` estimates `γ²`). The right track is synthesised as
    `γ·(left harmonic) + sqrt(1 - γ²)·(independent harmonic)`, which keeps its PSD equal to the
    left track's in expectation.
    """

    @abc.abstractmethod
    def __call__(self, spatial_frequency: Float[Array, " n"]) -> Float[Array, " n"]:
        """The coherence `γ(n)` at the given spatial frequencies [cycles/m]."""


class IdenticalTracks(AbstractTrackCoherence):
    """Both tracks the same profile: `γ = 1` (pure heave and pitch, no roll input)."""

    def __call__(self, spatial_frequency: Float[Array, " n"]) -> Float[Array, " n"]:
        return jnp.ones_like(spatial_frequency)


class IndependentTracks(AbstractTrackCoherence):
    """Tracks statistically independent: `γ = 0`."""

    def __call__(self, spatial_frequency: Float[Array, " n"]) -> Float[Array, " n"]:
        return jnp.zeros_like(spatial_frequency)


class ExponentialCoherence(AbstractTrackCoherence):
    """Exponential coherence `γ(n) = exp(-decay·n·track_width)` between the two tracks.

    Long waves (small `n·track_width`) are shared by both wheel paths, short ones are
    independent. A simple one-parameter fit to the coherence of measured roads and of the
    isotropic-surface model; `decay` of a few (e.g. 2 to 6) is typical.

    **Arguments:**

    - `track_width`: lateral distance between the two wheel paths [m], positive.
    - `decay`: the dimensionless decay rate `ρ`, non-negative.
    """

    track_width: Float[Array, ""] = eqx.field(converter=jnp.asarray)
    decay: Float[Array, ""] = eqx.field(converter=jnp.asarray)

    def __check_init__(self):
        if jnp.ndim(self.track_width) != 0 or jnp.ndim(self.decay) != 0:
            raise ValueError("ExponentialCoherence `track_width` and `decay` must be scalars.")
        if is_concrete(self.track_width, self.decay):
            if not float(self.track_width) > 0:
                raise ValueError(
                    f"ExponentialCoherence `track_width` must be positive, got "
                    f"{float(self.track_width)}."
                )
            if not float(self.decay) >= 0:
                raise ValueError(
                    f"ExponentialCoherence `decay` must be non-negative, got {float(self.decay)}."
                )

    def __call__(self, spatial_frequency: Float[Array, " n"]) -> Float[Array, " n"]:
        return jnp.exp(-self.decay * spatial_frequency * self.track_width)


def iso8608_profile(
    key: PRNGKeyArray,
    *,
    length: float,
    spacing: float,
    road_class: str | None = None,
    roughness: Float[ArrayLike, ""] | None = None,
    waviness: Float[ArrayLike, ""] = 2.0,
    min_spatial_frequency: float | None = None,
    max_spatial_frequency: float | None = None,
    tracks: AbstractTrackCoherence | None = None,
    start_distance: Float[ArrayLike, ""] = 0.0,
) -> RoadProfile:
    """A random ISO 8608 road profile by spectral synthesis (random-phase harmonics, one FFT).

    The harmonics sit at `n_k = k/(N·spacing)` for the `N` grid points; those inside the band
    `[min_spatial_frequency, max_spatial_frequency]` get amplitude `sqrt(2·G_d(n_k)·Δn)` and a
    uniform random phase, the others zero. Each realisation then has exactly the variance
    `Σ G_d(n_k)·Δn ≈ ∫ G_d dn` over the band; its values are Gaussian in the many-harmonic limit.
    The profile has zero mean and is periodic over `N·spacing`.

    **Arguments:**

    - `key`: a `jax.random` key; the same key gives the same road.
    - `length`: road length [m] (the grid has `round(length/spacing) + 1` points).
    - `spacing`: grid spacing [m]. The default band stops at ISO 8608's 2.83 cycles/m; choose
        `spacing` well below 1/(2·max frequency), e.g. 0.05 m, for a smooth interpolant.
    - `road_class`: ISO 8608 class letter `"A"` … `"H"`; or give `roughness` instead.
    - `roughness`: `G_d(n0)` [m³] directly (positive; differentiable).
    - `waviness`: PSD exponent `w` (2 in ISO 8608; differentiable).
    - `min_spatial_frequency`, `max_spatial_frequency`: the band [cycles/m]. Defaults: ISO
        8608's 0.011 to 2.83, narrowed to what the record resolves (`1/(N·spacing)` to the
        Nyquist frequency `1/(2·spacing)`). Explicit values outside that raise.
    - `tracks`: `None` for one track; an `AbstractTrackCoherence` (`IdenticalTracks()`,
        `IndependentTracks()`, `ExponentialCoherence(track_width, decay)`) for two tracks,
        left and right.
    - `start_distance`: distance of the first grid point [m].

    **Returns:**

    A `RoadProfile` with 1 or 2 tracks and no events.
    """
    if (road_class is None) == (roughness is None):
        raise ValueError("Give exactly one of `road_class` (a letter A to H) or `roughness`.")
    if road_class is not None:
        roughness = iso8608_roughness(road_class)
    roughness = check_positive("roughness", scalar("roughness", roughness))
    waviness = check_non_negative("waviness", scalar("waviness", waviness))
    length = float(length)
    spacing = float(spacing)
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"`spacing` must be positive, got {spacing}.")
    if not (np.isfinite(length) and length >= 2 * spacing):
        raise ValueError(f"`length` must be at least two spacings, got {length} m.")
    if tracks is not None and not isinstance(tracks, AbstractTrackCoherence):
        raise ValueError(
            "`tracks` must be None (one track) or an AbstractTrackCoherence such as "
            f"IdenticalTracks(); got {tracks!r}."
        )

    n_points = int(round(length / spacing)) + 1
    frequency_step = 1.0 / (n_points * spacing)
    nyquist = 0.5 / spacing
    if min_spatial_frequency is None:
        min_spatial_frequency = max(ISO8608_MIN_SPATIAL_FREQUENCY, frequency_step)
    if max_spatial_frequency is None:
        max_spatial_frequency = min(ISO8608_MAX_SPATIAL_FREQUENCY, nyquist)
    if not frequency_step <= min_spatial_frequency < max_spatial_frequency <= nyquist:
        raise ValueError(
            f"The band [{min_spatial_frequency}, {max_spatial_frequency}] cycles/m must lie "
            f"within what the record resolves, [{frequency_step:.6g}, {nyquist:.6g}] "
            "(1/record length to the Nyquist frequency), with min < max."
        )

    frequency = frequency_step * np.arange(n_points // 2 + 1)
    # strictly below Nyquist: the Nyquist bin of an even-length FFT carries no phase
    in_band = (
        (frequency >= min_spatial_frequency * (1 - 1e-12))
        & (frequency <= max_spatial_frequency * (1 + 1e-12))
        & (np.arange(frequency.size) > 0)
        & (np.arange(frequency.size) < n_points / 2)
    )
    if not in_band.any():
        raise ValueError("No harmonic of the record falls inside the band; widen it.")
    safe_frequency = np.where(in_band, frequency, 1.0)
    elevation = _synthesise(
        key,
        roughness,
        waviness,
        safe_frequency,
        in_band,
        tracks,
        frequency_step=frequency_step,
        n_points=n_points,
    )
    return RoadProfile(start_distance=start_distance, spacing=spacing, elevation=elevation)


# One compiled program per grid and track model: run eagerly, each of its operations would
# compile on its own on first use (about a second for a new grid).
@eqx.filter_jit
def _synthesise(
    key,
    roughness,
    waviness,
    safe_frequency,
    in_band,
    tracks,
    *,
    frequency_step: float,
    n_points: int,
) -> Float[Array, "n_points n_tracks"]:
    psd = iso8608_displacement_psd(safe_frequency, roughness, waviness)
    amplitude = jnp.where(in_band, jnp.sqrt(2.0 * psd * frequency_step), 0.0)

    def synthesise(harmonics: Array) -> Float[Array, " n_points"]:
        # irfft(X)[j] = Σ (2/N)·|X_k|·cos(2πkj/N + arg X_k) for 0 < k < N/2
        return jnp.fft.irfft(0.5 * n_points * harmonics, n=n_points)

    left_key, right_key = jax.random.split(key)
    left = amplitude * _random_phasors(left_key, safe_frequency.shape[0])
    if tracks is None:
        return synthesise(left)[:, None]
    coherence = tracks(safe_frequency)
    independent = amplitude * _random_phasors(right_key, safe_frequency.shape[0])
    right = coherence * left + jnp.sqrt(1.0 - coherence**2) * independent
    return jnp.stack([synthesise(left), synthesise(right)], axis=1)


def _random_phasors(key: PRNGKeyArray, n: int) -> Array:
    """`exp(i·φ)` with `φ` uniform on `[0, 2π)`."""
    phase = jax.random.uniform(key, (n,), maxval=2 * jnp.pi)
    return jnp.exp(1j * phase)
