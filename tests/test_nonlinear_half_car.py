"""The nonlinear-geometry half car: exact rest, the small-input limit against the linear half
car, an independent numpy/scipy reference of the same ODE on a large kerb strike, energy
conservation without dampers, geometry gradients against finite differences, and failures."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate

import bgjax
from bgjax._models._nonlinear_half_car import NonlinearHalfCar
from bgjax._simulate._lti import simulate_lti
from bgjax._simulate._nonlinear import simulate_nonlinear

AXLE = dict(r1=0.25, r2=0.20, r4=0.40)
# At rest: damper vertical (L_y = E_y + r1), pivot at the CM's height. Here the seed's linear
# half car is the exact tangent of the nonlinear model.
VERTICAL = dict(L=(0.45, 0.40), E=(0.20, 0.0))
# A general geometry: a slanted damper, pivot below the CM.
SLANTED = dict(L=(0.52, 0.36), E=(0.21, -0.04))
PARAMS = dict(
    m=620.0, J=260.0, m_1=42.0, m_2=38.0, k_1=31000.0, k_2=29000.0, b_1=2100.0, b_2=1900.0,
    k_p1=210000.0, k_p2=190000.0, b_p1=120.0, b_p2=80.0,
)  # fmt: skip
G = 9.80665
SPEED, SPACING, ROAD_LENGTH = 10.0, 0.01, 4.0  # 401 samples, 1 ms apart: one shape for all
KERB_START, KERB_RAMP = 0.5, 0.05


def make_car(geometry=SLANTED, **changes):
    params = {**PARAMS, **changes}
    return NonlinearHalfCar(bgjax.SwingAxle(**AXLE), **geometry, **params)


def roll_road(profile):
    return bgjax.wheel_inputs(profile, SPEED, layout="roll_half_car")


def cosine_road(height, tracks="right"):
    return roll_road(
        bgjax.cosine_bump(
            height, 0.5, start=0.5, road_length=ROAD_LENGTH, spacing=SPACING, tracks=tracks
        )
    )


def kerb_road(height):
    return roll_road(
        bgjax.kerb(
            height,
            ramp_length=KERB_RAMP,
            start=KERB_START,
            road_length=ROAD_LENGTH,
            spacing=SPACING,
            tracks="right",
        )
    )


# One compiled simulation serves every test (simulate_nonlinear compiles once per grid size
# and solver options; models, roads and start states are arguments).
def simulate(car, road, x0):
    return simulate_nonlinear(car, road, initial_state=x0, rtol=1e-10, atol=1e-12, throw=False)


def simulate_from_rest(car, road):
    return simulate_nonlinear(car, road, rtol=1e-10, atol=1e-12, throw=True)


X_REST = jnp.zeros(8)


# ----------------------------------------------------------------------------------------
# An independent numpy model of the same ODE: position kinematics written out, generalised
# forces as −∂V/∂q (the gradients by complex-step differentiation), preloads from the statics.


def np_beta1(q, side, geometry):
    """Column extension β1 of one side at coordinates q (leading axes broadcast)."""
    (L_y, L_z), (E_y, E_z) = geometry["L"], geometry["E"]
    z, phi, wheel = q[..., 0], q[..., 1], q[..., 2 if side == 1 else 3]
    c, s = np.cos(side * phi), np.sin(side * phi)
    L = (c * L_y - s * L_z, s * L_y + c * L_z + z)  # rigid roll about the CM, then heave
    E = (c * E_y - s * E_z, s * E_y + c * E_z + z)
    beta5 = np.arcsin((E_z + wheel - E[1]) / AXLE["r4"])  # wheel point G_z = E_z + z_j
    D = (E[0] + AXLE["r1"] * np.cos(beta5), E[1] + AXLE["r1"] * np.sin(beta5))
    dy, dz = D[0] - L[0], D[1] - L[1]
    return np.sqrt(dy * dy + dz * dz) - AXLE["r2"]


def np_beta1_and_gradient(q, side, geometry, h=1e-30):
    probe = q[None, :] + 1j * h * np.vstack([np.zeros(4), np.eye(4)])
    values = np_beta1(probe, side, geometry)
    return values[0].real, values[1:].imag / h


class NumpyHalfCar:
    def __init__(self, geometry, p):
        self.geometry, self.p = geometry, p
        self.mass = np.array([p["m"], p["J"], p["m_1"], p["m_2"]])
        q0 = np.zeros(4)
        (b1, g1), (b2, g2) = (np_beta1_and_gradient(q0, s, geometry) for s in (1, -1))
        self.beta1_static = np.array([b1, b2])
        # Heave and roll of the body: −Σ ∂β1_j/∂(z, φ) F0_j − (m g, 0) = 0.
        self.f0 = np.linalg.solve(
            np.array([[g1[0], g2[0]], [g1[1], g2[1]]]), np.array([-p["m"] * G, 0.0])
        )
        # Wheels: −∂β1_j/∂z_j F0_j − m_j g + F_t,j = 0.
        self.tyre0 = np.array(
            [p["m_1"] * G + g1[2] * self.f0[0], p["m_2"] * G + g2[3] * self.f0[1]]
        )
        self.k = np.array([p["k_1"], p["k_2"]])
        self.b = np.array([p["b_1"], p["b_2"]])
        self.kp = np.array([p["k_p1"], p["k_p2"]])
        self.bp = np.array([p["b_p1"], p["b_p2"]])

    def rhs(self, x, z0, z0d):
        q, qd = x[:4], x[4:]
        force = -G * np.array([self.p["m"], 0.0, self.p["m_1"], self.p["m_2"]])
        for j, side in enumerate((1, -1)):
            b1, grad = np_beta1_and_gradient(q, side, self.geometry)
            f = self.f0[j] + self.k[j] * (b1 - self.beta1_static[j]) + self.b[j] * (grad @ qd)
            force -= grad * f
        force[2:] += self.tyre0 + self.kp * (z0 - q[2:]) + self.bp * (z0d - qd[2:])
        return np.concatenate([qd, force / self.mass])

    def energy(self, x):
        """Kinetic + spring (with preload) + tyre (with preload) + gravity, zero at rest."""
        q, qd = x[:4], x[4:]
        e = 0.5 * np.sum(self.mass * qd**2)
        for j, side in enumerate((1, -1)):
            d = np_beta1(q, side, self.geometry) - self.beta1_static[j]
            e += self.f0[j] * d + 0.5 * self.k[j] * d**2
        e += np.sum(-self.tyre0 * q[2:] + 0.5 * self.kp * q[2:] ** 2)
        return e + G * (self.p["m"] * q[0] + self.p["m_1"] * q[2] + self.p["m_2"] * q[3])


def np_kerb(t, height):
    """The kerb's height under the right wheel at time t (the left track is flat)."""
    return np.array([height * np.clip((SPEED * t - KERB_START) / KERB_RAMP, 0.0, 1.0), 0.0])


# ----------------------------------------------------------------------------------------


def test_at_rest_on_a_flat_road_the_state_stays_at_zero():
    car = make_car()
    flat = cosine_road(0.0)
    res = simulate(car, flat, X_REST)
    assert bool(res.success)
    np.testing.assert_allclose(res.states, 0.0, atol=1e-12)
    # The default start (Newton on the statics) finds the same rest state.
    res = simulate_from_rest(car, flat)
    np.testing.assert_allclose(res.states, 0.0, atol=1e-12)
    # The preloads carry the weight: the tyres share the whole vehicle.
    statics = car.statics()
    total = (PARAMS["m"] + PARAMS["m_1"] + PARAMS["m_2"]) * G
    np.testing.assert_allclose(float(jnp.sum(statics.tyre_force)), total, rtol=1e-12)
    ref = NumpyHalfCar(SLANTED, PARAMS)
    np.testing.assert_allclose(statics.spring_force, ref.f0, rtol=1e-12)
    np.testing.assert_allclose(statics.tyre_force, ref.tyre0, rtol=1e-12)


def test_small_inputs_agree_with_the_linear_half_car_and_the_gap_grows_quadratically():
    car = make_car(VERTICAL)
    linear = car.linearised()
    assert linear.output_names == car.output_names
    gaps = []
    for height in (1e-3, 1e-2):
        road = cosine_road(height)
        nonlinear = simulate(car, road, X_REST)
        reference = bgjax.simulate(linear, road)
        assert bool(nonlinear.success)
        scale = np.max(np.abs(np.asarray(reference.outputs)), axis=0)
        gaps.append(
            np.max(np.abs(np.asarray(nonlinear.outputs - reference.outputs)), axis=0) / scale
        )
    small, large = gaps
    assert np.all(small < 2e-2), small
    # Relative gap ∝ amplitude, i.e. the absolute difference ∝ amplitude².
    ratio = large / small
    assert np.all((ratio > 5.0) & (ratio < 15.0)), ratio


def test_tangent_is_the_linear_half_car_for_a_vertical_damper_and_the_small_input_limit():
    car = make_car(VERTICAL)
    a, b = car.tangent_state_space()
    a_lin, b_lin, _, _ = car.linearised().state_space()
    np.testing.assert_allclose(a, a_lin, rtol=1e-10, atol=1e-8)
    np.testing.assert_allclose(b, b_lin, rtol=1e-10, atol=1e-8)
    # For a slanted damper the seed's model drops the preload's geometric stiffness and the
    # anchors' lateral velocity in roll; small motions follow the exact tangent instead.
    car = make_car(SLANTED)
    a, b = car.tangent_state_space()
    assert np.max(np.abs(np.asarray(a - car.linearised().state_space()[0]))) > 1.0
    road = cosine_road(1e-3)
    forces = jnp.zeros((road.ts.shape[0], 4))
    xs, _, ok = simulate_lti(
        a,
        b,
        jnp.zeros((1, 8)),
        jnp.zeros((1, 8)),
        road.ts,
        (forces, road.elevation, road.elevation_rate),
        X_REST,
        held=(False, False, True),  # z0 piecewise linear; its slope held over each interval
    )
    nonlinear = simulate(car, road, X_REST)
    scale = np.max(np.abs(np.asarray(xs)), axis=0)
    gap = np.max(np.abs(np.asarray(nonlinear.states - xs)), axis=0) / scale
    assert bool(ok) and np.all(gap < 1e-2), gap


def kerb_reference(height, ts):
    """The numpy model from rest over the kerb, DOP853 at rtol 1e-10 piece by piece between
    the kerb's corners (where the road is smooth): the states on `ts`."""
    ref = NumpyHalfCar(SLANTED, PARAMS)
    edges = [0.0, KERB_START / SPEED, (KERB_START + KERB_RAMP) / SPEED, ts[-1]]
    rates = [0.0, height * SPEED / KERB_RAMP, 0.0]  # the road's slope on each piece
    x, pieces = np.zeros(8), []
    for t0, t1, rate in zip(edges[:-1], edges[1:], rates):
        sol = scipy.integrate.solve_ivp(
            lambda t, x: ref.rhs(x, np_kerb(t, height), np.array([rate, 0.0])), (t0, t1), x,
            method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True,
        )  # fmt: skip
        inside = (ts >= t0) & ((ts < t1) | (t1 == ts[-1]))
        pieces.append(sol.sol(ts[inside]).T)
        x = sol.y[:, -1]
    return np.concatenate(pieces)


def test_large_kerb_strike_matches_an_independent_scipy_reference():
    height = 0.08
    car = make_car()
    res = simulate(car, kerb_road(height), X_REST)
    assert bool(res.success)
    ref = NumpyHalfCar(SLANTED, PARAMS)
    ts = np.asarray(res.ts)
    expected = kerb_reference(height, ts)
    assert expected.shape == res.states.shape
    scale = np.max(np.abs(expected), axis=0)
    assert np.all(scale > 1e-4)  # the kerb moves every coordinate
    np.testing.assert_allclose(np.asarray(res.states) / scale, expected / scale, atol=1e-8)
    # The arm swings through a large angle: far outside the linear range.
    assert np.max(np.abs(expected[:, 2])) > 0.05
    # Outputs: suspension deflection and dynamic tyre load, from the reference states.
    deflection = np.array(
        [
            np_beta1(expected[:, :4], 1, SLANTED) - ref.beta1_static[0],
            np_beta1(expected[:, :4], -1, SLANTED) - ref.beta1_static[1],
        ]
    ).T
    np.testing.assert_allclose(
        res["suspension_deflection_1"],
        deflection[:, 0],
        atol=1e-8 * np.max(np.abs(deflection[:, 0])),
    )
    z0 = np.stack([np_kerb(t, height) for t in ts])
    # Outputs read the input at the start of each interval: the slope just after the sample.
    z0d = np.diff(z0[:, 0], append=z0[-1, 0]) / (ts[1] - ts[0])
    tyre = PARAMS["k_p1"] * (z0[:, 0] - expected[:, 2]) + PARAMS["b_p1"] * (z0d - expected[:, 6])
    np.testing.assert_allclose(res["tyre_load_1"], tyre, atol=1e-8 * np.max(np.abs(tyre)))
    accel = np.stack(
        [ref.rhs(xk, z, np.array([zd, 0.0]))[4:] for xk, z, zd in zip(expected, z0, z0d)]
    )
    np.testing.assert_allclose(
        res["heave_acceleration"], accel[:, 0], atol=1e-8 * np.max(np.abs(accel[:, 0]))
    )
    # The wheels' accelerations, the reference's z̈_1, z̈_2 (up positive).
    for j in (1, 2):
        wheel = accel[:, 1 + j]
        np.testing.assert_allclose(
            res[f"unsprung_acceleration_{j}"], wheel, atol=1e-8 * np.max(np.abs(wheel))
        )


def test_energy_is_conserved_without_dampers():
    car = make_car(b_1=0.0, b_2=0.0, b_p1=0.0, b_p2=0.0)
    ref = NumpyHalfCar(SLANTED, {**PARAMS, "b_1": 0.0, "b_2": 0.0, "b_p1": 0.0, "b_p2": 0.0})
    x0 = np.array([0.03, 0.04, -0.02, 0.015, 0.0, 0.0, 0.0, 0.0])
    res = simulate(car, cosine_road(0.0), jnp.asarray(x0))
    assert bool(res.success)
    energy = np.array([ref.energy(x) for x in np.asarray(res.states)])
    assert energy[0] > 10.0  # a real oscillation
    np.testing.assert_allclose(energy, energy[0], rtol=1e-8)
    assert np.max(np.abs(np.asarray(res.states[:, 4:]))) > 0.1


def test_gradient_of_rms_heave_acceleration_matches_finite_differences():
    road = kerb_road(0.06)

    def rms_heave(car):
        res = simulate(car, road, X_REST)
        return jnp.sqrt(jnp.mean(res["heave_acceleration"] ** 2))

    car = make_car()
    grads = eqx.filter_jit(eqx.filter_grad(rms_heave))(car)
    # The arm length, and the damper top's lateral position.
    for where, index in ((lambda c: c.geometry.r4, ()), (lambda c: c.L, 0)):

        def shifted(delta):
            return float(rms_heave(eqx.tree_at(where, car, where(car).at[index].add(delta))))

        h = 1e-4
        fd = (shifted(h) - shifted(-h)) / (2 * h)
        assert abs(fd) > 1e-2
        np.testing.assert_allclose(float(where(grads)[index]), fd, rtol=1e-6)


def test_out_of_reach_stroke_reports_failure_and_never_nan():
    car = make_car()
    road = kerb_road(0.5)  # the wheel is driven past the arm's reach
    res = simulate(car, road, X_REST)
    assert not bool(res.success)
    assert not np.any(np.isnan(np.asarray(res.outputs)))
    assert not np.any(np.isnan(np.asarray(res.states)))
    with pytest.raises(Exception, match="out of its arm's reach"):
        simulate_from_rest(car, road).outputs.block_until_ready()


def test_bad_parameters_and_inputs_give_clear_errors():
    with pytest.raises(ValueError, match="m_1 must be positive"):
        make_car(m_1=-1.0)
    with pytest.raises(ValueError, match="b_2 must be non-negative"):
        make_car(b_2=-5.0)
    with pytest.raises(ValueError, match="shape"):
        make_car(dict(L=(0.5, 0.3, 0.1), E=(0.2, 0.0)))
    with pytest.raises(ValueError, match="horizontal"):
        make_car(dict(L=(0.6, 0.0), E=(0.2, 0.0)))  # damper top level with its lower mount
    with pytest.raises(ValueError, match="SwingAxle"):
        NonlinearHalfCar(geometry=(0.25, 0.2, 0.4), **SLANTED, **PARAMS)
    with pytest.raises(ValueError, match="r4"):
        bgjax.SwingAxle(r1=0.25, r2=0.2, r4=-0.4)
    car = make_car()
    ts = jnp.linspace(0.0, 1.0, 11)
    quarter = bgjax.WheelInputs(
        ts, jnp.zeros((11, 1)), jnp.zeros((11, 1)), jnp.zeros(0), wheel_names=("wheel",)
    )
    with pytest.raises(ValueError, match="roll_half_car"):
        simulate_nonlinear(car, quarter)
    with pytest.raises(ValueError, match="forces must have shape"):
        simulate_nonlinear(car, kerb_road(0.05), forces=jnp.zeros((3, 4)))
    with pytest.raises(ValueError, match="initial_state"):
        simulate_nonlinear(car, kerb_road(0.05), initial_state=jnp.zeros(4))
    with pytest.raises(ValueError, match="shape"):
        car.vector_field(0.0, jnp.zeros(8), jnp.zeros(6))
    # A bad value that is only known at run time (traced) raises there, by name.
    bad = eqx.tree_at(lambda c: c.k_1, car, -car.k_1)
    with pytest.raises(Exception, match="k_1 must be positive"):
        simulate(bad, kerb_road(0.05), X_REST).outputs.block_until_ready()


def np_port_jacobian(q, side, geometry):
    """∂[L_y, L_z, E_y, E_z, G_z]/∂q of one side (the chassis points rotate by side·φ)."""
    (L_y, L_z), (E_y, E_z) = geometry["L"], geometry["E"]
    c, s = np.cos(side * q[1]), np.sin(side * q[1])
    jac = np.zeros((5, 4))
    for row, (p_y, p_z) in ((0, (L_y, L_z)), (2, (E_y, E_z))):
        jac[row + 1, 0] = 1.0  # heave lifts both points
        jac[row, 1] = side * (-s * p_y - c * p_z)
        jac[row + 1, 1] = side * (c * p_y - s * p_z)
    jac[4, 2 if side == 1 else 3] = 1.0  # G_z = E_z + z_j
    return jac


def test_spring_rate_rows_are_the_gradient_of_beta1_and_the_kinematic_matrix_row():
    car = make_car()
    rng = np.random.default_rng(3)
    # Large strokes: arms up to ~50° from horizontal, body heave and roll.
    qs = rng.uniform(-1.0, 1.0, size=(40, 4)) * np.array([0.05, 0.08, 0.3, 0.3])
    for q in qs:
        beta1, rows = car.spring_rate_rows(jnp.asarray(q))
        for j, side in enumerate((1, -1)):
            want_beta1, want_row = np_beta1_and_gradient(q, side, SLANTED)
            np.testing.assert_allclose(float(beta1[j]), want_beta1, rtol=1e-13)
            np.testing.assert_allclose(rows[j], want_row, rtol=1e-11, atol=1e-13)
            # The β̇1 row of A_m (loop elimination) at the pose, times the chassis Jacobian.
            a_m = car.geometry.kinematic_matrix(car.pose(jnp.asarray(q), side))
            row = np.asarray(a_m)[2] @ np_port_jacobian(q, side, SLANTED)
            np.testing.assert_allclose(rows[j], row, rtol=1e-10, atol=1e-12)


def test_kerb_strike_at_a_loose_tolerance_stays_within_it():
    # The kerb's corners must be jump times of the step-size controller; stepping over them
    # (or switching the road's slope just before one) costs accuracy at a loose tolerance.
    height = 0.08
    car = make_car()
    res = simulate_nonlinear(car, kerb_road(height), initial_state=X_REST, rtol=1e-6,
                             atol=1e-8, throw=False)  # fmt: skip
    assert bool(res.success)
    expected = kerb_reference(height, np.asarray(res.ts))
    scale = np.max(np.abs(expected), axis=0)
    error = np.max(np.abs(np.asarray(res.states) - expected), axis=0) / scale
    assert np.all(error < 1e-6), error  # the requested rtol


def test_forward_mode_derivative_matches_finite_differences():
    road = kerb_road(0.06)
    car = make_car()

    def rms_heave(r4):
        # Forward mode through diffrax, as bgjax.fit takes it (checks=False, its route).
        c = eqx.tree_at(lambda c: c.geometry.r4, car, r4)
        res = simulate_nonlinear(
            c,
            road,
            initial_state=X_REST,
            rtol=1e-10,
            atol=1e-12,
            adjoint=diffrax.ForwardMode(),
            throw=False,
            checks=False,
        )
        return jnp.sqrt(jnp.mean(res["heave_acceleration"] ** 2))

    r4 = car.geometry.r4
    _, tangent = eqx.filter_jit(lambda r: jax.jvp(rms_heave, (r,), (jnp.ones_like(r),)))(r4)
    h = 1e-4
    fd = (float(rms_heave(r4 + h)) - float(rms_heave(r4 - h))) / (2 * h)
    assert abs(fd) > 1e-2
    np.testing.assert_allclose(float(tangent), fd, rtol=1e-6)


def test_the_default_solver_is_diffrax_tsit5_with_its_stages_written_out():
    # The default solver unrolls Tsit5's stages for speed; it must be the same method: the
    # same steps and, to rounding, the same states as diffrax's own Tsit5.
    import diffrax

    car, road = make_car(), kerb_road(0.08)
    options = dict(initial_state=X_REST, rtol=1e-7, atol=1e-9)
    ours = simulate_nonlinear(car, road, **options)
    theirs = simulate_nonlinear(car, road, solver=diffrax.Tsit5(), **options)
    scale = np.max(np.abs(np.asarray(theirs.states)), axis=0)
    error = np.max(np.abs(np.asarray(ours.states) - np.asarray(theirs.states)), axis=0) / scale
    assert np.all(error < 1e-10), error
