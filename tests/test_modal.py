"""Modal analysis: values against numpy/scipy and a published example, gradients against
central finite differences, finite gradients at repeated frequencies."""

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg
from helpers import FULL_CAR_ASYMMETRIC as FC, QUARTER_CAR_CORNER as QC

from bgjax._models import FullCar, QuarterCar, modal_analysis


def modes_of(cls):
    return jax.jit(lambda params: modal_analysis(cls(**params)))


quarter_modes = modes_of(QuarterCar)
full_modes = modes_of(FullCar)
quarter_mbk = jax.jit(lambda params: QuarterCar(**params).mbk())
full_mbk = jax.jit(lambda params: FullCar(**params).mbk())


def state_matrix(mass, damping, stiffness):
    """The Lagrangian state matrix, written here in numpy."""
    mass, damping, stiffness = map(np.asarray, (mass, damping, stiffness))
    n = mass.shape[0]
    return np.block(
        [
            [np.zeros((n, n)), np.eye(n)],
            [-np.linalg.solve(mass, stiffness), -np.linalg.solve(mass, damping)],
        ]
    )


def as_arrays(p):
    return {k: jnp.asarray(v, dtype=float) for k, v in p.items()}


def test_quarter_car_frequencies_against_closed_form():
    # Undamped two-mass chain: m_s m_u ω⁴ − (m_s (k_s + k_t) + m_u k_s) ω² + k_s k_t = 0.
    m_s, m_u, k_s, k_t = QC["m_s"], QC["m_u"], QC["k_s"], QC["k_t"]
    b = m_s * (k_s + k_t) + m_u * k_s
    omega_sq = np.roots([m_s * m_u, -b, k_s * k_t])
    expected = np.sort(np.sqrt(omega_sq.real)) / (2 * np.pi)
    modes = quarter_modes(as_arrays(QC))
    np.testing.assert_allclose(modes.natural_frequencies, expected, rtol=1e-12)


def test_quarter_car_published_example():
    """Barton & Fieldhouse, *Automotive Chassis Engineering* (Springer, 2018), §3.13
    "Vehicle Ride Models", eqs. 3.81–3.83: the rear corner of a mid-range saloon car,
    M_s = 317.5 kg, M_u = 45.4 kg, K_s = 22 kN/m, K_t = 192 kN/m, gives
    ω1 = 7.87 rad/s (f1 = 1.25 Hz) and ω2 = 68.73 rad/s (f2 = 10.9 Hz).

    The book solves its characteristic quadratic with coefficients rounded to four figures
    (4786, 293·10³), so its ω2 sits 3·10⁻⁴ above the exact root 68.709 rad/s: compare at
    the precision it quotes.
    """
    params = dict(m_s=317.5, m_u=45.4, k_s=22e3, b_s=0.0, k_t=192e3, b_t=0.0)
    modes = quarter_modes(as_arrays(params))
    omega = 2 * np.pi * np.asarray(modes.natural_frequencies)
    np.testing.assert_allclose(omega, [7.87, 68.73], rtol=1.5e-3)
    np.testing.assert_allclose(modes.natural_frequencies[0], 1.25, atol=0.005)
    np.testing.assert_allclose(modes.natural_frequencies[1], 10.9, atol=0.05)


def test_mode_shapes_solve_the_undamped_problem():
    mass, _, stiffness = map(np.asarray, full_mbk(as_arrays(FC)))
    modes = full_modes(as_arrays(FC))
    shapes = np.asarray(modes.mode_shapes)
    omega_sq = (2 * np.pi * np.asarray(modes.natural_frequencies)) ** 2
    np.testing.assert_allclose(shapes.T @ mass @ shapes, np.eye(7), atol=1e-12)
    np.testing.assert_allclose(
        stiffness @ shapes, mass @ shapes * omega_sq, rtol=1e-9, atol=1e-9 * np.abs(stiffness).max()
    )
    reference = np.sqrt(scipy.linalg.eigh(stiffness, mass, eigvals_only=True)) / (2 * np.pi)
    np.testing.assert_allclose(modes.natural_frequencies, reference, rtol=1e-11)
    # Sign convention: the largest entry of each mode shape is positive.
    assert np.all(shapes[np.argmax(np.abs(shapes), axis=0), np.arange(7)] > 0)


def test_proportional_damping_matches_exact_complex_eigenvalues():
    """With b_e = β k_e for every element, B = βK is classical damping, for which the modal
    damping ratios and damped frequencies are exact: compare with the state matrix's
    eigenvalues λ = −ζω ± jω sqrt(1 − ζ²) from scipy."""
    beta = 0.004
    p = {**FC, "b_s": beta * np.asarray(FC["k_s"]), "b_t": beta * np.asarray(FC["k_t"])}
    modes = full_modes(as_arrays(p))
    eigenvalues = scipy.linalg.eigvals(state_matrix(*full_mbk(as_arrays(p))))
    underdamped = eigenvalues[eigenvalues.imag > 1e-9]
    omega = np.abs(underdamped)
    order = np.argsort(omega)
    zeta = (-underdamped.real / omega)[order]
    damped = underdamped.imag[order] / (2 * np.pi)
    got_zeta = np.asarray(modes.damping_ratios)
    keep = got_zeta < 1  # overdamped modes have real eigenvalue pairs
    np.testing.assert_allclose(got_zeta[keep], zeta, rtol=1e-9)
    np.testing.assert_allclose(np.asarray(modes.damped_frequencies)[keep], damped, rtol=1e-9)
    np.testing.assert_array_equal(np.asarray(modes.damped_frequencies)[~keep], 0.0)
    # And ζ_i = β ω_i / 2 for B = βK.
    omega_n = 2 * np.pi * np.asarray(modes.natural_frequencies)
    np.testing.assert_allclose(got_zeta, beta * omega_n / 2, rtol=1e-10)


def test_light_damping_ratios_close_to_exact():
    """Non-classical damping: the modal projection is a first-order approximation; for a
    lightly damped quarter car it agrees with the exact eigenvalues to a few per cent."""
    p = {**QC, "b_s": 300.0, "b_t": 0.0}
    modes = quarter_modes(as_arrays(p))
    eigenvalues = scipy.linalg.eigvals(state_matrix(*quarter_mbk(as_arrays(p))))
    upper = eigenvalues[eigenvalues.imag > 0]
    upper = upper[np.argsort(np.abs(upper))]
    np.testing.assert_allclose(modes.damping_ratios, -upper.real / np.abs(upper), rtol=0.05)


def central_difference(f, params, name, index=None, relative_step=1e-5):
    x = np.asarray(params[name], dtype=float)
    step = relative_step * (np.abs(x if index is None else x[index]))
    up, down = x.copy(), x.copy()
    if index is None:
        up, down = x + step, x - step
    else:
        up[index] += step
        down[index] -= step
    return (f({**params, name: up}) - f({**params, name: down})) / (2 * step)


def frequencies_and_ratios(modes):
    return jnp.concatenate([modes.natural_frequencies, modes.damping_ratios])


def test_quarter_car_gradients_match_finite_differences():
    jacobian = jax.jit(
        jax.jacrev(lambda p: frequencies_and_ratios(modal_analysis(QuarterCar(**p))))
    )
    params = as_arrays(QC)
    grads = jacobian(params)
    numpy_params = {k: np.asarray(v) for k, v in params.items()}
    f = lambda p: np.asarray(frequencies_and_ratios(quarter_modes(as_arrays(p))))  # noqa: E731
    for name in ("m_s", "m_u", "k_s", "b_s", "k_t"):
        fd = central_difference(f, numpy_params, name)
        np.testing.assert_allclose(grads[name], fd, rtol=1e-6, atol=1e-12)


def test_full_car_gradients_match_finite_differences():
    """Asymmetric car: distinct frequencies, so every eigenvector is differentiable."""
    jacobian = jax.jit(jax.jacrev(lambda p: frequencies_and_ratios(modal_analysis(FullCar(**p)))))
    params = as_arrays(FC)
    grads = jacobian(params)
    numpy_params = {k: np.asarray(v) for k, v in params.items()}
    f = lambda p: np.asarray(frequencies_and_ratios(full_modes(as_arrays(p))))  # noqa: E731
    for name, index in (
        ("m_s", None),
        ("k_s", 0),
        ("k_s", 3),
        ("b_s", 2),
        ("I_xx", None),
        ("a", None),
        ("t_r", None),
    ):
        fd = central_difference(f, numpy_params, name, index)
        got = grads[name] if index is None else grads[name][:, index]
        np.testing.assert_allclose(got, fd, rtol=2e-5, atol=1e-9)


def test_gradients_finite_at_a_perfectly_symmetric_car():
    """a = b, t_f = t_r, equal corners, I_yy = m_s a², I_xx = m_s (t/2)²: heave, pitch and
    roll become three identical quarter cars, so body and wheel-hop frequencies are each
    exactly triple. jnp.linalg.eigh's own derivative is not finite here (or, where rounding
    splits a repeated eigenvalue, as large as one over the rounding); ours is finite, and the
    sum over each repeated group (the part that is differentiable) matches finite
    differences."""
    m_s, half_length, half_track = 1400.0, 1.3, 0.79
    params = as_arrays(
        dict(
            m_s=m_s,
            I_xx=m_s * half_track**2,
            I_yy=m_s * half_length**2,
            m_u=38.0,
            k_s=29e3,
            b_s=2300.0,
            k_t=200e3,
            b_t=50.0,
            a=half_length,
            b=half_length,
            t_f=2 * half_track,
            t_r=2 * half_track,
        )
    )
    modes = full_modes(params)
    frequencies = np.asarray(modes.natural_frequencies)
    np.testing.assert_allclose(frequencies[:3], frequencies[0], rtol=1e-12)
    assert np.ptp(frequencies[3:]) > 1e-4 * frequencies[3]  # wheel hop: triple + warp

    def totals(p):
        # [everything, the repeated body group alone]
        modes = modal_analysis(FullCar(**p))
        return jnp.stack(
            [
                jnp.sum(modes.natural_frequencies) + jnp.sum(modes.damping_ratios),
                jnp.sum(modes.natural_frequencies[:3]),
            ]
        )

    grads = jax.jit(jax.jacrev(totals))(params)
    for name, value in grads.items():
        assert np.all(np.isfinite(value)), name

    def naive(p):  # what jnp.linalg.eigh's own derivative does at this point
        mass, _, stiffness = FullCar(**p).mbk()
        scale = 1 / jnp.sqrt(jnp.diagonal(mass))
        return jnp.sum(jnp.linalg.eigh(scale[:, None] * stiffness * scale[None, :])[1] ** 3)

    naive_grads = jax.jit(jax.grad(naive))(params)
    # Its rule divides by the gaps eigh leaves within each repeated group: zero where the
    # eigenvalues come out equal bit for bit (inf, then NaN), a few ulps where rounding splits
    # them (derivatives near 1e12). Which one depends on the CPU's rounding; either way no
    # derivative (1 % away from this symmetry the same gradient stays below 100).
    assert not all(np.all(np.isfinite(v)) and np.all(np.abs(v) < 1e6) for v in naive_grads.values())

    numpy_params = {k: np.asarray(v) for k, v in params.items()}

    def body_group(p):
        return float(np.sum(full_modes(as_arrays(p)).natural_frequencies[:3]))

    for name in ("m_s", "k_s", "I_xx", "k_t"):
        fd = central_difference(body_group, numpy_params, name)
        np.testing.assert_allclose(grads[name][1], fd, rtol=1e-5)
