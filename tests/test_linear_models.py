"""The linear ride-model core and the quarter car, against references written here in numpy."""

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from helpers import FULL_CAR_ASYMMETRIC as FC, QUARTER_CAR_CORNER as QC, assert_spectra_match

import bgjax
from bgjax._models import (
    AccelerationOutput,
    DisplacementOutput,
    ElementDeflectionOutput,
    ElementForceOutput,
    FullCar,
    LinearRideModel,
    QuarterCar,
)

FREQUENCIES_HZ = (0.3, 1.1, 4.0, 11.0, 27.0)
FULL_WHEELS = ("front_left", "front_right", "rear_left", "rear_right")


def quarter_car_reference(m_s, m_u, k_s, b_s, k_t, b_t):
    """Newton's second law for the two masses, written out by hand."""
    mass = np.diag([m_s, m_u])
    stiffness = np.array([[k_s, -k_s], [-k_s, k_s + k_t]])
    damping = np.array([[b_s, -b_s], [-b_s, b_s + b_t]])
    return mass, damping, stiffness


def quarter_car_response(p, omega):
    """Responses of (body acceleration, suspension deflection, tyre load, wheel acceleration)
    to each input.

    Columns: F_s, F_u, and the road displacement with ż0 = jω z0.
    """
    mass, damping, stiffness = quarter_car_reference(**p)
    s = 1j * omega
    dynamic = stiffness + s * damping + s**2 * mass
    tyre = p["k_t"] + s * p["b_t"]
    forcing = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, tyre]])
    q = np.linalg.solve(dynamic, forcing)
    road = np.array([0.0, 0.0, 1.0])
    return np.stack([s**2 * q[0], q[1] - q[0], tyre * (road - q[1]), s**2 * q[1]])


def transfer(a, b, c, d, omega):
    a, b, c, d = map(np.asarray, (a, b, c, d))
    return c @ np.linalg.solve(1j * omega * np.eye(a.shape[0]) - a, b) + d


def combine_road(h, n_f, n_r, omega):
    """Merge the z0 and ż0 columns of a transfer matrix with ż0 = jω z0."""
    return np.concatenate(
        [h[:, :n_f], h[:, n_f : n_f + n_r] + 1j * omega * h[:, n_f + n_r :]], axis=1
    )


@jax.jit
def both_forms(model):
    """Both state spaces at once; one compile per model structure keeps the suite quick."""
    return model.state_space(), model.power_variable_state_space()


@functools.cache
def models():
    axle = bgjax.SwingAxle(r1=0.25, r2=0.2, r4=0.4)
    corner = bgjax.SwingAxleSuspension(axle, L=(0.55, 0.35), E=(0.35, -0.1), G_z=-0.08)
    return {
        "quarter": QuarterCar(**QC).linear_model(),
        "full": FullCar(**FC).linear_model(),
        "full_with_geometry": FullCar(**FC, suspensions=[corner] * 4).linear_model(),
    }


@pytest.mark.parametrize("name", ["quarter", "full", "full_with_geometry"])
def test_mbk_symmetric_and_definite(name):
    mass, damping, stiffness = map(np.asarray, models()[name].mbk())
    for matrix in (mass, damping, stiffness):
        np.testing.assert_array_equal(matrix, matrix.T)
    assert np.linalg.eigvalsh(mass).min() > 0
    assert np.linalg.eigvalsh(stiffness).min() > -1e-9 * np.abs(stiffness).max()
    assert np.linalg.eigvalsh(damping).min() > -1e-9 * np.abs(damping).max()


def test_quarter_car_matrices_against_newton():
    mass, damping, stiffness = quarter_car_reference(**QC)
    got = QuarterCar(**QC).mbk()
    for ours, reference in zip(got, (mass, damping, stiffness)):
        np.testing.assert_allclose(ours, reference, rtol=1e-14)
    force, road_stiffness, road_damping = QuarterCar(**QC).input_matrices()
    np.testing.assert_array_equal(force, np.eye(2))
    np.testing.assert_allclose(road_stiffness, [[0.0], [QC["k_t"]]])
    np.testing.assert_allclose(road_damping, [[0.0], [QC["b_t"]]])


def test_lagrangian_state_space_layout():
    """Seed eqs. 4.58–4.61: A = [[0, I], [−M⁻¹K, −M⁻¹B]], B_u = [[0], [M⁻¹[E, K̄_p, B̄_p]]]."""
    model = FullCar(**FC).linear_model()
    a, b, c, d = map(np.asarray, model.state_space())
    assert a.shape == (14, 14) and b.shape == (14, 15)
    assert c.shape == (19, 14) and d.shape == (19, 15)
    mass, damping, stiffness = map(np.asarray, model.mbk())
    inputs = np.concatenate([np.asarray(x) for x in model.input_matrices()], axis=1)
    np.testing.assert_array_equal(a[:7, :7], 0.0)
    np.testing.assert_array_equal(a[:7, 7:], np.eye(7))
    np.testing.assert_allclose(mass @ a[7:, :7], -stiffness, atol=1e-9)
    np.testing.assert_allclose(mass @ a[7:, 7:], -damping, atol=1e-9)
    np.testing.assert_array_equal(b[:7], 0.0)
    np.testing.assert_allclose(mass @ b[7:], inputs, atol=1e-9)
    assert model.output_names[:3] == (
        "heave_acceleration",
        "roll_acceleration",
        "pitch_acceleration",
    )
    assert len(model.input_names) == 15


@pytest.mark.parametrize("omega_hz", FREQUENCIES_HZ)
def test_quarter_car_frequency_response_against_reference(omega_hz):
    omega = 2 * np.pi * omega_hz
    reference = quarter_car_response(QC, omega)
    car = QuarterCar(**QC)
    assert car.output_names == (
        "sprung_acceleration",
        "suspension_deflection",
        "tyre_load",
        "unsprung_acceleration",
    )
    for form in both_forms(car.linear_model()):
        got = combine_road(transfer(*form, omega), 2, 1, omega)
        np.testing.assert_allclose(got, reference, rtol=1e-9, atol=1e-14)


def _smooth_road(n_wheels, wheel_names, dt=5e-4, n=2000):
    """Sinusoidal roads, a phase per wheel, sampled with their exact rates."""
    ts = dt * np.arange(n)
    phase = 0.7 * np.arange(n_wheels)
    omega = 2 * np.pi * 1.7
    elevation = 0.01 * np.sin(omega * ts[:, None] + phase)
    rate = 0.01 * omega * np.cos(omega * ts[:, None] + phase)
    return bgjax.WheelInputs(
        ts=jnp.asarray(ts),
        elevation=jnp.asarray(elevation),
        elevation_rate=jnp.asarray(rate),
        jump_ts=jnp.zeros(0),
        wheel_names=wheel_names,
    )


def test_quarter_car_wheel_acceleration_is_newtons_law():
    """m_u z̈_u = k_s (z_s − z_u) + b_s (ż_s − ż_u) + k_t (z0 − z_u) + b_t (ż0 − ż_u), in numpy,
    on the simulated states and the road at each sample (the outputs read the input there)."""
    road = _smooth_road(1, ("wheel",))
    res = bgjax.simulate(QuarterCar(**QC), road)
    assert res.output_names[-1] == "unsprung_acceleration"
    z_s, z_u, v_s, v_u = np.asarray(res.states).T
    z0, v0 = np.asarray(road.elevation)[:, 0], np.asarray(road.elevation_rate)[:, 0]
    force = (
        QC["k_s"] * (z_s - z_u)
        + QC["b_s"] * (v_s - v_u)
        + QC["k_t"] * (z0 - z_u)
        + QC["b_t"] * (v0 - v_u)
    )
    want = force / QC["m_u"]
    got = np.asarray(res["unsprung_acceleration"])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-10 * np.max(np.abs(want)))
    assert np.max(np.abs(want)) > 1.0  # a real wheel motion


def _half_car():
    return bgjax.HalfCar(
        m=600.0, J=250.0, m_1=40.0, m_2=42.0, k_1=3e4, k_2=3.2e4, b_1=2e3, b_2=1.8e3,
        k_p1=2e5, k_p2=2.1e5, b_p1=0.0, b_p2=0.0, alpha=1.2, l=0.4, l_m=0.3, l_s=0.5, l_i=0.2,
    )  # fmt: skip


@pytest.mark.parametrize("name", ["quarter", "half", "full", "full_with_geometry"])
def test_wheel_accelerations_are_the_second_differences_of_the_wheel_heights(name):
    """Each `unsprung_acceleration*` output against the second central difference (numpy) of
    its wheel coordinate in a simulation on a smooth road. Without tyre damping the wheel
    acceleration is continuous across the samples (the tyre force reads z0, which the
    simulation holds continuous, not its piecewise-constant rate), so the difference is
    O(dt²) accurate."""
    axle = bgjax.SwingAxle(r1=0.25, r2=0.2, r4=0.4)
    corner = bgjax.SwingAxleSuspension(axle, L=(0.55, 0.35), E=(0.35, -0.1), G_z=-0.08)
    car = {
        "quarter": lambda: QuarterCar(**dict(QC, b_t=0.0)),
        "half": _half_car,
        "full": lambda: FullCar(**dict(FC, b_t=0.0)),
        "full_with_geometry": lambda: FullCar(**dict(FC, b_t=0.0), suspensions=[corner] * 4),
    }[name]()
    lm = car.linear_model()
    wheels = [i for i, q in enumerate(lm.coordinates) if q.startswith(("unsprung", "wheel"))]
    channels = [n for n in lm.output_names if n.startswith("unsprung_acceleration")]
    assert len(wheels) == len(channels) == len(lm.road_inputs)
    # the new channels come last, after the tyre loads
    assert lm.output_names[-len(channels) :] == tuple(channels)
    names = {1: ("wheel",), 2: ("right", "left"), 4: FULL_WHEELS}[len(wheels)]
    road = _smooth_road(len(wheels), names)
    res = bgjax.simulate(car, road)
    dt = float(road.ts[1] - road.ts[0])
    heights = np.asarray(res.states)[:, wheels]
    second = (heights[2:] - 2 * heights[1:-1] + heights[:-2]) / dt**2
    got = np.stack([np.asarray(res[c]) for c in channels], axis=1)[1:-1]
    scale = np.max(np.abs(second), axis=0)
    assert np.all(scale > 1.0)
    np.testing.assert_allclose(got / scale, second / scale, rtol=0, atol=1e-3)


@pytest.mark.parametrize("name", ["quarter", "full", "full_with_geometry"])
def test_lagrangian_and_power_variable_forms_agree(name):
    model = models()[name]
    n_q, n_e, n_f, n_r = model.sizes
    lagrangian, power = both_forms(model)
    # Eigenvalues: the power-variable form has n_e − n_q extra structural zeros.
    eig_l = np.linalg.eigvals(np.asarray(lagrangian[0]))
    eig_p = np.linalg.eigvals(np.asarray(power[0]))
    structural = np.abs(eig_p) < 1e-8 * np.abs(eig_p).max()
    assert structural.sum() == n_e - n_q
    assert_spectra_match(eig_p[~structural], eig_l, rtol=1e-9)
    for omega_hz in FREQUENCIES_HZ:
        omega = 2 * np.pi * omega_hz
        h_l = combine_road(transfer(*lagrangian, omega), n_f, n_r, omega)
        h_p = combine_road(transfer(*power, omega), n_f, n_r, omega)
        np.testing.assert_allclose(h_p, h_l, rtol=1e-8, atol=1e-12 * np.abs(h_l).max())


def test_power_variable_form_layout():
    """ṗ = −B M⁻¹ p − Tᵀ diag(k) δ + E F + B̄_p ż0, δ̇ = T M⁻¹ p − T_road ż0."""
    model = QuarterCar(**QC).linear_model()
    a, b, _, _ = map(np.asarray, model.power_variable_state_space())
    mass, damping, _ = quarter_car_reference(**QC)
    minv = np.linalg.inv(mass)
    k_t, k_s, b_t = QC["k_t"], QC["k_s"], QC["b_t"]
    t = np.array([[-1.0, 1.0], [0.0, -1.0]])
    np.testing.assert_allclose(a[:2, :2], -damping @ minv, rtol=1e-13)
    np.testing.assert_allclose(a[:2, 2:], -t.T @ np.diag([k_s, k_t]), rtol=1e-13)
    np.testing.assert_allclose(a[2:, :2], t @ minv, rtol=1e-13)
    np.testing.assert_array_equal(a[2:, 2:], 0.0)
    # Columns: F_s, F_u, z0, ż0.
    np.testing.assert_allclose(b, [[1, 0, 0, 0], [0, 1, 0, b_t], [0, 0, 0, 0], [0, 0, 0, 1]])


def test_output_channels_of_a_hand_built_model():
    """A two-mass chain built directly from its junction structure, with every channel kind."""
    mass = np.array([[2.0, 0.3], [0.3, 1.0]])  # coupled inertia: tests non-diagonal M
    transformer = np.array([[1.0, 0.0], [-1.0, 1.0], [0.0, 1.0]])
    road_transformer = np.array([[1.0], [0.0], [0.0]])
    k, b = np.array([5.0, 3.0, 2.0]), np.array([0.2, 0.1, 0.0])
    force_input = np.array([[0.0], [1.0]])
    model = LinearRideModel(
        mass=mass,
        transformer=transformer,
        road_transformer=road_transformer,
        stiffness=k,
        damping=b,
        force_input=force_input,
        coordinates=("x1", "x2"),
        elements=("ground", "link", "wall"),
        road_inputs=("base",),
        force_inputs=("push",),
        outputs=(
            AccelerationOutput("a2", [0.0, 1.0]),
            DisplacementOutput("x1_from_base", [1.0, 0.0], [1.0]),
            ElementForceOutput("f_ground", "ground"),
            ElementDeflectionOutput("d_link", "link"),
        ),
    )
    stiffness = transformer.T @ np.diag(k) @ transformer
    damping = transformer.T @ np.diag(b) @ transformer
    for omega in (0.7, 2.3):
        s = 1j * omega
        dynamic = stiffness + s * damping + s**2 * mass
        # Columns: push, base (with base velocity s · base).
        rhs = np.concatenate(
            [force_input, transformer.T @ np.diag(k + s * b) @ road_transformer], axis=1
        )
        q = np.linalg.solve(dynamic, rhs)
        base = np.array([0.0, 1.0])
        deflection = transformer @ q - road_transformer @ base[None, :]
        reference = np.stack(
            [
                s**2 * q[1],
                q[0] - base,
                (k[0] + s * b[0]) * deflection[0],
                deflection[1],
            ]
        )
        for form in both_forms(model):
            got = combine_road(transfer(*form, omega), 1, 1, omega)
            np.testing.assert_allclose(got, reference, rtol=1e-10, atol=1e-13)


def test_structural_errors_name_the_problem():
    good = dict(
        mass=np.eye(2),
        transformer=np.eye(2),
        road_transformer=np.zeros((2, 1)),
        stiffness=np.ones(2),
        damping=np.zeros(2),
        force_input=np.eye(2),
        coordinates=("a", "b"),
        elements=("e1", "e2"),
        road_inputs=("r",),
        force_inputs=("f1", "f2"),
    )
    LinearRideModel(**good)
    bad_cases = {
        "mass must be a square": dict(mass=np.ones((2, 3))),
        "transformer must have shape": dict(transformer=np.eye(3)),
        "stiffness must have shape": dict(stiffness=np.ones(3)),
        "coordinates has 1 names": dict(coordinates=("a",)),
        "elements must be unique": dict(elements=("e", "e")),
        "mass matrix must be symmetric": dict(mass=np.array([[1.0, 0.5], [0.0, 1.0]])),
        "positive definite": dict(mass=np.array([[1.0, 2.0], [2.0, 1.0]])),
        "stiffnesses must be positive": dict(stiffness=np.array([1.0, 0.0])),
        "damping must be non-negative": dict(damping=np.array([0.0, -1.0])),
        "not one of the model's elements": dict(outputs=(ElementForceOutput("load", "tyre"),)),
        "coordinates must have shape": dict(outputs=(AccelerationOutput("acc", [1.0]),)),
    }
    for message, change in bad_cases.items():
        with pytest.raises(ValueError, match=message):
            LinearRideModel(**{**good, **change})


@pytest.mark.parametrize(
    "name, value, message",
    [
        ("m_s", 0.0, "m_s must be positive"),
        ("m_u", -1.0, "m_u must be positive"),
        ("k_s", -5.0, "k_s must be positive"),
        ("k_t", 0.0, "k_t must be positive"),
        ("b_s", -1.0, "b_s must be non-negative"),
        ("b_t", np.nan, "b_t must be non-negative"),
        ("m_s", [300.0, 310.0], "must be scalars"),
    ],
)
def test_quarter_car_bad_parameters(name, value, message):
    with pytest.raises(ValueError, match=message):
        QuarterCar(**{**QC, name: value})


def test_traced_bad_parameter_raises_at_run_time():
    @eqx.filter_jit
    def body_frequency_matrix(k_s):
        return QuarterCar(**{**QC, "k_s": k_s}).state_space()[0]

    body_frequency_matrix(jnp.asarray(20e3))
    with pytest.raises(eqx.EquinoxRuntimeError, match="k_s must be positive"):
        body_frequency_matrix(jnp.asarray(-20e3))


def test_vmap_over_parameter_batches():
    rng = np.random.default_rng(0)
    n = 16
    batch = {
        "m_s": rng.uniform(250, 450, n),
        "m_u": rng.uniform(30, 60, n),
        "k_s": rng.uniform(15e3, 40e3, n),
        "b_s": rng.uniform(800, 3000, n),
        "k_t": rng.uniform(150e3, 250e3, n),
        "b_t": rng.uniform(0, 200, n),
    }

    def state_matrix(params):
        return QuarterCar(**params).state_space()[0]

    got = jax.jit(jax.vmap(state_matrix))({k: jnp.asarray(v) for k, v in batch.items()})
    assert got.shape == (n, 4, 4)
    for i in range(n):
        p = {k: v[i] for k, v in batch.items()}
        mass, damping, stiffness = quarter_car_reference(**p)
        reference = np.block(
            [
                [np.zeros((2, 2)), np.eye(2)],
                [-np.linalg.solve(mass, stiffness), -np.linalg.solve(mass, damping)],
            ]
        )
        np.testing.assert_allclose(got[i], reference, rtol=1e-12, atol=1e-12)


def test_jit_does_not_recompile_for_new_values():
    @jax.jit
    @eqx.debug.assert_max_traces(max_traces=1)
    def response_matrices(params):
        return FullCar(**params).state_space()

    params = {k: jnp.asarray(v) for k, v in FC.items()}
    first = response_matrices(params)
    changed = {**params, "k_s": params["k_s"] * 1.1, "a": params["a"] + 0.05}
    second = response_matrices(changed)
    assert not np.allclose(first[0], second[0])
    np.testing.assert_allclose(
        second[0],
        FullCar(**{**FC, "k_s": np.asarray(FC["k_s"]) * 1.1, "a": FC["a"] + 0.05}).state_space()[0],
        rtol=1e-12,
    )


def test_gradient_of_a_frequency_response_matches_finite_differences():
    omega = 2 * np.pi * 1.3

    def peak_body_gain(k_s):
        a, b, c, d = QuarterCar(**{**QC, "k_s": k_s}).state_space()
        x = jnp.linalg.solve(1j * omega * jnp.eye(4) - a, b[:, 3] * 1j * omega + b[:, 2])
        return jnp.abs(c[0] @ x + d[0, 2] + 1j * omega * d[0, 3])

    k_s = 22e3
    grad = jax.jit(jax.grad(peak_body_gain))(k_s)
    peak_body_gain = jax.jit(peak_body_gain)
    step = 1.0
    fd = (peak_body_gain(k_s + step) - peak_body_gain(k_s - step)) / (2 * step)
    np.testing.assert_allclose(grad, fd, rtol=1e-6)
    # An independent check of the value itself.
    reference = np.abs(quarter_car_response({**QC, "k_s": k_s}, omega)[0, 2])
    np.testing.assert_allclose(peak_body_gain(k_s), reference, rtol=1e-10)


def test_state_space_exponential_matches_scipy_step_free_decay():
    """Free decay from a consistent initial state: both forms, exact matrix exponentials."""
    model = QuarterCar(**QC).linear_model()
    a_l, _, c_l, _ = map(np.asarray, model.state_space())
    a_p, _, c_p, _ = map(np.asarray, model.power_variable_state_space())
    q0, v0 = np.array([0.01, -0.002]), np.array([0.0, 0.1])
    mass = np.diag([QC["m_s"], QC["m_u"]])
    t = np.array([[-1.0, 1.0], [0.0, -1.0]])
    x_l = np.concatenate([q0, v0])
    x_p = np.concatenate([mass @ v0, t @ q0])
    for time in (0.01, 0.2, 1.5):
        np.testing.assert_allclose(
            c_p @ scipy.linalg.expm(a_p * time) @ x_p,
            c_l @ scipy.linalg.expm(a_l * time) @ x_l,
            rtol=1e-9,
            atol=1e-12,
        )
