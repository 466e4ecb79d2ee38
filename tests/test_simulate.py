"""Ride simulation: the exact first-order-hold path against scipy's DOP853 on the same input,
diffrax against the exact path, steady-state response against the transfer function, failure
reporting under vmap, gradients against finite differences and no recompiles."""

import diffrax
import equinox as eqx
import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
from helpers import QUARTER_CAR as QC

import bgjax
from bgjax._roads import RoadProfile, cosine_bump, wheel_inputs
from bgjax._simulate import simulate


def qc_matrices(p):
    """The quarter car written out by hand: x = [z_s, z_u, ż_s, ż_u], u = [z0, ż0]."""
    ms, mu, ks, bs, kt, bt = (p[k] for k in ("m_s", "m_u", "k_s", "b_s", "k_t", "b_t"))
    A = np.array([
        [0, 0, 1, 0],
        [0, 0, 0, 1],
        [-ks / ms, ks / ms, -bs / ms, bs / ms],
        [ks / mu, -(ks + kt) / mu, bs / mu, -(bs + bt) / mu],
    ])  # fmt: skip
    B = np.array([[0, 0], [0, 0], [0, 0], [kt / mu, bt / mu]])
    return A, B


def random_road(n=201, dt=0.005, seed=0):
    rng = np.random.default_rng(seed)
    z = np.cumsum(rng.normal(scale=2e-3, size=n))
    z -= z[0]
    speed = 10.0
    road = RoadProfile(0.0, speed * dt, z)
    return wheel_inputs(road, speed, layout="quarter_car"), z, dt


def scipy_reference(p, z, dt):
    """DOP853 at rtol 1e-12 over each interval of the piecewise-linear road, in plain numpy."""
    A, B = qc_matrices(p)
    x = np.zeros(4)
    xs = [x]
    for k in range(len(z) - 1):
        slope = (z[k + 1] - z[k]) / dt

        def f(t, x, k=k, slope=slope):
            return A @ x + B @ np.array([z[k] + slope * (t - k * dt), slope])

        sol = scipy.integrate.solve_ivp(
            f, (k * dt, (k + 1) * dt), x, method="DOP853", rtol=1e-12, atol=1e-15
        )
        x = sol.y[:, -1]
        xs.append(x)
    return np.array(xs)


def test_exact_path_matches_an_independent_dop853_solution():
    road, z, dt = random_road()
    res = simulate(bgjax.QuarterCar(**QC), road)
    ref = scipy_reference(QC, z, dt)
    scale = np.max(np.abs(ref), axis=0)
    np.testing.assert_allclose(res.states, ref, rtol=0, atol=1e-9 * scale.max())
    assert np.max(np.abs(res.states - ref) / scale) < 1e-8
    # Named outputs: suspension deflection z_u − z_s and the dynamic tyre load.
    np.testing.assert_allclose(res["suspension_deflection"], ref[:, 1] - ref[:, 0], atol=1e-12)
    load = QC["k_t"] * (z - ref[:, 1]) + QC["b_t"] * (
        np.asarray(road.elevation_rate[:, 0]) - ref[:, 3]
    )
    np.testing.assert_allclose(res["tyre_load"], load, rtol=1e-7, atol=1e-6)
    assert bool(res.success)


def test_diffrax_path_agrees_with_the_exact_path():
    road, _, _ = random_road(n=101)
    car = bgjax.QuarterCar(**QC)
    exact = simulate(car, road, method="exact")
    adaptive = simulate(
        car, road, method="diffrax", solver=diffrax.Dopri8(), rtol=1e-11, atol=1e-13
    )
    scale = np.max(np.abs(exact.outputs), axis=0)
    assert np.max(np.abs(adaptive.outputs - exact.outputs) / scale) < 1e-8
    assoc = simulate(car, road, scan="associative")
    np.testing.assert_allclose(assoc.states, exact.states, rtol=1e-10, atol=1e-14)


def test_steady_state_sine_response_matches_the_transfer_function():
    f_hz, amp, speed, dt = 1.5, 0.01, 10.0, 0.002
    t = np.arange(0.0, 12.0, dt)
    z = amp * np.sin(2 * np.pi * f_hz * t)
    road = wheel_inputs(RoadProfile(0.0, speed * dt, z), speed, layout="quarter_car")
    res = simulate(bgjax.QuarterCar(**QC), road)
    A, B = qc_matrices(QC)
    w = 2 * np.pi * f_hz
    H = np.linalg.solve(1j * w * np.eye(4) - A, B @ np.array([1.0, 1j * w]))
    tail = t > 8.0  # transients have died out (slowest decay ~0.5 s)
    zs = np.asarray(res.states[:, 0])
    fitted = np.linalg.lstsq(
        np.stack([np.sin(w * t[tail]), np.cos(w * t[tail])], 1), zs[tail], rcond=None
    )[0]
    np.testing.assert_allclose(np.hypot(*fitted), amp * abs(H[0]), rtol=2e-4)


def test_failures_are_reported_per_member_under_vmap():
    road, _, _ = random_road(n=101)

    def run(k_t):
        car = bgjax.QuarterCar(**dict(QC, k_t=k_t))
        return simulate(car, road, method="diffrax", max_steps=2000, throw=False).success

    ok = jax.jit(jax.vmap(run))(jnp.array([1.8e5, 1.8e12, 2.0e5]))  # the middle one is stiff
    np.testing.assert_array_equal(ok, [True, False, True])
    with pytest.raises(eqx.EquinoxRuntimeError, match="simulation failed"):
        simulate(bgjax.QuarterCar(**dict(QC, k_t=1.8e12)), road, method="diffrax", max_steps=2000)


def test_road_and_model_must_match():
    road, _, _ = random_road(n=11)
    two = wheel_inputs(RoadProfile(0.0, 0.05, np.zeros((11, 2))), 10.0, layout="roll_half_car")
    with pytest.raises(ValueError, match="road inputs"):
        simulate(bgjax.QuarterCar(**QC), two)
    with pytest.raises(ValueError, match="forces must have shape"):
        simulate(bgjax.QuarterCar(**QC), road, forces=np.zeros((3, 2)))


def test_gradient_through_the_simulation_matches_finite_differences():
    road = wheel_inputs(
        cosine_bump(0.05, 2.0, start=1.0, road_length=12.0, spacing=0.02),
        10.0,
        layout="quarter_car",
    )

    def rms_acc(b_s, method):
        car = bgjax.QuarterCar(**dict(QC, b_s=b_s))
        y = simulate(car, road, method=method, rtol=1e-10, atol=1e-12)["sprung_acceleration"]
        return jnp.sqrt(jnp.mean(y**2))

    for method in ("exact", "diffrax"):
        g = jax.jit(jax.grad(rms_acc), static_argnums=1)(1500.0, method)
        h = 1e-2
        fd = (rms_acc(1500.0 + h, method) - rms_acc(1500.0 - h, method)) / (2 * h)
        np.testing.assert_allclose(g, fd, rtol=1e-5)


def test_repeated_calls_do_not_recompile():
    road, _, _ = random_road(n=51)

    @eqx.filter_jit
    @eqx.debug.assert_max_traces(max_traces=1)
    def run(car, road):
        return simulate(car, road).outputs

    run(bgjax.QuarterCar(**QC), road)
    run(bgjax.QuarterCar(**dict(QC, k_s=25000.0)), random_road(n=51, seed=1)[0])


def test_output_selection():
    road, _, _ = random_road(n=51)
    car = bgjax.QuarterCar(**QC)
    full = simulate(car, road)
    some = simulate(car, road, outputs=["tyre_load"])
    assert some.output_names == ("tyre_load",)
    # The same channel, but from a step matrix with fewer output rows: XLA may vectorise and
    # fuse the products differently (it does here at its default optimisation level, above the
    # suite's level 0), so the last bits can differ. Equal to a few ulps of the channel's scale.
    tyre_load = np.asarray(full["tyre_load"])
    np.testing.assert_allclose(
        some["tyre_load"], tyre_load, rtol=1e-13, atol=1e-13 * np.max(np.abs(tyre_load))
    )
    with pytest.raises(ValueError, match="unknown output channels"):
        simulate(car, road, outputs=["roll_rate"])


def _central_differences(f, p, rel=1e-6):
    """Central differences of a scalar f over each entry of the parameter vector p."""
    g = np.zeros_like(p)
    for i in range(p.size):
        h = rel * abs(p[i])
        up, down = p.copy(), p.copy()
        up[i] += h
        down[i] -= h
        g[i] = (f(up) - f(down)) / (2 * h)
    return g


@pytest.mark.parametrize("checkpoint_segment", [None, 37])
def test_gradient_with_respect_to_every_parameter_matches_finite_differences(
    checkpoint_segment,
):
    """Every array field of the seed's half car (masses, inertia, stiffnesses, dampings, the
    spring angle and the lever arms), through the exact path, optionally checkpointed."""
    base = bgjax.example_half_car()
    params, static = eqx.partition(base, eqx.is_inexact_array)
    p0, unravel = jax.flatten_util.ravel_pytree(params)
    assert p0.size == len(jax.tree.leaves(params)) >= 15
    road = bgjax.wheel_inputs(
        bgjax.iso8608_profile(jax.random.key(3), length=30.0, spacing=0.05, road_class="C",
                              tracks=bgjax.IndependentTracks()),
        10.0, layout="roll_half_car",
    )  # fmt: skip

    def loss(p):
        car = eqx.combine(unravel(p), static)
        ride = simulate(car, road, checkpoint_segment=checkpoint_segment)
        return jnp.mean(ride.outputs**2)

    grad = np.asarray(jax.jit(jax.grad(loss))(p0))
    fd = _central_differences(jax.jit(loss), np.asarray(p0))
    scale = np.abs(np.asarray(p0))
    np.testing.assert_allclose(grad * scale, fd * scale, rtol=1e-5,
                               atol=1e-7 * np.max(np.abs(fd * scale)))  # fmt: skip


def test_checkpointing_gives_the_same_gradient_and_rejects_bad_segments():
    road = wheel_inputs(
        cosine_bump(0.05, 2.0, start=1.0, road_length=6.0, spacing=0.02), 10.0, layout="quarter_car"
    )

    @jax.jit
    def gradients(k_s):
        def loss(k_s, segment):
            car = bgjax.QuarterCar(**dict(QC, k_s=k_s))
            y = simulate(car, road, checkpoint_segment=segment)["sprung_acceleration"]
            return jnp.sum(y**2)

        return [jax.grad(loss)(k_s, segment) for segment in (None, 1, 47, 10_000)]

    plain, *checkpointed = gradients(20000.0)
    for g in checkpointed:
        np.testing.assert_allclose(g, plain, rtol=1e-12)
    with pytest.raises(ValueError, match="checkpoint_segment must be a positive"):
        simulate(bgjax.QuarterCar(**QC), road, checkpoint_segment=0)
    with pytest.raises(ValueError, match="exact path only"):
        simulate(bgjax.QuarterCar(**QC), road, method="diffrax", checkpoint_segment=10)


def test_forward_and_reverse_derivatives_of_the_exact_path_agree_with_differences():
    # The exact recursion has its own derivative rule (forcing out of the loop); forward mode
    # (what fit uses) and reverse mode must both be the derivative of the outputs.
    road, _, _ = random_road()
    car = bgjax.QuarterCar(**QC)
    params = jnp.array([QC["k_s"], QC["b_s"], QC["k_t"]])

    def outputs(p):
        vehicle = eqx.tree_at(lambda c: (c.k_s, c.b_s, c.k_t), car, (p[0], p[1], p[2]))
        return simulate(vehicle, road).outputs

    jac_forward = np.asarray(jax.jit(jax.jacfwd(outputs))(params))
    # Reverse mode: one vector-Jacobian product, checked by <v, J e_i> = (Jᵀ v)_i.
    v = jax.random.normal(jax.random.key(3), jac_forward.shape[:-1])
    _, pullback = jax.vjp(outputs, params)
    (vjp,) = pullback(v)
    h = 1e-5 * np.asarray(params)
    for i in range(3):
        step = jnp.zeros(3).at[i].set(h[i])
        fd = (np.asarray(outputs(params + step)) - np.asarray(outputs(params - step))) / (2 * h[i])
        scale = np.max(np.abs(fd))
        assert scale > 0
        np.testing.assert_allclose(jac_forward[..., i], fd, rtol=0, atol=1e-6 * scale)
    expected = np.tensordot(np.asarray(v), jac_forward, axes=v.ndim)
    np.testing.assert_allclose(np.asarray(vjp), expected, rtol=1e-10)


def test_the_input_just_before_a_sample_belongs_to_the_interval_that_holds_it():
    # The solver steps to just before each jump time; there the input must still be the
    # interval's own affine piece, also where the input jumps (u_end[k] != u_start[k+1]).
    from bgjax._simulate._lti import piecewise_linear_input

    rng = np.random.default_rng(4)
    ts = np.arange(0.0, 2.0 + 1e-12, 0.01)
    u_start, u_end = rng.normal(size=(2, ts.size, 2))
    u_of_t = jax.jit(jax.vmap(piecewise_linear_input(jnp.asarray(ts), jnp.asarray(u_start),
                                                     jnp.asarray(u_end))))  # fmt: skip
    k = np.arange(ts.size - 1)
    before = np.nextafter(ts[1:], -np.inf)
    assert np.sum(np.floor((before - ts[0]) / (ts[1] - ts[0])) > k) > 10  # rounding bites
    slope = (u_end[:-1] - u_start[:-1]) / (ts[1] - ts[0])
    expected = u_start[:-1] + slope * (before - ts[k])[:, None]
    np.testing.assert_allclose(u_of_t(jnp.asarray(before)), expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(u_of_t(jnp.asarray(ts[:-1])), u_start[:-1], rtol=0, atol=0)


def _assert_equal_to_rounding(actual, expected):
    """Each channel equal to rounding on its own scale: the shared recursion sums in another
    order, so values that pass through zero differ by far more than their own magnitude's
    rounding."""
    actual, expected = np.asarray(actual), np.asarray(expected)
    scale = np.abs(expected).max(axis=0)
    assert np.all(np.abs(actual - expected).max(axis=0) <= 1e-13 * scale), (
        np.abs(actual - expected).max(axis=0) / scale
    )


def test_one_car_on_many_records_runs_one_shared_recursion_and_agrees_member_by_member():
    """One car over a batch of records: the recursion of the shared system (inputs' share and
    outputs as whole-block products) where the members' systems are one, whether the time
    grid is shared or carried by each record; records of different time steps fall back to a
    system per member. Each member, states, outputs and derivative, equals its own run."""
    from bgjax._simulate import _lti

    n = 4 * 250 + 117
    car = bgjax.QuarterCar(**QC)
    roads = [random_road(n=n, seed=s)[0] for s in range(3)]
    other_step = random_road(n=n, dt=0.004, seed=3)[0]

    def run(road):
        out = simulate(car, road)
        return out.states, out.outputs

    def slope(road):  # the car's stiffness' tangent, shared by the members
        def of(k):
            return simulate(bgjax.QuarterCar(**dict(QC, k_s=k)), road).outputs

        return jax.jvp(of, (jnp.asarray(QC["k_s"]),), (jnp.asarray(1.0),))[1]

    calls = []
    shared = _lti._shared_system_recursion

    def counted(*args):
        calls.append(args[1][0].shape[0])  # the members of the first input part
        return shared(*args)

    for members in (roads, roads[:2] + [other_step]):
        batch = jax.tree.map(lambda *x: jnp.stack(x), *members)
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(_lti, "_shared_system_recursion", counted)
            states, outputs = jax.jit(jax.vmap(run))(batch)
            slopes = jax.jit(jax.vmap(slope))(batch)
            elevation_only = jax.jit(jax.vmap(lambda z: run(eqx.tree_at(
                lambda r: r.elevation, roads[0], z))[1]))(batch.elevation)  # fmt: skip
        for i, road in enumerate(members):
            x, y = run(road)
            _assert_equal_to_rounding(states[i], x)
            _assert_equal_to_rounding(outputs[i], y)
            _assert_equal_to_rounding(slopes[i], slope(road))
        for i in range(2):
            road = eqx.tree_at(lambda r: r.elevation, roads[0], members[i].elevation)
            _assert_equal_to_rounding(elevation_only[i], run(road)[1])
    # Traced for the batch (JAX may keep a batched trace for the second batch's shapes).
    assert calls and set(calls) == {3}


def test_the_shared_recursion_reads_its_inputs_block_by_block_as_a_plain_loop_would():
    """The batch's shared recursion assembles each block's input rows from the parts (each
    part at sample k, then the piecewise-linear ones at k + 1, the last sample repeated) in
    cache; against a plain numpy loop over the stacked rows, for records shorter than a
    block, ending one sample after a block, on a block boundary, and in between."""
    from bgjax._simulate import _lti

    rng = np.random.default_rng(7)
    n_x, n_y, widths, next_parts = 3, 2, (2, 1, 2), (0, 2)
    n_w = sum(widths) + sum(widths[j] for j in next_parts)
    phi = 0.9 * np.linalg.qr(rng.normal(size=(n_x, n_x)))[0]  # stable: |eigenvalues| 0.9
    step_matrix = np.block([[phi, rng.normal(size=(n_x, n_w))],
                            [rng.normal(size=(n_y, n_x + n_w))]])  # fmt: skip
    batch = 3
    block = max(16, min(_lti._BLOCK, _lti._SHARED_BLOCK_ELEMENTS // batch))
    for n_times in (40, block + 1, 2 * block, 2 * block + 1, 3 * block + 17):
        parts = [rng.normal(size=(batch, n_times, w)) for w in widths]
        x0 = rng.normal(size=(batch, n_x))
        xs, ys, x_end = _lti._shared_system_recursion(
            jnp.asarray(step_matrix), tuple(map(jnp.asarray, parts)), jnp.asarray(x0), 1,
            next_parts,
        )  # fmt: skip
        for b in range(batch):
            after = [np.concatenate([parts[j][b, 1:], parts[j][b, -1:]]) for j in next_parts]
            rows = np.concatenate([p[b] for p in parts] + after, axis=1)
            x, x_ref, y_ref = x0[b], [], []
            for w in rows:
                r = step_matrix @ np.concatenate([x, w])
                x_ref.append(x)
                y_ref.append(r[n_x:])
                x = r[:n_x]
            np.testing.assert_allclose(xs[b], np.array(x_ref), rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(ys[b], np.array(y_ref), rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(x_end[b], x, rtol=1e-12, atol=1e-12)


def test_one_car_on_many_roads_with_shared_forces_agrees_member_by_member():
    """Forces shared by the members (unbatched) beside batched roads: the shared recursion
    takes the forces as a part of every member."""
    n = 2 * 250 + 3
    car = bgjax.QuarterCar(**QC)
    roads = [random_road(n=n, seed=s)[0] for s in range(2)]
    forces = np.random.default_rng(1).normal(scale=50.0, size=(n, 2))

    def run(road):
        return simulate(car, road, forces=forces).outputs

    batch = jax.tree.map(lambda *x: jnp.stack(x), *roads)
    outputs = jax.jit(jax.vmap(run))(batch)
    for i, road in enumerate(roads):
        _assert_equal_to_rounding(outputs[i], run(road))


def test_vmap_scans_in_blocks_and_agrees_with_one_member_at_a_time():
    """Under `vmap` the exact recursion runs in blocks written in place (several blocks and
    a remainder here); each member, and its derivative, equals the unbatched run's."""
    n = 4 * 250 + 117
    roads = [random_road(n=n, seed=s)[0] for s in range(3)]
    batch = jax.tree.map(lambda *x: jnp.stack(x), *roads)
    k_s = jnp.array([1.5e4, 2.0e4, 2.6e4])

    def run(k, road):
        car = bgjax.QuarterCar(**dict(QC, k_s=k))
        return simulate(car, road).outputs

    def slope(k, road):  # forward mode through the recursion's own derivative rule
        return jax.jvp(lambda q: run(q, road), (k,), (jnp.ones_like(k),))[1]

    batched = jax.jit(jax.vmap(run))(k_s, batch)
    batched_slope = jax.jit(jax.vmap(slope))(k_s, batch)
    for i, road in enumerate(roads):
        np.testing.assert_allclose(batched[i], run(k_s[i], road), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(batched_slope[i], slope(k_s[i], road), rtol=1e-10,
                                   atol=1e-18)  # fmt: skip
    assert batched.shape == (3, n, batched.shape[-1])
