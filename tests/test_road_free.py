"""Identification without a measured road (`bgjax._identify._road_free`).

References written here, not the code under test: the first-order-hold discretisation from
`expm` and the closed forms `Γ₁ = A⁻¹(Φ − I)B`, `Γ₂ = A⁻¹(A⁻¹(Φ − I) − hI)B/h`; the literal
recursion `x_{k+1} = Φ x_k + (Γ₁ − Γ₂) u⁺_k + Γ₂ u⁻_k` on the road samples; wheel
accelerations from the rows of `A` and `B` (the acceleration equations); and the textbook
one-step-predictor Kalman filter with correlated process and measurement noise,
`K = (Φ P Cᵀ + G Q Hᵀ) S⁻¹`, `P' = Φ P Φᵀ + G Q Gᵀ − K S Kᵀ`, as a plain numpy loop.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
import scipy.linalg
from helpers import QUARTER_CAR as QC

import bgjax
from bgjax._identify._road_free import (
    DiffuseEquilibrium,
    GivenInitialState,
    random_walk_rate,
    road_free_log_likelihood,
    road_free_smoother,
    road_state_space,
)
from bgjax._roads import RoadProfile, wheel_inputs

HC = dict(
    m=620.0, J=260.0, m_1=42.0, m_2=38.0, k_1=31000.0, k_2=29000.0, b_1=2100.0, b_2=1900.0,
    k_p1=210000.0, k_p2=190000.0, b_p1=100.0, b_p2=100.0, alpha=1.25, l=0.42, l_m=0.31,
    l_s=0.52, l_i=0.21,
)  # fmt: skip
DT, SPEED = 0.005, 20.0  # 200 Hz at 20 m/s: one sample per 0.1 m of road
ROUGHNESS = 256e-6  # ISO 8608 class C, G_d(n0) [m³]
QC_CHANNELS = ("sprung_acceleration", "suspension_deflection", "unsprung_acceleration")
HC_CHANNELS = (
    "heave_acceleration",
    "roll_acceleration",
    "suspension_deflection_1",
    "suspension_deflection_2",
    "wheel_1_acceleration",
    "tyre_load_2",
)


# ----------------------------------------------------------------------------------------
# numpy references


def rate(roughness, speed):
    """q = 2π² n0² G_d(n0) v, n0 = 0.1 cycles/m."""
    return 2.0 * math.pi**2 * 0.1**2 * roughness * speed


def reference_matrices(car, channels):
    """`(A, B_road, C, D_road)` of the channels, in numpy: named outputs are rows of the
    model's own `C`, `D`; `<coordinate>_acceleration` (and the quarter car's
    `unsprung_acceleration`) the coordinate's rows of `A` and `B`, the acceleration equations."""
    lm = car.linear_model()
    a, b, c, d = (np.asarray(x) for x in lm.state_space())
    n_q, _, n_f, _ = lm.sizes
    rows_c, rows_d = [], []
    for name in channels:
        if name in lm.output_names:
            i = lm.output_names.index(name)
            rows_c.append(c[i])
            rows_d.append(d[i])
        else:
            coordinate = {"unsprung_acceleration": "unsprung_heave"}.get(
                name, name.removesuffix("_acceleration")
            )
            i = n_q + lm.coordinates.index(coordinate)
            rows_c.append(a[i])
            rows_d.append(b[i])
    return a, b[:, n_f:], np.array(rows_c), np.array(rows_d)[:, n_f:]


def foh(a, b, h):
    """Φ = e^{Ah}, Γ₁ = ∫₀ʰ e^{As} ds B, Γ₂ = (1/h)∫₀ʰ e^{A(h−s)} s ds B in closed form."""
    phi = scipy.linalg.expm(a * h)
    psi = np.linalg.solve(a, phi - np.eye(a.shape[0]))
    return phi, psi @ b, np.linalg.solve(a, psi - h * np.eye(a.shape[0])) @ b / h


def foh_response(a, b, c, d, z, h, x0):
    """The literal first-order-hold recursion on road samples `z` `(n, n_r)`: the slope over
    interval k is (z[k+1] − z[k])/h, the last one repeated (the convention of WheelInputs)."""
    phi, g1, g2 = foh(a, b, h)
    slope = np.diff(z, axis=0) / h
    slope = np.concatenate([slope, slope[-1:]], axis=0)
    z_next = np.concatenate([z[1:], z[-1:]], axis=0)
    x, xs, ys = x0, [], []
    for k in range(z.shape[0]):
        u_start = np.concatenate([z[k], slope[k]])
        u_end = np.concatenate([z_next[k], slope[k]])
        xs.append(x)
        ys.append(c @ x + d @ u_start)
        x = phi @ x + (g1 - g2) @ u_start + g2 @ u_end
    return np.array(xs), np.array(ys)


def reference_augmented(car, channels, h, q, n_tracks, track_of_wheel):
    """The augmented model in numpy: `(Φ_a, G_a, C_a, H_e, Q, equilibrium)`."""
    a, b, c, d = reference_matrices(car, channels)
    n_x, n_r = a.shape[0], b.shape[1] // 2
    phi, g1, g2 = foh(a, b, h)
    p = np.eye(n_tracks)[list(track_of_wheel)]
    transition = np.block([[phi, g1[:, :n_r] @ p], [np.zeros((n_tracks, n_x)), np.eye(n_tracks)]])
    noise = np.concatenate([(g2[:, :n_r] + g1[:, n_r:] / h) @ p, np.eye(n_tracks)])
    output = np.concatenate([c, d[:, :n_r] @ p], axis=1)
    output_noise = d[:, n_r:] @ p / h
    # At rest on constant road heights: 0 = A x + B_z z0.
    x_eq = -np.linalg.solve(a, b[:, :n_r] @ p)
    return (
        transition,
        noise,
        output,
        output_noise,
        np.diag(np.broadcast_to(q * h, (n_tracks,))),
        np.concatenate([x_eq, np.eye(n_tracks)]),
    )


def numpy_kalman_log_likelihood(model, y, noise_variance, mean, cov):
    """The one-step predictor with the cross-covariance `G Q Hᵀ` of process and measurement
    noise: gain `K = (Φ P Cᵀ + G Q Hᵀ) S⁻¹`, covariance of the prediction error
    `(Φ − K C) s̃ + (G e − K η)` written out for that `K` (the short form
    `Φ P Φᵀ + G Q Gᵀ − K S Kᵀ`, algebraically equal, loses definiteness within a hundred
    steps on the half car's channels, whose scales span ten orders of magnitude)."""
    phi, g, c, h, q, _ = model
    r = h @ q @ h.T + np.diag(noise_variance)
    cross = g @ q @ h.T
    x, p, total = mean.copy(), cov.copy(), 0.0
    for y_k in y:
        s = c @ p @ c.T + r
        nu = y_k - c @ x
        total -= 0.5 * (
            nu @ np.linalg.solve(s, nu) + np.linalg.slogdet(s)[1] + len(nu) * math.log(2 * math.pi)
        )
        k = (phi @ p @ c.T + cross) @ np.linalg.inv(s)
        x = phi @ x + k @ nu
        a = phi - k @ c
        p = a @ p @ a.T + g @ q @ g.T - cross @ k.T - k @ cross.T + k @ r @ k.T
        p = 0.5 * (p + p.T)
    return total


def synthetic_quarter_car_runs(n, seed, n_runs=1, noise_fraction=0.05):
    """Quarter-car runs on random-walk roads (one road sample per step of the data), numpy
    only: `(measured (n_runs, n, 3), true roads (n_runs, n), noise variances (n_runs, 3))`.
    The car starts at rest on the road; the wheel acceleration is Newton's law for the wheel,
    `m_u z̈_u = k_s (z_s − z_u) + b_s (ż_s − ż_u) + k_t (z0 − z_u) + b_t (ż0 − ż_u)`; white
    sensor noise of 5 % of each channel's RMS."""
    rng = np.random.default_rng(seed)
    q = rate(ROUGHNESS, SPEED)
    steps = rng.normal(scale=math.sqrt(q * DT), size=(n_runs, n))
    z = np.concatenate([np.zeros((n_runs, 1)), np.cumsum(steps, axis=1)], axis=1)
    a, b, c, d = reference_matrices(
        bgjax.QuarterCar(**QC), ("sprung_acceleration", "suspension_deflection")
    )
    phi, g1, g2 = foh(a, b, DT)
    slope = np.diff(z, axis=1) / DT
    x = np.zeros((n_runs, 4))
    xs, ys = [], []
    for k in range(n):
        u_start = np.stack([z[:, k], slope[:, k]], axis=1)
        u_end = np.stack([z[:, k + 1], slope[:, k]], axis=1)
        xs.append(x)
        ys.append(x @ c.T + u_start @ d.T)
        x = x @ phi.T + u_start @ (g1 - g2).T + u_end @ g2.T
    xs, ys = np.stack(xs, axis=1), np.stack(ys, axis=1)
    z_s, z_u, v_s, v_u = np.moveaxis(xs, -1, 0)
    wheel = (
        QC["k_s"] * (z_s - z_u)
        + QC["b_s"] * (v_s - v_u)
        + QC["k_t"] * (z[:, :n] - z_u)
        + QC["b_t"] * (slope - v_u)
    ) / QC["m_u"]
    clean = np.concatenate([ys, wheel[..., None]], axis=-1)
    sigma = noise_fraction * np.sqrt(np.mean(clean**2, axis=1))
    measured = clean + sigma[:, None, :] * rng.normal(size=clean.shape)
    return measured, z[:, :n], sigma**2


# ----------------------------------------------------------------------------------------
# (a) the augmented model


def test_random_walk_rate_is_the_variance_of_iso8608_increments():
    """q from the one-sided PSD: Var[z(x+Δ) − z(x)] = ∫ G_d(n)|e^{i2πnΔ} − 1|² dn, by
    quadrature, equals 2π² n0² G_d(n0)·Δ; at speed v, Δ = v·t."""
    delta, n0, n_max = 0.1, 0.1, 1e4
    n = np.linspace(0.0, n_max, 2_000_001)
    # G_d(n)·4 sin²(πnΔ) = 4 G_d(n0) n0² (πΔ)² sinc²(nΔ); the tail beyond n_max averages
    # sin² to ½: 4 G_d(n0) n0² / (2 n_max).
    integrand = 4 * ROUGHNESS * n0**2 * (np.pi * delta) ** 2 * np.sinc(n * delta) ** 2
    variance = np.trapezoid(integrand, n) + 4 * ROUGHNESS * n0**2 / (2 * n_max)
    np.testing.assert_allclose(
        variance / delta * SPEED, float(random_walk_rate(ROUGHNESS, SPEED)), rtol=1e-6
    )
    np.testing.assert_allclose(
        float(random_walk_rate(ROUGHNESS, SPEED)), rate(ROUGHNESS, SPEED), rtol=1e-14
    )


@pytest.mark.parametrize("vehicle", ["quarter", "half"])
def test_noise_free_response_is_simulate_and_the_numpy_discretisation(vehicle):
    """The augmented model driven by the road's own increments, without noise, against the
    numpy discretisation's literal recursion; the quarter car also against `bgjax.simulate`
    (the half car's simulation is the same exact path, with two road inputs)."""
    rng = np.random.default_rng(1)
    n = 300
    if vehicle == "quarter":
        car, channels, tracks = bgjax.QuarterCar(**QC), QC_CHANNELS, (0,)
        roughness = ROUGHNESS
        z = np.cumsum(rng.normal(scale=2e-3, size=(n, 1)), axis=0) + 0.01
        road = wheel_inputs(RoadProfile(0.0, SPEED * DT, z[:, 0]), SPEED, layout="quarter_car")
        np.testing.assert_allclose(np.asarray(road.elevation), z, atol=1e-15)
    else:
        car, channels, tracks = bgjax.HalfCar(**HC), HC_CHANNELS, (0, 1)
        roughness = np.array([ROUGHNESS, 2.0 * ROUGHNESS])
        z = np.cumsum(rng.normal(scale=2e-3, size=(n, 2)), axis=0) + np.array([0.01, -0.02])
    system = road_state_space(
        car, dt=DT, speed=SPEED, roughness=roughness, channels=channels, track_of_wheel=tracks
    )
    q = rate(roughness, SPEED)
    reference = reference_augmented(car, channels, DT, q, len(tracks), tracks)
    for name, mine, theirs in zip(
        ("transition", "noise_input", "output", "output_noise", "noise_covariance", "equilibrium"),
        (
            system.transition,
            system.noise_input,
            system.output,
            system.output_noise,
            system.noise_covariance,
            system.equilibrium,
        ),
        reference,
    ):
        scale = np.max(np.abs(theirs))
        np.testing.assert_allclose(
            np.asarray(mine), theirs, rtol=0, atol=1e-10 * scale, err_msg=name
        )

    # The augmented model's noise-free response: s_0 at rest on the road at t = 0, e_k the
    # road's increments (the last one repeated, as WheelInputs repeats the last slope).
    increments = np.diff(z, axis=0)
    increments = np.concatenate([increments, increments[-1:]], axis=0)
    phi, g, c, h = (
        np.asarray(m)
        for m in (system.transition, system.noise_input, system.output, system.output_noise)
    )
    s = np.asarray(system.equilibrium) @ z[0]
    states, outputs = [], []
    for e in increments:
        states.append(s)
        outputs.append(c @ s + h @ e)
        s = phi @ s + g @ e
    states, outputs = np.array(states), np.array(outputs)
    n_x = system.n_vehicle_states
    np.testing.assert_allclose(states[:, n_x:], z, atol=1e-13)

    # And the numpy discretisation's literal recursion on the same samples.
    a, b, c_ref, d_ref = reference_matrices(car, channels)
    xs, ys = foh_response(a, b, c_ref, d_ref, z, DT, states[0, :n_x])
    scale = np.max(np.abs(xs))
    np.testing.assert_allclose(states[:, :n_x], xs, rtol=0, atol=1e-9 * scale)
    relative = np.max(np.abs(outputs - ys), axis=0) / np.max(np.abs(ys), axis=0)
    assert np.all(relative < 1e-9), relative
    if vehicle == "half":
        return

    result = bgjax.simulate(car, road)
    np.testing.assert_allclose(states[:, :n_x], result.states, rtol=0, atol=1e-9 * scale)
    for name in ("sprung_acceleration", "suspension_deflection"):
        column = np.asarray(result[name])
        np.testing.assert_allclose(
            outputs[:, channels.index(name)],
            column,
            rtol=0,
            atol=1e-9 * np.max(np.abs(column)),
            err_msg=name,
        )
    # The wheel acceleration, by hand from the simulated states (Newton's law for the wheel).
    z_s, z_u, v_s, v_u = np.asarray(result.states).T
    slope = np.asarray(road.elevation_rate[:, 0])
    wheel = (
        QC["k_s"] * (z_s - z_u)
        + QC["b_s"] * (v_s - v_u)
        + QC["k_t"] * (z[:, 0] - z_u)
        + QC["b_t"] * (slope - v_u)
    ) / QC["m_u"]
    np.testing.assert_allclose(outputs[:, 2], wheel, rtol=0, atol=1e-9 * np.max(np.abs(wheel)))


def test_unobservable_offset_and_shape_errors():
    """Body, wheel and road raised together: a fixed point of Φ_a that no channel sees."""
    system = road_state_space(
        bgjax.QuarterCar(**QC), dt=DT, speed=SPEED, roughness=ROUGHNESS, channels=QC_CHANNELS
    )
    level = np.asarray(system.equilibrium)
    np.testing.assert_allclose(np.asarray(system.transition) @ level, level, atol=1e-12)
    np.testing.assert_allclose(np.asarray(system.output) @ level, 0.0, atol=1e-8)
    with pytest.raises(ValueError, match="unknown channel"):
        road_state_space(
            bgjax.QuarterCar(**QC),
            dt=DT,
            speed=SPEED,
            roughness=ROUGHNESS,
            channels=("roll_acceleration",),
        )
    with pytest.raises(ValueError, match="track_of_wheel"):
        road_state_space(
            bgjax.HalfCar(**HC),
            dt=DT,
            speed=SPEED,
            roughness=ROUGHNESS,
            channels=HC_CHANNELS,
            track_of_wheel=(0, 2),
        )
    with pytest.raises(ValueError, match="measured must have shape"):
        road_free_log_likelihood(
            bgjax.QuarterCar(**QC),
            np.zeros((10, 2)),
            dt=DT,
            speed=SPEED,
            roughness=ROUGHNESS,
            noise_variance=np.ones(3),
            channels=QC_CHANNELS,
        )


# ----------------------------------------------------------------------------------------
# (b) the likelihood against a numpy Kalman filter; (c) its gradient; (d) a fit


N_SAMPLES = 1200  # 6 s at 200 Hz


def negative_log_likelihood(theta, measured):
    """θ = [log k_s, log b_s, log G_d(n0), log noise variances (3)], per sample."""
    car = bgjax.QuarterCar(**dict(QC, k_s=jnp.exp(theta[0]), b_s=jnp.exp(theta[1])))
    ll = road_free_log_likelihood(
        car,
        measured,
        dt=DT,
        speed=SPEED,
        roughness=jnp.exp(theta[2]),
        noise_variance=jnp.exp(theta[3:]),
        channels=QC_CHANNELS,
    )
    return -ll / measured.shape[0]


# One compiled likelihood and gradient serves the checks, the fit and its uncertainty.
_value_and_grad = jax.jit(jax.value_and_grad(negative_log_likelihood))


@pytest.fixture(scope="module")
def quarter_car_run():
    measured, road, noise_variance = synthetic_quarter_car_runs(N_SAMPLES, seed=3)
    return jnp.asarray(measured[0]), road[0], noise_variance[0]


def truth_theta(noise_variance):
    return jnp.asarray(
        np.concatenate([np.log([QC["k_s"], QC["b_s"], ROUGHNESS]), np.log(noise_variance)])
    )


def test_log_likelihood_matches_numpy_kalman_filter_quarter_car(quarter_car_run):
    measured, _, noise_variance = quarter_car_run
    value, _ = _value_and_grad(truth_theta(noise_variance), measured)
    model = reference_augmented(
        bgjax.QuarterCar(**QC), QC_CHANNELS, DT, rate(ROUGHNESS, SPEED), 1, (0,)
    )
    cov0 = np.diag([1.0] * 4 + [0.0])  # DiffuseEquilibrium(): 1 on the vehicle, 0 on the road
    reference = numpy_kalman_log_likelihood(
        model, np.asarray(measured), noise_variance, np.zeros(5), cov0
    )
    np.testing.assert_allclose(-float(value) * N_SAMPLES, reference, rtol=1e-9)


def test_log_likelihood_matches_numpy_kalman_filter_roll_half_car():
    car = bgjax.HalfCar(**HC)
    rng = np.random.default_rng(4)
    n = 400
    roughness = np.array([ROUGHNESS, 2.0 * ROUGHNESS])  # one per track
    model = reference_augmented(car, HC_CHANNELS, DT, rate(roughness, SPEED), 2, (0, 1))
    phi, g, c, h, q, equilibrium = model
    noise_variance = np.array([0.05, 0.05, 1e-4, 1e-4, 0.5, 50.0]) ** 2
    # Data from the model itself, the car at rest on the road at the start.
    s = np.zeros(phi.shape[0])
    measured = []
    for _ in range(n):
        e = rng.normal(size=2) * np.sqrt(np.diag(q))
        measured.append(c @ s + h @ e + np.sqrt(noise_variance) * rng.normal(size=6))
        s = phi @ s + g @ e
    measured = np.array(measured)

    def mine(initial=None):
        return float(
            road_free_log_likelihood(
                car,
                measured,
                dt=DT,
                speed=SPEED,
                roughness=roughness,
                noise_variance=noise_variance,
                channels=HC_CHANNELS,
                track_of_wheel=(0, 1),
                initial=initial,
            )
        )

    cov0 = np.diag([1.0] * 8 + [0.0, 0.0])
    reference = numpy_kalman_log_likelihood(model, measured, noise_variance, np.zeros(10), cov0)
    np.testing.assert_allclose(mine(), reference, rtol=1e-9)
    # A diffuse road height lies along the unobservable level and tilt: the same likelihood.
    np.testing.assert_allclose(mine(DiffuseEquilibrium(road_std=1.0)), reference, rtol=1e-9)
    # A given prior, with the car at rest on a road raised 3 cm and tilted.
    mean = equilibrium @ np.array([0.03, 0.01])
    cov = np.diag([1e-4] * 4 + [1e-2] * 4 + [0.0, 0.0]) + 0.01 * equilibrium @ equilibrium.T
    np.testing.assert_allclose(
        mine(GivenInitialState(mean, cov)),
        numpy_kalman_log_likelihood(model, measured, noise_variance, mean, cov),
        rtol=1e-9,
    )


def test_gradient_matches_central_differences(quarter_car_run):
    measured, _, noise_variance = quarter_car_run
    theta = truth_theta(noise_variance) + jnp.array([0.1, -0.1, 0.2, 0.1, 0.0, -0.1])
    _, grad = _value_and_grad(theta, measured)
    assert np.all(np.isfinite(np.asarray(grad)))
    step = 1e-4
    for i in (0, 2):  # log k_s and log roughness
        up = float(_value_and_grad(theta.at[i].add(step), measured)[0])
        down = float(_value_and_grad(theta.at[i].add(-step), measured)[0])
        np.testing.assert_allclose(float(grad[i]), (up - down) / (2 * step), rtol=1e-5)


def lbfgs(theta, measured, max_steps=100, tolerance=1e-5):
    """Minimise the per-sample negative log-likelihood: optax's L-BFGS direction and a
    backtracking (Armijo) line search, on the one compiled likelihood gradient. Stops when
    every gradient entry is below `tolerance` (about 1e-7 in the log-parameters here), or
    when no step decreases the loss (rounding)."""
    transform = optax.scale_by_lbfgs()
    state = transform.init(theta)
    direction_of = jax.jit(transform.update)
    value, grad = _value_and_grad(theta, measured)
    for _ in range(max_steps):
        if float(jnp.max(jnp.abs(grad))) < tolerance:
            break
        direction, state = direction_of(grad, state, theta)
        slope = float(-grad @ direction)
        step = 1.0
        for _ in range(20):
            trial = theta - step * direction
            trial_value, trial_grad = _value_and_grad(trial, measured)
            if float(trial_value) <= float(value) + 1e-4 * step * slope:
                break
            step *= 0.5
        else:
            break
        theta, value, grad = trial, trial_value, trial_grad
    return theta, grad


def test_fit_recovers_suspension_and_roughness(quarter_car_run):
    measured, _, noise_variance = quarter_car_run
    truth = truth_theta(noise_variance)
    start = truth + jnp.log(jnp.array([1.2, 0.8, 1.2, 1.2, 0.8, 1.2]))
    theta, grad = lbfgs(start, measured)
    assert float(jnp.max(jnp.abs(grad))) < 1e-5
    k_s, b_s = np.exp(np.asarray(theta[:2]))
    assert abs(k_s / QC["k_s"] - 1) < 0.03, k_s
    assert abs(b_s / QC["b_s"] - 1) < 0.03, b_s
    # The roughness within its uncertainty: the observed information, by central differences
    # of the gradient.
    step = 1e-4
    hessian = N_SAMPLES * np.stack(
        [
            (
                np.asarray(_value_and_grad(theta.at[i].add(step), measured)[1])
                - np.asarray(_value_and_grad(theta.at[i].add(-step), measured)[1])
            )
            / (2 * step)
            for i in range(theta.shape[0])
        ]
    )
    std = np.sqrt(np.diag(np.linalg.inv(0.5 * (hessian + hessian.T))))
    error = np.asarray(theta - truth)
    print(
        f"fit from 20 % off: k_s {k_s:.0f} N/m, b_s {b_s:.0f} N s/m, roughness "
        f"{np.exp(float(theta[2])):.3g} m³ (truth {ROUGHNESS:.3g}); log-parameter errors / "
        f"their std {np.round(error / std, 2)}; std {np.round(std, 4)}"
    )
    assert std[2] < 0.2
    assert abs(error[2]) < 3 * std[2]
    assert np.all(np.abs(error[:2]) < 4 * std[:2])


# ----------------------------------------------------------------------------------------
# (e) the smoothed road


def test_smoothed_road_lies_within_its_band():
    """The road under the wheel, relative to the road at the start, against the truth, pooled
    over independent runs: within one run the error is dominated by the slow drift that no
    channel sees well (the level and rate of the road's long waves), so the samples of one
    run are one draw of it, not many."""
    n_runs = 48
    measured, road, noise_variance = synthetic_quarter_car_runs(N_SAMPLES, seed=11, n_runs=n_runs)
    car = bgjax.QuarterCar(**QC)

    def smooth(y, variance):
        estimate = road_free_smoother(
            car,
            y,
            dt=DT,
            speed=SPEED,
            roughness=ROUGHNESS,
            noise_variance=variance,
            channels=QC_CHANNELS,
        )
        return estimate.road[:, 0], estimate.road_std[:, 0]

    z_hat, z_std = (np.asarray(x) for x in jax.vmap(smooth)(measured, noise_variance))
    error = (z_hat - road)[:, 1:]
    coverage = float(np.mean(np.abs(error) <= 1.96 * z_std[:, 1:]))
    normalised = float(np.mean((error / z_std[:, 1:]) ** 2))
    increments = np.sqrt(
        np.mean(np.diff(z_hat - road, axis=1) ** 2) / np.mean(np.diff(road, axis=1) ** 2)
    )
    print(
        f"smoothed road within its 95 % band for {100 * coverage:.1f} % of the samples of "
        f"{n_runs} runs; mean squared normalised error {normalised:.2f}; sample-to-sample "
        f"road increments to {100 * increments:.0f} % rms"
    )
    np.testing.assert_array_equal(z_std[:, 0], 0.0)  # the reference: the road at the start
    assert 0.9 <= coverage <= 0.99
    assert 0.7 <= normalised <= 1.3
    # The profile's short waves are recovered: the increments to a fraction of their size.
    assert increments < 0.2
