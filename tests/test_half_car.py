"""The roll-plane half car with swing-arm geometry: its matrices against independent
references, the textbook limit, the three closed forms, invariants and geometry gradients."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from helpers import assert_spectra_match

import bgjax
from bgjax._models._half_car import HalfCar
from bgjax._models._modal import modal_analysis

PARAMS = dict(
    m=620.0, J=260.0, m_1=42.0, m_2=38.0, k_1=31000.0, k_2=29000.0, b_1=2100.0, b_2=1900.0,
    k_p1=210000.0, k_p2=190000.0, b_p1=120.0, b_p2=80.0, alpha=1.25, l=0.42, l_m=0.31,
    l_s=0.52, l_i=0.21,
)  # fmt: skip


def reference_mbk(p):
    """M, B, K typed from METHOD.md's spring-rate formula, independent of the library:
    rate_j = sin α (−v_s + (1 − r) v_i + r v_j), v_s = ż ± l_s φ̇, v_i = ż ± l_i φ̇, r = l_m/l.
    This is the seed's (4.56)–(4.57) with its typo (both lateral distances printed l_s)
    corrected: the roll lever of the spring is a = l_s − (1 − r) l_i."""
    s, r = np.sin(p["alpha"]), p["l_m"] / p["l"]
    a = p["l_s"] - (1 - r) * p["l_i"]
    T = np.array([
        [-r * s, -a * s, r * s, 0.0],   # side 1 (right, +y)
        [-r * s, +a * s, 0.0, r * s],   # side 2 (left)
        [0.0, 0.0, -1.0, 0.0],          # tyre 1: ż0_1 − ż_1
        [0.0, 0.0, 0.0, -1.0],
    ])  # fmt: skip
    k = np.array([p["k_1"], p["k_2"], p["k_p1"], p["k_p2"]])
    b = np.array([p["b_1"], p["b_2"], p["b_p1"], p["b_p2"]])
    M = np.diag([p["m"], p["J"], p["m_1"], p["m_2"]])
    return M, T.T @ np.diag(b) @ T, T.T @ np.diag(k) @ T


def test_matrices_match_the_independent_reference_and_the_corrected_seed():
    M, B, K = HalfCar(**PARAMS).mbk()
    M_ref, B_ref, K_ref = reference_mbk(PARAMS)
    np.testing.assert_allclose(M, M_ref, rtol=1e-14)
    np.testing.assert_allclose(K, K_ref, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(B, B_ref, rtol=1e-12, atol=1e-9)
    # The seed's (4.56) entries that it prints correctly (no lateral distance involved).
    s2, r = np.sin(PARAMS["alpha"]) ** 2, PARAMS["l_m"] / PARAMS["l"]
    k1, k2 = PARAMS["k_1"], PARAMS["k_2"]
    np.testing.assert_allclose(K[0, 0], (k1 + k2) * s2 * r**2, rtol=1e-12)
    np.testing.assert_allclose(K[0, 2], -k1 * s2 * r**2, rtol=1e-12)
    np.testing.assert_allclose(K[2, 2], k1 * s2 * r**2 + PARAMS["k_p1"], rtol=1e-12)
    np.testing.assert_allclose(K[2, 3], 0.0, atol=1e-12)


def test_symmetric_and_definite():
    M, B, K = (np.asarray(x) for x in HalfCar(**PARAMS).mbk())
    for X in (M, B, K):
        np.testing.assert_allclose(X, X.T, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(M) > 0)
    assert np.all(np.linalg.eigvalsh(K) > 0)  # the tyres ground it: K is definite
    assert np.all(np.linalg.eigvalsh(B) > -1e-9)


def test_textbook_limit_at_vertical_springs_on_the_wheel():
    # alpha = 90°, l_m = l: the springs act vertically between the body at ±l_s and the wheels.
    p = dict(PARAMS, alpha=np.pi / 2, l_m=PARAMS["l"])
    M, B, K = HalfCar(**p).mbk()
    k1, k2, kp1, kp2, ls = p["k_1"], p["k_2"], p["k_p1"], p["k_p2"], p["l_s"]
    K_text = np.array([
        [k1 + k2, (k1 - k2) * ls, -k1, -k2],
        [(k1 - k2) * ls, (k1 + k2) * ls**2, -k1 * ls, k2 * ls],
        [-k1, -k1 * ls, k1 + kp1, 0.0],
        [-k2, k2 * ls, 0.0, k2 + kp2],
    ])  # fmt: skip
    np.testing.assert_allclose(K, K_text, rtol=1e-12, atol=1e-8)


def test_from_swing_axle_maps_the_geometry():
    axle = bgjax.SwingAxle(r1=0.30, r2=0.2, r4=0.42)
    L, E = np.array([0.55, 0.40]), np.array([0.21, -0.05])
    rest = {k: v for k, v in PARAMS.items() if k not in ("alpha", "l", "l_m", "l_s", "l_i")}
    car = HalfCar.from_swing_axle(axle, L, E, **rest)
    D = E + np.array([0.30, 0.0])  # arm horizontal at the static pose
    alpha = np.arctan2(D[1] - L[1], D[0] - L[0])
    np.testing.assert_allclose(car.alpha, alpha, rtol=1e-13)
    ref = reference_mbk(dict(rest, alpha=alpha, l=0.42, l_m=0.30, l_s=0.55, l_i=0.21))
    for got, want in zip(car.mbk(), ref):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-8)
    with pytest.raises(ValueError, match="come from the swing axle"):
        HalfCar.from_swing_axle(axle, L, E, alpha=1.0, **rest)


def _freq_response(A, B, C, D, w):
    n = A.shape[0]
    return C @ np.linalg.solve(1j * w * np.eye(n) - A, B) + D


def test_the_three_closed_forms_agree():
    model = HalfCar(**PARAMS).linear_model()
    M, B, K = (np.asarray(x) for x in model.mbk())
    A, Bu, C, D = (np.asarray(x) for x in model.state_space())
    Ap, Bp, Cp, Dp = (np.asarray(x) for x in model.power_variable_state_space())
    # Eigenvalues: Lagrangian, power-variable and the second-order pencil (scipy).
    n = M.shape[0]
    pencil = scipy.linalg.eigvals(
        np.block([[np.zeros((n, n)), np.eye(n)], [-K, -B]]),
        np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), M]]),
    )
    for ev in (np.linalg.eigvals(A), np.linalg.eigvals(Ap)):
        assert_spectra_match(ev, pencil, rtol=1e-9)
    # Input-output: equal frequency responses (inputs [F, z0, ż0]; ż0 = jω z0 on a road).
    n_f, n_r = 4, 2
    for w in (0.7, 6.0, 40.0, 300.0):
        G = _freq_response(A, Bu, C, D, w)
        Gp = _freq_response(Ap, Bp, Cp, Dp, w)
        road = lambda g: g[:, n_f : n_f + n_r] + 1j * w * g[:, n_f + n_r :]  # noqa: E731
        np.testing.assert_allclose(G[:, :n_f], Gp[:, :n_f], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(road(G), road(Gp), rtol=1e-9, atol=1e-9)


def test_junction_structure_conserves_power():
    car = HalfCar(**PARAMS)
    t, t_road = car.transformers()
    js = bgjax.JunctionStructure.from_transformers(
        t, t_road, jnp.eye(4), coordinates=car.coordinates, elements=car.elements,
        road_inputs=("road_1", "road_2"), force_inputs=("F_z", "M_x", "F_1", "F_2"),
    )  # fmt: skip
    assert float(js.skew_defect()) == 0.0
    x = np.random.default_rng(7).normal(size=(50, js.matrix.shape[0]))
    assert np.max(np.abs(js.power_residual(x))) < 1e-10
    got_t, got_tr, got_e = js.transformers()
    np.testing.assert_array_equal(got_t, t)
    np.testing.assert_array_equal(got_tr, t_road)


def _energy_history(params, times):
    model = HalfCar(**params).linear_model()
    M, _, K = model.mbk()
    A = model.state_space()[0]
    x0 = jnp.array([0.02, 0.01, -0.01, 0.015, 0.1, -0.05, 0.3, 0.2])
    xs = jax.vmap(lambda t: jax.scipy.linalg.expm(A * t) @ x0)(times)
    q, qd = xs[:, :4], xs[:, 4:]
    return 0.5 * jnp.einsum("ti,ij,tj->t", qd, M, qd) + 0.5 * jnp.einsum("ti,ij,tj->t", q, K, q)


def test_energy_is_conserved_without_dampers_and_decays_with_them():
    times = jnp.linspace(0.0, 2.0, 201)
    undamped = dict(PARAMS, b_1=0.0, b_2=0.0, b_p1=0.0, b_p2=0.0)
    e = np.asarray(_energy_history(undamped, times))
    np.testing.assert_allclose(e, e[0], rtol=1e-8)
    e = np.asarray(_energy_history(PARAMS, times))
    assert np.all(np.diff(e) <= 1e-12 * e[0]) and e[-1] < 0.01 * e[0]


def _first_frequency(alpha, r4):
    axle = bgjax.SwingAxle(r1=0.30, r2=0.2, r4=r4)
    L = jnp.stack([0.55, 0.40])
    E = jnp.stack([0.21, -0.05])
    rest = {k: v for k, v in PARAMS.items() if k not in ("alpha", "l", "l_m", "l_s", "l_i")}
    car = HalfCar.from_swing_axle(axle, L, E, **rest)
    car = eqx.tree_at(lambda c: c.alpha, car, alpha) if alpha is not None else car
    return modal_analysis(car.linear_model()).natural_frequencies


def test_natural_frequency_gradients_match_finite_differences():
    def f_alpha(a):
        return modal_analysis(HalfCar(**dict(PARAMS, alpha=a)).linear_model()).natural_frequencies

    def f_r4(r4):
        return _first_frequency(None, r4)

    for f, x0 in ((f_alpha, 1.25), (f_r4, 0.42)):
        jac = np.asarray(jax.jit(jax.jacfwd(f))(x0))
        h = 1e-6
        fd = (np.asarray(f(x0 + h)) - np.asarray(f(x0 - h))) / (2 * h)
        np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-7)
        assert np.max(np.abs(jac)) > 1e-3


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(m=0.0), "m must be positive"),
        (dict(J=-1.0), "J must be positive"),
        (dict(k_p2=0.0), "k_p2 must be positive"),
        (dict(b_1=-1.0), "b_1 must be non-negative"),
        (dict(alpha=0.0), "transformer is singular"),
        (dict(l=np.array([0.4, 0.4])), "must be scalars"),
    ],
)
def test_bad_parameters_are_clear_errors(change, match):
    with pytest.raises(ValueError, match=match):
        HalfCar(**dict(PARAMS, **change))


def test_traced_bad_parameters_are_runtime_errors():
    f = eqx.filter_jit(lambda a: HalfCar(**dict(PARAMS, alpha=a)).mbk()[2])
    f(1.2)
    with pytest.raises(eqx.EquinoxRuntimeError, match="transformer is singular"):
        f(0.0)


def test_vmap_over_parameter_batches():
    ks = jnp.linspace(2e4, 4e4, 5)
    K = jax.vmap(lambda k: HalfCar(**dict(PARAMS, k_1=k, k_2=k)).mbk()[2])(ks)
    for i, k in enumerate(np.asarray(ks)):
        np.testing.assert_allclose(
            K[i], reference_mbk(dict(PARAMS, k_1=k, k_2=k))[2], rtol=1e-12, atol=1e-8
        )
