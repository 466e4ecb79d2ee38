"""The seven-degree-of-freedom full car against hand-derived numpy references."""

import jax
import numpy as np
import pytest
import scipy.linalg
from helpers import FULL_CAR_ASYMMETRIC as FC

import bgjax
from bgjax._models import CORNERS, FullCar, modal_analysis

# Left-right symmetric, front and rear different.
SYMMETRIC = dict(
    m_s=1400.0,
    I_xx=480.0,
    I_yy=2100.0,
    m_u=[40.0, 40.0, 35.0, 35.0],
    k_s=[30e3, 30e3, 26e3, 26e3],
    b_s=[2400.0, 2400.0, 2100.0, 2100.0],
    k_t=[200e3, 200e3, 190e3, 190e3],
    b_t=0.0,
    a=1.1,
    b=1.5,
    t_f=1.6,
    t_r=1.56,
)


def corners(p):
    x = np.array([p["a"], p["a"], -p["b"], -p["b"]])
    y = 0.5 * np.array([-p["t_f"], p["t_f"], -p["t_r"], p["t_r"]])
    return x, y


def per_corner(p, name):
    return np.broadcast_to(np.asarray(p[name], float), (4,))


def reference_matrices(p):
    """M, B, K, K̄_p, B̄_p of the 7-DOF car written entry by entry from Newton–Euler.

    The suspension force at corner c is k_c (z_wheel − z_c) + b_c (ż_wheel − ż_c) on the body
    (up) at (x_c, y_c), with z_c = z + y_c φ − x_c θ; the tyre force is
    k_t (z0 − z_wheel) + b_t (ż0 − ż_wheel) on the wheel.
    """
    x, y = corners(p)
    m_u = per_corner(p, "m_u")

    def assemble(spring, tyre):
        k = np.zeros((7, 7))
        k[0, 0] = spring.sum()
        k[0, 1] = k[1, 0] = (spring * y).sum()
        k[0, 2] = k[2, 0] = -(spring * x).sum()
        k[1, 1] = (spring * y**2).sum()
        k[1, 2] = k[2, 1] = -(spring * x * y).sum()
        k[2, 2] = (spring * x**2).sum()
        for c in range(4):
            w = 3 + c
            k[0, w] = k[w, 0] = -spring[c]
            k[1, w] = k[w, 1] = -spring[c] * y[c]
            k[2, w] = k[w, 2] = spring[c] * x[c]
            k[w, w] = spring[c] + tyre[c]
        road = np.zeros((7, 4))
        road[3:, :] = np.diag(tyre)
        return k, road

    stiffness, road_stiffness = assemble(per_corner(p, "k_s"), per_corner(p, "k_t"))
    damping, road_damping = assemble(per_corner(p, "b_s"), per_corner(p, "b_t"))
    mass = np.diag(np.concatenate([[p["m_s"], p["I_xx"], p["I_yy"]], m_u]))
    return mass, damping, stiffness, road_stiffness, road_damping


def undamped_frequencies_hz(mass, stiffness):
    return np.sqrt(scipy.linalg.eigh(stiffness, mass, eigvals_only=True)) / (2 * np.pi)


def quarter_car_frequencies_hz(m_s, m_u, k_s, k_t):
    """Closed form of the two-mass chain: roots of m_s m_u ω⁴ − (...) ω² + k_s k_t = 0."""
    b = m_s * (k_s + k_t) + m_u * k_s
    disc = np.sqrt(b**2 - 4 * m_s * m_u * k_s * k_t)
    return np.sqrt(np.array([b - disc, b + disc]) / (2 * m_s * m_u)) / (2 * np.pi)


analyse = jax.jit(lambda car: (car.mbk(), car.input_matrices(), modal_analysis(car)))


def test_matrices_against_newton_euler():
    (mass, damping, stiffness), (force, road_k, road_b), _ = analyse(FullCar(**FC))
    ref = reference_matrices(FC)
    for ours, theirs in zip((mass, damping, stiffness, road_k, road_b), ref):
        np.testing.assert_allclose(ours, theirs, rtol=1e-13, atol=1e-9)
    np.testing.assert_array_equal(force, np.eye(7))


def test_motion_ratios_scale_the_wheel_rates():
    """Rows (−r, r) with element rates k, b equal a plain corner with wheel rates r²k, r²b."""
    ratio = np.array([0.9, 0.9, 0.75, 0.8])
    modules = [bgjax.DirectSuspension(motion_ratio=r) for r in ratio]
    (_, damping, stiffness), _, _ = analyse(FullCar(**FC, suspensions=modules))
    wheel_rates = {
        **FC,
        "k_s": ratio**2 * np.asarray(FC["k_s"]),
        "b_s": ratio**2 * np.asarray(FC["b_s"]),
    }
    _, ref_damping, ref_stiffness, _, _ = reference_matrices(wheel_rates)
    np.testing.assert_allclose(stiffness, ref_stiffness, rtol=1e-12, atol=1e-8)
    np.testing.assert_allclose(damping, ref_damping, rtol=1e-12, atol=1e-10)


def test_frequency_response_of_outputs_against_reference():
    car = FullCar(**FC)
    assert car.output_names == (
        ("heave_acceleration", "roll_acceleration", "pitch_acceleration")
        + tuple(f"sprung_acceleration_{c}" for c in CORNERS)
        + tuple(f"suspension_deflection_{c}" for c in CORNERS)
        + tuple(f"tyre_load_{c}" for c in CORNERS)
        + tuple(f"unsprung_acceleration_{c}" for c in CORNERS)
    )
    mass, damping, stiffness, road_k, road_b = reference_matrices(FC)
    x, y = corners(FC)
    tyre_k, tyre_b = per_corner(FC, "k_t"), per_corner(FC, "b_t")
    forms = jax.jit(lambda c: (c.state_space(), c.power_variable_state_space()))(car)
    for omega in 2 * np.pi * np.array([0.5, 1.5, 8.0, 12.0, 30.0]):
        s = 1j * omega
        # Inputs: 7 generalised forces, then 4 road heights with ż0 = s z0.
        forcing = np.concatenate([np.eye(7), road_k + s * road_b], axis=1)
        q = np.linalg.solve(stiffness + s * damping + s**2 * mass, forcing)
        road = np.concatenate([np.zeros((4, 7)), np.eye(4)], axis=1)
        body = q[0] + y[:, None] * q[1] - x[:, None] * q[2]
        reference = np.concatenate(
            [
                s**2 * q[:3],
                s**2 * body,
                q[3:] - body,
                (tyre_k + s * tyre_b)[:, None] * (road - q[3:]),
                s**2 * q[3:],
            ]
        )
        for a, b, c, d in forms:
            a, b, c, d = map(np.asarray, (a, b, c, d))
            h = c @ np.linalg.solve(s * np.eye(a.shape[0]) - a, b) + d
            h = np.concatenate([h[:, :7], h[:, 7:11] + s * h[:, 11:]], axis=1)
            np.testing.assert_allclose(
                h, reference, rtol=1e-8, atol=1e-10 * np.abs(reference).max()
            )


def test_power_variable_form_has_one_warp_eigenvalue_at_zero():
    (a, b, _, _) = jax.jit(lambda c: c.power_variable_state_space())(FullCar(**FC))
    assert a.shape == (15, 15) and b.shape == (15, 15)
    eigenvalues = np.linalg.eigvals(np.asarray(a))
    assert (np.abs(eigenvalues) < 1e-8 * np.abs(eigenvalues).max()).sum() == 1
    # The zero mode is the chassis warp: its left eigenvector has no momentum part and its
    # deflection part w satisfies wᵀ T = 0.
    left = scipy.linalg.null_space(np.asarray(a).T)
    assert left.shape[1] == 1
    np.testing.assert_allclose(left[:7, 0], 0.0, atol=1e-12)


def test_rigid_tyres_and_symmetry_decouple_roll():
    """Rigid tyres, left-right symmetry: body modes of a 3-DOF body on the corner springs."""
    # Tyres 3e5 times stiffer than the springs: rigid to 2e-6 in frequency. Not stiffer: the
    # rounding of eigh grows with |K| and shows as coupling in the mode shapes (at 1e11 up to
    # 1.5e-10 with some BLAS kernels, a few times below the 1e-9 checked below; here 3e-11).
    p = {**SYMMETRIC, "k_t": 1e10}
    (mass, _, _), _, modes = analyse(FullCar(**p))
    x, y = corners(p)
    k = per_corner(p, "k_s")
    heave_pitch = np.array([[k.sum(), -(k * x).sum()], [-(k * x).sum(), (k * x**2).sum()]])
    expected = undamped_frequencies_hz(np.diag([p["m_s"], p["I_yy"]]), heave_pitch)
    expected_roll = np.sqrt((k * y**2).sum() / p["I_xx"]) / (2 * np.pi)
    body = np.sort(np.concatenate([expected, [expected_roll]]))
    np.testing.assert_allclose(modes.natural_frequencies[:3], body, rtol=1e-5)
    shapes = np.asarray(modes.mode_shapes)
    roll_mode = np.argmin(np.abs(np.asarray(modes.natural_frequencies) - expected_roll))
    # Roll mode: no heave or pitch; heave-pitch modes: no roll.
    np.testing.assert_allclose(shapes[[0, 2], roll_mode], 0.0, atol=1e-9)
    for i in range(3):
        if i != roll_mode:
            np.testing.assert_allclose(shapes[1, i], 0.0, atol=1e-9)


def test_symmetric_car_splits_into_bounce_pitch_and_roll_subsystems():
    """Left-right symmetry: the 7 modes are those of a 4-DOF bounce–pitch model on
    (z, θ, front wheel pair, rear wheel pair) and a 3-DOF roll model on (φ, front wheel
    antiphase, rear wheel antiphase), each derived by hand."""
    p = SYMMETRIC
    _, _, modes = analyse(FullCar(**p))
    k_f, k_r = p["k_s"][0], p["k_s"][2]
    kt_f, kt_r = p["k_t"][0], p["k_t"][2]
    mu_f, mu_r = p["m_u"][0], p["m_u"][2]
    a, b, h_f, h_r = p["a"], p["b"], p["t_f"] / 2, p["t_r"] / 2
    # Bounce–pitch: wheel pair coordinates z_f = (z_FL + z_FR)/2, z_r likewise.
    mass_bp = np.diag([p["m_s"], p["I_yy"], 2 * mu_f, 2 * mu_r])
    stiffness_bp = 2 * np.array(
        [
            [k_f + k_r, -a * k_f + b * k_r, -k_f, -k_r],
            [-a * k_f + b * k_r, a**2 * k_f + b**2 * k_r, a * k_f, -b * k_r],
            [-k_f, a * k_f, k_f + kt_f, 0.0],
            [-k_r, -b * k_r, 0.0, k_r + kt_r],
        ]
    )
    # Roll: antiphase coordinates d_f = (z_FR − z_FL)/2, d_r likewise.
    mass_roll = np.diag([p["I_xx"], 2 * mu_f, 2 * mu_r])
    stiffness_roll = 2 * np.array(
        [
            [h_f**2 * k_f + h_r**2 * k_r, -h_f * k_f, -h_r * k_r],
            [-h_f * k_f, k_f + kt_f, 0.0],
            [-h_r * k_r, 0.0, k_r + kt_r],
        ]
    )
    expected = np.sort(
        np.concatenate(
            [
                undamped_frequencies_hz(mass_bp, stiffness_bp),
                undamped_frequencies_hz(mass_roll, stiffness_roll),
            ]
        )
    )
    np.testing.assert_allclose(modes.natural_frequencies, expected, rtol=1e-10)


def test_equal_axles_decouple_heave_and_pitch():
    """a = b and equal front/rear corners: heave, pitch and roll are three quarter cars
    (sprung masses m_s/4, I_yy/(4a²), I_xx/(4(t/2)²)) plus a pure wheel warp mode."""
    p = dict(
        m_s=1400.0,
        I_xx=480.0,
        I_yy=2100.0,
        m_u=38.0,
        k_s=29e3,
        b_s=2300.0,
        k_t=200e3,
        b_t=0.0,
        a=1.3,
        b=1.3,
        t_f=1.58,
        t_r=1.58,
    )
    _, _, modes = analyse(FullCar(**p))
    half_track = p["t_f"] / 2
    expected = np.concatenate(
        [
            quarter_car_frequencies_hz(m_s, p["m_u"], p["k_s"], p["k_t"])
            for m_s in (
                p["m_s"] / 4,
                p["I_yy"] / (4 * p["a"] ** 2),
                p["I_xx"] / (4 * half_track**2),
            )
        ]
        + [[np.sqrt((p["k_s"] + p["k_t"]) / p["m_u"]) / (2 * np.pi)]]
    )
    np.testing.assert_allclose(modes.natural_frequencies, np.sort(expected), rtol=1e-10)
    shapes = np.asarray(modes.mode_shapes)
    heave_modes = np.abs(shapes[0]) > 1e-8 * np.abs(shapes).max()
    pitch_modes = np.abs(shapes[2]) > 1e-8 * np.abs(shapes).max()
    assert heave_modes.sum() == 2 and pitch_modes.sum() == 2
    assert not np.any(heave_modes & pitch_modes)


def test_roll_frequency_with_springs_in_series_with_tyres():
    """Textbook roll rate: each corner's spring in series with its tyre,
    k_roll = Σ_c k_s k_t / (k_s + k_t) y_c², f_roll = sqrt(k_roll / I_xx) / 2π, exact in the
    limit of massless wheels."""
    p = {**SYMMETRIC, "m_u": 1e-4}
    _, _, modes = analyse(FullCar(**p))
    _, y = corners(p)
    k_s, k_t = per_corner(p, "k_s"), per_corner(p, "k_t")
    ride_rate = k_s * k_t / (k_s + k_t)
    roll = np.sqrt((ride_rate * y**2).sum() / p["I_xx"]) / (2 * np.pi)
    frequencies = np.asarray(modes.natural_frequencies)
    assert np.min(np.abs(frequencies[:3] - roll)) < 1e-6 * roll


@pytest.mark.parametrize(
    "change, message",
    [
        ({"m_s": 0.0}, "m_s must be positive"),
        ({"I_xx": -480.0}, "I_xx must be positive"),
        ({"I_yy": 0.0}, "I_yy must be positive"),
        ({"m_u": [40.0, 40.0, 0.0, 35.0]}, "m_u must be positive"),
        ({"k_s": [30e3, -1.0, 26e3, 26e3]}, "k_s must be positive"),
        ({"k_t": 0.0}, "k_t must be positive"),
        ({"b_s": [2400.0, 2400.0, -1.0, 2100.0]}, "b_s must be non-negative"),
        ({"b_t": -5.0}, "b_t must be non-negative"),
        ({"a": -1.0}, "a must be positive"),
        ({"t_r": 0.0}, "t_r must be positive"),
        ({"m_u": [40.0, 40.0, 35.0]}, r"m_u must be a scalar or have one value per corner"),
        ({"k_t": np.ones((2, 4))}, r"k_t must be a scalar or have one value per corner"),
        ({"m_s": [1.0, 2.0]}, "m_s must be a scalar"),
        ({"suspensions": [bgjax.DirectSuspension()] * 3}, "four corner suspension modules"),
    ],
)
def test_bad_parameters(change, message):
    with pytest.raises(ValueError, match=message):
        FullCar(**{**SYMMETRIC, **change})


def test_scalar_per_corner_parameters_broadcast():
    car = FullCar(**{**SYMMETRIC, "m_u": 37.0})
    np.testing.assert_array_equal(car.m_u, np.full(4, 37.0))
