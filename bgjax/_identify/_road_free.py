"""Identification without a measured road: the road as a random walk in a Kalman filter.

**The road model.** ISO 8608 gives the one-sided displacement PSD (spatial frequency `n`
[cycles/m]) `G_d(n) = G_d(n0)·(n/n0)^(-w)`, `n0 = 0.1` cycles/m. With waviness `w = 2` the
*slope* `z'(x)` has the one-sided PSD `G_s(n) = (2πn)²·G_d(n) = (2π n0)²·G_d(n0)`, the same at
every `n`: white. A white noise of one-sided PSD `G_s` (per cycle/m) has the two-sided PSD
`G_s/2` and the autocorrelation `(G_s/2)·δ(Δx)`, so the height, its integral, is a Wiener
process in distance with the variance rate

    σ² = G_s/2 = 2π² n0² G_d(n0)   [m²/m].

The same from the increments directly: with `∫₀^∞ sin²(πnΔ)/n² dn = π²Δ/2`,
`Var[z(x+Δ) − z(x)] = ∫₀^∞ G_d(n)·|e^{i2πnΔ} − 1|² dn = 4 G_d(n0) n0² ∫₀^∞ sin²(πnΔ)/n² dn
= 2π² n0² G_d(n0)·Δ`. At a constant speed `v` the distance is `Δ = v·t`, so in time the road
under a wheel is a random walk of rate

    q = 2π² n0² G_d(n0)·v   [m²/s]      (`random_walk_rate`).

Only the product `G_d(n0)·v` enters: from ride data alone speed and roughness are one number.
(A synthesised ISO 8608 road is band-limited, 0.011 to 2.83 cycles/m; the random walk is the
same spectrum without those band edges.)

**The augmented model.** On the data's sample grid (step `h`) each track's height samples
follow `r_{k+1} = r_k + e_k`, `e_k ~ N(0, q h)`, and between samples the road is linear: the
slope over interval `k` is `e_k/h`. That is exactly the input the exact path of
[`bgjax.simulate`][] assumes (`z0` piecewise linear, `ż0` the interval's slope), so with the
vehicle's first-order-hold discretisation `(Φ, Γ₁, Γ₂)` (`foh_discretisation`; `Γ = [Γ_z, Γ_v]`
split over the road-height and road-velocity inputs, `z_k = W r_k` the heights under the
wheels)

    x_{k+1} = Φ x_k + (Γ₁_z − Γ₂_z) z_k + Γ₂_z z_{k+1} + Γ₁_v ż_k
            = Φ x_k + Γ₁_z W r_k + (Γ₂_z + Γ₁_v/h) W e_k,
    r_{k+1} = r_k + e_k,
    y_k     = C x_k + D_z W r_k + (D_v/h) W e_k + v_k,      v_k ~ N(0, R), R diagonal,

is exact: `s_k = [x_k, r_k]`, `s_{k+1} = Φ_a s_k + G_a e_k`, `y_k = C_a s_k + H_e e_k + v_k`.
(`RoadStateSpace` writes the road part generally, `r_{k+1} = Φ_r r_k + G_r e_k`, `z_k = W r_k`,
so that a delay line for the rear wheels only changes `Φ_r`, `G_r`, `W`.)

**Correlated noise, exactly.** The same `e_k` drives the state and, through the road velocity,
the output (`H_e ≠ 0` for accelerations and tyre loads). With `η_k = H_e e_k + v_k` (covariance
`R_η = H_e Q H_eᵀ + R`) write `e_k = L η_k + ẽ_k`, `L = Q H_eᵀ R_η⁻¹`, where `ẽ_k` is
uncorrelated with `η_k` and has the covariance `Q̃_e = (I − L H_e) Q (I − L H_e)ᵀ + L R Lᵀ`
(Joseph form of `Q − L R_η Lᵀ`). Substituting `η_k = y_k − C_a s_k`,

    s_{k+1} = (Φ_a − M C_a) s_k + M y_k + G_a ẽ_k,    M = G_a L,

a model with a known input `M y_k` and process noise `G_a ẽ_k` independent of `η_k`: the
ordinary Kalman filter (and Rauch–Tung–Striebel smoother) of this model is the exact filter of
the original one.

**The filter** runs in prediction-error form as one `lax.scan`: innovation `ν_k = y_k − C_a ŝ`,
`S_k = C_a P C_aᵀ + R_η`, update with `K = P C_aᵀ S_k⁻¹`, log-likelihood
`−½ Σ_k (ν_kᵀ S_k⁻¹ ν_k + log det S_k + n_y log 2π)`, the channels processed one at a time
after decorrelating them by `L_η⁻¹` (`_kalman_filter`). The covariance update is in Joseph
form, `P⁺ = (I − K C_a) P (I − K C_a)ᵀ + K R_η Kᵀ`: a sum of positive semidefinite terms, so
that rounding in `K` cannot make `P` indefinite. The short form `P − K S Kᵀ` subtracts nearly
equal matrices at every one of thousands of steps; in float64 it drifts from symmetry and
definiteness, the more so as the channels' scales differ (deflections of 1e-4 m beside tyre
loads of 1e3 N put `cond S` near 1e13), and ends in a negative variance or a failed Cholesky
(on the roll half car's test channels the textbook predictor in short form loses
definiteness within a hundred steps).

**What the data cannot see.** Raising body, wheels and road together by a constant (per
track: a level road tilted or raised, the vehicle in static equilibrium on it) changes no
acceleration, deflection or tyre load: the directions `RoadStateSpace.equilibrium` are
unobservable, and invariant under `Φ_a`. The data fix the road only up to one constant per
track. The default initial state ([`DiffuseEquilibrium`][]) therefore measures the road from its
height under each track at `t = 0` (road state exactly zero at the start) and puts a diffuse
variance on the vehicle's deviation from static equilibrium. A prior variance along an
unobservable direction never reaches the outputs, so the likelihood is the same as with any
diffuse road-height variance (`road_std > 0`, which is there for channels that do see the
absolute road), while the filter's covariance holds no huge entries: its largest part, the
road level's, grows only as the random walk's `q·t`. The smoothed road and its band are
relative to the road at the start. Long waves are seen little better than the level (an
acceleration sees a wave of frequency `f` as `(2πf)²` times its height, and a ramp that body
and wheels climb together deflects nothing), so the band of the smoothed road widens roughly
as `sqrt(q·t)` over a record while its short waves are recovered to a fraction of their size.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np

from .._models import AbstractOutputChannel, AccelerationOutput, LinearRideModel
from .._roads._iso8608 import REFERENCE_SPATIAL_FREQUENCY
from .._simulate import foh_discretisation, linear_model_of
from .._types import Array, ArrayLike, Float, as_float

__all__ = [
    "AbstractInitialState",
    "DiffuseEquilibrium",
    "GivenInitialState",
    "RoadEstimate",
    "RoadStateSpace",
    "channel_model",
    "random_walk_rate",
    "road_free_log_likelihood",
    "road_free_smoother",
    "road_state_space",
]

Channel = str | AbstractOutputChannel

# Measured names for the wheel (unsprung-mass) acceleration, which the vehicles do not output:
# name -> coordinate. Any `<coordinate>_acceleration` works too (`wheel_1_acceleration`).
_ACCELERATION_ALIASES = {
    "unsprung_acceleration": "unsprung_heave",
    "unsprung_acceleration_1": "wheel_1",
    "unsprung_acceleration_2": "wheel_2",
}


def random_walk_rate(
    roughness: Float[ArrayLike, "*tracks"], speed: Float[ArrayLike, ""]
) -> Float[Array, "*tracks"]:
    """The variance rate `q = 2π² n0² G_d(n0)·v` [m²/s] of the road height under a wheel, for
    an ISO 8608 road with waviness 2 (white slope) driven at `speed` `v` [m/s]; see the module
    docstring for the derivation. `roughness` is `G_d(n0)` [m³] at `n0 = 0.1` cycles/m."""
    n0 = REFERENCE_SPATIAL_FREQUENCY
    return 2.0 * math.pi**2 * n0**2 * as_float(roughness) * as_float(speed)


# ----------------------------------------------------------------------------------------
# Road models: `r_{k+1} = Φ_r r_k + G_r e_k`, heights under the wheels `z_k = W r_k`.


def _head_model(rate, speed, band, dtype):
    """The head's continuous model `ṡ = F s + L ξ` (`ξ` white of intensity 1) in time, for a
    road of slope PSD `σ² = 2π² n0² G_d(n0)` per metre (`rate = σ² v`):

    - `band = (0, None)`: the random walk, `s = z`, `F = 0`, `L = sqrt(q)`;
    - `band = (n_lo, None)`: an Ornstein–Uhlenbeck height, `F = −2π n_lo v`;
    - `band = (n_lo, n_hi)`: `s = [z, z']`, the slope a first-order low-pass of white noise,
      `ż = v (z' − α z)`, `ż' = −β v z' + β sqrt(q) ξ` (`α = 2π n_lo`, `β = 2π n_hi`): the
      height's PSD `G_d(n0) n0²·β²/((n² + (α/2π)²)(4π²n² + β²))·4π²`, ISO 8608's between the
      band edges, flat below `n_lo` and falling as `n⁻⁴` above `n_hi`."""
    lo, hi = band
    alpha = 2.0 * math.pi * lo
    if hi is None:
        return (jnp.full((1, 1), -alpha * speed, dtype),
                jnp.sqrt(rate).reshape(1, 1).astype(dtype))  # fmt: skip
    beta = 2.0 * math.pi * hi
    zero = jnp.zeros((), dtype)
    f = jnp.stack([jnp.stack([-alpha * speed + zero, speed + zero]),
                   jnp.stack([zero, -beta * speed + zero])])  # fmt: skip
    l_ = jnp.stack([zero, beta * jnp.sqrt(rate)]).reshape(2, 1)
    return f, l_


def _discretised(f, l_, tau):
    """`(Φ, Q)` of `ṡ = F s + L ξ` over `tau`, exactly. A scalar head (an Ornstein–Uhlenbeck
    height, `F = −a`) in closed form, `Φ = e^{−aτ}`, `Q = L² (1 − e^{−2aτ})/(2a)` (`L² τ` at
    `a = 0`); otherwise by Van Loan's method (`expm` of the block `[[−F, L Lᵀ], [0, Fᵀ]] τ`
    holds `Φ⁻¹ Q` top right and `Φᵀ` bottom right)."""
    m = f.shape[0]
    if m == 1:
        a = -f[0, 0]
        decay = jnp.exp(-a * tau)
        # (1 − e^{−2aτ})/(2a) without cancellation for small aτ: τ·(−expm1(−2aτ))/(2aτ).
        x = 2.0 * a * tau
        safe = jnp.where(x > 1e-12, x, 1.0)
        share = jnp.where(x > 1e-12, -jnp.expm1(-safe) / safe, 1.0 - 0.5 * x)
        return decay.reshape(1, 1), (l_[0, 0] ** 2 * tau * share).reshape(1, 1)
    block = jnp.block([[-f, l_ @ l_.T], [jnp.zeros_like(f), f.T]]) * tau
    e = jax.scipy.linalg.expm(block)
    phi = e[m:, m:].T
    return phi, _symmetric(phi @ e[:m, m:])


class _RoadTracks(eqx.Module):
    """The road state of each track: the track's head (its height, and with an upper band
    edge its slope, under the leading wheel) and, for wheels that meet the same road later,
    a register of past heights.

    Wheel `i` runs on track `track_of_wheel[i]`, `delay_of_wheel[i]` samples behind the
    head (the full car's rear wheels, a wheelbase `L` behind at speed `v`: `L/(v·h)`). A
    whole-sample delay `d` reads the register `d` places down (the head's past heights,
    shifted one place per step). A delay `d + f` with a fraction `0 < f < 1` meets points
    between the head's samples: passing from `s_{k−1}` to `s_k` the head first passes
    `s_k − f·Δ`, so each step is two sub-steps (`(1 − f) h`, then `f h`, each with its own
    increment), the first of which yields the road at that point exactly (no interpolation:
    a random road between two samples is not the line between them); the register holds
    those points, and the wheel reads the one `d` places down. One fraction per track (the
    layouts here have at most one delayed axle)."""

    track_of_wheel: tuple[int, ...] = eqx.field(static=True)
    delay_of_wheel: tuple[float, ...] = eqx.field(static=True)
    band: tuple[float, float | None] = eqx.field(static=True, default=(0.0, None))

    @property
    def n_tracks(self) -> int:
        return max(self.track_of_wheel) + 1

    @property
    def head_size(self) -> int:
        return 1 if self.band[1] is None else 2

    def _split(self, delay):
        whole = math.floor(delay + 1e-9)
        frac = delay - whole
        return whole, (frac if 1e-9 < frac < 1 - 1e-9 else 0.0)

    def layout(self):
        """Per track `(register length, fraction)`."""
        out = []
        for t in range(self.n_tracks):
            splits = [self._split(d) for w, d in zip(self.track_of_wheel, self.delay_of_wheel)
                      if w == t]  # fmt: skip
            fractions = {f for _, f in splits if f}
            if len(fractions) > 1:
                raise ValueError(
                    f"track {t}: wheels with different fractional delays {sorted(fractions)} "
                    "(in samples) are not supported"
                )
            frac = fractions.pop() if fractions else 0.0
            if frac and any(whole > 0 and not f for whole, f in splits):
                raise ValueError(
                    f"track {t}: a whole-sample delay beside a fractional one is not supported"
                )
            longest = max(whole for whole, _ in splits)
            out.append((longest + 1 if frac else longest, frac))
        return out

    @property
    def register_lengths(self) -> tuple[int, ...]:
        """States per track: the head, then its register."""
        return tuple(self.head_size + n for n, _ in self.layout())

    def state_names(self) -> tuple[str, ...]:
        names = []
        for t, (n_reg, frac) in enumerate(self.layout()):
            names.append(f"road_track_{t}")
            if self.head_size == 2:
                names.append(f"road_track_{t}_slope")
            lag = "point" if frac else "lag"
            first = 0 if frac else 1
            names += [f"road_track_{t}_{lag}_{i}" for i in range(first, n_reg + first)]
        return tuple(names)

    def matrices(self, speed, dt, rate, dtype):
        """`(Φ_r, G_r, W, level, Q)`: `r_{k+1} = Φ_r r_k + G_r e_k`, `e_k ~ N(0, Q)`; the
        heights under the wheels `W r_k`; `level` a constant height per track."""
        layout = self.layout()
        m = self.head_size
        lengths = self.register_lengths
        offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(int)
        n_rho = int(sum(lengths))
        n_e = sum(m * (2 if frac else 1) for _, frac in layout)
        # The constant structure (the registers' shifts, the selectors) in numpy, so that
        # the traced program holds only the heads' blocks, which depend on the parameters.
        shift = np.zeros((n_rho, n_rho))
        g_const = np.zeros((n_rho, n_e))
        level = np.zeros((n_rho, self.n_tracks))
        rate = jnp.broadcast_to(rate, (self.n_tracks,))
        blocks = []  # (rows, columns, value) of Φ_r, G_r and Q that depend on the parameters
        e = 0
        for t, (start, (n_reg, frac)) in enumerate(zip(offsets, layout)):
            level[start, t] = 1.0
            level[start + m : start + m + n_reg, t] = 1.0
            head = slice(start, start + m)
            reg = start + m  # the register's first entry
            f, l_ = _head_model(rate[t], speed, self.band, dtype)
            for i in range(1, n_reg):  # the register shifts
                shift[reg + i, reg + i - 1] = 1.0
            if frac:
                # Sub-steps (1 − f) h to the point s − fΔ (the register's newest entry),
                # then f h on to the head's next sample.
                phi1, q1 = _discretised(f, l_, (1.0 - frac) * dt)
                phi2, q2 = _discretised(f, l_, frac * dt)
                blocks += [("phi", head, head, phi2 @ phi1), ("phi", slice(reg, reg + 1), head,
                            phi1[:1]), ("g", head, slice(e, e + m), phi2),
                           ("q", slice(e, e + m), slice(e, e + m), q1),
                           ("q", slice(e + m, e + 2 * m), slice(e + m, e + 2 * m), q2)]  # fmt: skip
                g_const[head, e + m : e + 2 * m] = np.eye(m)
                g_const[reg, e] = 1.0
                e += 2 * m
            else:
                phi1, q1 = _discretised(f, l_, dt)
                blocks += [("phi", head, head, phi1),
                           ("q", slice(e, e + m), slice(e, e + m), q1)]  # fmt: skip
                if n_reg:
                    shift[reg, start] = 1.0
                g_const[head, e : e + m] = np.eye(m)
                e += m
        phi = jnp.asarray(shift, dtype)
        g = jnp.asarray(g_const, dtype)
        q = jnp.zeros((n_e, n_e), dtype)
        for name, rows, cols, value in blocks:
            if name == "phi":
                phi = phi.at[rows, cols].set(value)
            elif name == "g":
                g = g.at[rows, cols].set(value)
            else:
                q = q.at[rows, cols].set(value)
        wheel = np.zeros((len(self.track_of_wheel), n_rho))
        for i, (t, delay) in enumerate(zip(self.track_of_wheel, self.delay_of_wheel)):
            whole, frac = self._split(delay)
            _, track_frac = layout[t]
            if track_frac and frac:  # the register's point `whole` places down
                wheel[i, offsets[t] + m + whole] = 1.0
            elif whole:  # the head's height `whole` steps ago
                wheel[i, offsets[t] + m + whole - 1] = 1.0
            else:
                wheel[i, offsets[t]] = 1.0
        return phi, g, jnp.asarray(wheel, dtype), jnp.asarray(level, dtype), q


def _check_tracks(track_of_wheel, n_wheels: int) -> tuple[int, ...]:
    if track_of_wheel is None:
        return tuple(range(n_wheels))
    tracks = tuple(int(t) for t in track_of_wheel)
    if len(tracks) != n_wheels:
        raise ValueError(
            f"track_of_wheel has {len(tracks)} entries but the model has {n_wheels} road inputs"
        )
    if min(tracks) < 0 or set(tracks) != set(range(max(tracks) + 1)):
        raise ValueError(
            f"track_of_wheel must number the tracks 0, 1, ... without gaps, got {tracks}"
        )
    return tracks


# ----------------------------------------------------------------------------------------
# The augmented model.


class RoadStateSpace(eqx.Module):
    """The vehicle on a random-walk road, exact on the sample grid (module docstring):

        s_{k+1} = Φ_a s_k + G_a e_k,    y_k = C_a s_k + H_e e_k + v_k,    e_k ~ N(0, Q),

    `s = [x, r]`, vehicle state `x = [q, q̇]` then the road state `r` (one height per track).

    **Fields:**

    - `transition` `Φ_a`, `noise_input` `G_a`, `output` `C_a`, `output_noise` `H_e`,
      `noise_covariance` `Q = diag(q·h)`, one road increment per track.
    - `wheel_road`: the road height under each wheel, `z_k = wheel_road @ s_k`.
    - `equilibrium`: one column per track, the state at rest on a road level at a constant
      height on that track (the vehicle in static equilibrium on it). These directions are
      unobservable from accelerations, deflections and tyre loads.
    - `dt`: the sample step `h` [s].
    - `state_names`, `channel_names`, `wheel_names` (static), `n_vehicle_states` (static).
    """

    transition: Float[Array, "n_s n_s"]
    noise_input: Float[Array, "n_s n_w"]
    output: Float[Array, "n_y n_s"]
    output_noise: Float[Array, "n_y n_w"]
    noise_covariance: Float[Array, "n_w n_w"]
    wheel_road: Float[Array, "n_r n_s"]
    equilibrium: Float[Array, "n_s n_tracks"]
    dt: Float[Array, ""]
    state_names: tuple[str, ...] = eqx.field(static=True)
    channel_names: tuple[str, ...] = eqx.field(static=True)
    wheel_names: tuple[str, ...] = eqx.field(static=True)
    n_vehicle_states: int = eqx.field(static=True)

    @property
    def n_states(self) -> int:
        return self.transition.shape[0]


def channel_model(model, channels: Sequence[Channel]) -> LinearRideModel:
    """The linear model of `model` with exactly `channels` as its outputs, in order.

    A channel is one of the model's output names, an [`bgjax.AbstractOutputChannel`][], or a
    coordinate's acceleration, which the vehicles do not output: `"<coordinate>_acceleration"`
    (`"unsprung_heave_acceleration"`, `"wheel_1_acceleration"`) or the aliases
    `"unsprung_acceleration"` (the quarter car's wheel) and `"unsprung_acceleration_j"` (the
    half car's wheel `j`). Its `C`, `D` rows are that coordinate's row of the acceleration
    equations `q̈ = M⁻¹(−K q − B q̇ + E F + K̄_p z0 + B̄_p ż0)` (an
    [`bgjax.AccelerationOutput`][] on the coordinate); for the quarter car's wheel
    `m_u z̈_u = k_s (z_s − z_u) + b_s (ż_s − ż_u) + k_t (z0 − z_u) + b_t (ż0 − ż_u)`.
    """
    lm = linear_model_of(model)
    if isinstance(channels, str):
        raise ValueError(f"channels must be a sequence of channels, got the string {channels!r}")
    by_name = dict(zip(lm.output_names, lm.outputs))
    resolved = []
    for channel in channels:
        if isinstance(channel, AbstractOutputChannel):
            channel.check(lm)
            resolved.append(channel)
            continue
        if not isinstance(channel, str):
            raise ValueError(f"a channel is a name or an output channel, got {channel!r}")
        if channel in by_name:
            resolved.append(by_name[channel])
            continue
        coordinate = _ACCELERATION_ALIASES.get(channel)
        if coordinate is None and channel.endswith("_acceleration"):
            coordinate = channel.removesuffix("_acceleration")
        if coordinate in lm.coordinates:
            row = np.eye(len(lm.coordinates))[lm.coordinates.index(coordinate)]
            resolved.append(AccelerationOutput(channel, jnp.asarray(row, lm.mass.dtype)))
            continue
        accelerations = [f"{q}_acceleration" for q in lm.coordinates]
        raise ValueError(
            f"unknown channel {channel!r}; the model has the outputs "
            f"{lm.output_names} and the coordinate accelerations {accelerations}"
        )
    names = [c.name for c in resolved]
    if len(set(names)) != len(names):
        raise ValueError(f"channels must be unique, got {names}")
    if not resolved:
        raise ValueError("at least one channel is needed")
    return eqx.tree_at(lambda m: m.outputs, lm, tuple(resolved))


def road_state_space(
    model,
    *,
    dt: Float[ArrayLike, ""],
    speed: Float[ArrayLike, ""],
    roughness: Float[ArrayLike, "*tracks"],
    channels: Sequence[Channel],
    track_of_wheel: Sequence[int] | None = None,
    delay_of_wheel: Sequence[float] | None = None,
    band: tuple[float, float | None] | None = None,
) -> RoadStateSpace:
    """The exact discrete-time model of a vehicle on a random-walk road (module docstring).

    **Arguments:**

    - `model`: a linear vehicle ([`bgjax.QuarterCar`][], [`bgjax.HalfCar`][],
      [`bgjax.FullCar`][]) or a [`bgjax.LinearRideModel`][].
    - `dt`: the sample step `h` [s] of the data.
    - `speed`: the forward speed `v` [m/s].
    - `roughness`: ISO 8608 `G_d(n0)` [m³] (waviness 2), one value or one per track.
    - `channels`: the measured channels (see `channel_model`): output names, output channels,
      or coordinate accelerations such as `"unsprung_heave_acceleration"`.
    - `track_of_wheel`: the track each road input (wheel) runs on, numbered from 0; default
      one independent track per wheel. `(0, 0)` puts the half car's two wheels on one road;
      a full car is `(0, 1, 0, 1)` (left, right).
    - `delay_of_wheel`: per wheel, how long after its track's head it meets the same road [s]
      (a full car's rear wheels: `wheelbase/speed`); default no delay. The road state then
      holds each track's samples over the longest delay (a delay line); a delay between two
      samples adds the road's exact points at that lag (`_RoadTracks`), not an interpolation.
      It must be a concrete number, as must `dt`.
    - `band`: `(n_lo, n_hi)` [cycles/m], the road's band; default `None`, the random walk
      (ISO 8608's PSD at every `n`). With `n_lo > 0` the head of each track is an
      Ornstein–Uhlenbeck process (the PSD flat below `n_lo`), which makes the whole model
      stationary, as a steady-state filter needs; with `n_hi` (or `None`) the road's slope is
      a first-order low-pass at `n_hi` (one more state per track; the PSD falls as `n⁻⁴`
      above it), as roads synthesised in ISO 8608's band (`iso8608_profile`) are smooth
      between its samples while a random walk is rough at every scale.

    **Returns:** a [`RoadStateSpace`][], differentiable in the vehicle's parameters, `dt`
    (without delays), `speed` (without delays) and `roughness`. No forces act (`F = 0`).
    """
    lm = channel_model(model, channels)
    n_q, _, n_f, n_r = lm.sizes
    tracks = _check_tracks(track_of_wheel, n_r)
    if delay_of_wheel is None:
        delays = (0.0,) * n_r
    else:
        delays = tuple(delay_of_wheel)
        if len(delays) != n_r:
            raise ValueError(
                f"delay_of_wheel has {len(delays)} entries but the model has {n_r} road inputs"
            )
        try:
            step = float(dt)
            delays = tuple(float(d) / step for d in delays)
        except (TypeError, jax.errors.ConcretizationTypeError):
            raise ValueError("with delay_of_wheel, dt and the delays must be concrete") from None
        if not all(math.isfinite(d) and d >= 0 for d in delays):
            raise ValueError(
                f"delay_of_wheel must be finite and non-negative, got {delay_of_wheel}"
            )
    band = (0.0, None) if band is None else band
    try:
        lo, hi = band
        lo, hi = float(lo), (None if hi is None else float(hi))
    except (TypeError, ValueError):
        raise ValueError(f"band must be a pair (n_lo, n_hi) in cycles/m, got {band!r}") from None
    if not (math.isfinite(lo) and lo >= 0) or (
        hi is not None and not (math.isfinite(hi) and hi > lo)
    ):
        raise ValueError(f"band must satisfy 0 <= n_lo < n_hi (cycles/m), got {band!r}")
    road = _RoadTracks(tracks, delays, (lo, hi))
    roughness = as_float(roughness)
    if roughness.shape not in ((), (road.n_tracks,)):
        raise ValueError(
            f"roughness must be a scalar or one value per track "
            f"({road.n_tracks},), got shape {roughness.shape}"
        )
    return _road_state_space(lm, as_float(dt), as_float(speed), roughness, road)


@eqx.filter_jit
def _road_state_space(lm: LinearRideModel, dt, speed, roughness, road: _RoadTracks):
    a, b, c, d = lm.state_space()
    n_q, _, n_f, n_r = lm.sizes
    n_x = 2 * n_q
    dtype = a.dtype
    b_road, d_z, d_v = b[:, n_f:], d[:, n_f : n_f + n_r], d[:, n_f + n_r :]
    phi, g1, g2 = foh_discretisation(a, b_road, dt)
    g1_z, g1_v, g2_z = g1[:, :n_r], g1[:, n_r:], g2[:, :n_r]
    rate = random_walk_rate(roughness, speed)
    phi_r, g_r, wheel, level, noise_covariance = road.matrices(speed, dt, rate, dtype)
    n_rho, n_w = g_r.shape
    # z_k = W r_k, z_{k+1} = W Φ_r r_k + W G_r e_k, ż_k = (z_{k+1} − z_k)/h:
    # x_{k+1} = Φ x_k + (Γ₁_z − Γ₂_z) z_k + Γ₂_z z_{k+1} + Γ₁_v ż_k.
    slope_r = wheel @ (phi_r - jnp.eye(n_rho, dtype=dtype)) / dt
    slope_e = wheel @ g_r / dt
    x_from_r = (g1_z - g2_z) @ wheel + g2_z @ (wheel @ phi_r) + g1_v @ slope_r
    x_from_e = g2_z @ (wheel @ g_r) + g1_v @ slope_e
    transition = jnp.block([[phi, x_from_r], [jnp.zeros((n_rho, n_x), dtype), phi_r]])
    noise_input = jnp.concatenate([x_from_e, g_r], axis=0)
    output = jnp.concatenate([c, d_z @ wheel + d_v @ slope_r], axis=1)
    output_noise = d_v @ slope_e
    # Static equilibrium on constant road heights: q = K⁻¹ K̄_p z0, q̇ = 0.
    _, _, stiffness = lm.mbk()
    _, road_stiffness, _ = lm.input_matrices()
    q_eq = jnp.linalg.solve(stiffness, road_stiffness @ (wheel @ level))
    equilibrium = jnp.concatenate([q_eq, jnp.zeros_like(q_eq), level], axis=0)
    names = tuple(lm.coordinates) + tuple(f"{q}_dot" for q in lm.coordinates)
    return RoadStateSpace(
        transition=transition,
        noise_input=noise_input,
        output=output,
        output_noise=output_noise,
        noise_covariance=noise_covariance,
        wheel_road=jnp.concatenate([jnp.zeros((n_r, n_x), dtype), wheel], axis=1),
        equilibrium=equilibrium,
        dt=dt,
        state_names=names + road.state_names(),
        channel_names=lm.output_names,
        wheel_names=tuple(lm.road_inputs),
        n_vehicle_states=n_x,
    )


# ----------------------------------------------------------------------------------------
# Initial states.


class AbstractInitialState(eqx.Module):
    """The Gaussian prior of the augmented state `s_0 = [x_0, r_0]` at the first sample."""

    @abc.abstractmethod
    def mean_and_covariance(
        self, system: RoadStateSpace
    ) -> tuple[Float[Array, " n_s"], Float[Array, "n_s n_s"]]:
        """`(mean, covariance)` of `s_0` for `system`."""


class DiffuseEquilibrium(AbstractInitialState):
    """The vehicle at static equilibrium on the road at `t = 0`, with diffuse variances.

    `s_0 = equilibrium · r_0 + [δx, 0]`, `r_0 ~ N(0, road_std²)` per track and the deviation
    from equilibrium `δx ~ N(0, state_std² I)` per vehicle state (SI units: m, rad, m/s,
    rad/s). The mean is zero: the road is measured from its height at the start.

    **Arguments:**

    - `state_std`: default 1 (m, rad, m/s, rad/s): diffuse against ride motions of
      centimetres and tenths of a metre per second, and small enough that the covariance
      stays well scaled.
    - `road_std`: default 0: the road's height at `t = 0` is the reference. Along the
      unobservable offset (module docstring) any value gives the same likelihood for
      accelerations, deflections and tyre loads; a positive value matters only for channels
      that see the absolute road.
    """

    state_std: Float[Array, ""] = eqx.field(default=1.0, converter=as_float)
    road_std: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)

    def mean_and_covariance(self, system):
        n_s, n_x = system.n_states, system.n_vehicle_states
        vehicle = jnp.concatenate([jnp.ones(n_x), jnp.zeros(n_s - n_x)]).astype(
            system.transition.dtype
        )
        covariance = (
            self.state_std**2 * jnp.diag(vehicle)
            + self.road_std**2 * system.equilibrium @ system.equilibrium.T
        )
        return jnp.zeros(n_s, system.transition.dtype), covariance


class GivenInitialState(AbstractInitialState):
    """A given prior `s_0 ~ N(mean, covariance)` over `[x, r]` (`RoadStateSpace.state_names`).

    **Arguments:** `mean` of shape `(n_s,)`, `covariance` `(n_s, n_s)`, symmetric positive
    semidefinite.
    """

    mean: Float[Array, " n_s"] = eqx.field(converter=as_float)
    covariance: Float[Array, "n_s n_s"] = eqx.field(converter=as_float)

    def mean_and_covariance(self, system):
        n_s = system.n_states
        if self.mean.shape != (n_s,) or self.covariance.shape != (n_s, n_s):
            raise ValueError(
                f"the initial mean and covariance must have shapes ({n_s},) and ({n_s}, "
                f"{n_s}) for the states {system.state_names}, got {self.mean.shape} and "
                f"{self.covariance.shape}"
            )
        return self.mean, self.covariance


# ----------------------------------------------------------------------------------------
# The Kalman filter and the Rauch–Tung–Striebel smoother.


def _symmetric(x):
    return 0.5 * (x + x.T)


def _decorrelated(system: RoadStateSpace, noise_variance):
    """`(Φ̃, M, Q̃, R_η)`: the model with the noise's correlation taken out (module docstring),
    `s_{k+1} = Φ̃ s_k + M y_k + w̃_k`, `Cov w̃ = Q̃`, `η_k = y_k − C_a s_k ~ N(0, R_η)`."""
    g, h_e, q = system.noise_input, system.output_noise, system.noise_covariance
    r = jnp.diag(noise_variance)
    r_eta = _symmetric(h_e @ q @ h_e.T + r)
    # L = Q Hᵀ R_η⁻¹, by the symmetric R_η: L = (R_η⁻¹ H Q)ᵀ.
    gain = jsl.cho_solve(jsl.cho_factor(r_eta), h_e @ q).T
    residual = jnp.eye(q.shape[0], dtype=q.dtype) - gain @ h_e
    q_post = _symmetric(residual @ q @ residual.T + gain @ r @ gain.T)
    m = g @ gain
    return system.transition - m @ system.output, m, _symmetric(g @ q_post @ g.T), r_eta


def _check_measured(system: RoadStateSpace, measured, noise_variance):
    n_y = len(system.channel_names)
    if measured.ndim != 2 or measured.shape[1] != n_y:
        raise ValueError(
            f"measured must have shape (n_times, {n_y}) for the channels "
            f"{system.channel_names}, got {measured.shape}"
        )
    if noise_variance.shape != (n_y,):
        raise ValueError(
            f"noise_variance must have one variance per channel, shape ({n_y},), "
            f"got {noise_variance.shape}"
        )


def _kalman_filter(system: RoadStateSpace, measured, noise_variance, mean0, cov0, keep: bool):
    """The exact filter as one scan. Returns the log-likelihood, the standardised innovations
    and, with `keep`, the filtered `(mean, covariance)` at each sample and the predictions for
    the next one; then `Φ̃` and `Q̃` for the smoother.

    The measurement update processes the channels one at a time: `y' = L_η⁻¹ y` (`R_η = L_η
    L_ηᵀ`, one Cholesky outside the loop) has unit, uncorrelated noise, and updating with its
    entries in turn is the same update as with the whole vector (the chain rule of the joint
    Gaussian), with scalar innovation variances `s_j` in place of a factorisation of `S_k`
    at every step: `log p(y_k) = Σ_j log N(ν'_j; 0, s_j) − log det L_η`. The Joseph form
    holds for each scalar update, `P⁺ = (I − K c'_j) P (I − K c'_j)ᵀ + K Kᵀ`."""
    _check_measured(system, measured, noise_variance)
    phi_t, m, q_t, r_eta = _decorrelated(system, noise_variance)
    noise_factor = jnp.linalg.cholesky(r_eta)
    c = system.output
    n_y, n_s = c.shape
    # Decorrelated channels: y' = L_η⁻¹ y, C' = L_η⁻¹ C_a.
    c_white = jsl.solve_triangular(noise_factor, c, lower=True)
    y_white = jsl.solve_triangular(noise_factor, measured.T, lower=True).T
    eye = jnp.eye(n_s, dtype=c.dtype)
    constant = -0.5 * n_y * math.log(2.0 * math.pi) - jnp.sum(jnp.log(jnp.diagonal(noise_factor)))

    def step(carry, inputs):
        mean, cov = carry
        y, y_w = inputs
        log_likelihood = constant
        standardised = []
        for j in range(n_y):
            row = c_white[j]
            pc = cov @ row
            variance = row @ pc + 1.0
            innovation = y_w[j] - row @ mean
            gain = pc / variance
            mean = mean + gain * innovation
            residual = eye - gain[:, None] * row[None, :]
            # Joseph form: positive semidefinite by construction (module docstring).
            cov = residual @ cov @ residual.T + gain[:, None] * gain[None, :]
            log_likelihood = log_likelihood - 0.5 * (innovation**2 / variance + jnp.log(variance))
            standardised.append(innovation / jnp.sqrt(variance))
        cov = _symmetric(cov)
        next_mean = phi_t @ mean + m @ y
        next_cov = _symmetric(phi_t @ cov @ phi_t.T + q_t)
        out = (log_likelihood, jnp.stack(standardised))
        if keep:
            out += (mean, cov, next_mean, next_cov)
        return (next_mean, next_cov), out

    _, out = jax.lax.scan(step, (mean0, _symmetric(cov0)), (measured, y_white))
    return jnp.sum(out[0]), out[1:], phi_t, q_t


def _rts_smoother(phi_t, q_t, filtered_mean, filtered_cov, next_mean, next_cov):
    """Rauch–Tung–Striebel on the decorrelated model, backwards as one scan. The covariance in
    the Joseph-like form `(I − J Φ̃) P_f (I − J Φ̃)ᵀ + J (P_s' + Q̃) Jᵀ` (equal to
    `P_f + J (P_s' − P_pred) Jᵀ`, but a sum of positive semidefinite terms)."""
    eye = jnp.eye(phi_t.shape[0], dtype=phi_t.dtype)

    def step(carry, k):
        smoothed_mean, smoothed_cov = carry
        p_f, p_pred = filtered_cov[k], next_cov[k]
        # J = P_f Φ̃ᵀ P_pred⁻¹, through the symmetric P_pred.
        gain = jnp.linalg.solve(p_pred, phi_t @ p_f).T
        mean = filtered_mean[k] + gain @ (smoothed_mean - next_mean[k])
        residual = eye - gain @ phi_t
        cov = _symmetric(residual @ p_f @ residual.T + gain @ (smoothed_cov + q_t) @ gain.T)
        return (mean, cov), (mean, cov)

    n = filtered_mean.shape[0]
    last = (filtered_mean[-1], filtered_cov[-1])
    _, (means, covs) = jax.lax.scan(step, last, jnp.arange(n - 1), reverse=True)
    means = jnp.concatenate([means, last[0][None]], axis=0)
    covs = jnp.concatenate([covs, last[1][None]], axis=0)
    return means, covs


def _safe_sqrt(x):
    positive = x > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)


class RoadEstimate(eqx.Module):
    """The smoothed road and vehicle state of [`road_free_smoother`][].

    - `road`: the road height under each wheel [m], `(n_times, n_wheels)`, relative to the
      road at the start (with the default [`DiffuseEquilibrium`][]); `road_std` its standard
      deviation given all the data.
    - `states`, `covariances`: the smoothed augmented state `s_k = [x_k, r_k]` and its
      covariance.
    - `log_likelihood`: the data's exact Gaussian log-likelihood.
    - `innovations`: the filter's standardised innovations, `(n_times, n_channels)`: the
      channels decorrelated by `L_η⁻¹` and processed one at a time, each innovation over its
      standard deviation (a Cholesky whitening of `ν_k`); independent standard normal when
      the model is right, so their whiteness tests the fit.
    - `wheel_names`, `state_names` (static).
    """

    road: Float[Array, "n_times n_wheels"]
    road_std: Float[Array, "n_times n_wheels"]
    states: Float[Array, "n_times n_s"]
    covariances: Float[Array, "n_times n_s n_s"]
    log_likelihood: Float[Array, ""]
    innovations: Float[Array, "n_times n_y"]
    wheel_names: tuple[str, ...] = eqx.field(static=True)
    state_names: tuple[str, ...] = eqx.field(static=True)


def _prepare(model, measured, noise_variance, initial, **options):
    """The system and the filter's arrays. The prior is evaluated here, outside the compiled
    filter, so that every kind of initial state shares one compilation."""
    initial = DiffuseEquilibrium() if initial is None else initial
    if not isinstance(initial, AbstractInitialState):
        raise ValueError(
            f"initial must be an AbstractInitialState (DiffuseEquilibrium(), "
            f"GivenInitialState(mean, covariance)), got {type(initial).__name__}"
        )
    system = road_state_space(model, **options)
    mean, covariance = initial.mean_and_covariance(system)
    return system, as_float(measured), as_float(noise_variance), mean, covariance


def road_free_log_likelihood(
    model,
    measured: Float[ArrayLike, "n_times n_channels"],
    *,
    dt: Float[ArrayLike, ""],
    speed: Float[ArrayLike, ""],
    roughness: Float[ArrayLike, "*tracks"],
    noise_variance: Float[ArrayLike, " n_channels"],
    channels: Sequence[Channel],
    track_of_wheel: Sequence[int] | None = None,
    delay_of_wheel: Sequence[float] | None = None,
    band: tuple[float, float | None] | None = None,
    initial: AbstractInitialState | None = None,
) -> Float[Array, ""]:
    """The exact Gaussian log-likelihood of measured ride channels with the road unknown.

    The road is a random walk (ISO 8608, waviness 2) in the state of an exact Kalman filter
    (module docstring): no road measurement is needed, and the vehicle's parameters, the
    roughness and the sensor noise are all parameters of one likelihood.

    **Arguments:**

    - `model`, `dt`, `speed`, `roughness`, `channels`, `track_of_wheel`, `delay_of_wheel`,
      `band`: as for [`road_state_space`][].
    - `measured`: the channels' samples on the grid of step `dt`, `(n_times, n_channels)`,
      from static equilibrium (accelerations, deflections and tyre loads from their static
      values, as the models' outputs are).
    - `noise_variance`: the white sensor noise's variance per channel (diagonal `R`).
    - `initial`: the prior of the first state; default [`DiffuseEquilibrium`][]`()`.

    **Returns:** `log p(measured | parameters)`, a scalar. jit-, vmap- and grad-able in every
    array argument (one `lax.scan` over the samples); compiled once per model structure,
    channels and record length.
    """
    arrays = _prepare(
        model,
        measured,
        noise_variance,
        initial,
        dt=dt,
        speed=speed,
        roughness=roughness,
        channels=channels,
        track_of_wheel=track_of_wheel,
        delay_of_wheel=delay_of_wheel,
        band=band,
    )
    return _log_likelihood(*arrays)


@eqx.filter_jit
def _log_likelihood(system, measured, noise_variance, mean, covariance):
    return _kalman_filter(system, measured, noise_variance, mean, covariance, keep=False)[0]


def road_free_smoother(
    model,
    measured: Float[ArrayLike, "n_times n_channels"],
    *,
    dt: Float[ArrayLike, ""],
    speed: Float[ArrayLike, ""],
    roughness: Float[ArrayLike, "*tracks"],
    noise_variance: Float[ArrayLike, " n_channels"],
    channels: Sequence[Channel],
    track_of_wheel: Sequence[int] | None = None,
    delay_of_wheel: Sequence[float] | None = None,
    band: tuple[float, float | None] | None = None,
    initial: AbstractInitialState | None = None,
) -> RoadEstimate:
    """The road under each wheel, estimated from the ride data: Kalman filter forwards, then
    the Rauch–Tung–Striebel smoother backwards (both `lax.scan`), on the exactly decorrelated
    model (module docstring). Arguments as for [`road_free_log_likelihood`][].

    **Returns:** a [`RoadEstimate`][]: the smoothed road height under each wheel and its
    standard deviation, the smoothed states, the log-likelihood and the innovations.
    """
    arrays = _prepare(
        model,
        measured,
        noise_variance,
        initial,
        dt=dt,
        speed=speed,
        roughness=roughness,
        channels=channels,
        track_of_wheel=track_of_wheel,
        delay_of_wheel=delay_of_wheel,
        band=band,
    )
    return _smoother(*arrays)


@eqx.filter_jit
def _smoother(system, measured, noise_variance, mean, covariance):
    log_likelihood, out, phi_t, q_t = _kalman_filter(
        system, measured, noise_variance, mean, covariance, keep=True
    )
    innovations, *filtered = out
    means, covs = _rts_smoother(phi_t, q_t, *filtered)
    w = system.wheel_road
    road_var = jnp.einsum("ri,kij,rj->kr", w, covs, w)
    return RoadEstimate(
        road=means @ w.T,
        road_std=_safe_sqrt(road_var),
        states=means,
        covariances=covs,
        log_likelihood=log_likelihood,
        innovations=innovations,
        wheel_names=system.wheel_names,
        state_names=system.state_names,
    )
