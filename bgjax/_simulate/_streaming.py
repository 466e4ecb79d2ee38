"""Streaming ride metrics: the sweep's metrics reduced inside the time recursion.

The trajectory route of a sweep member simulates the whole record (every state and output at
every sample), then reduces it: ISO 2631-1 weighting by FFT, RMS and peaks. Here the same
numbers come out of one recursion whose memory is `O(states)` per member:

- **Augmented state.** The car's exact first-order-hold recursion (as [`bgjax.simulate`][])
  carries beside it the states of the Wk weighting filter, discretised exactly for an input
  that is linear between samples ([`bgjax.FrequencyWeighting.state_space`][] through
  [`bgjax.foh_discretisation`][]): `w_{k+1} = Φ_w w_k + (Γ₁ − Γ₂)_w a_k + Γ₂_w a_{k+1}`
  driven by the body acceleration samples `a_k`, from rest at the first sample. That is
  exactly what the FFT route computes (its filter also starts at rest at the first sample
  and sees the samples linearly interpolated), so the two agree to round-off, start
  transient included: there is no start-up difference between them to correct for. Since
  `a_{k+1} = C_a x_{k+1} + D_a u⁺_{k+1}` and `x_{k+1}` is linear in `x_k` and the step's
  inputs, the filter's update folds into the same step matrix as the car's.
- **One product per step.** Each step is `[x_{k+1}; w_{k+1}; y_k] = S [x_k; w_k; r_k]`, with
  `r_k = (ẑ_k, ẑ_{k+1}, ẑ_{k+2})` the wheels' elevations at three samples (the slopes `ż0`
  and the next sample's input are linear in them, folded into `S`), and `y_k` only the
  channels the metrics reduce: the weighted acceleration, the suspension deflections and the
  tyre loads. Sums of squares and the running peak of `|deflection|` are the carry.
- **Inputs from the road inside the recursion.** The wheels' elevations are interpolated from
  the (shared, unbatched) road grid in blocks of samples, never materialised per member: a
  member holds one block of inputs at a time. Past the record's last sample the elevations
  are extrapolated linearly, which reproduces [`bgjax.wheel_inputs`][]' repeated last slope
  exactly where it is used (the last output) and only moves the state after the record.
"""

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._metrics._ride import _root
from .._metrics._weighting import iso2631_weighting
from .._models import static_tyre_loads
from .._roads._profile import _LAYOUTS
from ._simulate import linear_model_of

__all__ = [
    "StreamingRoads",
    "STREAMING_OPTIONS",
    "padded_roads",
    "ride_channels",
    "streaming_roads",
    "streaming_ride_metrics",
    "streams_with",
]

# `simulate` options the streaming recursion reproduces (it is the exact path).
STREAMING_OPTIONS = frozenset({"throw", "method", "scan"})


def streams_with(options) -> bool:
    """Whether `simulate` with these options is the recursion the streaming metrics run."""
    return not (set(options) - STREAMING_OPTIONS) and options.get("method", "auto") in (
        "auto",
        "exact",
    )


def ride_channels(names: tuple[str, ...]):
    """The channels [`bgjax.ride_metrics`][] reduces: `(body, deflections, tyres)`, the body
    acceleration's name and `(name, suffix)` pairs of the suspension deflections and the tyre
    loads, in model order."""
    body = "heave_acceleration" if "heave_acceleration" in names else "sprung_acceleration"
    if body not in names:
        raise ValueError(f"no body acceleration channel for the ride metrics among {names}")
    deflections = [
        (n, n[len("suspension_deflection") :])
        for n in names
        if n.startswith("suspension_deflection")
    ]
    tyres = [(n, n[len("tyre_load") :]) for n in names if n.startswith("tyre_load")]
    return body, deflections, tyres


def padded_roads(elevation, most_behind: float, block: int):
    """Every road's grid `(n_roads, n_points, n_tracks)` as the streaming recursion reads it:
    tracks first `(n_roads, n_tracks, pad + n_points + block + 3)`, each track a contiguous
    row, with `pad` copies of its first elevation in front (a wheel `most_behind` grid
    intervals behind the front axle stands there before the road starts) and `block + 3`
    copies of its last one behind (read past the record's end, then replaced by the
    extrapolation). **Returns:** `(padded, pad)`."""
    pad = int(math.ceil(most_behind)) + 2
    rows = jnp.swapaxes(jnp.asarray(elevation), 1, 2)
    n_roads, n_tracks, _ = rows.shape
    front = jnp.broadcast_to(rows[:, :, :1], (n_roads, n_tracks, pad))
    back = jnp.broadcast_to(rows[:, :, -1:], (n_roads, n_tracks, block + 3))
    return jnp.concatenate([front, rows, back], axis=2), pad


class StreamingRoads(NamedTuple):
    """What the streaming recursion needs of a batch of roads for one wheel layout: the
    padded grids (an array) and, static, each wheel's track and distance behind the front
    axle [m], the padding, the samples per record and the block length."""

    padded: jax.Array
    tracks: tuple[int, ...]
    behind: tuple[float, ...]
    pad: int
    n_times: int
    block: int


def streaming_roads(roads, layout: str, wheelbase: float | None, block: int) -> StreamingRoads:
    """[`StreamingRoads`][] of stacked `roads` (a `RoadProfile` of shape `(n_roads, n_points,
    n_tracks)`) driven with the wheels of `layout`, the rear ones `wheelbase` behind."""
    wheels = _LAYOUTS[layout]
    n_tracks = roads.elevation.shape[-1]
    tracks = tuple(min(track, n_tracks - 1) for _, track, _ in wheels)
    behind = tuple(b * (0.0 if wheelbase is None else float(wheelbase)) for _, _, b in wheels)
    most_behind = max(behind) / float(np.min(np.asarray(roads.spacing)))
    padded, pad = padded_roads(roads.elevation, most_behind, int(block))
    return StreamingRoads(padded, tracks, behind, pad, roads.elevation.shape[1], int(block))


def _elevations(padded, road, samples, whole, fraction, tracks, pad):
    """Each wheel's elevation at the integer samples `samples`: the wheel runs `whole +
    fraction` grid intervals behind the front axle (`0 ≤ fraction < 1`) on its track, so at
    sample `j` it is between grid points `j − whole − 1` and `j − whole`, linear between them
    (`jnp.interp` of [`bgjax.wheel_inputs`][] for the default time step `spacing / speed`),
    and on the first grid point before the road starts (the padding)."""
    _, n_tracks, m = padded.shape
    first = samples[:, None] - whole[None, :] - 1 + pad
    flat = (road * n_tracks + jnp.asarray(tracks)[None, :]) * m + first
    values = padded.reshape(-1)
    return fraction[None, :] * values[flat] + (1.0 - fraction[None, :]) * values[flat + 1]


def _window(padded, road, first, length, whole, fraction, tracks, pad):
    """`_elevations` at the consecutive samples `first, ..., first + length − 1`, one
    contiguous slice of each wheel's track (under `vmap` a gather of whole rows, not of
    single values)."""
    columns = []
    for w, track in enumerate(tracks):
        start = first - whole[w] - 1 + pad
        row = jax.lax.dynamic_slice(padded, (road, track, start), (1, 1, length + 1))[0, 0]
        columns.append(fraction[w] * row[:-1] + (1.0 - fraction[w]) * row[1:])
    return jnp.stack(columns, axis=1)


_PADE13 = (
    64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
    129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
    40840800.0, 960960.0, 16380.0, 182.0, 1.0,
)  # fmt: skip
_PADE13_MAX_NORM = 5.371920351148152  # Higham (2005): Padé 13 to double precision below it


def _expm(a):
    """`e^A` by scaling and squaring with the degree-13 Padé approximant (Higham 2005, the
    algorithm of `jax.scipy.linalg.expm` for `‖A‖₁ > 2.1`), squaring only as often as this
    matrix needs. `jax.scipy.linalg.expm` picks its Padé degree and squarings with `lax.switch`
    and `lax.cond`, which `vmap` turns into computing every degree and all 16 squarings for
    every member: several times the work in a sweep. Here under `vmap` the squarings run as
    often as the chunk's largest matrix needs (a `while_loop`). Forward mode only: reverse
    mode cannot differentiate the loop."""
    b = _PADE13
    norm = jnp.max(jnp.sum(jnp.abs(a), axis=0))
    squarings = jnp.maximum(0.0, jnp.ceil(jnp.log2(norm / _PADE13_MAX_NORM)))
    a = a / 2.0**squarings
    eye = jnp.eye(a.shape[0], dtype=a.dtype)
    a2 = a @ a
    a4 = a2 @ a2
    a6 = a4 @ a2
    u = a @ (a6 @ (b[13] * a6 + b[11] * a4 + b[9] * a2) + b[7] * a6 + b[5] * a4 + b[3] * a2
             + b[1] * eye)  # fmt: skip
    v = a6 @ (b[12] * a6 + b[10] * a4 + b[8] * a2) + b[6] * a6 + b[4] * a4 + b[2] * a2 + b[0] * eye
    r = jnp.linalg.solve(v - u, v + u)
    return jax.lax.fori_loop(0, squarings.astype(int), lambda _, x: x @ x, r)


def _foh(a, b, h, expm=_expm):
    """[`bgjax.foh_discretisation`][] with `expm`: `(Φ, Γ₁, Γ₂)`."""
    n, m = b.shape
    block = jnp.zeros((n + 2 * m, n + 2 * m), dtype=a.dtype)
    block = block.at[:n, :n].set(a * h)
    block = block.at[:n, n : n + m].set(b * h)
    block = block.at[n : n + m, n + m :].set(jnp.eye(m, dtype=a.dtype))
    e = expm(block)
    return e[:n, :n], e[:n, n : n + m], e[:n, n + m :]


def _step_matrix(vehicle, h, rows, weighting, expm=_expm):
    """`S` of `[x_{k+1}; w_{k+1}; y_k] = S [x_k; w_k; r_k]` (see the module notes), the
    car's initial state's building blocks, and the sizes."""
    lm = linear_model_of(vehicle)
    a, b, c, d = lm.state_space()
    n_q, _, n_f, n_r = lm.sizes
    b, d = b[:, n_f:], d[:, n_f:]  # inputs [z0 (n_r), ż0 (n_r)]; no forces in a sweep
    body, outputs = rows
    phi, g1, g2 = _foh(a, b, h, expm)
    aw, bw, cw, dw = weighting.state_space()
    aw, bw, cw, dw = (x.astype(a.dtype) for x in (aw, bw, cw, dw))
    phi_w, gw1, gw2 = _foh(aw, bw, h, expm)
    eye, zero = jnp.eye(n_r, dtype=a.dtype), jnp.zeros((n_r, n_r), dtype=a.dtype)
    # r = [ẑ_k, ẑ_{k+1}, ẑ_{k+2}]: u⁺_k = p0 r, u⁻_k = p1 r, u⁺_{k+1} = p2 r.
    p0 = jnp.block([[eye, zero, zero], [-eye / h, eye / h, zero]])
    p1 = jnp.block([[zero, eye, zero], [-eye / h, eye / h, zero]])
    p2 = jnp.block([[zero, eye, zero], [zero, -eye / h, eye / h]])
    g_r = (g1 - g2) @ p0 + g2 @ p1
    c_a, d_a = c[body][None, :], d[body][None, :]
    outputs = jnp.asarray(outputs, dtype=int)
    c_o, d_o = c[outputs], d[outputs]
    gw_start, gw_end = gw1 - gw2, gw2
    n, n_w, n_o = a.shape[0], aw.shape[0], outputs.shape[0]
    s = jnp.block(
        [
            [phi, jnp.zeros((n, n_w), a.dtype), g_r],
            [gw_start @ c_a + gw_end @ c_a @ phi, phi_w,
             gw_start @ d_a @ p0 + gw_end @ (c_a @ g_r + d_a @ p2)],
            [dw @ c_a, cw, dw @ d_a @ p0],
            [c_o, jnp.zeros((n_o, n_w), a.dtype), d_o @ p0],
        ]
    )  # fmt: skip
    return s, lm, n, n_w


def streaming_ride_metrics(
    vehicle,
    padded,
    road,
    spacing,
    speed,
    behind,
    *,
    tracks: tuple[int, ...],
    pad: int,
    n_times: int,
    block: int = 256,
    reverse_mode: bool = False,
) -> tuple[dict[str, jax.Array], jax.Array]:
    """The [`bgjax.ride_metrics`][] of one member, reduced inside the recursion.

    **Arguments:**

    - `vehicle`: a linear vehicle (or a [`bgjax.LinearRideModel`][]).
    - `padded`, `pad`: every road's grid as [`padded_roads`][] gives it (not batched; `pad`
      static).
    - `road`: this member's road (an index into `padded`); `spacing` its grid spacing [m].
    - `speed`: forward speed [m/s]; the sample interval is `spacing / speed`.
    - `behind`: per wheel, its distance behind the front axle [m] (the wheelbase for the rear
      wheels, 0 for the front ones), at most `pad − 2` grid intervals.
    - `tracks`: per wheel, its track (static).
    - `block`: at most this many samples' inputs are read from the road at once; memory
      `O(block)`.
    - `n_times`: samples of the record (the road's grid points, as [`bgjax.wheel_inputs`][]).
    - `reverse_mode`: discretise with `jax.scipy.linalg.expm`, which reverse mode can
      differentiate (a design's gradient), instead of the sweep's faster forward-only one.

    **Returns:** `(metrics, success)`: the metrics of [`bgjax.ride_metrics`][] under the same
    keys, and whether every reduced value and the final state are finite.
    """
    lm = linear_model_of(vehicle)
    names = lm.output_names
    n_r = lm.sizes[3]
    if len(tracks) != n_r:
        raise ValueError(
            f"the road has {len(tracks)} wheels (its layout) but the model has {n_r} road inputs "
            f"{lm.road_inputs}: pick the matching wheel layout"
        )
    body, deflections, tyres = ride_channels(names)
    rows = [names.index(n) for n, _ in deflections] + [names.index(n) for n, _ in tyres]
    h = spacing / speed
    expm = jax.scipy.linalg.expm if reverse_mode else _expm
    s, lm, n, n_w = _step_matrix(
        vehicle, h, (names.index(body), rows), iso2631_weighting("Wk"), expm
    )
    n_x, n_def = n + n_w, len(deflections)

    last = n_times - 1
    delta = behind / spacing  # grid intervals behind the front axle
    whole = jnp.floor(delta).astype(int)
    fraction = delta - whole
    z0, z_before_last, z_last = _elevations(
        padded, road, jnp.array([0, last - 1, last]), whole, fraction, tracks, pad
    )
    _, _, k = lm.mbk()
    _, k_road, _ = lm.input_matrices()
    q0 = jnp.linalg.solve(k, k_road @ z0)
    x0 = jnp.concatenate([q0, jnp.zeros_like(q0), jnp.zeros((n_w,), q0.dtype)])
    dtype = x0.dtype

    def step(carry, r_and_weight):
        x, squares, peaks = carry
        r, weight = r_and_weight
        # S z, not z Sᵀ: under vmap a batched product contracting S's rows in memory order
        # (measured faster on a CPU than against a transposed copy)
        out = s @ jnp.concatenate([x, r])
        y = out[n_x:] * weight  # steps past the record's end count nothing
        peaks = jnp.maximum(peaks, jnp.abs(y[1 : 1 + n_def]))
        return (out[:n_x], squares + y * y, peaks), None

    # Blocks of equal length; the last one runs past the record by fewer than n_blocks steps.
    n_blocks = -(-n_times // max(1, int(block)))
    length = -(-n_times // n_blocks)

    def run_block(carry, first):
        samples = first + jnp.arange(length + 2)
        z = _window(padded, road, first, length + 2, whole, fraction, tracks, pad)
        # ẑ_j past the last sample: extrapolated linearly (see the module notes).
        beyond = jnp.maximum(samples - last, 0).astype(dtype)[:, None]
        z = jnp.where(beyond > 0, z_last[None, :] + beyond * (z_last - z_before_last)[None, :], z)
        r = jnp.concatenate([z[:-2], z[1:-1], z[2:]], axis=1)
        weight = (samples[:length] <= last).astype(dtype)
        return jax.lax.scan(step, carry, (r, weight))[0], None

    carry = (x0, jnp.zeros((1 + len(rows),), dtype), jnp.zeros((n_def,), dtype))
    carry = jax.lax.scan(run_block, carry, length * jnp.arange(n_blocks))[0]
    x_end, squares, peaks = carry

    rms = _root(squares / n_times, 2)
    out = {"comfort_wk": rms[0]}
    for i, (_, suffix) in enumerate(deflections):
        out[f"working_space_rms{suffix}"] = rms[1 + i]
        out[f"working_space_peak{suffix}"] = peaks[i]
    static = static_tyre_loads(vehicle)
    for i, (_, suffix) in enumerate(tyres):
        out[f"tyre_load_ratio{suffix}"] = rms[1 + n_def + i] / static[i]
    success = jnp.all(jnp.isfinite(squares)) & jnp.all(jnp.isfinite(x_end))
    return out, success
