"""The road-free fit: the steady-state filter against independent numpy references, the road
model's band and delay line against the continuous process, and fits of synthetic runs made
with numpy/scipy (never `bgjax.simulate`)."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
import scipy.signal

import bgjax
from bgjax._identify import _road_free as rf, _steady_state as ss
from bgjax._identify._road_free_fit import BAND, road_class_of

N0 = 0.1
QUARTER = dict(m_s=300.0, m_u=40.0, k_s=20000.0, b_s=1500.0, k_t=180000.0, b_t=50.0)
QC_CHANNELS = ("sprung_acceleration", "suspension_deflection", "unsprung_acceleration")


def _quarter_system(dt=0.01, speed=12.0, roughness=256e-6, band=BAND):
    return rf.road_state_space(
        bgjax.QuarterCar(**QUARTER), dt=dt, speed=speed, roughness=roughness,
        channels=QC_CHANNELS, band=band,
    )  # fmt: skip


def _riccati_numpy(system, noise_variance, n_iter=20000):
    """The textbook predictor's Riccati recursion with correlated noise, iterated in numpy to
    its fixed point: `P' = Φ P Φᵀ + G Q Gᵀ − (Φ P Cᵀ + G Q Hᵀ) S⁻¹ (·)ᵀ`."""
    phi, g, c, h, q = (np.asarray(x) for x in (system.transition, system.noise_input,
                                                system.output, system.output_noise,
                                                system.noise_covariance))  # fmt: skip
    r = np.diag(noise_variance)
    p = g @ q @ g.T
    for _ in range(n_iter):
        s = c @ p @ c.T + h @ q @ h.T + r
        k = (phi @ p @ c.T + g @ q @ h.T) @ np.linalg.inv(s)
        new = phi @ p @ phi.T + g @ q @ g.T - k @ s @ k.T
        new = 0.5 * (new + new.T)
        if np.max(np.abs(new - p)) <= 1e-15 * np.max(np.abs(p)):
            return new
        p = new
    return p


def test_dare_solution_against_numpy_riccati_and_scipy():
    system = _quarter_system()
    noise = np.array([0.05, 1e-3, 0.5]) ** 2
    kf = ss.steady_filter(system, jnp.asarray(noise))
    # The decorrelated model's predicted covariance is the original predictor's.
    reference = _riccati_numpy(system, noise)
    np.testing.assert_allclose(np.asarray(kf.predicted), reference, rtol=1e-7,
                               atol=1e-9 * np.abs(reference).max())  # fmt: skip
    phi_t, _, q_t, r_eta = rf._decorrelated(system, jnp.asarray(noise))
    p = scipy.linalg.solve_discrete_are(np.asarray(phi_t).T, np.asarray(system.output).T,
                                        np.asarray(q_t), np.asarray(r_eta))  # fmt: skip
    np.testing.assert_allclose(np.asarray(kf.predicted), p, rtol=1e-7,
                               atol=1e-9 * np.abs(p).max())  # fmt: skip


def test_steady_likelihood_equals_dense_gaussian_density():
    """The filter's log-likelihood of a short record against the joint Gaussian density of
    all its samples, built in numpy from the model (state from the stationary predictor)."""
    system = _quarter_system()
    noise = np.array([0.05, 1e-3, 0.5]) ** 2
    phi, g, c, h, q = (np.asarray(x) for x in (system.transition, system.noise_input,
                                                system.output, system.output_noise,
                                                system.noise_covariance))  # fmt: skip
    p0 = _riccati_numpy(system, noise)
    n_t, n_y, n_s, n_e = 40, c.shape[0], phi.shape[0], g.shape[1]
    # y = O s0 + Ψ e + v: O stacks C Φ^k; Ψ the responses to each increment.
    obs = np.zeros((n_t * n_y, n_s))
    psi = np.zeros((n_t * n_y, n_t * n_e))
    power = np.eye(n_s)
    for k in range(n_t):
        obs[k * n_y : (k + 1) * n_y] = c @ power
        power = phi @ power
        psi[k * n_y : (k + 1) * n_y, k * n_e : (k + 1) * n_e] = h
        reach = g
        for j in range(k - 1, -1, -1):
            psi[k * n_y : (k + 1) * n_y, j * n_e : (j + 1) * n_e] = c @ reach
            reach = phi @ reach
    noise_cov = np.kron(np.eye(n_t), np.diag(noise))
    cov = obs @ p0 @ obs.T + psi @ np.kron(np.eye(n_t), q) @ psi.T + noise_cov
    rng = np.random.default_rng(3)
    y = np.linalg.cholesky(cov) @ rng.normal(size=n_t * n_y)
    sign, logdet = np.linalg.slogdet(cov)
    reference = -0.5 * (y @ np.linalg.solve(cov, y) + logdet + y.size * math.log(2 * math.pi))
    kf = ss.steady_filter(system, jnp.asarray(noise))
    value, standardised = ss.steady_log_likelihood(kf, jnp.asarray(y.reshape(n_t, n_y)))
    assert sign > 0
    np.testing.assert_allclose(float(value), reference, rtol=1e-9)
    assert standardised.shape == (n_t, n_y)


def test_stationary_covariance_and_warmup_against_scipy_and_a_sample_by_sample_search():
    system = _quarter_system()
    phi, g, q = (np.asarray(x) for x in (system.transition, system.noise_input,
                                          system.noise_covariance))  # fmt: skip
    sigma = ss.stationary_covariance(system)
    reference = scipy.linalg.solve_discrete_lyapunov(phi, g @ q @ g.T)
    np.testing.assert_allclose(sigma, reference, rtol=1e-8, atol=1e-12 * np.abs(reference).max())
    kf = ss.steady_filter(system, jnp.asarray(np.array([0.05, 1e-3, 0.5]) ** 2))
    f, c = np.asarray(kf.closed_loop), np.asarray(kf.output)
    lower = np.linalg.cholesky(
        np.asarray(kf.innovation_factor) @ np.asarray(kf.innovation_factor).T
    )
    for start, tolerance in ((sigma, 0.05), (sigma, 0.25), (None, 0.01)):
        cov = np.asarray(kf.predicted) if start is None else start
        root = np.linalg.cholesky(cov + 1e-30 * np.eye(cov.shape[0]))
        # The first k at which a start one standard deviation off moves no standardised
        # innovation by more than the tolerance, one sample at a time.
        power, expected = np.eye(f.shape[0]), None
        for k in range(5000):
            if np.linalg.norm(np.linalg.solve(lower, c @ power @ root), 2) <= tolerance:
                expected = k
                break
            power = f @ power
        assert expected is not None and expected > 0
        assert ss.warmup_samples(kf, 5000, tolerance, start) == expected
    assert ss.warmup_samples(kf, 3, 1e-6, sigma) == 3  # at most the run's length


def _recursion_numpy(f, g, c, y):
    """`ν_k = y_k − C ŝ_k`, `ŝ_{k+1} = F ŝ_k + G y_k`, `ŝ_0 = 0`, one sample at a time."""
    s = np.zeros(f.shape[0])
    nu = np.zeros_like(y)
    for k in range(y.shape[0]):
        nu[k] = y[k] - c @ s
        s = f @ s + g @ y[k]
    return nu


def test_filter_recursion_derivatives_against_finite_differences():
    """The innovations' own derivative rule, forward and reverse, against central
    differences of a numpy recursion."""
    rng = np.random.default_rng(11)
    n_s, n_y, n_t = 6, 3, 200
    q, _ = np.linalg.qr(rng.normal(size=(n_s, n_s)))
    f = 0.9 * q @ np.diag(rng.uniform(0.3, 1.0, n_s)) @ q.T
    g, c = rng.normal(size=(n_s, n_y)), rng.normal(size=(n_y, n_s))
    y = rng.normal(size=(n_t, n_y))
    primals = (f, g, c, y)
    tangents = tuple(rng.normal(size=x.shape) for x in primals)
    h = 1e-6
    plus = _recursion_numpy(*(x + h * t for x, t in zip(primals, tangents)))
    minus = _recursion_numpy(*(x - h * t for x, t in zip(primals, tangents)))
    reference = (plus - minus) / (2 * h)
    nu, d_nu = jax.jvp(lambda *a: ss._filter_recursion(*a)[0], tuple(map(jnp.asarray, primals)),
                       tuple(map(jnp.asarray, tangents)))  # fmt: skip
    np.testing.assert_allclose(np.asarray(nu), _recursion_numpy(*primals), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.asarray(d_nu), reference, rtol=1e-6,
                               atol=1e-7 * np.abs(reference).max())  # fmt: skip
    # Reverse mode: ⟨w, J t⟩ = ⟨Jᵀ w, t⟩ for a weight w on the innovations.
    w = rng.normal(size=y.shape)
    grads = jax.grad(lambda *a: jnp.sum(w * ss._filter_recursion(*a)[0]), argnums=(0, 1, 2, 3))(
        *map(jnp.asarray, primals))  # fmt: skip
    directional = sum(float(np.sum(np.asarray(gr) * t)) for gr, t in zip(grads, tangents))
    np.testing.assert_allclose(directional, float(np.sum(w * reference)), rtol=1e-6)


EDGED_BAND = (0.011, 2.83)  # ISO 8608's tabulated band, as `iso8608_profile` synthesises


def _continuous_road(speed, roughness, band):
    """The road head's continuous model in numpy: `(F, L Lᵀ)` of `z` (no upper edge) or of
    `[z, z']` (module docstring of `_road_free`), written out again here."""
    alpha = 2 * math.pi * band[0]
    q = 2 * math.pi**2 * N0**2 * roughness * speed
    if band[1] is None:
        return np.array([[-alpha * speed]]), np.array([[q]])
    beta = 2 * math.pi * band[1]
    f = np.array([[-alpha * speed, speed], [0.0, -beta * speed]])
    return f, np.array([[0.0, 0.0], [0.0, beta**2 * q]])


def _height_psd(n, roughness, band):
    """ISO 8608's PSD shaped by the band edges: flat below `n_lo`, `n⁻⁴` above `n_hi`."""
    alpha = 2 * math.pi * band[0]
    psd = roughness * N0**2 * 4 * math.pi**2 / (4 * math.pi**2 * n**2 + alpha**2)
    if band[1] is not None:
        beta = 2 * math.pi * band[1]
        psd = psd * beta**2 / (4 * math.pi**2 * n**2 + beta**2)
    return psd


@pytest.mark.parametrize("band", [BAND, EDGED_BAND], ids=["white_slope", "upper_edge"])
def test_road_band_variance_and_delay_line_against_the_continuous_process(band):
    """The discrete road state's stationary covariance (register points included) equals the
    continuous process's autocovariance at the points' distances; the height's variance is
    the integral of its PSD, which is ISO 8608's between the band's edges."""
    speed, dt, roughness = 15.0, 0.005, 256e-6
    delay = 0.1734  # 34.68 samples: a fractional delay
    track = rf._RoadTracks((0, 0), (0.0, delay / dt), band)
    phi, g, wheel, _, q = (np.asarray(x) for x in track.matrices(
        jnp.asarray(speed), jnp.asarray(dt), jnp.asarray(
            2 * math.pi**2 * N0**2 * roughness * speed), jnp.float64))  # fmt: skip
    stationary = scipy.linalg.solve_discrete_lyapunov(phi, g @ q @ g.T)
    f, llt = _continuous_road(speed, roughness, band)
    sigma = scipy.linalg.solve_continuous_lyapunov(f, -llt)
    n = np.geomspace(1e-5, 1e5, 800001)
    psd = _height_psd(n, roughness, band)
    # Below n = 1e-5 the PSD is flat: its share there is psd[0]·n[0]; above 1e5 the tail of
    # n⁻² (or n⁻⁴) adds psd[-1]·n[-1] (or a third of it).
    tail = psd[-1] * n[-1] * (1.0 if band[1] is None else 1.0 / 3.0)
    np.testing.assert_allclose(sigma[0, 0], np.trapezoid(psd, n) + psd[0] * n[0] + tail,
                               rtol=1e-5)  # fmt: skip
    mid = (n > 0.1) & (n < 0.3)
    np.testing.assert_allclose(psd[mid], roughness * (n[mid] / N0) ** -2, rtol=0.02)
    # The rear wheel's road is the front's `delay` earlier: cov(z(t), z(t − τ)) = [e^{Fτ} Σ]₀₀.
    heights = wheel @ stationary @ wheel.T
    np.testing.assert_allclose(heights[0, 0], sigma[0, 0], rtol=1e-9)
    np.testing.assert_allclose(heights[1, 1], sigma[0, 0], rtol=1e-9)
    lagged = (scipy.linalg.expm(f * delay) @ sigma)[0, 0]
    np.testing.assert_allclose(heights[0, 1], lagged, rtol=1e-9)


def _quarter_run(seed, duration=40.0, rate=100.0, speed=12.0, noise=0.05, road_class="C"):
    """A quarter car on an ISO 8608 road (sum of cosines in the band), by `lsim`, with 5 %
    white noise on its three channels: `(ts, road, measured)`."""
    rng = np.random.default_rng(seed)
    ts = np.arange(int(duration * rate) + 1) / rate
    edges = np.geomspace(*EDGED_BAND, 2001)
    n = np.sqrt(edges[:-1] * edges[1:])
    amplitude = np.sqrt(2 * bgjax.iso8608_roughness(road_class) * (n / N0) ** -2
                        * np.diff(edges))  # fmt: skip
    phase = rng.uniform(0, 2 * np.pi, n.size)
    s = speed * ts
    road = np.cos(2 * np.pi * s[:, None] * n + phase) @ amplitude
    p = QUARTER
    m = np.diag([p["m_s"], p["m_u"]])
    k = np.array([[p["k_s"], -p["k_s"]], [-p["k_s"], p["k_s"] + p["k_t"]]])
    b = np.array([[p["b_s"], -p["b_s"]], [-p["b_s"], p["b_s"] + p["b_t"]]])
    mi = np.linalg.inv(m)
    a = np.block([[np.zeros((2, 2)), np.eye(2)], [-mi @ k, -mi @ b]])
    b_z = np.concatenate([np.zeros(2), mi @ [0.0, p["k_t"]]])[:, None]
    b_v = np.concatenate([np.zeros(2), mi @ [0.0, p["b_t"]]])[:, None]
    system = scipy.signal.StateSpace(a, b_z + a @ b_v, np.eye(4), b_v)
    x0 = np.array([road[0], road[0], 0.0, 0.0])  # at rest on the road
    _, x, _ = scipy.signal.lsim(system, road, ts, X0=x0 - b_v[:, 0] * road[0])
    slope = np.append(np.diff(road) * rate, 0.0)
    xdot = x @ a.T + np.outer(road, b_z[:, 0]) + np.outer(slope, b_v[:, 0])
    clean = np.stack([xdot[:, 2], x[:, 1] - x[:, 0], xdot[:, 3]], axis=1)
    measured = clean + noise * clean.std(axis=0) * rng.normal(size=clean.shape)
    return ts, road, measured


def _road_free(ts, measured, speed=12.0, channels=QC_CHANNELS, name="run"):
    units = {"sprung_acceleration": "m/s^2", "suspension_deflection": "m",
             "unsprung_acceleration": "m/s^2"}  # fmt: skip
    return bgjax.RideRun(None, jnp.asarray(measured), tuple(channels),
                         tuple(units[c] for c in channels), name=name, time=jnp.asarray(ts),
                         speed=speed)  # fmt: skip


def test_scoring_terms_and_observed_information_against_finite_differences():
    """The scoring step's gradient and Fisher information (Harvey's formula assembled here in
    numpy from central differences of the innovations and their covariance), and the
    observed information, against finite differences of the likelihood and its gradient."""
    from bgjax._identify import _road_free_fit as rff

    ts, _, measured = _quarter_run(8, duration=8.0, rate=50.0)
    problem, _ = rff.road_free_problem(bgjax.QuarterCar(**QUARTER), [_road_free(ts, measured)],
                                       free=["k_s", "b_s"])  # fmt: skip
    rng = np.random.default_rng(2)
    theta = jnp.asarray(rng.uniform(-0.2, 0.2, problem.n_theta))
    f, g, info = (np.asarray(x) for x in rff._scoring_terms(theta, problem))
    skip = int(problem.skips[0])

    nll_compiled = eqx.filter_jit(lambda p, th: p.negative_log_likelihood(th))

    def nll(th):
        return float(nll_compiled(problem, jnp.asarray(th)))

    @eqx.filter_jit
    def innovations_compiled(p, th):
        ((_, kf),) = p.filters(th)
        return ss.steady_innovations(kf, p.measured[0]), kf.innovation_factor

    def innovations(th):
        nu, factor = (np.asarray(x) for x in innovations_compiled(problem, jnp.asarray(th)))
        return nu[skip:], factor @ factor.T

    n, h = problem.n_theta, 1e-5
    assert np.isclose(f, nll(theta), rtol=1e-12)
    nu, cov = innovations(theta)
    inv = np.linalg.inv(cov)
    grad_fd, d_nu, d_cov = np.zeros(n), [], []
    for i in range(n):
        e = h * np.eye(n)[i]
        grad_fd[i] = (nll(theta + e) - nll(theta - e)) / (2 * h)
        (nu_p, cov_p), (nu_m, cov_m) = innovations(theta + e), innovations(theta - e)
        d_nu.append((nu_p - nu_m) / (2 * h))
        d_cov.append((cov_p - cov_m) / (2 * h))
    np.testing.assert_allclose(g, grad_fd, rtol=1e-5, atol=1e-6 * np.abs(grad_fd).max())
    harvey = np.array([[np.einsum("kj,jl,kl->", d_nu[i], inv, d_nu[j])
                        + 0.5 * nu.shape[0] * np.trace(inv @ d_cov[i] @ inv @ d_cov[j])
                        for j in range(n)] for i in range(n)])  # fmt: skip
    np.testing.assert_allclose(info, harvey, rtol=1e-5, atol=1e-6 * np.abs(harvey).max())
    hessian = np.asarray(rff._observed_information(theta, problem))
    grad_compiled = eqx.filter_jit(lambda p, th: jax.grad(p.negative_log_likelihood)(th))

    def grad(th):
        return np.asarray(grad_compiled(problem, th))

    steps = h * np.eye(n)
    columns = [(grad(theta + e) - grad(theta - e)) / (2 * h) for e in steps]
    np.testing.assert_allclose(hessian, np.array(columns).T, rtol=1e-5,
                               atol=1e-6 * np.abs(hessian).max())  # fmt: skip


def test_road_free_fit_refuses_options_it_cannot_honour_and_mixed_runs():
    ts, _, measured = _quarter_run(5, duration=5.0, rate=50.0)
    run = _road_free(ts, measured)
    car = bgjax.QuarterCar(**QUARTER)
    with pytest.raises(ValueError, match="band: not available for runs without a road"):
        bgjax.fit(car, run, free=["k_s"], band=(0.5, 10.0))
    with pytest.raises(ValueError, match="initial_state"):
        bgjax.fit(car, run, free=["k_s"], initial_state="equilibrium")
    road_run = bgjax.RideRun(
        bgjax.WheelInputs(ts=jnp.asarray(ts), elevation=jnp.zeros((ts.size, 1)),
                          elevation_rate=jnp.zeros((ts.size, 1)), jump_ts=jnp.zeros(0),
                          wheel_names=("wheel",)),
        jnp.asarray(measured), QC_CHANNELS, ("m/s^2", "m", "m/s^2"), name="with_road",
    )  # fmt: skip
    with pytest.raises(ValueError, match="have no road and the others do"):
        bgjax.fit(car, [run, road_run], free=["k_s"])
    with pytest.raises(ValueError, match="needs a linear vehicle"):
        bgjax.fit(bgjax.example_nonlinear_half_car(), run, free=["k_1"])


def test_road_free_run_with_body_acceleration_only_warns_what_is_missing():
    """Only the body's acceleration: a warning naming the missing channels; and a run too
    short for the filter's start-up: a clear error (which also keeps this test short)."""
    ts, _, measured = _quarter_run(6, duration=1.5, rate=50.0)
    run = _road_free(ts, measured[:, :1], channels=QC_CHANNELS[:1])
    with pytest.warns(bgjax.IdentifiabilityWarning,
                      match="suspension_deflection or unsprung_acceleration"):  # fmt: skip
        with pytest.raises(ValueError, match="too short for a fit without the road"):
            bgjax.fit(bgjax.QuarterCar(**QUARTER), run, free=["k_s"])


def test_road_class_letters_follow_the_iso_bands():
    assert road_class_of(256e-6) == "C"
    assert road_class_of(256e-6 * 1.9) == "C" and road_class_of(256e-6 * 2.1) == "D"
    assert road_class_of(1e-9) == "A" and road_class_of(1.0) == "H"


HALF_CHANNELS = ("heave_acceleration", "roll_acceleration", "suspension_deflection_1",
                 "suspension_deflection_2", "unsprung_acceleration_1",
                 "unsprung_acceleration_2")  # fmt: skip


def test_road_free_half_car_recovers_both_sides_and_the_road_class():
    """The roll-plane half car (two tracks, no delay): a run generated here with scipy from
    the model's `M`, `T`, `T_road`, `k`, `b` on exact ISO 8608 white-slope tracks, starting at
    rest on the road; `k_1, k_2, b_1, b_2` from 25 % off come back within 3 %, inside four
    standard deviations, and the road class is found."""
    from experiments._reference import iso8608_markov_track

    rng = np.random.default_rng(21)
    car = bgjax.example_half_car()
    lm = car.linear_model()
    mass, t, t_road = (np.asarray(x) for x in (lm.mass, lm.transformer, lm.road_transformer))
    k, b = np.asarray(lm.stiffness), np.asarray(lm.damping)
    mi, n_q = np.linalg.inv(mass), mass.shape[0]
    a = np.block([[np.zeros((n_q, n_q)), np.eye(n_q)],
                  [-mi @ t.T @ (k[:, None] * t), -mi @ t.T @ (b[:, None] * t)]])  # fmt: skip
    b_z = np.vstack([np.zeros((n_q, 2)), mi @ t.T @ (k[:, None] * t_road)])
    b_v = np.vstack([np.zeros((n_q, 2)), mi @ t.T @ (b[:, None] * t_road)])
    speed, rate, duration = 15.0, 100.0, 20.0
    ts = np.arange(int(duration * rate) + 1) / rate
    road = np.stack([iso8608_markov_track(rng, "C", 20.0 + speed * ts) for _ in range(2)], axis=1)
    q0 = np.linalg.solve(t.T @ (k[:, None] * t), t.T @ (k[:, None] * t_road) @ road[0])
    x0 = np.concatenate([q0, np.zeros(n_q)])  # at rest on the road
    system = scipy.signal.StateSpace(a, b_z + a @ b_v, np.eye(2 * n_q), b_v)
    _, x, _ = scipy.signal.lsim(system, road, ts, X0=x0 - b_v @ road[0])
    slope = np.vstack([np.diff(road, axis=0) * rate, np.zeros((1, 2))])
    xdot = x @ a.T + road @ b_z.T + slope @ b_v.T
    coordinate = {c: i for i, c in enumerate(lm.coordinates)}
    deflection = x[:, :n_q] @ t.T - road @ t_road.T
    suspension = [lm.elements.index(f"suspension_{j}") for j in (1, 2)]
    clean = np.column_stack([xdot[:, n_q + coordinate["heave"]], xdot[:, n_q + coordinate["roll"]],
                             deflection[:, suspension[0]], deflection[:, suspension[1]],
                             xdot[:, n_q + coordinate["wheel_1"]],
                             xdot[:, n_q + coordinate["wheel_2"]]])  # fmt: skip
    measured = clean + 0.05 * clean.std(axis=0) * rng.normal(size=clean.shape)
    units = ("m/s^2", "rad/s^2", "m", "m", "m/s^2", "m/s^2")
    run = bgjax.RideRun(None, jnp.asarray(measured), HALF_CHANNELS, units, name="half",
                        time=jnp.asarray(ts), speed=speed)  # fmt: skip
    names = ("k_1", "k_2", "b_1", "b_2")
    truth = np.array([float(getattr(car, n)) for n in names])
    start = eqx_tree_at(car, names, truth * np.array([1.25, 0.75, 0.75, 1.25]))
    res = bgjax.fit(start, run, free=list(names))
    assert res.converged
    np.testing.assert_allclose(res.estimate, truth, rtol=0.03)
    assert np.all(np.abs(res.estimate - truth) <= 4 * res.std)
    assert res.road_estimates[0].road_class == "C"
    assert res.road_estimates[0].road.shape == (ts.size, 2)


def eqx_tree_at(model, names, values):
    import equinox as eqx

    return eqx.tree_at(lambda m: tuple(getattr(m, n) for n in names), model,
                       tuple(jnp.asarray(v) for v in values))  # fmt: skip


@pytest.fixture(scope="module")
def full_car_report(tmp_path_factory):
    """The experiment's study in small, through the command line: one 7-DOF run of 12 s at
    100 Hz from its numpy/scipy generator (the exact ISO 8608 white-slope road under each
    wheel, the rear wheels on the front track's road a wheelbase later), 5 % noise on eleven
    channels, written as a ride-data file without road columns; `bgjax fit DATA` from a
    vehicle file with `k_s`, `b_s` 20–40 % off."""
    import json

    from bgjax.cli import main
    from experiments import identification_without_road as study

    ts, road, measured = study.make_run(3, duration=12.0, rate=100.0)
    folder = tmp_path_factory.mktemp("road_free_full_car")
    data, car, out = folder / "ride.csv", folder / "car.json", folder / "report"
    bgjax.save_ride_data(data, study.road_free_run(ts, measured, "run3"))
    bgjax.save_vehicle(car, study.start_car(3))
    assert main(["fit", str(data), "--model", "full-car", "--vehicle", str(car),
                 "--out", str(out)]) == 0  # fmt: skip
    record = json.loads((out / "result.json").read_text())
    return study, record, out, ts, road, measured


def test_road_free_full_car_recovers_every_corner_and_the_road(full_car_report):
    study, record, out, ts, road, measured = full_car_report
    truth = study.truth_vector()
    params = record["parameters"]
    assert [p["name"] for p in params] == [f"{n}[{i}]" for n in ("k_s", "b_s") for i in range(4)]
    estimate = np.array([p["estimate"] for p in params])
    std = np.array([p["std"] for p in params])
    assert record["converged"] and record["road"] == "estimated"
    assert record["result"] == "successful"
    np.testing.assert_array_less(np.abs(estimate / truth - 1), 0.03)
    np.testing.assert_array_less(np.abs(estimate - truth) / std, 4.0)
    (road_record,) = record["road_estimates"]
    assert road_record["road_class"] == "C"
    assert road_record["roughness_lower95_m3"] < 256e-6 < road_record["roughness_upper95_m3"]
    # The road file: time, then each wheel's road and its standard deviation, the rear wheels
    # read from the delay line: short waves within a fifth of the true road's.
    path = out / road_record["file"]
    header = path.read_text().splitlines()[0].split(",")
    assert header == ["time"] + [c for w in ("FL", "FR", "RL", "RR")
                                 for c in (f"road_{w}", f"road_{w}_std")]  # fmt: skip
    rows = np.loadtxt(path, delimiter=",", skiprows=1)
    assert rows.shape == (ts.size, 9) and np.all(rows[:, 2::2] > 0)
    np.testing.assert_allclose(rows[:, 0], ts, atol=1e-9)
    spacing = study.SPEED / 100.0
    error = study.band_rms(rows[:, 1::2] - road, spacing)
    np.testing.assert_array_less(error, 0.2 * study.band_rms(road, spacing))
    # The noise levels found: the 5 % of each clean channel's spread that the generator added
    # (the measured spread is sqrt(1 + 0.05²) times the clean one).
    added = 0.05 * measured.std(axis=0) / math.sqrt(1 + 0.05**2)
    found = np.array([record["noise_std"][c]["std"] for c in study.CHANNELS])
    np.testing.assert_allclose(found, added, rtol=0.15)


def test_cli_report_says_the_road_was_estimated_and_shows_it(full_car_report):
    study, record, out, *_ = full_car_report
    table = (out / "table.txt").read_text()
    assert "road (estimated, not measured): ISO 8608 class C" in table
    assert "likelihood: " + ", ".join(study.CHANNELS) in table
    assert "observed information" in table and "each over its RMS" not in table
    assert set(record["noise_std"]) == set(study.CHANNELS)
    assert (out / f"road_{record['road_estimates'][0]['run']}.png").stat().st_size > 0
