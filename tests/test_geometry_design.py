"""Geometry design to target kinematic curves (`bgjax.design_geometry`).

The designed geometries are checked by constructions written here in numpy/scipy, not by the
code under test: poses by `scipy.optimize.root` on the 4-bar closure (double wishbone) or
trigonometry (swing axle), camber gain by central differences of the solved kingpin angle,
the roll centre by following the line from the contact patch through the arms' intersection
to the centre plane. Few compilations: one double-wishbone and one swing-axle design
structure, each reused.
"""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

import bgjax
from bgjax._design import _geometry

TRAVEL = np.linspace(-0.08, 0.08, 9)
WHEEL_RADIUS = 0.3
CAMBER_GAIN = np.radians(-0.5) / 0.01  # -0.5 deg per 10 mm of bump [rad/m]
ROLL_CENTRE = 0.06  # [m]
TOLERANCE = 0.05  # AssemblyGuard's default


def unit(t):
    return np.array([np.cos(t), np.sin(t)])


def np_double_wishbone(s, h, guess):
    """The pose at wheel height `h`: angles (β5, β7, β8) and the points E, G, J, B, R."""
    g = {k: float(getattr(s.geometry, k)) for k in ("r4", "r5", "r7", "r8", "rho4")}
    J, E = np.asarray(s.J), np.asarray(s.E)

    def closure(a):
        G = E + g["r4"] * unit(a[0])
        loop = G + g["r8"] * unit(a[2]) - J - g["r5"] * unit(a[1])
        return [loop[0], loop[1], G[1] + g["r7"] * np.sin(a[2] + g["rho4"]) - h]

    sol = scipy.optimize.root(closure, guess, method="hybr", tol=1e-14)
    a = sol.x
    assert np.max(np.abs(closure(a))) < 1e-11, h  # (hybr may stop at xtol, solved)
    G = E + g["r4"] * unit(a[0])
    return dict(angles=a, E=E, G=G, J=J, B=J + g["r5"] * unit(a[1]),
                R=G + g["r7"] * unit(a[2] + g["rho4"]))  # fmt: skip


def np_design_point_curves(s, h=1e-5):
    """Camber gain and roll-centre height at the design position, by construction."""
    R_z = float(s.R_z)
    p = np_double_wishbone(s, R_z, (0.0, 0.0, np.pi / 2))
    plus = np_double_wishbone(s, R_z + h, p["angles"])
    minus = np_double_wishbone(s, R_z - h, p["angles"])
    camber_gain = -(plus["angles"][2] - minus["angles"][2]) / (2 * h)
    # Instant centre: E + u (G − E) = J + v (B − J); the patch below the wheel point.
    a = np.column_stack([p["G"] - p["E"], -(p["B"] - p["J"])])
    centre = p["E"] + np.linalg.solve(a, p["J"] - p["E"])[0] * (p["G"] - p["E"])
    patch = p["R"] - np.array([0.0, WHEEL_RADIUS])
    direction = centre - patch
    roll_centre = patch + (-patch[0] / direction[0]) * direction
    return camber_gain, roll_centre[1] - patch[1]


@pytest.fixture(scope="module")
def corner():
    return bgjax.example_full_car("double-wishbone").suspensions[0]


@pytest.fixture(scope="module")
def designed(corner):
    return bgjax.design_geometry(
        corner,
        targets={"camber_gain": CAMBER_GAIN, "roll_centre_height": ROLL_CENTRE},
        free=["J", "E"],
        travel=TRAVEL,
        wheel_radius=WHEEL_RADIUS,
    )


def test_the_design_reaches_its_targets_by_an_independent_construction(designed, corner):
    r = designed
    assert r.converged and r.met, r.format_table()
    assert r.result is bgjax.RESULTS.successful and r.record()["result"] == "successful"
    assert r.labels == ("J_y", "J_z", "E_y", "E_z")
    camber_gain, roll_centre = np_design_point_curves(r.suspension)
    np.testing.assert_allclose(camber_gain, CAMBER_GAIN, rtol=1e-4)
    np.testing.assert_allclose(roll_centre, ROLL_CENTRE, atol=1e-5)
    # ... and the start was far from them (near-zero camber gain and roll centre).
    start_gain, start_rc = np_design_point_curves(corner)
    assert abs(start_gain) < 1e-3 and abs(start_rc) < 1e-3
    # The free names moved, the others did not; the curves are the module's.
    s = r.suspension
    np.testing.assert_array_equal(s.L, corner.L)
    assert float(s.geometry.r5) == float(corner.geometry.r5) and float(s.R_z) == float(corner.R_z)
    np.testing.assert_allclose(r.values, [*np.asarray(s.J), *np.asarray(s.E)], rtol=1e-15)
    np.testing.assert_allclose(r.curves_after["wheel_travel"], TRAVEL)
    design = int(np.flatnonzero(TRAVEL == 0.0)[0])
    np.testing.assert_allclose(r.curves_after["camber_gain"][design], camber_gain, rtol=1e-6)
    assert r.targets["camber_gain"]["before"] == pytest.approx(start_gain, abs=1e-6)


def test_the_design_assembles_with_margin_over_the_whole_travel(designed):
    s = designed.suspension
    guess = (0.0, 0.0, np.pi / 2)
    for h in float(s.R_z) + TRAVEL:
        p = np_double_wishbone(s, h, guess)
        b5, b7, b8 = p["angles"]
        assert np.cos(b5) > TOLERANCE and np.cos(b7) > TOLERANCE and abs(np.sin(b8)) > TOLERANCE
    assert designed.lowest_margin > 0 and all(v > 0 for v in designed.margins.values())


def test_the_margins_match_the_design_layers(designed):
    """The double wishbone's margins from solved angles (one Newton step, differentiable)
    equal the design layer's (`assembly_margins` of a corner) at travel points."""
    from bgjax._design._design import _double_wishbone_margins

    s = designed.suspension
    heights = float(s.R_z) + np.array([-0.08, 0.05])
    angles = np.array([np_double_wishbone(s, h, (0.0, 0.0, np.pi / 2))["angles"] for h in heights])

    @jax.jit
    def both(s, heights, angles):
        def at(h, a):
            moved = dataclasses.replace(s, R_z=h)
            return (_geometry._double_wishbone_margins_at(s, h, a, TOLERANCE, 1e-6),
                    _double_wishbone_margins(moved, TOLERANCE, 1e-6))  # fmt: skip

        return jax.vmap(at)(heights, angles)

    ours, reference = both(s, jnp.asarray(heights), jnp.asarray(angles))
    assert ours.keys() == reference.keys()
    for name, value in ours.items():
        np.testing.assert_allclose(value, reference[name], rtol=1e-8, atol=1e-12, err_msg=name)


def test_the_objective_gradient_matches_finite_differences(corner):
    """The Jacobian the solver uses (forward mode through the poses and A_m) and the
    objective's gradient `Jᵀr`, against central differences of the residuals."""
    problem, _ = _geometry._build_problem(
        corner, {"camber_gain": CAMBER_GAIN, "roll_centre_height": ROLL_CENTRE}, ["J", "E"],
        TRAVEL, WHEEL_RADIUS, None, bgjax.AssemblyGuard(barrier_weight=1e-2, barrier_width=1.0),
    )  # fmt: skip

    @jax.jit
    def linearised(problem, theta):
        r = problem.residuals(theta)
        return r, jax.jacfwd(problem.residuals)(theta)

    theta = jnp.array([0.05, -0.1, -0.05, -0.05])
    r, jac = linearised(problem, theta)
    assert np.all(np.isfinite(jac)) and np.count_nonzero(r[2:]) > 0  # the barrier is active
    h = 1e-6
    fd = np.stack([(linearised(problem, theta.at[i].add(h))[0]
                    - linearised(problem, theta.at[i].add(-h))[0]) / (2 * h)
                   for i in range(theta.size)], axis=1)  # fmt: skip
    np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-6 * np.max(np.abs(fd)))
    loss = lambda th: 0.5 * np.sum(np.asarray(linearised(problem, th)[0]) ** 2)  # noqa: E731
    fd_grad = [(loss(theta.at[i].add(h)) - loss(theta.at[i].add(-h))) / (2 * h) for i in range(4)]
    np.testing.assert_allclose(jac.T @ r, fd_grad, rtol=1e-5)


def test_the_report_is_written_whole_and_never_over_a_folder(designed, tmp_path):
    out = tmp_path / "report"
    bgjax.write_geometry_report(out, designed)
    record = json.loads((out / "result.json").read_text())
    assert record["met"] and record["targets"]["roll_centre_height"]["after"] == pytest.approx(
        ROLL_CENTRE, abs=1e-5
    )
    assert (out / "curves.png").stat().st_size > 0
    assert "roll_centre_height" in (out / "table.txt").read_text()
    with pytest.raises(FileExistsError, match="force=True"):
        bgjax.write_geometry_report(out, designed)
    bgjax.write_geometry_report(out, designed, force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


# ------------------------------------------------------------------------------------------
# The swing axle: a target beyond the assemblable region ends on its boundary

AXLE = bgjax.SwingAxleSuspension(bgjax.SwingAxle(r1=0.25, r2=0.2, r4=0.4), L=(0.55, 0.35),
                                 E=(0.35, -0.1), G_z=-0.1)  # fmt: skip
AXLE_TRAVEL = np.linspace(-0.15, 0.15, 7)


def test_a_target_out_of_reach_stops_at_the_assembly_margin():
    # A swing arm at its horizontal design position gains -1/r4 of camber per metre of bump:
    # -10 rad/m asks for r4 = 0.1 m, but 0.15 m of travel needs r4 > 0.15 / sqrt(1 - tol²).
    r = bgjax.design_geometry(AXLE, targets={"camber_gain": -10.0}, free=["r4"],
                              travel=AXLE_TRAVEL, wheel_radius=WHEEL_RADIUS)  # fmt: skip
    r4 = float(r.suspension.geometry.r4)
    reach = 0.15 / np.sqrt(1 - TOLERANCE**2)
    assert reach < r4 < 1.05 * reach, r.format_table()
    for h in float(AXLE.G_z) + AXLE_TRAVEL:  # every travel point assembles with margin
        assert np.sqrt(1 - ((h - float(AXLE.E[1])) / r4) ** 2) > TOLERANCE
    assert not r.met and r.targets["camber_gain"]["after"] == pytest.approx(-1 / r4, rel=1e-9)
    assert r.lowest_margin > 0


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        (dict(targets={"camber_rate": 1.0}), "unknown target 'camber_rate'"),
        (dict(targets={"instant_centre_at_infinity": 1.0}), "a flag, not a curve"),
        (dict(free=["r9"]), "unknown free name 'r9'"),
        (dict(free=["J"]), "SwingAxleSuspension .* has no J"),
        (dict(free=["rho4"]), "has no rho4"),
        (dict(targets={"wheel_rate": 2e4}), "needs spring_rate"),
        (dict(targets={"camber": [0.0, 0.1]}), r"shape \(7,\)"),
        (dict(free=[]), "non-empty list"),
    ],
    ids=["target", "flag", "free", "J", "rho4", "wheel_rate", "shape", "empty"],
)
def test_bad_names_are_clear_errors(kw, message):
    args = dict(targets={"camber_gain": -1.0}, free=["r4"], travel=AXLE_TRAVEL,
                wheel_radius=WHEEL_RADIUS)  # fmt: skip
    with pytest.raises(ValueError, match=message):
        bgjax.design_geometry(AXLE, **{**args, **kw})


def test_a_start_that_cannot_assemble_over_the_travel_names_where():
    short = dataclasses.replace(AXLE, geometry=bgjax.SwingAxle(r1=0.25, r2=0.2, r4=0.12))
    with pytest.raises(ValueError, match=r"start geometry does not assemble .* at travel -150 mm"
                       r".*lower arm reach"):  # fmt: skip
        bgjax.design_geometry(short, targets={"camber_gain": -1.0}, free=["r4"],
                              travel=AXLE_TRAVEL, wheel_radius=WHEEL_RADIUS)  # fmt: skip
    with pytest.raises(ValueError, match="opposite sign"):
        bgjax.design_geometry(AXLE, targets={"motion_ratio": 0.7}, free=["r4"],
                              travel=AXLE_TRAVEL, wheel_radius=WHEEL_RADIUS)  # fmt: skip
