"""Streaming sweeps: the ISO 2631-1 weightings as exact state-space filters (against scipy and
the FFT route), and the sweep's streaming ride metrics against the trajectory route on the
same members.

Tolerances. Both weighting routes are the analog filter applied exactly to the record
interpolated linearly between samples, from rest at the first sample (the FFT route is a
causal convolution, not a whole-record transform), so they differ by round-off only, start
transient included: the comparisons below are at 1e-9, far inside the issue's 0.5 %.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from helpers import QUARTER_CAR as QC

import bgjax
from bgjax._metrics._weighting import iso2631_weighting
from bgjax._simulate._streaming import _expm

# -------------------------------------------------------------------------------------------
# The weightings as state space


@pytest.mark.parametrize("name", ["Wk", "Wd", "Wf", "Wc", "We", "Wj"])
def test_state_space_is_the_analog_weighting(name):
    """`C (sI − A)⁻¹ B + D` is the Annex A cascade at every frequency."""
    a, b, c, d = (np.asarray(x) for x in iso2631_weighting(name).state_space())
    assert a.shape == (b.shape[0],) * 2 and c.shape == (1, a.shape[0]) and d.shape == (1, 1)
    f = np.logspace(-2, 2.5, 60)
    s = 2j * np.pi * f
    got = np.array([(c @ np.linalg.solve(x * np.eye(a.shape[0]) - a, b) + d)[0, 0] for x in s])
    want = np.asarray(bgjax.weighting_response(f, name))
    np.testing.assert_allclose(got, want, rtol=1e-11)
    # every pole in the left half plane: the filter is stable
    assert np.all(np.linalg.eigvals(a).real < 0)


def _foh_filter(name, record, dt):
    """The discretised state-space weighting run over a record (numpy loop, from rest)."""
    a, b, c, d = iso2631_weighting(name).state_space()
    phi, g1, g2 = (np.asarray(x) for x in bgjax.foh_discretisation(a, b, dt))
    c, d = np.asarray(c), np.asarray(d)
    w = np.zeros(phi.shape[0])
    out = np.empty_like(record)
    for k in range(record.shape[0]):
        out[k] = (c @ w)[0] + d[0, 0] * record[k]
        if k + 1 < record.shape[0]:
            w = phi @ w + (g1 - g2)[:, 0] * record[k] + g2[:, 0] * record[k + 1]
    return out


@pytest.mark.parametrize("name", ["Wk", "Wd"])
def test_discrete_filter_against_scipy_and_the_fft_route(name):
    """12 s of a broadband record at 500 Hz: the discretised state-space filter equals
    scipy's lsim (interp=True) of the analog filter built by scipy from the zeros, poles and
    gain, and scipy's own first-order-hold discretisation (cont2discrete) run by dlsim; its
    weighted RMS equals today's FFT `weighted_rms`, over the whole record and over its first
    second (the filter's start transient, 0.56 s time constant of the 0.4 Hz high pass)."""
    dt, n = 0.002, 6000
    t = dt * np.arange(n)
    rng = np.random.default_rng(3)
    walk = np.cumsum(rng.normal(size=n)) * 0.05
    # starts at zero: scipy's FOH state is x − Γ₂u, at rest only where u(0) = 0
    record = walk - walk[0] + np.sin(2 * np.pi * 5.0 * t)
    ours = _foh_filter(name, record, dt)
    zeros, poles, gain = (np.asarray(x) for x in iso2631_weighting(name).zeros_poles_gain())
    system = scipy.signal.ZerosPolesGain(zeros, poles, float(np.real(gain)))
    _, lsim, _ = scipy.signal.lsim(system, record, t, interp=True)
    scale = np.max(np.abs(lsim))
    np.testing.assert_allclose(ours, lsim, rtol=0, atol=1e-9 * scale)
    ss = scipy.signal.zpk2ss(zeros, poles, float(np.real(gain)))
    discrete = scipy.signal.cont2discrete(ss, dt, method="foh")
    _, dlsim, _ = scipy.signal.dlsim(discrete[:4] + (dt,), record)
    # zpk2ss gives the companion form, whose 8th-degree coefficients span ω⁸ ~ 1e22: scipy's
    # own rounding there is ~1e-8 of the signal (lsim's modal route above is exact to 1e-9)
    np.testing.assert_allclose(ours, dlsim[:, 0], rtol=0, atol=1e-6 * scale)
    fft = np.asarray(bgjax.frequency_weighted_acceleration(record, dt, name))
    np.testing.assert_allclose(ours, fft, rtol=0, atol=1e-10 * scale)
    for part in (slice(None), slice(0, 500)):  # the whole 12 s and its first second
        rms_ss = np.sqrt(np.mean(ours[part] ** 2))
        rms_fft = float(bgjax.weighted_rms(record[part], dt, name))
        assert abs(rms_ss / rms_fft - 1) < 1e-9


def test_expm_against_scipy():
    """The sweep's matrix exponential (Padé 13, as many squarings as needed) at norms that
    need none, a few and many squarings, and under vmap (the squarings of the largest)."""
    rng = np.random.default_rng(0)
    mats = [rng.normal(size=(12, 12)) * s for s in (0.01, 1.0, 40.0)]
    for m in mats:
        want = scipy.linalg.expm(m)
        got = np.asarray(_expm(jnp.asarray(m)))
        np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-13 * np.abs(want).max())
    batched = np.asarray(jax.vmap(_expm)(jnp.asarray(np.stack(mats[:2]))))
    for got, m in zip(batched, mats[:2], strict=True):
        np.testing.assert_allclose(got, scipy.linalg.expm(m), rtol=1e-11, atol=1e-13)


# -------------------------------------------------------------------------------------------
# Streaming sweeps against the trajectory route

FULL = dict(
    m_s=1200.0, I_xx=420.0, I_yy=1800.0, m_u=40.0, k_s=3e4, b_s=2200.0, k_t=2e5, b_t=60.0,
    a=1.1, b=1.53, t_f=1.5, t_r=1.48,
)  # fmt: skip


def build_full(p):
    return bgjax.FullCar(**dict(FULL, k_s=p["k_s"], b_s=p["b_s"]))


def test_streaming_full_car_equals_the_trajectory_route():
    """Full car, two independent tracks, a wheelbase (2.63 m) that is no multiple of the
    spacing (the rear wheels interpolate between grid points and start before the road),
    two speeds, blocks of 37 samples (the last block runs past the record): the streaming
    metrics are the trajectory route's (simulate, then ride_metrics with the FFT weighting)
    to round-off, under the same keys (test_sweep checks the trajectory route against direct
    simulations member by member)."""
    roads = [
        bgjax.iso8608_profile(jax.random.key(s), length=12.0, spacing=0.05, road_class="C",
                              tracks=bgjax.IndependentTracks())
        for s in range(2)
    ]  # fmt: skip
    params = {"k_s": np.array([2.2e4, 3.6e4]), "b_s": np.array([1500.0, 2600.0])}
    kw = dict(layout="full_car", wheelbase=2.63)
    stream = bgjax.sweep(build_full, params, roads, [8.0, 21.0], streaming=True, block_size=37,
                         **kw)  # fmt: skip
    old = bgjax.sweep(build_full, params, roads, [8.0, 21.0], streaming=False, **kw)
    assert list(stream.metrics) == list(old.metrics)
    assert "working_space_peak_RL" in stream.metrics and stream.success.all()
    for name, values in old.metrics.items():
        np.testing.assert_allclose(stream.metrics[name], values, rtol=1e-9, err_msg=name)


def build_quarter(p):
    return bgjax.QuarterCar(**dict(QC, k_s=p["k_s"]))


def test_streaming_choice_and_blocks():
    road = [bgjax.iso8608_profile(jax.random.key(1), length=10.0, spacing=0.1, road_class="D")]
    params = {"k_s": np.array([1.5e4, 2.5e4])}
    kw = dict(layout="quarter_car")
    # blocks of one sample (101 blocks) and one block for the whole record
    one = bgjax.sweep(build_quarter, params, road, [10.0], block_size=1, **kw)
    whole = bgjax.sweep(build_quarter, params, road, [10.0], **kw)
    for name, values in whole.metrics.items():
        np.testing.assert_allclose(one.metrics[name], values, rtol=1e-12)

    def plain(vehicle, result):
        return {"rms": bgjax.rms(result["sprung_acceleration"])}

    # custom metrics take the trajectory route; forcing them to stream is an error
    with pytest.raises(ValueError, match="cannot stream: the metrics are not"):
        bgjax.sweep(build_quarter, params, road, [10.0], metrics=plain, streaming=True, **kw)
    with pytest.raises(ValueError, match="speeds must be positive"):
        bgjax.sweep(build_quarter, params, road, [10.0, -1.0], **kw)
