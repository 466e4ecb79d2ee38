"""Kinematics layer: A_m against the Jacobian of the position kinematics, the seed's printed
matrices, mobility, gradients and the errors for bad input.

References are written here in plain numpy/scipy, independent of the code under test.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize
from hypothesis import given, settings, strategies as st

import bgjax

RNG_SEED = 20261212


def unit(t):
    return np.array([np.cos(t), np.sin(t)])


# ------------------------------------------------------------------------------------------
# Independent numpy position kinematics


def np_swing_axle_outputs(r1, r2, r4, x):
    """[β6, β5, β1, G_y] from [L_y, L_z, E_y, E_z, G_z]."""
    L, E, Gz = x[0:2], x[2:4], x[4]
    b5 = np.arcsin((Gz - E[1]) / r4)
    d = E + r1 * unit(b5) - L
    return np.array([np.arctan2(d[1], d[0]), b5, np.hypot(*d) - r2, E[0] + r4 * np.cos(b5)])


def np_double_wishbone_outputs(g, x, guess):
    """[β5, β6, β7, β8, β1, R_y] from [J_y, J_z, L_y, L_z, E_y, E_z, R_z], by scipy's root."""
    J, L, E, Rz = x[0:2], x[2:4], x[4:6], x[6]

    def closure(a):
        b5, b7, b8 = a
        G = E + g["r4"] * unit(b5)
        loop = G + g["r8"] * unit(b8) - J - g["r5"] * unit(b7)
        return [loop[0], loop[1], G[1] + g["r7"] * np.sin(b8 + g["rho4"]) - Rz]

    sol = scipy.optimize.root(closure, guess, method="hybr", tol=1e-14)
    assert np.max(np.abs(closure(sol.x))) < 1e-13
    b5, b7, b8 = sol.x
    d = E + g["r1"] * unit(b5) - L
    G = E + g["r4"] * unit(b5)
    Ry = G[0] + g["r7"] * np.cos(b8 + g["rho4"])
    return np.array([b5, np.arctan2(d[1], d[0]), b7, b8, np.hypot(*d) - g["r2"], Ry])


def central_jacobian(f, x, h=1e-6):
    cols = []
    for i in range(len(x)):
        dx = np.zeros_like(x)
        dx[i] = h
        cols.append((f(x + dx) - f(x - dx)) / (2 * h))
    return np.stack(cols, axis=1)


# ------------------------------------------------------------------------------------------
# Random, well-conditioned geometries and poses, built so that they assemble by construction.


def random_swing_axles(n, rng):
    r4 = rng.uniform(0.3, 0.5, n)
    r1 = r4 * rng.uniform(0.4, 0.9, n)
    r2 = rng.uniform(0.1, 0.3, n)
    E = rng.uniform(-0.05, 0.05, (n, 2))
    b5 = rng.uniform(-0.5, 0.5, n)
    D = E + r1[:, None] * np.stack([np.cos(b5), np.sin(b5)], 1)
    L = D + np.stack([rng.uniform(-0.1, 0.1, n), rng.uniform(0.3, 0.5, n)], 1)
    Gz = E[:, 1] + r4 * np.sin(b5)
    x = np.concatenate([L, E, Gz[:, None]], axis=1)
    return dict(r1=r1, r2=r2, r4=r4), x


def random_double_wishbones(n, rng):
    r4 = rng.uniform(0.35, 0.45, n)
    r1 = r4 * rng.uniform(0.4, 0.8, n)
    r2 = rng.uniform(0.1, 0.3, n)
    r5 = rng.uniform(0.25, 0.35, n)
    r8 = rng.uniform(0.28, 0.34, n)
    r7 = rng.uniform(0.05, 0.15, n)
    E = rng.uniform(-0.03, 0.03, (n, 2))
    b5 = rng.uniform(-0.3, 0.3, n)
    b8 = np.pi / 2 + rng.uniform(-0.2, 0.3, n)
    b7 = rng.uniform(-0.3, 0.3, n)
    rho4 = -b8 + rng.uniform(-0.3, 0.3, n)  # wheel point roughly outboard of G
    G = E + r4[:, None] * np.stack([np.cos(b5), np.sin(b5)], 1)
    B = G + r8[:, None] * np.stack([np.cos(b8), np.sin(b8)], 1)
    J = B - r5[:, None] * np.stack([np.cos(b7), np.sin(b7)], 1)
    D = E + r1[:, None] * np.stack([np.cos(b5), np.sin(b5)], 1)
    L = D + np.stack([rng.uniform(-0.1, 0.1, n), rng.uniform(0.3, 0.5, n)], 1)
    Rz = G[:, 1] + r7 * np.sin(b8 + rho4)
    x = np.concatenate([J, L, E, Rz[:, None]], axis=1)
    geometry = dict(r1=r1, r2=r2, r4=r4, r5=r5, r7=r7, r8=r8, rho4=rho4)
    return geometry, x, np.stack([b5, b7, b8], 1)


def _sa_matrix_and_jacobian(g, x):
    axle = bgjax.SwingAxle(g["r1"], g["r2"], g["r4"])
    state = axle.solve_position(x[0:2], x[2:4], x[4])
    jac = jax.jacfwd(lambda y: axle.position_outputs(y[0:2], y[2:4], y[4]))(x)
    return axle.kinematic_matrix(state), jac


def _dw_matrix_and_jacobian(g, x):
    dw = bgjax.DoubleWishbone(**g)
    state = dw.solve_position(x[0:2], x[2:4], x[4:6], x[6])
    jac = jax.jacfwd(lambda y: dw.position_outputs(y[0:2], y[2:4], y[4:6], y[6]))(x)
    angles = jnp.stack([state.beta5, state.beta7, state.beta8])
    return dw.kinematic_matrix(state), jac, angles


# ------------------------------------------------------------------------------------------
# Mobility


def test_mobility_of_the_seed_mechanisms():
    # Swing axle: arm, rod, tube; revolute at L, E, D and the damper's prismatic joint.
    assert bgjax.mobility(3, ["revolute"] * 3 + ["prismatic"]) == (1, 1)
    # Double wishbone: + upper arm and kingpin; revolute at J, G, B.
    assert bgjax.mobility(5, ["revolute"] * 6 + ["prismatic"]) == (1, 2)
    # The wheel-positioning 4-bar alone (Figure 33b).
    assert bgjax.mobility(3, [1, 1, 1, 1]) == (1, 1)
    # Spatial RSSR 4-bar: 2 freedoms, one of them the coupler's idle spin.
    assert bgjax.mobility(3, ["revolute", "spherical", "spherical", "revolute"], spatial=True) == (
        2,
        1,
    )
    # An open chain (a single pendulum) has no loop.
    assert bgjax.mobility(1, ["revolute"]) == (1, 0)
    assert bgjax.JOINT_DOFS["spherical"] == 3 and bgjax.JOINT_DOFS["universal"] == 2


@pytest.mark.parametrize(
    "args, match",
    [
        ((0, [1]), "n_bodies"),
        ((2, ["hinge"]), "unknown joint type"),
        ((2, ["spherical"]), "planar"),
        ((2, [3]), "between 1 and 2"),
        ((2, "revolute"), "sequence"),
    ],
)
def test_mobility_rejects_bad_input(args, match):
    with pytest.raises(ValueError, match=match):
        bgjax.mobility(*args)


# ------------------------------------------------------------------------------------------
# Single-body constraints and the seed's printed body matrices


def test_spatial_rigid_body_M0_M1_as_in_the_seed():
    r = np.array([0.3, -0.2, 0.5])
    c = bgjax.rigid_body_constraint(r, ("v_Sx", "v_Sy", "w_x"))
    rx, ry, rz = r
    np.testing.assert_allclose(c.m0, [[1, 0, 0], [0, 1, rz], [0, 0, -ry]], atol=1e-15)  # (4.10)
    assert c.inputs == ("v_Ex", "v_Ey", "v_Ez", "v_Sz", "w_y", "w_z")
    # (4.9) with the seed's stray −1 moved to the v_Sz equation where (4.5) puts it.
    m1 = [[1, 0, 0, 0, rz, -ry], [0, 1, 0, 0, 0, rx], [0, 0, 1, -1, -rx, 0]]
    np.testing.assert_allclose(c.m1, m1, atol=1e-15)
    np.testing.assert_allclose(c.determinant(), -ry, rtol=1e-14)
    # A = M0⁻¹M1 reproduces v_S = v_E + ω × r for random motions.
    rng = np.random.default_rng(RNG_SEED)
    a = np.asarray(c.kinematic_matrix())
    for _ in range(5):
        vE, w = rng.normal(size=3), rng.normal(size=3)
        vS = vE + np.cross(w, r)
        out = a @ np.array([*vE, vS[2], w[1], w[2]])
        np.testing.assert_allclose(out, [vS[0], vS[1], w[0]], rtol=1e-12, atol=1e-14)


def test_singular_causality_is_reported():
    c = bgjax.rigid_body_constraint([0.3, 0.0, 0.5], ("v_Sx", "v_Sy", "w_x"))  # r_Sy = 0
    assert float(c.determinant()) == 0.0
    with pytest.raises(eqx.EquinoxRuntimeError, match="M0 is singular"):
        c.kinematic_matrix()


def test_planar_body_matrices_match_the_seed():
    b5, b6, b7, b8, rho4 = 0.2, 1.9, -0.1, 1.7, -1.6
    r1, r2, r4, r5, r7, r8, b1 = 0.25, 0.2, 0.4, 0.3, 0.1, 0.3, 0.15
    t5, t7 = np.tan(b5), np.tan(b7)
    phi_se = [[1, t5, -t5], [0, -1 / (r4 * np.cos(b5)), 1 / (r4 * np.cos(b5))]]  # (4.19)
    phi_d = [[1, 0, -r1 * np.sin(b5)], [0, 1, r1 * np.cos(b5)]]  # (4.20)
    phi_bs = [[1, t7, -t7], [0, -1 / (r5 * np.cos(b7)), 1 / (r5 * np.cos(b7))]]
    c7, s7, s8 = np.cos(b8 + rho4), np.sin(b8 + rho4), np.sin(b8)
    phi_pm = [  # as printed before (4.41)
        [1, (r7 * c7 - r8 * np.cos(b8)) / (r8 * s8), -(r7 * c7 - r8 * np.cos(b8)) / (r8 * s8)],
        [1, r7 * c7 / (r8 * s8), -r7 * c7 / (r8 * s8)],
        [0, r7 * s7 / (r8 * s8), 1 - r7 * s7 / (r8 * s8)],
        [0, -1 / (r8 * s8), 1 / (r8 * s8)],
    ]
    rho = b1 + r2
    phi_ct = [  # METHOD.md's telescopic column (the seed's 4.18 is misprinted)
        [-np.cos(b6), -np.sin(b6), np.cos(b6), np.sin(b6)],
        [np.sin(b6) / rho, -np.cos(b6) / rho, -np.sin(b6) / rho, np.cos(b6) / rho],
    ]
    k = dict(planar=True)
    got_se = bgjax.rigid_body_constraint(
        r4 * unit(b5), ("v_Gy", "w_h"), points=("E", "G"), angular_velocity="w_h", **k
    )
    got_d = bgjax.rigid_body_constraint(
        r1 * unit(b5), ("v_Dy", "v_Dz"), points=("E", "D"), angular_velocity="w_h", **k
    )
    got_bs = bgjax.rigid_body_constraint(
        r5 * unit(b7), ("v_By", "w_b"), points=("J", "B"), angular_velocity="w_b", **k
    )
    got_pm = bgjax.rigid_body_constraint(
        np.stack([r8 * unit(b8), r7 * unit(b8 + rho4)]),
        ("v_Bz", "v_Gz", "v_Ry", "w_k"),
        points=("G", "B", "R"),
        angular_velocity="w_k",
        inputs=("v_Rz", "v_By", "v_Gy"),
        **k,
    )
    got_ct = bgjax.telescopic_constraint(rho, b6)
    assert got_se.inputs == ("v_Ey", "v_Ez", "v_Gz")
    assert got_d.inputs == ("v_Ey", "v_Ez", "w_h")
    assert got_ct.inputs == ("v_Ly", "v_Lz", "v_Dy", "v_Dz")
    for got, want in [
        (got_se, phi_se),
        (got_d, phi_d),
        (got_bs, phi_bs),
        (got_pm, phi_pm),
        (got_ct, phi_ct),
    ]:
        np.testing.assert_allclose(got.kinematic_matrix(), want, rtol=1e-12, atol=1e-14)


def test_constraint_rejects_bad_choices():
    with pytest.raises(ValueError, match="exactly 3 outputs"):
        bgjax.rigid_body_constraint([0.1, 0.2, 0.3], ("v_Sx", "v_Sy"))
    with pytest.raises(ValueError, match="unknown output"):
        bgjax.rigid_body_constraint([0.1, 0.2], ("v_Sy", "w_q"), planar=True)
    with pytest.raises(ValueError, match="shape"):
        bgjax.rigid_body_constraint([0.1, 0.2, 0.3], ("v_Sy", "w"), planar=True)


# ------------------------------------------------------------------------------------------
# Swing axle


def test_swing_axle_reproduces_the_closed_form_4_37():
    axle = bgjax.SwingAxle(0.22, 0.18, 0.41)
    L, E, Gz = np.array([0.27, 0.43]), np.array([0.01, -0.02]), 0.06
    st = axle.solve_position(L, E, Gz)
    b1, b5, b6 = float(st.beta1), float(st.beta5), float(st.beta6)
    r1, r2, r4 = 0.22, 0.18, 0.41
    s6, c6, c5, t5 = np.sin(b6), np.cos(b6), np.cos(b5), np.tan(b5)
    q = r2 + b1
    want = np.array(
        [
            [s6 / q, -c6 / q, -s6 / q, c6 / q - r1 * np.cos(b6 - b5) / (q * r4 * c5),
             r1 * np.cos(b6 - b5) / (q * r4 * c5)],
            [0, 0, 0, -1 / (r4 * c5), 1 / (r4 * c5)],
            [-c6, -s6, c6, s6 - r1 * np.sin(b6 - b5) / (r4 * c5), r1 * np.sin(b6 - b5) / (r4 * c5)],
            [0, 0, 1, t5, -t5],
        ]
    )  # fmt: skip
    np.testing.assert_allclose(axle.kinematic_matrix(st), want, rtol=1e-12, atol=1e-14)
    # And the pose itself against plain trigonometry.
    np.testing.assert_allclose(
        [st.beta6, st.beta5, st.beta1, st.G_y],
        np_swing_axle_outputs(r1, r2, r4, np.array([*L, *E, Gz])),
        rtol=1e-13,
    )


def test_swing_axle_matrix_is_the_jacobian_of_its_position_kinematics():
    rng = np.random.default_rng(RNG_SEED)
    g, x = random_swing_axles(64, rng)
    a, jac = jax.jit(jax.vmap(_sa_matrix_and_jacobian))(g, x)
    scale = np.maximum(1.0, np.abs(jac))
    assert np.max(np.abs(a - jac) / scale) < 1e-10
    # An independent reference: central differences of the numpy kinematics.
    for i in range(0, 64, 8):
        gi = {k: v[i] for k, v in g.items()}
        ref = central_jacobian(
            lambda y: np_swing_axle_outputs(gi["r1"], gi["r2"], gi["r4"], y), x[i]
        )
        np.testing.assert_allclose(a[i], ref, rtol=1e-6, atol=1e-7)


_SA_COMPILED = jax.jit(_sa_matrix_and_jacobian)


@settings(max_examples=30, deadline=None)
@given(
    r4=st.floats(0.3, 0.5), ratio=st.floats(0.4, 0.9), r2=st.floats(0.1, 0.3),
    e_y=st.floats(-0.05, 0.05), e_z=st.floats(-0.05, 0.05), b5=st.floats(-0.6, 0.6),
    l_y=st.floats(-0.1, 0.1), l_z=st.floats(0.25, 0.5),
)  # fmt: skip
def test_swing_axle_matrix_is_the_jacobian_at_any_assemblable_pose(
    r4, ratio, r2, e_y, e_z, b5, l_y, l_z
):
    """Poses drawn by hypothesis, assemblable by construction (the arm at angle `b5`, the
    damper's top above its mount): `A_m` against central differences of the numpy position
    kinematics."""
    g = dict(r1=ratio * r4, r2=r2, r4=r4)
    mount = np.array([e_y, e_z]) + g["r1"] * unit(b5)
    x = np.array([mount[0] + l_y, mount[1] + l_z, e_y, e_z, e_z + r4 * np.sin(b5)])
    a, _ = _SA_COMPILED({k: jnp.asarray(v) for k, v in g.items()}, jnp.asarray(x))
    ref = central_jacobian(lambda y: np_swing_axle_outputs(g["r1"], r2, r4, y), x)
    np.testing.assert_allclose(np.asarray(a), ref, rtol=1e-6, atol=1e-7)


# ------------------------------------------------------------------------------------------
# Double wishbone


def test_double_wishbone_matrix_is_the_jacobian_of_its_position_kinematics():
    rng = np.random.default_rng(RNG_SEED + 1)
    g, x, angles_true = random_double_wishbones(64, rng)
    a, jac, angles = jax.jit(jax.vmap(_dw_matrix_and_jacobian))(g, x)
    # The default guess finds the branch the poses were built on.
    np.testing.assert_allclose(angles, angles_true, atol=1e-10)
    scale = np.maximum(1.0, np.abs(jac))
    assert np.max(np.abs(a - jac) / scale) < 1e-10
    for i in range(0, 64, 8):
        gi = {k: v[i] for k, v in g.items()}
        ref = central_jacobian(lambda y: np_double_wishbone_outputs(gi, y, angles_true[i]), x[i])
        np.testing.assert_allclose(a[i], ref, rtol=1e-6, atol=1e-7)
    # Structure of (4.44)/(4.45): the upper anchor L only drives the damper rows (ω_s, β̇1),
    # and the printed column 3 of row 5 is −cos β6 (the seed misprints it).
    other_rows = [0, 2, 3, 5]
    assert np.max(np.abs(a[:, other_rows][:, :, 2:4])) < 1e-12
    dw = bgjax.DoubleWishbone(**{k: v[0] for k, v in g.items()})
    st = dw.solve_position(x[0, 0:2], x[0, 2:4], x[0, 4:6], x[0, 6])
    np.testing.assert_allclose(a[0, 4, 2], -np.cos(float(st.beta6)), rtol=1e-12)


def test_reduction_to_the_swing_axle():
    rng = np.random.default_rng(RNG_SEED + 2)
    g, x, _ = random_double_wishbones(1, rng)
    g = {k: float(v[0]) for k, v in g.items()}
    x = x[0]
    # Wheel point on the lower ball joint: R = G, so the reduced matrix *is* the swing axle's.
    g0 = dict(g, r7=0.0)
    dw = bgjax.DoubleWishbone(**g0)
    G = x[4:6] + g["r4"] * unit(np.arcsin((x[6] - x[5]) / g["r4"]))
    Rz = G[1]  # keep the same lower-arm pose
    st = dw.solve_position(x[0:2], x[2:4], x[4:6], Rz)
    reduced = bgjax.reduce_to_swing_axle(dw.kinematic_matrix(st))
    axle = dw.lower_swing_axle()
    sa = axle.kinematic_matrix(axle.solve_position(x[2:4], x[4:6], Rz))
    np.testing.assert_allclose(reduced, sa, rtol=1e-12, atol=1e-13)
    # (4.46): the removed upper anchor J no longer reaches the swing-axle outputs.
    full = np.asarray(dw.kinematic_matrix(st))
    assert np.max(np.abs(full[[0, 1, 4, 5]][:, 0:2])) < 1e-12
    # With an offset wheel point the damper column's L-columns still agree.
    dw = bgjax.DoubleWishbone(**g)
    st = dw.solve_position(x[0:2], x[2:4], x[4:6], x[6])
    reduced = np.asarray(bgjax.reduce_to_swing_axle(dw.kinematic_matrix(st)))
    G_z = x[5] + g["r4"] * np.sin(float(st.beta5))
    sa = np.asarray(axle.kinematic_matrix(axle.solve_position(x[2:4], x[4:6], G_z)))
    np.testing.assert_allclose(reduced[:, 0:2], sa[:, 0:2], rtol=1e-12, atol=1e-13)


# ------------------------------------------------------------------------------------------
# Gradients through the geometry and the pose


def _fd(f, x, h):
    return (f(x + h) - f(x - h)) / (2 * h)


def test_gradients_of_kinematic_matrix_entries_match_finite_differences():
    L, E = jnp.array([0.25, 0.45]), jnp.array([0.0, 0.0])

    def sa_entry(r4, Gz):
        axle = bgjax.SwingAxle(0.25, 0.2, r4)
        return axle.kinematic_matrix(axle.solve_position(L, E, Gz))[0, 3]

    J = jnp.array([0.05, 0.3])

    def dw_entry(r4, Rz):
        dw = bgjax.DoubleWishbone(0.25, 0.2, r4, 0.3, 0.1, 0.3, -1.2)
        return dw.kinematic_matrix(dw.solve_position(J, L, E, Rz))[5, 6]

    for f, pose in [(sa_entry, 0.05), (dw_entry, 0.1)]:
        grad = jax.jit(jax.grad(f, argnums=(0, 1)))(0.4, pose)
        fd_r4 = _fd(lambda r: float(f(r, pose)), 0.4, 1e-6)
        fd_pose = _fd(lambda p: float(f(0.4, p)), pose, 1e-6)
        np.testing.assert_allclose(grad[0], fd_r4, rtol=1e-6)
        np.testing.assert_allclose(grad[1], fd_pose, rtol=1e-6)
        assert abs(float(grad[0])) > 1e-3 and abs(float(grad[1])) > 1e-3


def test_no_recompile_on_new_values():
    @eqx.debug.assert_max_traces(max_traces=1)
    def matrix(axle, L, E, Gz):
        return axle.kinematic_matrix(axle.solve_position(L, E, Gz))

    f = eqx.filter_jit(matrix)
    L, E = jnp.array([0.25, 0.45]), jnp.array([0.0, 0.0])
    f(bgjax.SwingAxle(0.25, 0.2, 0.4), L, E, jnp.asarray(0.05))
    f(bgjax.SwingAxle(0.21, 0.19, 0.38), L + 0.01, E, jnp.asarray(-0.03))


# ------------------------------------------------------------------------------------------
# Bad input


@pytest.mark.parametrize("lengths", [(0.0, 0.2, 0.4), (0.25, -0.2, 0.4), (0.25, 0.2, np.nan)])
def test_non_positive_lengths_are_rejected(lengths):
    with pytest.raises(ValueError, match="link length r"):
        bgjax.SwingAxle(*lengths)


def test_double_wishbone_rejects_bad_lengths():
    with pytest.raises(ValueError, match="link length r5"):
        bgjax.DoubleWishbone(0.25, 0.2, 0.4, 0.0, 0.1, 0.3, -1.2)
    bgjax.DoubleWishbone(0.25, 0.2, 0.4, 0.3, 0.0, 0.3, -1.2)  # r7 = 0 is allowed
    with pytest.raises(ValueError, match="link length r7"):
        bgjax.DoubleWishbone(0.25, 0.2, 0.4, 0.3, -0.1, 0.3, -1.2)


def test_traced_bad_lengths_are_runtime_errors():
    L, E = jnp.array([0.25, 0.45]), jnp.array([0.0, 0.0])
    f = eqx.filter_jit(lambda r4: bgjax.SwingAxle(0.25, 0.2, r4).solve_position(L, E, 0.0).beta5)
    with pytest.raises(eqx.EquinoxRuntimeError, match="link length r4"):
        f(-0.4)


def test_poses_that_cannot_assemble_raise():
    axle = bgjax.SwingAxle(0.25, 0.2, 0.4)
    L, E = jnp.array([0.25, 0.45]), jnp.array([0.0, 0.0])
    with pytest.raises(eqx.EquinoxRuntimeError, match="out of the arm's reach"):
        axle.solve_position(L, E, 0.41)
    with pytest.raises(eqx.EquinoxRuntimeError, match="coincides with the chassis point L"):
        axle.solve_position(jnp.array([0.25, 0.0]), E, 0.0)
    dw = bgjax.DoubleWishbone(0.25, 0.2, 0.4, 0.3, 0.1, 0.3, -1.2)
    with pytest.raises(eqx.EquinoxRuntimeError, match="4-bar"):
        dw.solve_position(jnp.array([0.05, 0.3]), L, E, 0.6)
    with pytest.raises(eqx.EquinoxRuntimeError, match="4-bar"):  # J too far for r5 + r8
        dw.solve_position(jnp.array([-0.9, 0.3]), L, E, 0.0)
    with pytest.raises(ValueError, match="point L"):
        axle.solve_position(jnp.zeros(3), E, 0.0)
    with pytest.raises(ValueError, match="guess"):
        dw.solve_position(jnp.array([0.05, 0.3]), L, E, 0.0, guess=jnp.zeros(2))


# ------------------------------------------------------------------------------------------
# Generic loop elimination


def _lever(pose):
    return jnp.array([[pose]])


def test_loop_elimination_on_a_known_loop():
    # a = 2 v + c, c = k a  ->  a = 2 v / (1 - k), c = 2 k v / (1 - k).
    bodies = [
        bgjax.Body("one", ("v", "c"), ("a",), lambda k: jnp.array([[2.0, 1.0]])),
        bgjax.Body("two", ("a",), ("c",), lambda k: jnp.array([[k]])),
    ]
    loops = bgjax.LoopElimination(bodies, independent=("v",), intermediate=("c",), outputs=("a",))
    sol = loops(0.25)
    np.testing.assert_allclose(sol.kinematic_matrix, [[2 / 0.75]], rtol=1e-14)
    np.testing.assert_allclose(sol.psi_intermediate, [[2 * 0.25 / 0.75]], rtol=1e-14)
    x_e, x_s = loops.selection_matrices
    np.testing.assert_array_equal(x_e, [[1, 0, 0], [0, 1, 0], [0, 0, 1]])
    np.testing.assert_array_equal(x_s, [[0, 1], [1, 0]])
    with pytest.raises(eqx.EquinoxRuntimeError, match="I - Y_D is singular"):
        loops(1.0)  # k = 1: the loop has no solution


def test_swing_axle_intermediate_rows_are_the_damper_mount_velocity():
    # Ψ_Int (4.35) gives v_D; compare with differences of D = E + r1 u(β5).
    axle = bgjax.SwingAxle(0.25, 0.2, 0.4)
    x = np.array([0.25, 0.45, 0.01, -0.02, 0.07])
    st = axle.solve_position(x[0:2], x[2:4], x[4])
    from bgjax._kinematics import SWING_AXLE_LOOPS

    psi_int = SWING_AXLE_LOOPS((axle, st)).psi_intermediate

    def D(y):
        b5 = np.arcsin((y[4] - y[3]) / 0.4)
        return y[2:4] + 0.25 * unit(b5)

    np.testing.assert_allclose(psi_int, central_jacobian(D, x), rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize(
    "bodies, ind, inter, out, match",
    [
        ([("b", ("v", "q"), ("a",))], ("v",), (), ("a",), "produced by no body"),
        ([("b", ("v",), ("a",)), ("c", ("v",), ("a",))], ("v",), (), ("a",), "produced twice"),
        ([("b", ("v",), ("a", "z"))], ("v",), (), ("a",), "neither intermediate nor output"),
        ([("b", ("v",), ("a",))], ("v",), (), ("a", "y"), "no body produces"),
        ([("b", ("v",), ("v",))], ("v",), (), ("a",), "declared independent"),
        ([("b", ("v",), ("a",))], ("v", "v"), (), ("a",), "listed twice"),
    ],
)
def test_loop_elimination_rejects_inconsistent_names(bodies, ind, inter, out, match):
    bodies = [bgjax.Body(n, i, o, _lever) for n, i, o in bodies]
    with pytest.raises(ValueError, match=match):
        bgjax.LoopElimination(bodies, ind, inter, out)


def test_loop_elimination_checks_body_matrix_shapes():
    bodies = [bgjax.Body("b", ("v",), ("a",), lambda p: jnp.ones((2, 1)))]
    loops = bgjax.LoopElimination(bodies, ("v",), (), ("a",))
    with pytest.raises(ValueError, match="body 'b': matrix has shape"):
        loops(0.0)


# ------------------------------------------------------------------------------------------
# Junction structure of a mechanism


def test_mechanism_junction_structure_conserves_power():
    axle = bgjax.SwingAxle(0.25, 0.2, 0.4)
    a = axle.kinematic_matrix(axle.solve_position(jnp.array([0.25, 0.45]), jnp.zeros(2), 0.03))
    s = np.asarray(bgjax.mechanism_junction_structure(a))
    assert s.shape == (9, 9)
    np.testing.assert_array_equal(s, -s.T)
    rng = np.random.default_rng(RNG_SEED)
    x = rng.normal(size=(100, 9))
    assert np.max(np.abs(bgjax.power_residual(s, x))) < 1e-12
    # Power in at the input ports equals power out at the outputs: e_E·v_E = e_S·v_S.
    v_e, e_s = x[:, :5], x[:, 5:]
    y = x @ s.T
    e_e, v_s = -y[:, :5], y[:, 5:]
    np.testing.assert_allclose(v_s, v_e @ np.asarray(a).T, rtol=1e-12)
    np.testing.assert_allclose(
        np.sum(e_e * v_e, axis=1), np.sum(e_s * v_s, axis=1), rtol=1e-10, atol=1e-12
    )


def test_kinematic_matrix_columns_of_chosen_inputs_are_those_of_the_whole_matrix():
    axle = bgjax.SwingAxle(r1=0.25, r2=0.2, r4=0.4)
    state = axle.solve_position(jnp.array([0.25, 0.45]), jnp.zeros(2), 0.02)
    whole = axle.kinematic_matrix(state)
    part = axle.kinematic_matrix(state, inputs=("v_Gz", "v_Ly"))
    # Two products of different shapes: equal to rounding, not bit for bit on every CPU.
    np.testing.assert_allclose(part, whole[:, [4, 0]], rtol=1e-13, atol=1e-15)
    dw = bgjax.DoubleWishbone(r1=0.25, r2=0.2, r4=0.4, r5=0.3, r7=0.1, r8=0.304, rho4=-1.736)
    pose = dw.solve_position(jnp.array([0.05, 0.3]), jnp.array([0.25, 0.45]), jnp.zeros(2), 0.02)
    whole = dw.kinematic_matrix(pose)
    np.testing.assert_allclose(
        dw.kinematic_matrix(pose, inputs=("v_Rz",)), whole[:, [6]], rtol=1e-13, atol=1e-15
    )
    with pytest.raises(ValueError, match="independent variables"):
        axle.kinematic_matrix(state, inputs=("v_Rz",))
