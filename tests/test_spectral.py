"""Frequency responses and spectral ride metrics against an independent numpy quadrature.

The reference takes the state space `(A, B, C, D)` of the model, solves `(sI − A) X = B` with
numpy at 20 001 log-spaced spatial frequencies, lays the wheels on the tracks with their
delays by hand and integrates with scipy's Simpson rule: none of the code under test."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate

import bgjax

ROUGHNESS = 256e-6  # class C
# (track, wheelbases behind the front axle) of each road input, as wheel_inputs lays them
LAYOUT = {
    bgjax.QuarterCar: [(0, 0.0)],
    bgjax.HalfCar: [(1, 0.0), (0, 0.0)],
    bgjax.FullCar: [(0, 0.0), (1, 0.0), (0, 1.0), (1, 1.0)],
}


def _road_response(vehicle, frequency_hz):
    """numpy `H(f)` from each road height (with its rate) to every output."""
    a, b, c, d = (np.asarray(x) for x in vehicle.state_space())
    model = vehicle.linear_model()
    n_f, n_r = len(model.force_inputs), len(model.road_inputs)
    s = 2j * np.pi * np.asarray(frequency_hz)[:, None, None]
    z0 = b[None, :, n_f : n_f + n_r] + s * b[None, :, n_f + n_r :]
    x = np.linalg.solve(s * np.eye(a.shape[0]) - a, z0 + 0j)
    return c[None] @ x + d[None, :, n_f : n_f + n_r] + s * d[None, :, n_f + n_r :]


def _reference(vehicle, speed, tracks=None, wheelbase=None, n_points=20001):
    n = np.geomspace(0.011, 2.83, n_points)
    h = _road_response(vehicle, speed * n)
    names = vehicle.output_names
    if wheelbase is None and isinstance(vehicle, bgjax.FullCar):
        wheelbase = float(vehicle.a + vehicle.b)
    left, right = 0.0, 0.0
    for i, (track, behind) in enumerate(LAYOUT[type(vehicle)]):
        column = h[:, :, i] * np.exp(-2j * np.pi * n * behind * (wheelbase or 0.0))[:, None]
        if track == 0:
            left = left + column
        else:
            right = right + column
    if tracks is None or isinstance(tracks, bgjax.IdenticalTracks):
        power = np.abs(left + right) ** 2
    else:
        gamma = np.asarray(tracks(jnp.asarray(n)))[:, None]
        power = np.abs(left) ** 2 + np.abs(right) ** 2 + 2 * gamma * np.real(left * np.conj(right))
    psd = ROUGHNESS * (n / 0.1)[:, None] ** -2.0 * power  # per cycle/m
    mean_square = scipy.integrate.simpson(psd, x=n, axis=0)
    body = names.index(
        "heave_acceleration" if "heave_acceleration" in names else "sprung_acceleration"
    )
    # ISO 2631-1 Wk, written out here from its Annex A definition
    s = 2j * np.pi * speed * n
    w1, w2, w3, w4, w5, w6 = (2 * np.pi * f for f in (0.4, 100.0, 12.5, 12.5, 2.37, 3.35))
    wk = (
        1
        / (1 + np.sqrt(2) * w1 / s + (w1 / s) ** 2)
        / (1 + np.sqrt(2) * s / w2 + (s / w2) ** 2)
        * (1 + s / w3)
        / (1 + s / (0.63 * w4) + (s / w4) ** 2)
        * (1 + s / (0.91 * w5) + (s / w5) ** 2)
        / (1 + s / (0.91 * w6) + (s / w6) ** 2)
        * (w5 / w6) ** 2
    )
    out = {"comfort_wk": np.sqrt(scipy.integrate.simpson(psd[:, body] * np.abs(wk) ** 2, x=n))}
    static = np.asarray(bgjax.static_tyre_loads(vehicle))
    tyre = 0
    for j, name in enumerate(names):
        if name.startswith("suspension_deflection"):
            out["working_space_rms" + name[len("suspension_deflection") :]] = np.sqrt(
                mean_square[j]
            )
        elif name.startswith("tyre_load"):
            out["tyre_load_ratio" + name[len("tyre_load") :]] = (
                np.sqrt(mean_square[j]) / static[tyre]
            )
            tyre += 1
        elif name in ("heave_acceleration", "roll_acceleration", "pitch_acceleration") or (
            name == "sprung_acceleration"
        ):
            out[f"{name}_rms"] = np.sqrt(mean_square[j])
    return out


def _assert_metrics_match(metrics, reference, rtol, skip=()):
    assert set(reference) == set(metrics)
    for key, value in reference.items():
        if key in skip:
            continue
        np.testing.assert_allclose(float(metrics[key]), value, rtol=rtol, err_msg=key)


def test_frequency_response_matches_the_state_space():
    car = bgjax.example_full_car("double-wishbone")
    f = np.array([0.3, 1.2, 7.0, 11.0, 40.0])
    h = np.asarray(bgjax.frequency_response(car, f))
    model = car.linear_model()
    assert h.shape == (5, len(model.output_names), len(model.road_inputs + model.force_inputs))
    np.testing.assert_allclose(h[:, :, :4], _road_response(car, f), rtol=1e-9, atol=1e-9)
    # forces: the state space's force columns
    a, b, c, d = (np.asarray(x) for x in car.state_space())
    s = 2j * np.pi * f[:, None, None]
    forces = c[None] @ np.linalg.solve(s * np.eye(14) - a, b[None, :, :7] + 0j) + d[None, :, :7]
    np.testing.assert_allclose(h[:, :, 4:], forces, rtol=1e-9, atol=1e-12)
    # named subsets; the bare linear model (dense elimination) agrees with the vehicle
    some = bgjax.frequency_response(
        model, f, inputs=["road_RL", "pitch_moment"], outputs=["pitch_acceleration"]
    )
    np.testing.assert_allclose(some[:, 0, 0], h[:, 2, 2], rtol=1e-10)
    np.testing.assert_allclose(some[:, 0, 1], h[:, 2, 6], rtol=1e-10)
    with pytest.raises(ValueError, match="unknown inputs"):
        bgjax.frequency_response(car, f, inputs=["road_1"])


@pytest.mark.parametrize(
    "vehicle, tracks",
    [
        (bgjax.example_quarter_car(), None),
        (bgjax.example_half_car(), bgjax.ExponentialCoherence(1.5, 3.0)),
        (bgjax.example_full_car("swing-axle"), bgjax.IndependentTracks()),
    ],
    ids=["quarter", "half-coherent", "full-swing-axle-independent"],
)
def test_metrics_match_the_numpy_quadrature(vehicle, tracks):
    for speed in (8.0, 30.0):
        metrics = bgjax.spectral_ride_metrics(vehicle, speed, roughness=ROUGHNESS, tracks=tracks)
        _assert_metrics_match(metrics, _reference(vehicle, speed, tracks), rtol=1e-3)


def test_identical_tracks_and_the_wheelbase_delay():
    car = bgjax.example_full_car()
    # one track under both sides: no roll; the rear wheels' delay makes the pitch
    metrics = bgjax.spectral_ride_metrics(car, 20.0, roughness=ROUGHNESS)
    reference = _reference(car, 20.0)
    _assert_metrics_match(metrics, reference, rtol=1e-3, skip={"roll_acceleration_rms"})
    assert float(metrics["roll_acceleration_rms"]) < 1e-10
    # another wheelbase, given explicitly, changes the pitch as the reference says
    other = bgjax.spectral_ride_metrics(car, 20.0, roughness=ROUGHNESS, wheelbase=3.4)
    reference = _reference(car, 20.0, wheelbase=3.4)
    _assert_metrics_match(other, reference, rtol=1e-3, skip={"roll_acceleration_rms"})
    assert (
        abs(float(other["pitch_acceleration_rms"]) / float(metrics["pitch_acceleration_rms"]) - 1)
        > 0.02
    )


def test_lightly_damped_resonances_are_resolved():
    # damping ratio about 0.05 at the body, 0.03 at the wheel
    car = bgjax.QuarterCar(m_s=320.0, m_u=40.0, k_s=20000.0, b_s=250.0, k_t=180000.0, b_t=0.0)
    metrics = bgjax.spectral_ride_metrics(car, 15.0, roughness=ROUGHNESS)
    _assert_metrics_match(metrics, _reference(car, 15.0, n_points=200001), rtol=1e-3)


def test_psd_sums_to_the_metrics():
    car = bgjax.example_half_car()
    metrics, spectra = bgjax.spectral_ride_metrics(car, 20.0, road_class="C", return_psd=True)
    assert isinstance(spectra, bgjax.RideSpectra)
    np.testing.assert_allclose(spectra.frequencies, 20.0 * spectra.spatial_frequencies)
    np.testing.assert_allclose(float(jnp.sum(spectra.weights)), 20.0 * (2.83 - 0.011))
    mean_square = spectra.weights @ spectra.psd
    names = spectra.output_names
    np.testing.assert_allclose(mean_square[names.index("comfort_wk")], metrics["comfort_wk"] ** 2)
    np.testing.assert_allclose(
        mean_square[names.index("suspension_deflection_1")],
        metrics["working_space_rms_1"] ** 2,
    )


def test_gradients_match_finite_differences():
    base = bgjax.example_quarter_car()

    def comfort(x):
        b_s, speed, waviness = x
        car = eqx.tree_at(lambda c: c.b_s, base, b_s)
        m = bgjax.spectral_ride_metrics(car, speed, roughness=ROUGHNESS, waviness=waviness)
        return m["comfort_wk"] + 10 * m["tyre_load_ratio"]

    x = jnp.array([1500.0, 20.0, 2.0])
    grad = jax.jit(jax.grad(comfort))(x)
    value = jax.jit(comfort)
    for i, h in enumerate((1.0, 1e-3, 1e-5)):
        e = jnp.zeros(3).at[i].set(h)
        fd = (value(x + e) - value(x - e)) / (2 * h)
        # The grid is held fixed under differentiation, finite differences move it with the
        # modes: they differ by the change of the quadrature error (about 1e-4).
        np.testing.assert_allclose(grad[i], fd, rtol=5e-4)


def test_the_body_wheel_solve_and_its_derivatives_against_numpy():
    """The solve behind every vehicle's frequency response, `(K − ω²M + jωB) X = R` with a
    diagonal wheel block, and its hand-written derivative: values against numpy's dense
    complex solve; forward and reverse mode with respect to every input against central
    differences of it. A coupling that is not symmetric checks that the transposed solve
    is the one with `Zᴴ`."""
    from bgjax._metrics._spectral import _body_wheel_solve

    rng = np.random.default_rng(3)
    n, body, m, n_w = 7, 3, 2, 5

    def matrix(scale, shift):
        a = shift * np.eye(n) + scale * rng.normal(size=(n, n))
        a = a + a.T
        a[body:, body:] = np.diag(np.diag(a[body:, body:]))  # wheels couple to the body only
        return a

    mass, damping, stiffness = matrix(0.1, 1.0), matrix(0.1, 0.5), matrix(1.0, 25.0)
    stiffness[0, 4] += 0.3
    args = [mass, damping, stiffness, np.linspace(0.5, 9.0, n_w),
            rng.normal(size=(n, m, n_w)), rng.normal(size=(n, m, n_w))]  # fmt: skip
    weights = rng.normal(size=(2, n, m, n_w))

    def reference(mass, damping, stiffness, omega, rr, ri):
        z = stiffness[..., None] - omega**2 * mass[..., None] + 1j * omega * damping[..., None]
        x = np.linalg.solve(np.moveaxis(z, -1, 0), np.moveaxis(rr + 1j * ri, -1, 0))
        return np.moveaxis(x, 0, -1)

    def loss(*a):  # nonlinear in X, so that the cotangent differs from entry to entry
        xr, xi = _body_wheel_solve(*a, body)
        return jnp.sum(weights[0] * xr + weights[1] * xi**2)

    xr, xi = _body_wheel_solve(*(jnp.asarray(a) for a in args), body)
    np.testing.assert_allclose(xr + 1j * xi, reference(*args), rtol=1e-12, atol=1e-14)
    primals = tuple(jnp.asarray(a) for a in args)
    grads = jax.jit(jax.grad(loss, argnums=range(6)))(*primals)
    h = 1e-6
    for i, (arg, grad) in enumerate(zip(args, grads)):
        direction = rng.normal(size=arg.shape)
        values = []
        for sign in (1, -1):
            moved = list(args)
            moved[i] = arg + sign * h * direction
            x = reference(*moved)
            values.append(np.sum(weights[0] * x.real + weights[1] * x.imag**2))
        fd = (values[0] - values[1]) / (2 * h)
        np.testing.assert_allclose(np.sum(np.asarray(grad) * direction), fd, rtol=1e-6)
        tangents = tuple(jnp.asarray(direction if j == i else np.zeros_like(a))
                         for j, a in enumerate(args))  # fmt: skip
        np.testing.assert_allclose(jax.jvp(loss, primals, tangents)[1], fd, rtol=1e-6)


def test_bad_input_raises_when_concrete():
    car = bgjax.example_quarter_car()
    with pytest.raises(ValueError, match="speed"):
        bgjax.spectral_ride_metrics(car, 0.0, road_class="C")
    with pytest.raises(ValueError, match="band"):
        bgjax.spectral_ride_metrics(car, 20.0, road_class="C", min_spatial_frequency=0.0)
    with pytest.raises(ValueError, match="band"):
        bgjax.spectral_ride_metrics(
            car, 20.0, road_class="C", min_spatial_frequency=1.0, max_spatial_frequency=0.5
        )
    with pytest.raises(ValueError, match="no wheelbase"):
        bgjax.spectral_ride_metrics(car, 20.0, road_class="C", wheelbase=2.5)
    with pytest.raises(ValueError, match="no wheelbase"):
        bgjax.spectral_ride_metrics(bgjax.example_half_car(), 20.0, road_class="C", wheelbase=2.5)
    undamped = eqx.tree_at(lambda c: (c.b_s, c.b_t), car, (jnp.array(0.0), jnp.array(0.0)))
    with pytest.raises(ValueError, match="not asymptotically stable"):
        bgjax.spectral_ride_metrics(undamped, 20.0, road_class="C")
    with pytest.raises(ValueError, match="exactly one"):
        bgjax.spectral_ride_metrics(car, 20.0, road_class="C", roughness=1e-4)
    with pytest.raises(ValueError, match="wheelbase"):
        bgjax.spectral_ride_metrics(bgjax.example_full_car(), 20.0, road_class="C", wheelbase=-1.0)


def test_bad_members_of_a_batch_are_nan():
    base = bgjax.example_quarter_car()

    def metrics(speed, b_s):
        car = eqx.tree_at(lambda c: (c.b_s, c.b_t), base, (b_s, b_s * 0.0))
        return bgjax.spectral_ride_metrics(car, speed, road_class="C")["comfort_wk"]

    out = jax.jit(jax.vmap(metrics))(
        jnp.array([20.0, -5.0, 20.0]), jnp.array([1500.0, 1500.0, 0.0])
    )
    assert np.isfinite(out[0]) and np.isnan(out[1]) and np.isnan(out[2])
    single = bgjax.spectral_ride_metrics(base, 20.0, road_class="C")["comfort_wk"]
    b_t_zero = bgjax.spectral_ride_metrics(
        eqx.tree_at(lambda c: c.b_t, base, jnp.array(0.0)), 20.0, road_class="C"
    )["comfort_wk"]
    np.testing.assert_allclose(out[0], b_t_zero, rtol=1e-12)
    assert abs(float(single) / float(b_t_zero) - 1) < 0.05


@pytest.mark.parametrize("vehicle", [bgjax.example_quarter_car, bgjax.example_full_car])
def test_a_parameter_replaced_by_a_plain_number_is_accepted(vehicle):
    """`eqx.tree_at` bypasses `__init__`, so a leaf may be a Python float: the run-time
    checks must still attach to it (they once raised "No arrays to thread error on to")."""
    car = vehicle()
    plain = eqx.tree_at(lambda c: c.m_s, car, 300.0)
    array = eqx.tree_at(lambda c: c.m_s, car, jnp.asarray(300.0))
    a = bgjax.spectral_ride_metrics(plain, 20.0, road_class="C")
    b = bgjax.spectral_ride_metrics(array, 20.0, road_class="C")
    assert set(a) == set(b)
    for key in a:  # a constant folded into the program may round differently
        np.testing.assert_allclose(a[key], b[key], rtol=1e-12, err_msg=key)
