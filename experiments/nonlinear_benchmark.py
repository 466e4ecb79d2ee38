"""Nonlinear-geometry half car benchmark: bgjax against the scipy route, simulation and fit.

The model is the roll-plane half car whose swing-axle poses move with the motion
(`bgjax.NonlinearHalfCar`), on a kerb strike under the right wheel that swings the arm through
a large angle. The scipy side is an independent numpy implementation of the same equations
(position kinematics written out, generalised forces `−∂β1/∂q · f` with the gradient by
complex-step differentiation, preloads from the statics), as in the model's tests.

(a) **Simulation.** bgjax (`bgjax.simulate`, diffrax Tsit5, jitted) against
`scipy.integrate.solve_ivp` (RK45, the same order and the same `rtol`/`atol`) of the numpy
model, both fed the same input (the road elevation linear between samples, its rate constant
per interval), from rest. Time per run after compilation (`block_until_ready`), measured in
alternating rounds (one solve_ivp run and a block of bgjax runs as long, each after an
untimed warm-up call; `experiments._common.paired_speedup`), so that both sides of each
ratio see the same machine load; the speed-up is the median of the rounds' ratios, reported
with their range. Also bgjax's compile time, a batch of parameter sets through `jax.vmap`,
and each route's error against a tight reference: DOP853 at rtol
1e-12 integrated piece by piece between the kerb's corners (where the input is smooth).
Target of the issue: bgjax ≥ 100× faster than solve_ivp at equal tolerance.

(b) **Identification.** The swing axle's `r1`, `r4` and the chassis anchors `L`, `E` (six
numbers) fitted to a synthetic kerb-strike record (two body accelerometers above the wheels and
two suspension-deflection sensors, 2 % sensor noise), the same data and the same start for
both: `bgjax.fit` (Levenberg–Marquardt, forward-mode Jacobians through the simulation) against
`scipy.optimize.least_squares` (trust-region reflective with the same bounds, a
finite-difference Jacobian) over `solve_ivp` of the numpy model, residuals normalised alike.
The finite-difference step is matched to the integrator's tolerance (`diff_step =
sqrt(rtol)`); scipy's default step (~1e-8) is below the integrator's error and gives a
Jacobian of noise. Target: bgjax ≥ 50× faster at equal or better accuracy. Accuracy is judged
by one independent evaluator: the least-squares cost of each estimate with the numpy model
integrated tightly (bgjax's may exceed scipy's by 0.1 %); the largest error against the truth
in units of bgjax's standard errors is reported beside it.

Numbers are as measured on the machine that runs the script; targets that fail, fail.

`--quick` proves the script runs, it does not measure: (a) on a 0.6 s record at one
tolerance, without the batched run; (b) the scipy route alone (`bgjax.fit` and the targets
that compare with it report SKIP: its compilation would be most of the run), on a record made
with the numpy model (integrated by DOP853) instead of bgjax, only the two link lengths
fitted. Everything is compiled with most XLA optimisations off
(`experiments._common.quick_compilation`).

    python -m experiments.nonlinear_benchmark [--quick] [--out DIR] [--force]
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from experiments._common import (
    check_finite,
    default_out_dir,
    median_time,
    paired_speedup,
    pass_fail,
    quick_compilation,
    refuse_existing,
    relative_error,
    run_cli,
    timed,
    write_outputs,
)

__all__ = ["NumpyNonlinearHalfCar", "main", "piecewise_reference", "road_corners", "solve_ivp_run"]

NAME = "nonlinear_benchmark"
GRAVITY = 9.80665

# The model of tests/test_nonlinear_half_car.py: a slanted damper, the pivot below the CM.
AXLE = dict(r1=0.25, r2=0.20, r4=0.40)
ANCHORS = dict(L=(0.52, 0.36), E=(0.21, -0.04))
PARAMETERS = dict(
    m=620.0, J=260.0, m_1=42.0, m_2=38.0, k_1=31000.0, k_2=29000.0, b_1=2100.0, b_2=1900.0,
    k_p1=210000.0, k_p2=190000.0, b_p1=120.0, b_p2=80.0,
)  # fmt: skip
KERB_HEIGHT, KERB_START, KERB_RAMP = 0.08, 1.0, 0.05  # [m]
SPEED, SPACING = 5.0, 0.02  # [m/s], [m]: 250 Hz
# The identification: free geometry, bounds, the start (every value 7-50 % away).
FREE = {"geometry.r1": (0.2, 0.3), "geometry.r4": (0.33, 0.47), "L": (0.3, 0.6),
        "E": (-0.1, 0.3)}  # fmt: skip
START = dict(r1=0.23, r4=0.43, L=(0.48, 0.40), E=(0.18, -0.01))
CHANNELS = ("sprung_acceleration_1", "sprung_acceleration_2", "suspension_deflection_1",
            "suspension_deflection_2")  # fmt: skip
NOISE = 0.02
AXLE_AND_ANCHORS = dict(r1=AXLE["r1"], r4=AXLE["r4"], L=ANCHORS["L"], E=ANCHORS["E"])


# --------------------------------------------------------------------------------------------
# The independent numpy model


def _beta1(q, side, geometry):
    """Column extension β1 of one side at coordinates `q` (leading axes broadcast)."""
    (L_y, L_z), (E_y, E_z) = geometry["L"], geometry["E"]
    r1, r2, r4 = geometry["r1"], geometry["r2"], geometry["r4"]
    z, phi, wheel = q[..., 0], q[..., 1], q[..., 2 if side == 1 else 3]
    c, s = np.cos(side * phi), np.sin(side * phi)
    L = (c * L_y - s * L_z, s * L_y + c * L_z + z)  # rigid roll about the CM, then heave
    E = (c * E_y - s * E_z, s * E_y + c * E_z + z)
    beta5 = np.arcsin((E_z + wheel - E[1]) / r4)  # the wheel point at G_z = E_z + z_j
    D = (E[0] + r1 * np.cos(beta5), E[1] + r1 * np.sin(beta5))
    dy, dz = D[0] - L[0], D[1] - L[1]
    return np.sqrt(dy * dy + dz * dz) - r2


_PROBES = np.vstack([np.zeros(4), np.eye(4)])


def _beta1_and_gradient(q, side, geometry, h=1e-30):
    values = _beta1(q[None, :] + 1j * h * _PROBES, side, geometry)
    return values[0].real, values[1:].imag / h


class NumpyNonlinearHalfCar:
    """The nonlinear-geometry half car in plain numpy (independent of bgjax).

    `geometry`: `r1`, `r2`, `r4`, `L`, `E` (the right side's anchors, mirrored for the left);
    `p`: masses, stiffnesses and damping by bgjax's names. `rhs(x, z0, ż0)` is `ẋ`,
    `outputs(x, z0, ż0)` the channels of `CHANNELS`' kind by name."""

    def __init__(self, geometry: dict, p: dict):
        self.geometry, self.p = geometry, p
        self.mass = np.array([p["m"], p["J"], p["m_1"], p["m_2"]])
        (b1, g1), (b2, g2) = (_beta1_and_gradient(np.zeros(4), s, geometry) for s in (1, -1))
        self.beta1_static = np.array([b1, b2])
        # Heave and roll of the body: −Σ ∂β1_j/∂(z, φ) F0_j − (m g, 0) = 0.
        self.f0 = np.linalg.solve(
            np.array([[g1[0], g2[0]], [g1[1], g2[1]]]), np.array([-p["m"] * GRAVITY, 0.0])
        )
        # Wheels: −∂β1_j/∂z_j F0_j − m_j g + F_t,j = 0.
        self.tyre0 = np.array(
            [p["m_1"] * GRAVITY + g1[2] * self.f0[0], p["m_2"] * GRAVITY + g2[3] * self.f0[1]]
        )
        self.k = np.array([p["k_1"], p["k_2"]])
        self.b = np.array([p["b_1"], p["b_2"]])
        self.kp = np.array([p["k_p1"], p["k_p2"]])
        self.bp = np.array([p["b_p1"], p["b_p2"]])
        self.gravity = -GRAVITY * np.array([p["m"], 0.0, p["m_1"], p["m_2"]])

    def rhs(self, x, z0, z0d):
        q, qd = x[:4], x[4:]
        force = self.gravity.copy()
        for j, side in enumerate((1, -1)):
            b1, grad = _beta1_and_gradient(q, side, self.geometry)
            f = self.f0[j] + self.k[j] * (b1 - self.beta1_static[j]) + self.b[j] * (grad @ qd)
            force -= grad * f
        force[2:] += self.tyre0 + self.kp * (z0 - q[2:]) + self.bp * (z0d - qd[2:])
        return np.concatenate([qd, force / self.mass])

    def outputs(self, xs, z0s, z0ds, channels):
        """The named channels along a trajectory (rows of `xs`, inputs per row)."""
        arm = self.geometry["E"][0] + self.geometry["r4"]
        acc = np.stack([self.rhs(x, z, zd)[4:] for x, z, zd in zip(xs, z0s, z0ds)])
        phi, phi_d = xs[:, 1], xs[:, 5]
        rolling = arm * (np.cos(phi) * acc[:, 1] - np.sin(phi) * phi_d**2)
        columns = {
            "heave_acceleration": acc[:, 0],
            "roll_acceleration": acc[:, 1],
            "sprung_acceleration_1": acc[:, 0] + rolling,
            "sprung_acceleration_2": acc[:, 0] - rolling,
            "suspension_deflection_1": _beta1(xs[:, :4], 1, self.geometry) - self.beta1_static[0],
            "suspension_deflection_2": _beta1(xs[:, :4], -1, self.geometry) - self.beta1_static[1],
        }
        return np.stack([columns[c] for c in channels], axis=1)


def _road_functions(ts, elevation, rate):
    """`z0(t)` linear between samples and `ż0(t)` the slope of the interval holding `t`."""
    h, n = ts[1] - ts[0], ts.shape[0]

    def inputs(t):
        k = min(max(int((t - ts[0]) / h), 0), n - 2)
        return elevation[k] + (t - ts[k]) * rate[k], rate[k]

    return inputs


def solve_ivp_run(car, ts, elevation, rate, rtol, atol, method="RK45"):
    """`scipy.integrate.solve_ivp` of the numpy model from rest over the sampled road: the
    states on `ts`, or `None` when the solver fails."""
    import scipy.integrate

    inputs = _road_functions(ts, elevation, rate)

    def rhs(t, x):
        z0, z0d = inputs(t)
        return car.rhs(x, z0, z0d)

    with np.errstate(invalid="ignore"):  # arcsin past the arm's reach: the solver fails
        sol = scipy.integrate.solve_ivp(rhs, (ts[0], ts[-1]), np.zeros(8), method=method,
                                        t_eval=ts, rtol=rtol, atol=atol)  # fmt: skip
    if not sol.success or sol.y.shape[1] != ts.shape[0] or not np.all(np.isfinite(sol.y)):
        return None
    return sol.y.T


def road_corners(ts, rate):
    """The sample times where the sampled road's slope changes (on any track)."""
    changes = np.any(np.diff(rate[:-1], axis=0) != 0, axis=1)
    return ts[1:-1][changes]


def piecewise_reference(car, ts, elevation, rate):
    """DOP853 at rtol 1e-12, integrated separately between the road's corners (the samples
    where its slope changes), where the input is smooth: the states on `ts`."""
    import scipy.integrate

    inputs = _road_functions(ts, elevation, rate)
    edges = np.unique(np.concatenate([[ts[0]], road_corners(ts, rate), [ts[-1]]]))
    x, pieces = np.zeros(8), []
    for t0, t1 in zip(edges[:-1], edges[1:]):
        z_mid, rate_mid = inputs(0.5 * (t0 + t1))
        z_start = z_mid - (0.5 * (t1 - t0)) * rate_mid

        def rhs(t, x, t0=t0, z_start=z_start, rate_mid=rate_mid):
            return car.rhs(x, z_start + (t - t0) * rate_mid, rate_mid)

        sol = scipy.integrate.solve_ivp(rhs, (t0, t1), x, method="DOP853", rtol=1e-12,
                                        atol=1e-14, dense_output=True)  # fmt: skip
        if not sol.success:
            raise RuntimeError(f"DOP853 reference failed on [{t0}, {t1}]: {sol.message}")
        inside = (ts >= t0) & ((ts < t1) | (t1 == ts[-1]))
        pieces.append(sol.sol(ts[inside]).T)
        x = sol.y[:, -1]
    return np.concatenate(pieces)


# --------------------------------------------------------------------------------------------
# The problem


def _geometry(r1, r4, L, E):
    return dict(r1=float(r1), r2=AXLE["r2"], r4=float(r4), L=tuple(map(float, L)),
                E=tuple(map(float, E)))  # fmt: skip


def _problem(quick: bool):
    import bgjax

    road_length = 3.0 if quick else 6.0  # 0.6 s or 1.2 s at 5 m/s
    profile = bgjax.kerb(KERB_HEIGHT, ramp_length=KERB_RAMP, start=KERB_START,
                         road_length=road_length, spacing=SPACING, tracks="right")  # fmt: skip
    road = bgjax.wheel_inputs(profile, SPEED, layout="roll_half_car")
    truth = bgjax.NonlinearHalfCar(bgjax.SwingAxle(**AXLE), **ANCHORS, **PARAMETERS)
    return truth, road


def simulation_benchmark(quick: bool, progress=print) -> dict:
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    import bgjax

    truth, road = _problem(quick)
    ts = np.asarray(road.ts)
    elevation, rate = np.asarray(road.elevation), np.asarray(road.elevation_rate)
    car = NumpyNonlinearHalfCar(_geometry(**AXLE_AND_ANCHORS), PARAMETERS)
    progress("reference (DOP853 at rtol 1e-12, piece by piece)")
    reference = piecewise_reference(car, ts, elevation, rate)
    rows = []
    for rtol, atol in ((1e-6, 1e-8),) if quick else ((1e-6, 1e-8), (1e-8, 1e-10)):
        run = eqx.filter_jit(
            lambda model, road, rtol=rtol, atol=atol: (
                bgjax.simulate(model, road, rtol=rtol, atol=atol, throw=False).states
            )
        )
        first = timed(lambda: run(truth, road))
        states = run(truth, road)
        # A batch of parameter sets (spring stiffness spread ±20 %) through jax.vmap. A quick
        # run leaves it out: it would be a second compilation of the same simulation.
        n_batch = batch_first = batch_s = None
        if not quick:
            n_batch = 64
            k = PARAMETERS["k_1"] * np.linspace(0.8, 1.2, n_batch)
            batched = eqx.filter_jit(
                jax.vmap(lambda kk: run(eqx.tree_at(lambda m: m.k_1, truth, kk), road))
            )
            batch_first = timed(lambda: batched(jnp.asarray(k)))
            batch_s = median_time(lambda: batched(jnp.asarray(k)), 5)[0] / n_batch
        progress(f"solve_ivp RK45 at rtol {rtol:g}, timed in turn with bgjax")
        ivp = solve_ivp_run(car, ts, elevation, rate, rtol, atol)
        # Alternating rounds of both, the speed-up the median of the rounds' ratios (see
        # experiments._common.paired_speedup).
        paired = paired_speedup(
            lambda: jax.block_until_ready(run(truth, road)),
            lambda: solve_ivp_run(car, ts, elevation, rate, rtol, atol),
            pairs=1 if quick else 9, inner=3 if quick else None,
        )  # fmt: skip
        bgjax_s, scipy_s = paired["fast_s"], paired["slow_s"]
        rows.append(dict(
            rtol=rtol, atol=atol,
            bgjax_s=bgjax_s, bgjax_first_call_s=first, bgjax_compile_s=first - bgjax_s,
            bgjax_error=relative_error(states, reference),
            batch_size=n_batch, bgjax_batched_s_per_run=batch_s,
            bgjax_batched_first_call_s=batch_first,
            scipy_s=scipy_s, scipy_error=relative_error(ivp, reference),
            speedup=paired["speedup"], timing_rounds=paired["pairs"],
            speedup_range=[paired["ratio_min"], paired["ratio_max"]],
            speedup_batched=None if batch_s is None else scipy_s / batch_s,
        ))  # fmt: skip
    return dict(samples=int(ts.shape[0]), duration_s=float(ts[-1] - ts[0]), runs=rows)


def _measured_run(truth, road, quick: bool = False):
    """The synthetic record: the truth's channels over the road plus sensor noise.

    A full run simulates them with bgjax; a quick run takes them from the numpy model
    integrated by `piecewise_reference` (the same equations, to ~1e-7, far below the noise),
    which spares a compilation of its own."""
    import jax.numpy as jnp

    import bgjax

    if quick:
        ts = np.asarray(road.ts)
        elevation, rate = np.asarray(road.elevation), np.asarray(road.elevation_rate)
        car = NumpyNonlinearHalfCar(_geometry(**AXLE_AND_ANCHORS), PARAMETERS)
        states = piecewise_reference(car, ts, elevation, rate)
        clean = car.outputs(states, elevation, rate, CHANNELS)
    else:
        clean = np.asarray(bgjax.simulate(truth, road, outputs=CHANNELS).outputs)
    rng = np.random.default_rng(0)
    measured = clean + NOISE * clean.std(axis=0) * rng.normal(size=clean.shape)
    units = tuple("m" if c.startswith("suspension") else "m/s^2" for c in CHANNELS)
    return bgjax.RideRun(road, jnp.asarray(measured), CHANNELS, units)


# The six identified numbers in order; a quick run frees only the two link lengths (the
# anchors held at the truth).
_TRUTH = np.array([AXLE["r1"], AXLE["r4"], *ANCHORS["L"], *ANCHORS["E"]])
_QUICK_FREE = np.array([True, True, False, False, False, False])


def _full(p, free_mask):
    """The six numbers with the free ones from `p` and the others at the truth."""
    full = _TRUTH.copy()
    full[free_mask] = p
    return full


def _residual_scale(measured):
    return 1.0 / (np.sqrt(np.mean(measured**2, axis=0)) * np.sqrt(measured.shape[0]))


def _reference_cost(run, p, free_mask) -> float:
    """½‖r‖² of the normalised residuals at the free parameters `p`, the numpy model
    integrated by `piecewise_reference` (DOP853 at rtol 1e-12; neither route's own
    integrator)."""
    p = _full(p, free_mask)
    ts = np.asarray(run.ts)
    elevation, rate = np.asarray(run.road.elevation), np.asarray(run.road.elevation_rate)
    measured = np.asarray(run.measured)
    car = NumpyNonlinearHalfCar(_geometry(p[0], p[1], p[2:4], p[4:6]), PARAMETERS)
    xs = piecewise_reference(car, ts, elevation, rate)
    r = (car.outputs(xs, elevation, rate, CHANNELS) - measured) * _residual_scale(measured)
    return 0.5 * float(np.sum(r**2))


def _scipy_fit(run, p0, lo, hi, rtol, atol, free_mask):
    """least_squares (trf, bounds, 2-point FD Jacobian) over solve_ivp of the numpy model."""
    import scipy.optimize

    ts = np.asarray(run.ts)
    elevation = np.asarray(run.road.elevation)
    rate = np.asarray(run.road.elevation_rate)
    measured = np.asarray(run.measured)
    scale = _residual_scale(measured)
    failed = np.full(measured.size, 10.0)  # bgjax's residual of a failed simulation

    def residuals(p):
        # Trial geometries may blow the numpy model up (overflow, arcsin past the reach):
        # those are failed evaluations, scored like bgjax's.
        p = _full(p, free_mask)
        with np.errstate(over="ignore", invalid="ignore"):
            car = NumpyNonlinearHalfCar(_geometry(p[0], p[1], p[2:4], p[4:6]), PARAMETERS)
            xs = solve_ivp_run(car, ts, elevation, rate, rtol, atol)
            if xs is None:
                return failed
            y = car.outputs(xs, elevation, rate, CHANNELS)
            r = ((y - measured) * scale).reshape(-1)
        return r if np.all(np.isfinite(r)) else failed

    sol = scipy.optimize.least_squares(residuals, p0, bounds=(lo, hi), method="trf",
                                       x_scale="jac", diff_step=np.sqrt(rtol))  # fmt: skip
    return sol.x, int(sol.nfev), int(sol.njev), bool(sol.success)


def identification_benchmark(quick: bool, progress=print) -> dict:
    import equinox as eqx
    import jax.numpy as jnp

    import bgjax

    truth, road = _problem(quick)
    run = _measured_run(truth, road, quick)
    free_mask = _QUICK_FREE if quick else np.ones(6, bool)
    want = _TRUTH[free_mask]
    start_all = np.array([START["r1"], START["r4"], *START["L"], *START["E"]])
    start_all = np.where(free_mask, start_all, _TRUTH)
    start = eqx.tree_at(lambda c: (c.geometry.r1, c.geometry.r4, c.L, c.E), truth,
                        (jnp.asarray(start_all[0]), jnp.asarray(start_all[1]),
                         jnp.asarray(start_all[2:4]), jnp.asarray(start_all[4:6])))  # fmt: skip
    p0 = start_all[free_mask]
    bounds = [FREE["geometry.r1"], FREE["geometry.r4"], FREE["L"], FREE["L"], FREE["E"],
              FREE["E"]]  # fmt: skip
    lo = np.array([b[0] for b in bounds])[free_mask]
    hi = np.array([b[1] for b in bounds])[free_mask]
    free = FREE if not quick else {k: FREE[k] for k in ("geometry.r1", "geometry.r4")}
    rtol, atol = 1e-6, 1e-8  # the simulations' tolerance, both routes

    if quick:
        # The fit's compilation (forward-mode Jacobians through the adaptive solve) would be
        # most of a quick run's time: a quick run checks the scipy route and the reference
        # evaluator on the same problem and leaves the fit (and the comparison) to a full run.
        progress("bgjax.fit: not run (quick)")
        res = None
        labels = list(free)
    else:
        progress("bgjax.fit")
        steps = []
        t = time.perf_counter()
        res = bgjax.fit(start, run, free=free, rtol=1e-6, atol=1e-8,
                        simulate_options=dict(rtol=rtol, atol=atol),
                        initial_state="equilibrium",  # a kerb strike from rest
                        progress=lambda n, loss: steps.append(time.perf_counter()))  # fmt: skip
        bgjax_total = time.perf_counter() - t
        # Iterations alone: from the end of the first (compiling) iteration to the last,
        # scaled to all iterations; the total includes every compilation.
        per_step = (steps[-1] - steps[0]) / max(len(steps) - 1, 1)
        bgjax_iterations = per_step * len(steps)
        labels = list(res.labels)

    progress("scipy least_squares over solve_ivp")
    t = time.perf_counter()
    scipy_p, nfev, njev, scipy_ok = _scipy_fit(run, p0, lo, hi, rtol, atol, free_mask)
    scipy_total = time.perf_counter() - t

    # The fairer judge of "equal or better accuracy": both estimates scored by one independent
    # evaluator, the least-squares cost of the numpy model integrated tightly (DOP853, rtol
    # 1e-12). Along a weakly identified direction (here L_z) two converged fits may sit a
    # standard error apart with the same cost; the cost tells which fits the data better.
    cost_scipy = _reference_cost(run, scipy_p, free_mask)
    scipy_result = {"estimate": scipy_p.tolist(), "max_error_in_std": None,
                    "max_relative_error": float(np.max(np.abs(scipy_p / want - 1))),
                    "reference_cost": cost_scipy,
                    "seconds": scipy_total, "function_evaluations": nfev,
                    "jacobian_evaluations": njev, "success": scipy_ok}  # fmt: skip
    if res is None:
        bgjax_result = {"status": "skipped", "reason": "quick run: the fit is left to a full run"}
        speedups = (None, None)
    else:
        std = res.std
        scipy_result["max_error_in_std"] = float(np.max(np.abs(scipy_p - want) / std))
        bgjax_result = {"estimate": res.estimate.tolist(), "std": std.tolist(),
                        "max_error_in_std": float(np.max(np.abs(res.estimate - want) / std)),
                        "max_relative_error": float(np.max(np.abs(res.estimate / want - 1))),
                        "reference_cost": _reference_cost(run, res.estimate, free_mask),
                        "seconds_including_compile": bgjax_total,
                        "seconds_iterations_only": bgjax_iterations,
                        "iterations": res.n_steps, "converged": res.converged}  # fmt: skip
        speedups = (scipy_total / bgjax_iterations, scipy_total / bgjax_total)
    return {
        "samples": int(run.measured.shape[0]),
        "duration_s": float(run.ts[-1] - run.ts[0]),
        "channels": list(CHANNELS),
        "noise_fraction_of_std": NOISE,
        "parameters": labels,
        "truth": want.tolist(),
        "start": p0.tolist(),
        "simulation_rtol": rtol,
        "bgjax": bgjax_result,
        "scipy": scipy_result,
        "speedup_excluding_compile": speedups[0],
        "speedup_including_compile": speedups[1],
    }


# --------------------------------------------------------------------------------------------


def _targets(sim: dict, ident: dict) -> list[dict]:
    tight = sim["runs"][-1]
    rows = [
        dict(key="simulation_speedup", target=f"simulation >= 100x faster than solve_ivp "
             f"(RK45) at equal tolerance (rtol {tight['rtol']:g})", threshold=100.0,
             measured=tight["speedup"]),
        dict(key="simulation_accuracy", target="simulation error <= solve_ivp's at equal "
             "tolerance", threshold=tight["scipy_error"], measured=tight["bgjax_error"],
             kind="max"),
        dict(key="fit_speedup_excluding_compile", target="fit >= 50x faster than "
             "least_squares over solve_ivp (excluding compilation)", threshold=50.0,
             measured=ident["speedup_excluding_compile"]),
        dict(key="fit_speedup_including_compile", target="fit >= 50x faster than "
             "least_squares over solve_ivp (including compilation)", threshold=50.0,
             measured=ident["speedup_including_compile"]),
        dict(key="fit_accuracy", target="fit cost (tight reference integration) <= scipy's "
             "+ 0.1 %", threshold=ident["scipy"]["reference_cost"] * 1.001,
             measured=ident["bgjax"].get("reference_cost"), kind="max"),
    ]  # fmt: skip
    for r in rows:
        kind = r.pop("kind", "min")
        if r["measured"] is None:  # the fit, left out of a quick run
            r["status"] = "SKIP"
            continue
        ok = r["measured"] <= r["threshold"] if kind == "max" else r["measured"] >= r["threshold"]
        r["status"] = pass_fail(ok)
    return rows


def _table(results: dict) -> str:
    sim, ident = results["simulation"], results["identification"]
    lines = [
        f"# Nonlinear-geometry half car benchmark ({'quick' if results['quick'] else 'full'})",
        "",
        f"Kerb strike {KERB_HEIGHT * 1e3:g} mm under the right wheel at {SPEED:g} m/s: "
        f"{sim['duration_s']:g} s, {sim['samples']} samples, float64, CPU.",
        "",
        "## Simulation (per run, after compilation)",
        "",
        "| rtol | bgjax [ms] | bgjax batched [ms/run] | solve_ivp RK45 [ms] | speed-up (range) "
        "| batched speed-up | bgjax compile [s] | bgjax error | solve_ivp error |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in sim["runs"]:
        if r["batch_size"] is None:
            batched, speedup_batched = "not run (quick)", "—"
        else:
            batched = f"{1e3 * r['bgjax_batched_s_per_run']:.2f} (batch {r['batch_size']})"
            speedup_batched = f"{r['speedup_batched']:.1f}"
        lines.append(
            f"| {r['rtol']:g} | {1e3 * r['bgjax_s']:.2f} | {batched} "
            f"| {1e3 * r['scipy_s']:.1f} "
            f"| {r['speedup']:.1f} ({r['speedup_range'][0]:.0f}–{r['speedup_range'][1]:.0f}) "
            f"| {speedup_batched} | {r['bgjax_compile_s']:.1f} "
            f"| {r['bgjax_error']:.1e} | {r['scipy_error']:.1e} |"
        )
    b, s = ident["bgjax"], ident["scipy"]
    lines += [
        "",
        f"## Identification ({len(ident['parameters'])} parameters: "
        f"{', '.join(ident['parameters'])}; {ident['samples']} samples × "
        f"{len(ident['channels'])} channels, {100 * ident['noise_fraction_of_std']:g} % noise)",
        "",
        "| route | seconds | iterations / evaluations | cost (reference) | max error [std] "
        "| max relative error |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    if b.get("status") == "skipped":
        lines.append("| bgjax.fit | not run (quick) | | | | |")
    else:
        lines += [
            f"| bgjax.fit incl. compile | {b['seconds_including_compile']:.2f} "
            f"| {b['iterations']} | {b['reference_cost']:.6g} | {b['max_error_in_std']:.2f} "
            f"| {b['max_relative_error']:.2e} |",
            f"| bgjax.fit iterations | {b['seconds_iterations_only']:.2f} | | | | |",
        ]
    in_std = "—" if s["max_error_in_std"] is None else f"{s['max_error_in_std']:.2f}"
    lines += [
        f"| scipy least_squares over solve_ivp | {s['seconds']:.2f} | "
        f"{s['function_evaluations']} f + {s['jacobian_evaluations']} FD Jacobians "
        f"| {s['reference_cost']:.6g} | {in_std} | {s['max_relative_error']:.2e} |",
        "",
        "| target | measured | threshold | status |",
        "|---|---:|---:|---|",
    ]
    for t in results["targets"]:
        measured = "—" if t["measured"] is None else f"{t['measured']:.3g}"
        lines.append(f"| {t['target']} | {measured} | {t['threshold']:.3g} | {t['status']} |")
    return "\n".join(lines) + "\n"


def main(quick: bool = False, out_dir: str | os.PathLike | None = None, *,
         force: bool = False) -> dict:  # fmt: skip
    """Run both benchmarks and write `nonlinear_benchmark.json` and `.md`.

    **Arguments:** `quick` (a 0.6 s record instead of 1.2 s, one tolerance, no batched run;
    the identification by the scipy route alone, `bgjax.fit` not run, on a record made with
    the numpy model, only the two link lengths free; compiled with most XLA optimisations
    off: it proves the script runs, it does not measure), `out_dir` (default a new folder
    under `out/nonlinear_benchmark/`), `force` (replace existing result files).

    **Returns:** the results dict, with `"files"` naming the files written.
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    out = default_out_dir(NAME, quick) if out_dir is None else Path(out_dir)
    names = [out / f"{NAME}.json", out / f"{NAME}.md"]
    refuse_existing(names, force)

    def progress(s):
        print(f"[{NAME}] {s}", flush=True)

    results = {"quick": quick}
    with quick_compilation(quick):
        results["simulation"] = simulation_benchmark(quick, progress)
        results["identification"] = identification_benchmark(quick, progress)
    results["targets"] = _targets(results["simulation"], results["identification"])
    check_finite(results, label=f"{NAME} result ")
    table = _table(results)
    text = json.dumps(results, indent=1, allow_nan=False) + "\n"
    files = write_outputs(names, (text, table), force=force)
    print(table)
    results["files"] = files
    return results


if __name__ == "__main__":
    sys.exit(
        run_cli(
            main,
            NAME,
            __doc__,
            quick_help="a 0.6 s record, one tolerance, no batch; "
            "scipy's fit of two parameters only, no bgjax.fit",
        )
    )
