"""Kinematic curves of the swing axle and the double wishbone against numpy constructions.

The references are written here in plain numpy/scipy, independent of the code under test:
poses by trigonometry (swing axle) and `scipy.optimize.root` on the 4-bar closure (double
wishbone); the rates by central differences of those positions; the contact patch by moving
the design pose's patch with the carrier as a rigid body; the instant centre by intersecting
the link lines; the roll centre by the graphical construction (the line from the patch
through the instant centre, followed to the centre plane). Gradients against central
differences. Few compilations: one eager and one traced function per mechanism, reused.
"""

import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

from bgjax._kinematics import DoubleWishbone, SwingAxle, kinematic_curves

# Geometries [m, rad]; y = 0 is the vehicle's centre plane, so the pivots sit off it.
SA = dict(r1=0.25, r2=0.2, r4=0.4)
SA_POINTS = dict(L=np.array([0.5, 0.45]), E=np.array([0.3, 0.0]))
DW = dict(r1=0.25, r2=0.2, r4=0.4, r5=0.3, r7=0.1, r8=0.304, rho4=-1.736)
DW_POINTS = dict(J=np.array([0.42, 0.30]), L=np.array([0.55, 0.45]), E=np.array([0.3, 0.0]))
# A parallelogram: upper arm as long as the lower and parallel to it, the kingpin upright.
PARALLELOGRAM = dict(r1=0.25, r2=0.2, r4=0.4, r5=0.4, r7=0.1, r8=0.3, rho4=-1.2)
PARALLELOGRAM_POINTS = dict(J=np.array([0.3, 0.3]), L=np.array([0.55, 0.45]),
                            E=np.array([0.3, 0.0]))  # fmt: skip
WHEEL_RADIUS = 0.3
SPRING_RATE = 3e4
TRAVEL = np.linspace(-0.15, 0.15, 13)  # includes the design height 0
NAMES = ("damper_length", "motion_ratio", "camber", "camber_gain", "track_change",
         "instant_centre_y", "instant_centre_z", "roll_centre_height")  # fmt: skip


def unit(t):
    return np.array([np.cos(t), np.sin(t)])


# ------------------------------------------------------------------------------------------
# Independent numpy poses: the wheel point W, the carrier's angle, the damper length and the
# link lines (a point and a second point on each arm).


def np_swing_axle_pose(g, points, t):
    L, E = points["L"], points["E"]
    b5 = np.arcsin((t - E[1]) / g["r4"])
    G, D = E + g["r4"] * unit(b5), E + g["r1"] * unit(b5)
    return dict(W=G, carrier=b5, damper=np.linalg.norm(D - L), lower=(E, G), upper=None)


def np_double_wishbone_pose(g, points, t, guess=(0.0, 0.0, np.pi / 2)):
    J, L, E = points["J"], points["L"], points["E"]

    def closure(a):
        b5, b7, b8 = a
        G = E + g["r4"] * unit(b5)
        loop = G + g["r8"] * unit(b8) - J - g["r5"] * unit(b7)
        return [loop[0], loop[1], G[1] + g["r7"] * np.sin(b8 + g["rho4"]) - t]

    b5, b7, b8 = scipy.optimize.root(closure, guess, method="hybr", tol=1e-14).x
    assert np.max(np.abs(closure((b5, b7, b8)))) < 1e-12
    G, D = E + g["r4"] * unit(b5), E + g["r1"] * unit(b5)
    R, B = G + g["r7"] * unit(b8 + g["rho4"]), J + g["r5"] * unit(b7)
    return dict(W=R, carrier=b8, damper=np.linalg.norm(D - L), lower=(E, G), upper=(J, B),
                angles=(b5, b7, b8))  # fmt: skip


def rotation(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def np_curves(pose_at, travel, *, wheel_radius, design=0.0, h=1e-6):
    """The curves by construction, point by point."""
    d = pose_at(design)
    patch_design = d["W"] - np.array([0.0, wheel_radius])  # wheel plane vertical at design
    rows = {name: [] for name in NAMES + ("at_infinity",)}
    for t in travel:
        p, plus, minus = pose_at(t), pose_at(t + h), pose_at(t - h)
        turn = p["carrier"] - d["carrier"]
        # The patch is a point of the carrier: the design patch moved by the carrier's motion.
        patch = p["W"] + rotation(turn) @ (patch_design - d["W"])
        (E, G) = p["lower"]
        if p["upper"] is None:  # the swing arm turns about its pivot
            centre, direction = E, E - patch
        else:  # E + s (G − E) = J + q (B − J)
            J, B = p["upper"]
            a = np.column_stack([G - E, -(B - J)])
            parallel = abs(np.linalg.det(a)) < 1e-9 * np.linalg.norm(G - E) * np.linalg.norm(B - J)
            if parallel:
                centre, direction = None, G - E
            else:
                s = np.linalg.solve(a, J - E)[0]
                centre = E + s * (G - E)
                direction = centre - patch
        # Graphical roll centre: follow the line from the patch to the centre plane y = 0.
        lam = -patch[0] / direction[0]
        roll_centre = patch + lam * direction
        rows["damper_length"].append(p["damper"])
        rows["motion_ratio"].append((plus["damper"] - minus["damper"]) / (2 * h))
        rows["camber"].append(-turn)
        rows["camber_gain"].append(-(plus["carrier"] - minus["carrier"]) / (2 * h))
        rows["track_change"].append(patch[0] - patch_design[0])
        rows["instant_centre_y"].append(np.nan if centre is None else centre[0])
        rows["instant_centre_z"].append(np.nan if centre is None else centre[1])
        rows["at_infinity"].append(centre is None)
        rows["roll_centre_height"].append(roll_centre[1] - patch[1])
    return {k: np.array(v) for k, v in rows.items()}


def sa_pose_at(g=SA, points=SA_POINTS):
    return lambda t: np_swing_axle_pose(g, points, t)


def dw_pose_at(g, points):
    guess = np_double_wishbone_pose(g, points, 0.0)["angles"]
    return lambda t: np_double_wishbone_pose(g, points, t, guess)


# ------------------------------------------------------------------------------------------
# The code under test, computed once per mechanism


@pytest.fixture(scope="module")
def swing_axle_curves():
    return kinematic_curves(SwingAxle(**SA), travel=TRAVEL, **SA_POINTS,
                            wheel_radius=WHEEL_RADIUS, spring_rate=SPRING_RATE)  # fmt: skip


@pytest.fixture(scope="module")
def double_wishbone_curves():
    return kinematic_curves(DoubleWishbone(**DW), travel=TRAVEL, **DW_POINTS,
                            wheel_radius=WHEEL_RADIUS)  # fmt: skip


def _assert_curves_match(ds, ref, *, rate_atol):
    for name in NAMES:
        got = ds[name].values
        atol = rate_atol if name in ("motion_ratio", "camber_gain") else 1e-10
        np.testing.assert_allclose(got, ref[name], rtol=1e-7, atol=atol, err_msg=name)
    np.testing.assert_array_equal(ds["instant_centre_at_infinity"].values, ref["at_infinity"])


def test_swing_axle_curves_match_the_numpy_construction(swing_axle_curves):
    ds = swing_axle_curves
    ref = np_curves(sa_pose_at(), TRAVEL, wheel_radius=WHEEL_RADIUS)
    _assert_curves_match(ds, ref, rate_atol=1e-8)
    # The swing arm turns about its pivot, so the instant centre is E at every point.
    np.testing.assert_allclose(ds["instant_centre_y"], SA_POINTS["E"][0], rtol=1e-15)
    np.testing.assert_allclose(ds["instant_centre_z"], SA_POINTS["E"][1], atol=1e-15)
    # Wheel rate: k · motion ratio², from the differenced motion ratio.
    np.testing.assert_allclose(ds["wheel_rate"], SPRING_RATE * ref["motion_ratio"] ** 2,
                               rtol=1e-7)  # fmt: skip
    # ... and from energy: an unloaded spring at the design point stores ½ k (Δl)², whose
    # second derivative in the travel is the wheel rate there.
    h, length = 1e-4, lambda t: np_swing_axle_pose(SA, SA_POINTS, t)["damper"]
    energy = [0.5 * SPRING_RATE * (length(t) - length(0.0)) ** 2 for t in (-h, 0.0, h)]
    design = int(np.flatnonzero(TRAVEL == 0.0)[0])
    second_difference = (energy[0] - 2 * energy[1] + energy[2]) / h**2
    np.testing.assert_allclose(ds["wheel_rate"][design], second_difference, rtol=1e-6)
    # Signs: the damper shortens in bump; the swing arm tips the wheel's top inboard in bump
    # (SAE camber negative), the top of the wheel W + rot(−camber)(0, 1) moves to −y.
    assert np.all(ds["motion_ratio"] < 0)
    bump = TRAVEL > 0
    assert np.all(ds["camber"].values[bump] < 0) and np.all(ds["camber"].values[~bump] >= 0)
    tops = [rotation(-c) @ np.array([0.0, 1.0]) for c in ds["camber"].values]
    assert all(np.sign(top[0]) == np.sign(c) for top, c in zip(tops, ds["camber"].values) if c)
    assert ds["camber"].values[design] == 0.0 and ds["track_change"].values[design] == 0.0


def test_double_wishbone_curves_match_the_numpy_construction(double_wishbone_curves):
    ds = double_wishbone_curves
    pose_at = dw_pose_at(DW, DW_POINTS)
    ref = np_curves(pose_at, TRAVEL, wheel_radius=WHEEL_RADIUS, h=1e-5)
    _assert_curves_match(ds, ref, rate_atol=1e-7)
    assert "wheel_rate" not in ds
    # The instant centre is where the wheel point's velocity has no component along W − IC:
    # a second, velocity-based construction of it.
    for i in range(0, len(TRAVEL), 3):
        t, h = TRAVEL[i], 1e-5
        velocity = (pose_at(t + h)["W"] - pose_at(t - h)["W"]) / (2 * h)
        arm = pose_at(t)["W"] - np.array([ds["instant_centre_y"][i], ds["instant_centre_z"][i]])
        assert abs(velocity @ arm) < 1e-7 * np.linalg.norm(velocity) * np.linalg.norm(arm)


def test_parallel_arms_flag_the_instant_centre_and_keep_the_roll_centre():
    ds = kinematic_curves(DoubleWishbone(**PARALLELOGRAM), travel=TRAVEL,
                          **PARALLELOGRAM_POINTS, wheel_radius=WHEEL_RADIUS)  # fmt: skip
    assert bool(ds["instant_centre_at_infinity"].all())
    assert np.all(np.isnan(ds["instant_centre_y"])) and np.all(np.isnan(ds["instant_centre_z"]))
    ref = np_curves(dw_pose_at(PARALLELOGRAM, PARALLELOGRAM_POINTS), TRAVEL,
                    wheel_radius=WHEEL_RADIUS, h=1e-5)  # fmt: skip
    assert ref["at_infinity"].all()
    # The kingpin translates: no camber; the roll centre follows the arms' direction.
    np.testing.assert_allclose(ds["camber"], 0.0, atol=1e-12)
    np.testing.assert_allclose(ds["roll_centre_height"], ref["roll_centre_height"], rtol=1e-8,
                               atol=1e-10)  # fmt: skip
    assert np.all(np.isfinite(ds["roll_centre_height"]))


def test_dataset_layout_and_units(swing_axle_curves, monkeypatch):
    ds = swing_axle_curves
    assert ds.sizes == {"travel": len(TRAVEL)}
    np.testing.assert_array_equal(ds["travel"], TRAVEL)
    assert set(ds.data_vars) == {*NAMES, "instant_centre_at_infinity", "wheel_rate"}
    units = {name: ds[name].attrs["units"] for name in ds.data_vars}
    assert units["camber"] == "rad" and units["camber_gain"] == "rad/m"
    assert units["motion_ratio"] == "m/m" and units["wheel_rate"] == "N/m"
    assert ds["travel"].attrs["units"] == "m" and "G_z" in ds["travel"].attrs["long_name"]
    assert ds.attrs["mechanism"] == "SwingAxle" and ds.attrs["design_travel"] == 0.0
    # Without xarray: a clear error for the dataset, the dict still works.
    monkeypatch.setitem(sys.modules, "xarray", None)
    args = dict(travel=TRAVEL, **SA_POINTS, wheel_radius=WHEEL_RADIUS, spring_rate=SPRING_RATE)
    with pytest.raises(ImportError, match="needs xarray.*as_dataset=False"):
        kinematic_curves(SwingAxle(**SA), **args)
    out = kinematic_curves(SwingAxle(**SA), **args, as_dataset=False)
    assert isinstance(out["camber"], jax.Array) and bool(out["valid"].all())
    np.testing.assert_array_equal(out["camber"], ds["camber"])


def test_new_geometry_values_reuse_the_compiled_curves(swing_axle_curves):
    from bgjax._kinematics._curves import _compiled_curves

    before = _compiled_curves._cache_size()
    g = dict(SA, r4=0.42)
    ds = kinematic_curves(SwingAxle(**g), travel=TRAVEL + 0.01, L=SA_POINTS["L"] + 0.01,
                          E=SA_POINTS["E"], wheel_radius=0.31, spring_rate=2e4)  # fmt: skip
    assert _compiled_curves._cache_size() == before
    points = dict(SA_POINTS, L=SA_POINTS["L"] + 0.01)
    ref = np_curves(sa_pose_at(g, points), TRAVEL + 0.01, wheel_radius=0.31)
    np.testing.assert_allclose(ds["camber_gain"], ref["camber_gain"], rtol=1e-7, atol=1e-8)


def test_vmap_over_geometries():
    arms = np.array([0.38, 0.4, 0.43])

    @jax.jit
    @jax.vmap
    def gains(r4):
        out = kinematic_curves(SwingAxle(SA["r1"], SA["r2"], r4), travel=TRAVEL, **SA_POINTS,
                               wheel_radius=WHEEL_RADIUS, as_dataset=False)  # fmt: skip
        return out["camber_gain"], out["roll_centre_height"]

    camber_gain, roll_centre = gains(arms)
    for k, r4 in enumerate(arms):
        ref = np_curves(sa_pose_at(dict(SA, r4=r4)), TRAVEL, wheel_radius=WHEEL_RADIUS)
        np.testing.assert_allclose(camber_gain[k], ref["camber_gain"], rtol=1e-7, atol=1e-8)
        np.testing.assert_allclose(roll_centre[k], ref["roll_centre_height"], rtol=1e-9)


# ------------------------------------------------------------------------------------------
# Traced: gradients, the validity mask, unreachable points as NaN


def _traced(build, weights):
    """`(params, travel, design) -> (weighted sum over valid points, curves)`, its value and
    gradient, jitted once. `build(params) -> (mechanism, points, wheel_radius)`."""

    def total(params, travel, design):
        mechanism, points, wheel_radius = build(params)
        out = kinematic_curves(mechanism, travel=travel, **points, wheel_radius=wheel_radius,
                               spring_rate=SPRING_RATE, design_travel=design,
                               as_dataset=False)  # fmt: skip
        value = 0.0
        for w, name in zip(weights, NAMES + ("wheel_rate",)):
            finite = out["valid"] & ~out["instant_centre_at_infinity"]
            value = value + w * jnp.sum(jnp.where(finite, out[name], 0.0))
        return value, out

    return jax.jit(jax.value_and_grad(total, has_aux=True))


def _sa_build(p):
    r1, r4, e_y, l_z, radius = p
    points = dict(L=jnp.stack([0.5, l_z]), E=jnp.stack([e_y, 0.0]))
    return SwingAxle(r1, SA["r2"], r4), points, radius


def _dw_build(p):
    r5, r7, rho4, j_z, radius = p
    g = dict(DW, r5=r5, r7=r7, rho4=rho4)
    points = dict(DW_POINTS, J=jnp.stack([DW_POINTS["J"][0], j_z]))
    return DoubleWishbone(**g), points, radius


CASES = {
    # (build, parameters, a travel out of reach)
    "swing axle": (_sa_build, np.array([0.25, 0.4, 0.3, 0.45, WHEEL_RADIUS]), 0.45),
    "double wishbone": (_dw_build, np.array([0.3, 0.1, -1.736, 0.3, WHEEL_RADIUS]), 0.5),
}


@pytest.fixture(scope="module")
def traced():
    rng = np.random.default_rng(20261213)
    weights = rng.uniform(0.5, 1.5, len(NAMES) + 1) * np.array([1, 1, 10, 1, 10, 0.1, 0.1, 1,
                                                                1e-4])  # fmt: skip
    return {name: _traced(build, weights) for name, (build, _, _) in CASES.items()}


@pytest.mark.parametrize("case", CASES)
def test_gradients_match_finite_differences_with_an_unreachable_point(case, traced):
    build, params, unreachable = CASES[case]
    travel = TRAVEL.copy()
    travel[4] = unreachable
    f = traced[case]
    (value, out), grad = f(params, travel, 0.0)
    assert np.isfinite(value) and np.all(np.isfinite(grad))
    assert not bool(out["valid"][4]) and int(out["valid"].sum()) == len(TRAVEL) - 1
    for i in range(len(params)):
        h = 1e-6 * max(1.0, abs(params[i]))
        dp = np.zeros_like(params)
        dp[i] = h
        fd = (f(params + dp, travel, 0.0)[0][0] - f(params - dp, travel, 0.0)[0][0]) / (2 * h)
        np.testing.assert_allclose(grad[i], fd, rtol=1e-6, atol=1e-6 * abs(value), err_msg=str(i))
    assert np.min(np.abs(grad)) > 1e-6  # every parameter reaches the curves


@pytest.mark.parametrize("case", CASES)
def test_unreachable_points_are_nan_and_masked_under_jit(case, traced, swing_axle_curves,
                                                         double_wishbone_curves):  # fmt: skip
    build, params, unreachable = CASES[case]
    eager = swing_axle_curves if case == "swing axle" else double_wishbone_curves
    travel = TRAVEL.copy()
    travel[[2, 9]] = unreachable, -unreachable
    (_, out), _ = traced[case](params, travel, 0.0)
    valid = np.asarray(out["valid"])
    np.testing.assert_array_equal(valid, ~np.isin(np.arange(len(TRAVEL)), [2, 9]))
    assert bool(out["design_valid"])
    for name in NAMES:
        got = np.asarray(out[name])
        assert np.all(np.isnan(got[~valid])), name
        np.testing.assert_allclose(got[valid], eager[name].values[valid], rtol=1e-9,
                                   atol=1e-12, err_msg=name)  # fmt: skip
    assert not np.any(np.asarray(out["instant_centre_at_infinity"])[~valid])
    # An unreachable design position leaves no valid point, and the gradient finite.
    (value, out), grad = traced[case](params, TRAVEL, unreachable)
    assert not bool(out["design_valid"]) and not bool(out["valid"].any())
    assert all(np.all(np.isnan(np.asarray(out[name]))) for name in NAMES)
    assert value == 0.0 and np.all(np.isfinite(grad))


# ------------------------------------------------------------------------------------------
# Bad input, concrete: errors that name the value


def test_unreachable_travel_names_the_first_value():
    travel = TRAVEL.copy()
    travel[[5, 8]] = 0.45, 0.5
    with pytest.raises(ValueError, match=r"travel\[5\] = 0\.45 m \(G_z\) cannot be reached "
                       r"\(1 more after it\): .*out of the arm's reach"):  # fmt: skip
        kinematic_curves(SwingAxle(**SA), travel=travel, **SA_POINTS, wheel_radius=WHEEL_RADIUS,
                         spring_rate=SPRING_RATE)  # fmt: skip
    travel = TRAVEL.copy()
    travel[7] = -0.6
    with pytest.raises(ValueError, match=r"travel\[7\] = -0\.6 m \(R_z\) cannot be reached: "
                       "the 4-bar"):  # fmt: skip
        kinematic_curves(DoubleWishbone(**DW), travel=travel, **DW_POINTS,
                         wheel_radius=WHEEL_RADIUS)  # fmt: skip
    # The damper mount on L: D = E + r1 (1, 0) at G_z = 0.
    points = dict(SA_POINTS, L=SA_POINTS["E"] + np.array([SA["r1"], 0.0]))
    with pytest.raises(ValueError, match=r"travel\[6\] = 0 m .* damper mount D meets"):
        kinematic_curves(SwingAxle(**SA), travel=TRAVEL, **points, wheel_radius=WHEEL_RADIUS,
                         design_travel=0.1, spring_rate=SPRING_RATE)  # fmt: skip
    with pytest.raises(ValueError, match=r"design_travel = 0\.5 m \(G_z\) cannot be reached"):
        kinematic_curves(SwingAxle(**SA), travel=TRAVEL, **SA_POINTS, wheel_radius=WHEEL_RADIUS,
                         design_travel=0.5, spring_rate=SPRING_RATE)  # fmt: skip


@pytest.mark.parametrize(
    "mechanism, kwargs, error, match",
    [
        ("sa", dict(J=(0.1, 0.3)), ValueError, "a SwingAxle has none"),
        ("dw", dict(J=None), ValueError, "needs J"),
        ("sa", dict(travel=np.zeros((2, 3))), ValueError, "1-D array"),
        ("sa", dict(travel=np.zeros(0)), ValueError, "non-empty"),
        ("sa", dict(wheel_radius=-0.1), ValueError, "wheel_radius must be finite and non-neg"),
        ("sa", dict(wheel_radius=np.zeros(2)), ValueError, "wheel_radius must be a scalar"),
        ("sa", dict(E=np.zeros(3)), ValueError, "point E"),
        ("model", {}, TypeError, "SwingAxle or a DoubleWishbone"),
    ],
)
def test_structural_errors(mechanism, kwargs, error, match):
    m = {"sa": SwingAxle(**SA), "dw": DoubleWishbone(**DW), "model": object()}[mechanism]
    points = DW_POINTS if mechanism == "dw" else SA_POINTS
    args = dict(travel=TRAVEL, **points, wheel_radius=WHEEL_RADIUS) | kwargs
    with pytest.raises(error, match=match):
        kinematic_curves(m, **args)


def test_a_dataset_cannot_be_traced():
    f = jax.jit(lambda t: kinematic_curves(SwingAxle(**SA), travel=t, **SA_POINTS,
                                           wheel_radius=WHEEL_RADIUS))  # fmt: skip
    with pytest.raises(ValueError, match="as_dataset=False"):
        f(TRAVEL)


def test_acyclic_loop_elimination_sums_instead_of_factorising():
    """The swing axle's bodies feed no output back (Y_D nilpotent): Ψ by substitution equals
    the factorised (I − Y_D)⁻¹ Y_I; the double wishbone's 4-bar is a true loop."""
    from bgjax._kinematics import DOUBLE_WISHBONE_LOOPS, SWING_AXLE_LOOPS

    assert SWING_AXLE_LOOPS._nilpotent_order == 3 and DOUBLE_WISHBONE_LOOPS._nilpotent_order is None
    axle = SwingAxle(**SA)

    @jax.jit
    def solution(g_z):
        state = axle.solve_position(SA_POINTS["L"], SA_POINTS["E"], g_z)
        return SWING_AXLE_LOOPS((axle, state))

    sol = solution(0.07)
    y_d = np.asarray(sol.y_dependent)
    assert np.all(np.linalg.matrix_power(y_d, 3) == 0.0) and np.any(y_d @ y_d != 0.0)
    np.testing.assert_allclose(sol.psi, np.linalg.solve(np.eye(6) - y_d, sol.y_independent),
                               rtol=1e-14, atol=1e-15)  # fmt: skip
