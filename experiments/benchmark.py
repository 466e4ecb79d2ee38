"""Simulation benchmark: the 7-DOF full car over an ISO 8608 class C road, side by side.

One run times, on the machine it runs on and in float64:

- bgjax, one road profile (`bgjax.simulate`, exact first-order-hold path, jitted);
- bgjax, a batch of profiles (`jax.vmap` of the same call);
- `scipy.signal.lsim` and python-control's `forced_response` (both exact for an input that is
  linear between samples);
- `scipy.integrate.solve_ivp` (RK45) and bgjax's diffrax path (adaptive Tsit5), at the same
  tolerances;
- the reverse-mode gradient of the mean squared heave acceleration with respect to every
  parameter of the car, against the forward evaluation of the same scalar;

and reports time per profile (median of several warm repeats, `block_until_ready`), first-call
and compile time, and each method's error against the exact solution. The single-profile
speed-up over lsim that the target judges comes from alternating rounds (one lsim run and a
block of bgjax runs as long, each after an untimed warm-up call; the median of the rounds'
ratios, `experiments._common.paired_speedup`), so that a machine whose load drifts during
the run moves both sides of each ratio alike; the table's own medians are reported beside
it.
Results go to
`benchmark.json` and `benchmark.md` in a new output folder, with a PASS/FAIL column for each of
the performance targets. The numbers are reported as measured; targets that fail, fail.

**The input every method sees.** bgjax's exact path takes the road elevation `z0(t)` as the
piecewise-linear interpolant of its samples and `ż0(t)` as its piecewise-constant slope, the
inputs of `ẋ = A x + B_F F + B_z z0 + B_ż ż0`. `lsim` and `forced_response` interpolate every
input column linearly, so feeding them `ż0` as a column would smear its steps. Instead they
simulate the same system in the shifted state `x̃ = x − B_ż z0`, for which

    dx̃/dt = A x̃ + (A B_ż + B_z) z0,    y = C x̃ + (C B_ż + D_z) z0 + D_ż ż0,

with `z0` alone as the (linearly interpolated, hence exactly represented) input; `x` and the
`D_ż ż0` feed-through are added back afterwards. `solve_ivp` and diffrax integrate the original
system with `z0(t)` interpolated and `ż0(t)` looked up per interval.

**The exact solution.** An independent modal solution in numpy: with `A = V Λ V⁻¹`, each mode
obeys `ξ' = λ ξ + β₀ + β₁ s` over an interval, solved in closed form
(`ξ(h) = e^{λh} ξ(0) + h φ₁(λh) β₀ + h² φ₂(λh) β₁`), and the recursion over intervals is a
first-order filter per mode (`scipy.signal.lfilter`). It is cross-checked against scipy's DOP853
at rtol 1e-12, interval by interval, on the first samples of the record; that discrepancy is
reported too. Errors are `max_t |x − x_exact| / max_t |x_exact|` per state, worst state.

`--quick` proves the script runs and checks every method against the exact solution: 1 s of
road, 16 profiles, few repeats, no separate forward timing (the gradient / forward ratio and
the nonlinear half car report SKIP), compiled with most XLA optimisations off. Its timings
are not representative.

Run: `python -m experiments.benchmark [--quick] [--out DIR] [--force]`.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass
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

__all__ = ["BenchmarkConfig", "exact_reference", "main", "run_benchmark"]

# The full car of the tour (docs/index.md), without suspension geometry (the linear 7-DOF model).
CAR_PARAMETERS = dict(
    m_s=1200.0, I_xx=420.0, I_yy=1800.0, m_u=40.0, k_s=3e4, b_s=2200.0, k_t=2e5, b_t=60.0,
    a=1.1, b=1.5, t_f=1.5, t_r=1.48,
)  # fmt: skip

# Column blocks of the full car's input u = [F (7), z0 (4), ż0 (4)].
_N_FORCES, _N_WHEELS = 7, 4
_ROAD = slice(_N_FORCES, _N_FORCES + _N_WHEELS)
_ROAD_RATE = slice(_N_FORCES + _N_WHEELS, _N_FORCES + 2 * _N_WHEELS)


@dataclass(frozen=True)
class BenchmarkConfig:
    """What one benchmark run simulates and how often it repeats each timing.

    - `road_length` [m], `spacing` [m], `speed` [m/s]: the record is `road_length / speed`
      seconds long, sampled every `spacing / speed` seconds (1 kHz at 0.02 m and 20 m/s).
    - `road_class`: ISO 8608 class; the two tracks are independent.
    - `n_profiles`: road profiles in the batched run.
    - `repeats_fast`, `repeats_slow`: timed repeats (after a warm-up) for the fast methods
      (bgjax, lsim, forced_response) and the slow ones (solve_ivp, diffrax, batched bgjax).
    - `rtol`, `atol`: tolerances of the adaptive solvers (solve_ivp RK45 and diffrax Tsit5).
    - `check_intervals`: intervals of the DOP853 cross-check of the exact solution.
    - `error_members`: members of the batch whose error against the exact solution is checked.
    - `seed`: seed of the road profiles.
    - `time_forward`: compile and time the forward evaluation of the gradient's scalar on its
      own (the gradient / forward ratio). Without it (quick runs) the ratio is not measured
      (its target reports SKIP) and the finite-difference check of the gradient evaluates
      the scalar from the one-profile simulation, whose compilation is already there.
    - `compiled_setup`: synthesise the one-profile road by one compiled call (quick runs:
      run eagerly, JAX compiles each of its operations on first use, which takes longer);
      a full run synthesises it eagerly.
    - `sweep_parameter_sets`, `sweep_roads`, `sweep_road_length` [m], `sweep_rounds`: the
      sweep against the plain batched recursion (see `sweep_benchmark`): parameter sets ×
      roads members at `speed` on roads of that length, timed in that many alternating rounds.
    - `sweep_trajectory`: also run the sweep's trajectory route (simulate, then
      `ride_metrics`) and compare the metrics (quick runs: not, the target reports SKIP; the
      floor's metrics, assembled independently, are compared in every run).
    """

    road_length: float = 200.0
    spacing: float = 0.02
    speed: float = 20.0
    road_class: str = "C"
    n_profiles: int = 256
    repeats_fast: int = 15
    repeats_slow: int = 5
    rtol: float = 1e-6
    atol: float = 1e-9
    check_intervals: int = 200
    error_members: int = 8
    seed: int = 0
    time_forward: bool = True
    compiled_setup: bool = False
    sweep_parameter_sets: int = 64
    sweep_roads: int = 4
    sweep_road_length: float = 210.0
    sweep_rounds: int = 5
    sweep_trajectory: bool = True

    @classmethod
    def quick(cls) -> BenchmarkConfig:
        """1 s of road, 16 profiles, few repeats, no separate forward timing: every method
        and the gradient exercised and checked against the exact solution, in well under a
        minute."""
        return cls(
            road_length=20.0,
            n_profiles=16,
            repeats_fast=3,
            repeats_slow=2,
            check_intervals=40,
            error_members=4,
            time_forward=False,
            compiled_setup=True,
            sweep_parameter_sets=2,
            sweep_roads=2,
            sweep_road_length=20.0,
            sweep_rounds=2,
            sweep_trajectory=False,
        )


# Targets of the issue: (key, description, threshold, "max" or "min").
TARGETS = (
    ("batched_ms_per_profile", "batched bgjax time per profile [ms] <= 0.15", 0.15, "max"),
    ("batched_speedup_vs_lsim", "batched bgjax speed-up over scipy.signal.lsim >= 300", 300.0,
     "min"),
    ("single_speedup_vs_lsim", "single-profile bgjax speed-up over lsim (after compile, "
     "alternating rounds) >= 20", 20.0, "min"),
    ("bgjax_relative_error", "bgjax error relative to the exact solution <= 1e-8", 1e-8, "max"),
    ("gradient_forward_ratio", "reverse-mode gradient time / forward time <= 3", 3.0, "max"),
    ("single_first_call_s", "bgjax first call (trace + compile + run) [s] <= 2", 2.0, "max"),
    ("sweep_vs_floor", "sweep with ride_metrics per member / the plain batched recursion "
     "(alternating rounds) <= 1.2", 1.2, "max"),
    ("vmap_vs_single", "vmap of simulate per profile / one profile (alternating rounds) <= 1.0",
     1.0, "max"),
    ("sweep_metrics_vs_trajectory", "streaming sweep metrics against the trajectory route "
     "(ISO 2631 weighting by FFT), largest relative difference <= 0.005", 0.005, "max"),
)  # fmt: skip


# --------------------------------------------------------------------------------------------
# Machine and timing helpers


def device_info() -> dict:
    """The machine the benchmark ran on: CPU model, cores, JAX devices and library versions."""
    import control
    import diffrax
    import jax
    import scipy

    model = platform.processor() or ""
    try:
        lscpu = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
        for line in lscpu.splitlines():
            if line.startswith("Model name:"):
                model = line.split(":", 1)[1].strip()
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # not on every platform
        usable = os.cpu_count()
    return {
        "cpu_model": model,
        "cpu_count": os.cpu_count(),
        "cpu_usable": usable,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "jax_devices": [str(d) for d in jax.devices()],
        "jax_backend": jax.default_backend(),
        # Other work on the machine slows every timing; the load says how busy it was.
        "load_average_1_5_15_min": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "versions": {
            "jax": jax.__version__,
            "diffrax": diffrax.__version__,
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "control": control.__version__,
        },
    }


def _block(out):
    import jax

    return jax.block_until_ready(out)


# --------------------------------------------------------------------------------------------
# Reference solutions, plain numpy / scipy


def exact_reference(
    a: np.ndarray, b: np.ndarray, h: float, road: np.ndarray, road_rate: np.ndarray,
    x0: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """The exact state trajectory for a road input linear between samples, by modes.

    Over interval `k` the input is `z0 = road[k] + s (road[k+1] − road[k]) / h` and
    `ż0 = road_rate[k]` (forces zero), so `ẋ = A x + b₀ + b₁ s` there. In the modes of `A`
    (`x = V ξ`) each component obeys `ξ' = λ ξ + β₀ + β₁ s`, whose solution after one step is
    `e^{λh} ξ + h φ₁(λh) β₀ + h² φ₂(λh) β₁` with `φ₁(z) = (e^z − 1)/z`,
    `φ₂(z) = (e^z − 1 − z)/z²`; the recursion over steps is a first-order filter per mode.

    **Arguments:**

    - `a`, `b`: the state-space matrices `(n, n)`, `(n, 15)` of the full car.
    - `h`: the sample interval [s].
    - `road`, `road_rate`: `z0` samples and per-interval slopes, shape `(..., n_times, 4)`.
    - `x0`: initial states, shape `(..., n)`.

    **Returns:** the states at the samples, shape `(..., n_times, n)`.
    """
    import scipy.signal

    eigenvalues, modes = np.linalg.eig(a)
    if np.min(np.abs(eigenvalues * h)) < 1e-8:
        raise ValueError("exact_reference needs A without (near-)zero eigenvalues")
    to_modes = np.linalg.inv(modes)
    b_road, b_rate = b[:, _ROAD], b[:, _ROAD_RATE]
    b0 = road[..., :-1, :] @ b_road.T + road_rate[..., :-1, :] @ b_rate.T
    b1 = np.diff(road, axis=-2) / h @ b_road.T
    z = eigenvalues * h
    phi1 = np.expm1(z) / z
    phi2 = (np.expm1(z) - z) / z**2
    forcing = (b0 @ to_modes.T) * (h * phi1) + (b1 @ to_modes.T) * (h**2 * phi2)
    xi0 = x0 @ to_modes.T  # (..., n)
    xi = np.empty(forcing.shape[:-2] + (forcing.shape[-2] + 1, a.shape[0]), dtype=complex)
    xi[..., 0, :] = xi0
    decay = np.exp(z)
    for i in range(a.shape[0]):  # one first-order recursion per mode: ξ_{k+1} = e^{λh} ξ_k + c_k
        initial = (decay[i] * xi0[..., i])[..., None]  # the filter's state before sample 0
        xi[..., 1:, i], _ = scipy.signal.lfilter(
            [1.0], [1.0, -decay[i]], forcing[..., i], axis=-1, zi=initial
        )
    return np.real(xi @ modes.T)


def dop853_reference(
    a: np.ndarray, b: np.ndarray, h: float, road: np.ndarray, road_rate: np.ndarray,
    x0: np.ndarray, n_intervals: int,
) -> np.ndarray:  # fmt: skip
    """States at the first `n_intervals + 1` samples by DOP853 at rtol 1e-12, integrating each
    interval separately (the input's slope changes at every sample)."""
    import scipy.integrate

    b_road, b_rate = b[:, _ROAD], b[:, _ROAD_RATE]
    xs = [np.asarray(x0, dtype=float)]
    for k in range(n_intervals):
        slope = (road[k + 1] - road[k]) / h
        constant = b_rate @ road_rate[k]

        def rhs(s, x, k=k, slope=slope, constant=constant):
            return a @ x + b_road @ (road[k] + slope * s) + constant

        sol = scipy.integrate.solve_ivp(
            rhs, (0.0, h), xs[-1], method="DOP853", rtol=1e-12, atol=1e-16
        )
        if not sol.success:
            raise RuntimeError(f"DOP853 reference failed on interval {k}: {sol.message}")
        xs.append(sol.y[:, -1])
    return np.array(xs)


def static_equilibrium(a: np.ndarray, b: np.ndarray, road_start: np.ndarray) -> np.ndarray:
    """The state at rest on the road's first elevation: `A x + B_z z0 = 0`."""
    return np.linalg.solve(a, -(road_start @ b[:, _ROAD].T).T).T


# --------------------------------------------------------------------------------------------
# The methods


def _shifted_system(a, b, c, d):
    """The system in `x̃ = x − B_ż z0` with `z0` as its only input (see the module docstring)."""
    b_road, b_rate = b[:, _ROAD], b[:, _ROAD_RATE]
    return (a, a @ b_rate + b_road, c, c @ b_rate + d[:, _ROAD]), b_rate, d[:, _ROAD_RATE]


def _lsim_run(system, b_rate, d_rate, ts, road, road_rate, x0):
    import scipy.signal

    _, y, xt = scipy.signal.lsim(system, road, ts, X0=x0 - b_rate @ road[0], interp=True)
    return xt + road @ b_rate.T, y + road_rate @ d_rate.T


def _forced_response_run(system, b_rate, d_rate, ts, road, road_rate, x0):
    import control

    response = control.forced_response(
        system, T=ts, U=road.T, X0=x0 - b_rate @ road[0], return_x=True
    )
    return response.states.T + road @ b_rate.T, response.outputs.T + road_rate @ d_rate.T


def _solve_ivp_run(a, b, c, d, ts, road, road_rate, x0, rtol, atol):
    import scipy.integrate

    h = ts[1] - ts[0]
    n = ts.shape[0]
    b_road, b_rate = b[:, _ROAD], b[:, _ROAD_RATE]
    slope = np.diff(road, axis=0) / h

    def rhs(t, x):
        k = min(max(int(t / h), 0), n - 2)
        return a @ x + b_road @ (road[k] + slope[k] * (t - ts[k])) + b_rate @ road_rate[k]

    sol = scipy.integrate.solve_ivp(
        rhs, (ts[0], ts[-1]), x0, method="RK45", t_eval=ts, rtol=rtol, atol=atol
    )
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    x = sol.y.T
    u = np.concatenate([np.zeros((n, _N_FORCES)), road, road_rate], axis=1)
    return x, x @ c.T + u @ d.T


def nonlinear_half_car_benchmark(config: BenchmarkConfig) -> dict:
    """The nonlinear-geometry half car (swing-axle poses solved along the ride) on a kerb
    strike against `scipy.integrate.solve_ivp` (RK45) of an independent numpy model at equal
    tolerance: the simulation part of `experiments.nonlinear_benchmark`, which see. A quick
    run (a record under 10 s) leaves it to that script's own quick mode and reports SKIP."""
    if config.road_length / config.speed < 10.0:
        return {"status": "skipped", "reason": "quick run: see experiments.nonlinear_benchmark"}
    from experiments.nonlinear_benchmark import simulation_benchmark

    sim = simulation_benchmark(False, progress=lambda s: print(f"[benchmark] nonlinear: {s}",
                                                               flush=True))  # fmt: skip
    return {"status": "measured", **sim}


def _gpu_batched(car, inputs, config: BenchmarkConfig, n_steps: int, n_states: int):
    """Batched throughput on the first GPU, when JAX sees one (None otherwise)."""
    import jax

    gpus = [d for d in jax.devices() if d.platform == "gpu"]
    if not gpus:
        return None
    import bgjax

    try:
        car_g, inputs_g = jax.device_put((car, inputs), gpus[0])
        batched = jax.jit(jax.vmap(lambda v, i: bgjax.simulate(v, i), in_axes=(None, 0)))
        first = timed(lambda: batched(car_g, inputs_g))
        steady, times = median_time(lambda: batched(car_g, inputs_g), config.repeats_slow)
    except Exception as e:  # the GPU part is optional: report and carry on
        return {"device": str(gpus[0]), "error": f"{type(e).__name__}: {e}"}
    n = config.n_profiles
    return {
        "device": str(gpus[0]),
        "n_profiles": n,
        "time_per_profile_s": steady / n,
        "batch_time_s": steady,
        "first_call_s": first,
        "compile_s": max(first - steady, 0.0),
        "profile_steps_per_s": n * n_steps / steady,
        "state_steps_per_s": n * n_steps * n_states / steady,
    }


def floor_step_matrix(car, h):
    """The step matrix of the sweep's recursion for one car, assembled from bgjax's public
    pieces (untimed setup of the floor): `[x'; w'; y] = S [x; w; r]` with `x` the car's 14
    states, `w` the 8 states of the Wk filter (first-order hold of the heave acceleration
    samples, from rest), `r = (z_k, z_{k+1}, z_{k+2})` the four wheels' elevations at three
    samples and `y` the 9 reduced outputs: weighted heave acceleration, 4 suspension
    deflections, 4 tyre loads. See `bgjax._simulate._streaming` for the derivation."""
    import jax.numpy as jnp

    import bgjax

    lm = car.linear_model()
    a, b, c, d = lm.state_space()
    n_f, n_r = lm.sizes[2], lm.sizes[3]
    b, d = b[:, n_f:], d[:, n_f:]
    names = lm.output_names
    ca, da = c[names.index("heave_acceleration")][None], d[names.index("heave_acceleration")][None]
    rows = jnp.array([i for i, n in enumerate(names)
                      if n.startswith(("suspension_deflection", "tyre_load"))])  # fmt: skip
    phi, g1, g2 = bgjax.foh_discretisation(a, b, h)
    aw, bw, cw, dw = bgjax.iso2631_weighting("Wk").state_space()
    pw, gw1, gw2 = bgjax.foh_discretisation(aw, bw, h)
    i, o = jnp.eye(n_r), jnp.zeros((n_r, n_r))
    p0 = jnp.block([[i, o, o], [-i / h, i / h, o]])  # r -> u(t_k) = [z, ż]
    p1 = jnp.block([[o, i, o], [-i / h, i / h, o]])  # r -> u(t_{k+1}-)
    p2 = jnp.block([[o, i, o], [o, -i / h, i / h]])  # r -> u(t_{k+1}+)
    gr = (g1 - g2) @ p0 + g2 @ p1
    n, nw = a.shape[0], aw.shape[0]
    return jnp.block([
        [phi, jnp.zeros((n, nw)), gr],
        [(gw1 - gw2) @ ca + gw2 @ ca @ phi, pw, (gw1 - gw2) @ da @ p0 + gw2 @ (ca @ gr + da @ p2)],
        [dw @ ca, cw, dw @ da @ p0],
        [c[rows], jnp.zeros((rows.shape[0], nw)), d[rows] @ p0],
    ])  # fmt: skip


def floor_recursion(step_matrices, inputs, x0, n_peaks):
    """The floor: the plain batched recursion, one batched product per step, running sums of
    squares of every output and running peaks of the first `n_peaks` after the first.

    `step_matrices` `(B, n + p, n + m)`, `inputs` `(T, B, m)` (time-major), `x0` `(B, n)`.
    **Returns:** `(x_T, sums of squares (B, p), peaks (B, n_peaks))`."""
    import jax
    import jax.numpy as jnp

    n = x0.shape[1]

    def step(carry, r):
        x, squares, peaks = carry
        # contracting each S's rows in memory order: faster on a CPU than a transposed copy
        out = jnp.einsum("bji,bi->bj", step_matrices, jnp.concatenate([x, r], axis=1))
        y = out[:, n:]
        peaks = jnp.maximum(peaks, jnp.abs(y[:, 1 : 1 + n_peaks]))
        return (out[:, :n], squares + y * y, peaks), None

    p = step_matrices.shape[1] - n
    start = (x0, jnp.zeros((x0.shape[0], p), x0.dtype), jnp.zeros((x0.shape[0], n_peaks)))
    return jax.lax.scan(step, start, inputs)[0]


def _relative_difference(a: dict, b: dict) -> float:
    return float(max(np.max(np.abs(np.asarray(a[k]) / np.asarray(b[k]) - 1.0)) for k in b))


def sweep_benchmark(config: BenchmarkConfig, *, progress: Callable[[str], None] = print) -> dict:
    """`bgjax.sweep` with its default `ride_metrics` against the floor, in one process.

    Members: `sweep_parameter_sets` full cars (suspension stiffness and damping varied
    together) × `sweep_roads` ISO 8608 class C roads (independent tracks) at `speed`. The
    floor (`floor_recursion`) gets per member the sweep's step matrix and its inputs,
    precomputed (time-major, `T × B × 12`: what the sweep interpolates from the road as it
    goes) and runs the same recursion with the same augmented state and the same reduced
    outputs: it is what a batched recursion costs on this machine without any library around
    it. The ratio is the median over `sweep_rounds` alternating rounds (one sweep call and one
    floor call, each after an untimed warm-up call). The metrics of the sweep are compared
    with the trajectory route (`streaming=False`: `bgjax.simulate` of every member, then
    `ride_metrics`, weighting by FFT) and with the floor's."""
    import jax
    import jax.numpy as jnp

    import bgjax

    car0 = bgjax.FullCar(**CAR_PARAMETERS)
    wheelbase = float(car0.a + car0.b)
    n_p, n_r = config.sweep_parameter_sets, config.sweep_roads
    params = {
        "k_s": np.linspace(2.0e4, 4.0e4, n_p),
        "b_s": np.linspace(1500.0, 3000.0, n_p),
    }

    def build(p):
        return bgjax.FullCar(**dict(CAR_PARAMETERS, k_s=p["k_s"], b_s=p["b_s"]))

    progress(f"sweep: {n_p} parameter sets x {n_r} roads")
    keys = jax.random.split(jax.random.key(config.seed + 2), n_r)
    roads = [
        bgjax.iso8608_profile(k, length=config.sweep_road_length, spacing=config.spacing,
                              road_class=config.road_class, tracks=bgjax.IndependentTracks())
        for k in keys
    ]  # fmt: skip
    kw = dict(layout="full_car", wheelbase=wheelbase, chunk_size=n_p * n_r)

    def streaming():
        return bgjax.sweep(build, params, roads, [config.speed], **kw)

    first = timed(lambda: streaming().success)
    result = streaming()

    # The floor's setup (untimed): per member the step matrix, its inputs and initial state.
    h = config.spacing / config.speed
    member_params = {k: jnp.asarray(np.repeat(v, n_r)) for k, v in params.items()}
    elevations = []
    for road in roads:
        z = bgjax.wheel_inputs(road, config.speed, layout="full_car", wheelbase=wheelbase)
        z = np.asarray(z.elevation)
        # Two samples past the end, extrapolated linearly (the last slope repeated).
        z = np.concatenate([z, z[-1:] + (z[-1:] - z[-2:-1]) * np.array([[1.0], [2.0]])])
        elevations.append(z)
    n_times = elevations[0].shape[0] - 2
    member_z = np.stack([elevations[j] for _ in range(n_p) for j in range(n_r)])

    @jax.jit
    @jax.vmap
    def member_setup(p, z_start):
        car = build(p)
        lm = car.linear_model()
        q0 = jnp.linalg.solve(lm.mbk()[2], lm.input_matrices()[1] @ z_start)
        x0 = jnp.concatenate([q0, jnp.zeros(q0.shape[0] + 8)])
        return floor_step_matrix(car, h), x0, bgjax.static_tyre_loads(car)

    steps, x0, static = member_setup(member_params, jnp.asarray(member_z[:, 0]))
    inputs = jnp.asarray(
        np.concatenate([member_z[:, :-2], member_z[:, 1:-1], member_z[:, 2:]], axis=2).transpose(
            1, 0, 2
        )
    )  # (T, B, 12)
    static = np.asarray(static)
    floor_jit = jax.jit(floor_recursion, static_argnums=3)

    def floor():
        return floor_jit(steps, inputs, x0, 4)

    floor_first = timed(floor)
    _, squares, peaks = (np.asarray(x) for x in floor())
    rms = np.sqrt(squares / n_times)
    suffixes = ("_FL", "_FR", "_RL", "_RR")
    floor_metrics = {"comfort_wk": rms[:, 0]}
    for i, c in enumerate(suffixes):
        floor_metrics[f"working_space_rms{c}"] = rms[:, 1 + i]
        floor_metrics[f"working_space_peak{c}"] = peaks[:, i]
        floor_metrics[f"tyre_load_ratio{c}"] = rms[:, 5 + i] / static[:, i]
    sweep_metrics = {k: v.reshape(-1) for k, v in result.metrics.items()}

    progress("sweep and the floor, timed in turn")
    pair = paired_speedup(lambda: _block(floor()), lambda: streaming().success,
                          pairs=config.sweep_rounds, inner=1)  # fmt: skip
    # The floor above gets each member's step matrix and initial state precomputed, which the
    # sweep computes in its own time: the same comparison with that setup timed too.
    z_start = jnp.asarray(member_z[:, 0])

    def floor_with_setup():
        steps_, x0_, _ = member_setup(member_params, z_start)
        return _block(floor_jit(steps_, inputs, x0_, 4))

    with_setup = paired_speedup(floor_with_setup, lambda: streaming().success,
                                pairs=config.sweep_rounds, inner=1)  # fmt: skip

    trajectory_s = trajectory_first = versus_trajectory = None
    if config.sweep_trajectory:
        progress("sweep, trajectory route (simulate, then ride_metrics)")

        def trajectory():
            return bgjax.sweep(build, params, roads, [config.speed], streaming=False, **kw)

        trajectory_first = timed(lambda: trajectory().success)
        trajectory_s = timed(lambda: trajectory().success)
        old = trajectory()
        assert old.success.all()
        versus_trajectory = _relative_difference(result.metrics, old.metrics)
    n = n_p * n_r
    return {
        "n_members": n,
        "n_parameter_sets": n_p,
        "n_roads": n_r,
        "n_times": n_times,
        "duration_s": (n_times - 1) * h,
        "state": "14 car states + 8 Wk filter states; 12 inputs; 9 reduced outputs",
        "streaming_first_call_s": first,
        "floor_first_call_s": floor_first,
        "streaming_s_per_member": pair["slow_s"] / n,
        "floor_s_per_member": pair["fast_s"] / n,
        "ratio": pair["speedup"],
        "ratio_min": pair["ratio_min"],
        "ratio_max": pair["ratio_max"],
        "rounds": pair["pairs"],
        "floor_with_setup_s_per_member": with_setup["fast_s"] / n,
        "ratio_with_setup": with_setup["speedup"],
        "ratio_with_setup_min": with_setup["ratio_min"],
        "ratio_with_setup_max": with_setup["ratio_max"],
        "trajectory_s_per_member": None if trajectory_s is None else trajectory_s / n,
        "trajectory_first_call_s": trajectory_first,
        "all_succeeded": bool(result.success.all()),
        "streaming_vs_trajectory": versus_trajectory,
        "streaming_vs_floor": _relative_difference(sweep_metrics, floor_metrics),
    }


def run_benchmark(config: BenchmarkConfig, *, progress: Callable[[str], None] = print) -> dict:
    """Run every method on the configured road and return the results (a JSON-ready dict).

    **Arguments:**

    - `config`: what to simulate and how often to repeat.
    - `progress`: called with a line of text as each stage starts.

    **Returns:** a dict with `config`, `device`, `problem`, `reference`, `methods`,
    `gradient`, `nonlinear_half_car`, `gpu` and `targets`.
    """
    import control
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import scipy.signal

    import bgjax

    if not jax.config.jax_enable_x64:
        raise RuntimeError("the benchmark runs in float64: enable jax_enable_x64 first")
    cpu = jax.devices("cpu")[0]
    results: dict = {"config": asdict(config), "device": device_info()}
    with jax.default_device(cpu):
        car = bgjax.FullCar(**CAR_PARAMETERS)
        wheelbase = float(car.a + car.b)

        def make_inputs(key):
            road = bgjax.iso8608_profile(
                key, length=config.road_length, spacing=config.spacing,
                road_class=config.road_class, tracks=bgjax.IndependentTracks(),
            )  # fmt: skip
            return bgjax.wheel_inputs(road, config.speed, layout="full_car", wheelbase=wheelbase)

        progress("road profiles")
        inputs = (jax.jit(make_inputs) if config.compiled_setup else make_inputs)(
            jax.random.key(config.seed)
        )
        keys = jax.random.split(jax.random.key(config.seed + 1), config.n_profiles)
        batch = jax.jit(jax.vmap(make_inputs))(keys)
        ts = np.asarray(inputs.ts)
        h = float(ts[1] - ts[0])
        road, road_rate = np.asarray(inputs.elevation), np.asarray(inputs.elevation_rate)
        a, b, c, d = (np.asarray(m) for m in car.state_space())
        n_states, n_steps = a.shape[0], ts.shape[0] - 1
        x0 = static_equilibrium(a, b, road[0])
        results["problem"] = {
            "model": "bgjax.FullCar (7 DOF, no suspension geometry)",
            "parameters": CAR_PARAMETERS,
            "n_states": n_states,
            "n_outputs": c.shape[0],
            "n_times": ts.shape[0],
            "time_step_s": h,
            "duration_s": float(ts[-1] - ts[0]),
            "road": f"ISO 8608 class {config.road_class}, independent tracks, "
            f"{config.road_length} m at {config.spacing} m spacing",
            "speed_m_per_s": config.speed,
            "wheelbase_m": wheelbase,
        }

        progress("exact reference (modal) and its DOP853 cross-check")
        exact = exact_reference(a, b, h, road, road_rate, x0)
        n_check = min(config.check_intervals, n_steps)
        dop = dop853_reference(a, b, h, road, road_rate, x0, n_check)
        results["reference"] = {
            "method": "modal closed form per interval, scipy.signal.lfilter recursion",
            "dop853_check_intervals": n_check,
            "dop853_relative_difference": relative_error(exact[: n_check + 1], dop),
        }

        methods: dict = {}

        progress("bgjax, one profile")
        single = jax.jit(lambda vehicle, i: bgjax.simulate(vehicle, i))
        first = timed(lambda: single(car, inputs))
        steady, times = median_time(lambda: single(car, inputs), config.repeats_fast)
        out = single(car, inputs)
        methods["bgjax_single"] = dict(
            label="bgjax exact, one profile", n_profiles=1, time_per_profile_s=steady,
            first_call_s=first, compile_s=max(first - steady, 0.0), repeats=len(times),
            best_time_per_profile_s=min(times),
            relative_error=relative_error(np.asarray(out.states), exact),
        )  # fmt: skip

        progress(f"bgjax, {config.n_profiles} profiles (vmap)")
        batched = jax.jit(jax.vmap(lambda v, i: bgjax.simulate(v, i), in_axes=(None, 0)))
        first = timed(lambda: batched(car, batch))
        steady, times = median_time(lambda: batched(car, batch), config.repeats_slow)
        states = np.asarray(batched(car, batch).states[: config.error_members])
        del out
        sub = jax.tree.map(lambda x: np.asarray(x[: config.error_members]), batch)
        sub_road, sub_rate = np.asarray(sub.elevation), np.asarray(sub.elevation_rate)
        sub_x0 = np.stack([static_equilibrium(a, b, r[0]) for r in sub_road])
        sub_exact = exact_reference(a, b, h, sub_road, sub_rate, sub_x0)
        n = config.n_profiles
        methods["bgjax_batched"] = dict(
            label=f"bgjax exact, vmap over {n} profiles", n_profiles=n,
            time_per_profile_s=steady / n, batch_time_s=steady, first_call_s=first,
            compile_s=max(first - steady, 0.0), repeats=len(times),
            best_time_per_profile_s=min(times) / n,
            relative_error=relative_error(states, sub_exact),
            profile_steps_per_s=n * n_steps / steady,
            state_steps_per_s=n * n_steps * n_states / steady,
        )  # fmt: skip
        del states
        progress(f"vmap of simulate over {n} profiles and one profile, timed in turn")
        pair = paired_speedup(
            lambda: _block(single(car, inputs)),
            lambda: _block(batched(car, batch)),
            pairs=config.repeats_slow,
        )
        # What no batched route avoids and one record does not pay: the batch's trajectories
        # in fresh memory (XLA fills each output buffer before writing it; one record's
        # buffers are reused from the allocator, in cache). Timed alone, in turn with the
        # batched call.
        structure = jax.eval_shape(batched, car, batch)
        fill = jax.jit(lambda: jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), structure))
        buffers = paired_speedup(lambda: _block(fill()), lambda: _block(batched(car, batch)),
                                 pairs=config.repeats_slow)  # fmt: skip
        # The loop a user would write instead of vmap: one record at a time, every result
        # kept (its buffers are the batch's size in all, from the allocator's reused heap).
        records = [jax.tree.map(lambda x, i=i: x[i], batch) for i in range(n)]

        def loop_kept():
            kept = [single(car, r) for r in records]
            return _block(kept)

        loop_kept()
        loop = paired_speedup(loop_kept, lambda: _block(batched(car, batch)),
                              pairs=config.repeats_slow, inner=1)  # fmt: skip
        results["vmap_vs_single_paired"] = {
            "vs_loop_keeping_results": loop["speedup"],
            "vs_loop_keeping_results_min": loop["ratio_min"],
            "vs_loop_keeping_results_max": loop["ratio_max"],
            "loop_keeping_results_per_profile_s": loop["fast_s"] / n,
            **pair,
            "n_profiles": n,
            "per_profile_ratio": pair["speedup"] / n,
            "per_profile_ratio_min": pair["ratio_min"] / n,
            "per_profile_ratio_max": pair["ratio_max"] / n,
            # the output buffers' share of the batched call (median over rounds)
            "output_buffers_share": 1.0 / buffers["speedup"],
            "output_buffers_per_profile_s": buffers["fast_s"] / n,
        }  # fmt: skip

        shifted, b_rate, d_rate = _shifted_system(a, b, c, d)
        progress("scipy.signal.lsim")
        lsim_system = scipy.signal.StateSpace(*shifted)

        def lsim():
            return _lsim_run(lsim_system, b_rate, d_rate, ts, road, road_rate, x0)

        first = timed(lsim)
        steady, times = median_time(lsim, config.repeats_fast)
        methods["scipy_lsim"] = dict(
            label="scipy.signal.lsim (interp=True, shifted state)", n_profiles=1,
            time_per_profile_s=steady, first_call_s=first, compile_s=None, repeats=len(times),
            best_time_per_profile_s=min(times),
            relative_error=relative_error(lsim()[0], exact),
        )  # fmt: skip

        progress("python-control forced_response")
        control_system = control.ss(*shifted)

        def forced():
            return _forced_response_run(control_system, b_rate, d_rate, ts, road, road_rate, x0)

        first = timed(forced)
        steady, times = median_time(forced, config.repeats_fast)
        methods["control_forced_response"] = dict(
            label="python-control forced_response (shifted state)", n_profiles=1,
            time_per_profile_s=steady, first_call_s=first, compile_s=None, repeats=len(times),
            best_time_per_profile_s=min(times),
            relative_error=relative_error(forced()[0], exact),
        )  # fmt: skip

        progress("scipy solve_ivp RK45")

        def ivp():
            return _solve_ivp_run(a, b, c, d, ts, road, road_rate, x0, config.rtol, config.atol)

        first = timed(ivp)
        steady, times = median_time(ivp, config.repeats_slow)
        methods["scipy_solve_ivp_rk45"] = dict(
            label=f"scipy solve_ivp RK45 (rtol {config.rtol:g}, atol {config.atol:g})",
            n_profiles=1, time_per_profile_s=steady, first_call_s=first, compile_s=None,
            repeats=len(times), relative_error=relative_error(ivp()[0], exact),
            best_time_per_profile_s=min(times),
        )  # fmt: skip

        progress("bgjax diffrax path (Tsit5, adaptive)")
        adaptive = jax.jit(lambda v, i: bgjax.simulate(
            v, i, method="diffrax", rtol=config.rtol, atol=config.atol))  # fmt: skip
        first = timed(lambda: adaptive(car, inputs))
        steady, times = median_time(lambda: adaptive(car, inputs), config.repeats_slow)
        methods["bgjax_diffrax_tsit5"] = dict(
            label=f"bgjax diffrax Tsit5 (rtol {config.rtol:g}, atol {config.atol:g})",
            n_profiles=1, time_per_profile_s=steady, first_call_s=first,
            compile_s=max(first - steady, 0.0), repeats=len(times),
            best_time_per_profile_s=min(times),
            relative_error=relative_error(np.asarray(adaptive(car, inputs).states), exact),
        )  # fmt: skip

        lsim_time = methods["scipy_lsim"]["time_per_profile_s"]
        for m in methods.values():
            m["speedup_vs_lsim"] = lsim_time / m["time_per_profile_s"]
        results["methods"] = methods

        # The single-profile target from alternating rounds of both, so that both sides of a
        # ratio see the same load (the medians above were taken minutes apart).
        progress("bgjax one profile and lsim, timed in turn")
        results["single_vs_lsim_paired"] = paired_speedup(
            lambda: _block(single(car, inputs)), lsim, pairs=config.repeats_fast
        )

        progress("gradient of the mean squared heave acceleration")

        def loss(vehicle, i):
            ride = bgjax.simulate(vehicle, i, outputs=["heave_acceleration"])
            return jnp.mean(ride["heave_acceleration"] ** 2)

        gradient = eqx.filter_jit(eqx.filter_grad(loss))
        if config.time_forward:
            forward = eqx.filter_jit(loss)
            first_forward = timed(lambda: forward(car, inputs))
            t_forward, _ = median_time(lambda: forward(car, inputs), config.repeats_fast)
        else:  # the same scalar from the one-profile simulation (compiled above), untimed

            def forward(vehicle, i):
                heave = np.asarray(single(vehicle, i)["heave_acceleration"])
                return np.mean(heave**2)

            first_forward = t_forward = None
        first_gradient = timed(lambda: gradient(car, inputs))
        t_gradient, _ = median_time(lambda: gradient(car, inputs), config.repeats_fast)
        grads = gradient(car, inputs)
        # Central difference along k_s (all corners scaled together) as a sanity check.
        eps = 1e-5
        scaled = [eqx.tree_at(lambda v: v.k_s, car, car.k_s * (1 + s)) for s in (eps, -eps)]
        fd = float(forward(scaled[0], inputs) - forward(scaled[1], inputs)) / (2 * eps)
        ad = float(jnp.sum(grads.k_s * car.k_s))
        leaves = [np.asarray(x) for x in jax.tree.leaves(eqx.filter(grads, eqx.is_inexact_array))]
        results["gradient"] = {
            "scalar": "mean squared heave acceleration",
            "with_respect_to": "every array parameter of the FullCar",
            "n_parameters": int(sum(x.size for x in leaves)),
            "forward_s": t_forward,
            "gradient_s": t_gradient,
            "ratio": None if t_forward is None else t_gradient / t_forward,
            "forward_first_call_s": first_forward,
            "gradient_first_call_s": first_gradient,
            "gradient_compile_s": max(first_gradient - t_gradient, 0.0),
            "finite_difference_check_k_s": abs(ad - fd) / max(abs(fd), 1e-300),
            "all_finite": bool(all(np.all(np.isfinite(x)) for x in leaves)),
        }

        results["sweep"] = sweep_benchmark(config, progress=progress)

    results["nonlinear_half_car"] = nonlinear_half_car_benchmark(config)
    progress("GPU (only where JAX sees one)")
    results["gpu"] = _gpu_batched(car, batch, config, n_steps, n_states)

    measured = {
        "batched_ms_per_profile": 1e3 * methods["bgjax_batched"]["time_per_profile_s"],
        "batched_speedup_vs_lsim": methods["bgjax_batched"]["speedup_vs_lsim"],
        "single_speedup_vs_lsim": results["single_vs_lsim_paired"]["speedup"],
        "bgjax_relative_error": max(
            methods["bgjax_single"]["relative_error"], methods["bgjax_batched"]["relative_error"]
        ),
        "gradient_forward_ratio": results["gradient"]["ratio"],
        "single_first_call_s": methods["bgjax_single"]["first_call_s"],
        "sweep_vs_floor": results["sweep"]["ratio"],
        "vmap_vs_single": results["vmap_vs_single_paired"]["per_profile_ratio"],
        "sweep_metrics_vs_trajectory": results["sweep"]["streaming_vs_trajectory"],
    }
    targets = []
    for key, description, threshold, kind in TARGETS:
        value = measured[key]
        if value is None:  # not measured in this run (the forward timing of a quick run)
            targets.append(
                dict(
                    key=key,
                    target=description,
                    threshold=threshold,
                    measured=None,
                    factor_of_target=None,
                    status="SKIP",
                )
            )
            continue
        ok = value <= threshold if kind == "max" else value >= threshold
        # How far off: the factor by which the measurement misses (or beats) the target.
        factor = value / threshold if kind == "max" else threshold / value
        targets.append(
            dict(
                key=key,
                target=description,
                threshold=threshold,
                measured=value,
                factor_of_target=factor,
                status=pass_fail(ok),
            )
        )
    target = "nonlinear half car >= 100x faster than solve_ivp at equal tolerance"
    if results["nonlinear_half_car"]["status"] == "measured":
        tight = results["nonlinear_half_car"]["runs"][-1]
        targets.append(dict(key="nonlinear_half_car_speedup_vs_solve_ivp",
                            target=f"{target} (rtol {tight['rtol']:g})", threshold=100.0,
                            measured=tight["speedup"], factor_of_target=tight["speedup"] / 100.0,
                            status=pass_fail(tight["speedup"] >= 100.0)))  # fmt: skip
    else:
        targets.append(dict(key="nonlinear_half_car_speedup_vs_solve_ivp", target=target,
                            threshold=100.0, measured=None, factor_of_target=None,
                            status="SKIP"))  # fmt: skip
    results["targets"] = targets
    return results


# --------------------------------------------------------------------------------------------
# Output


def _fmt(x, spec: str = ".3g") -> str:
    return "—" if x is None else format(x, spec)


def markdown_table(results: dict) -> str:
    """The results as Markdown: the problem, one row per method, the gradient and the targets."""
    p, dev = results["problem"], results["device"]
    lines = [
        "# bgjax simulation benchmark",
        "",
        f"{p['model']}, {p['road']}, {p['speed_m_per_s']} m/s: {p['duration_s']:g} s at "
        f"{1 / p['time_step_s']:g} Hz ({p['n_times']} samples), float64."
        + (" **Quick mode: not representative.**" if results.get("quick") else ""),
        "",
        f"Machine: {dev['cpu_model']}, {dev['cpu_usable']} usable of {dev['cpu_count']} CPU "
        f"cores (load average {_fmt((dev['load_average_1_5_15_min'] or [None])[0], '.2f')} at "
        f"the start); JAX {dev['versions']['jax']}, devices {', '.join(dev['jax_devices'])}.",
        "",
        "| method | profiles | time per profile [ms], median | best | first call [s] "
        "| compile [s] | speed-up vs lsim | relative error |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for m in results["methods"].values():
        lines.append(
            f"| {m['label']} | {m['n_profiles']} | {_fmt(1e3 * m['time_per_profile_s'])} "
            f"| {_fmt(1e3 * m['best_time_per_profile_s'])} | {_fmt(m['first_call_s'])} "
            f"| {_fmt(m['compile_s'])} "
            f"| {_fmt(m['speedup_vs_lsim'])} | {_fmt(m['relative_error'], '.2e')} |"
        )
    g, r = results["gradient"], results["reference"]
    forward = ("not timed (quick)" if g["forward_s"] is None
               else f"{_fmt(1e3 * g['forward_s'])} ms")  # fmt: skip
    lines += [
        "",
        f"Gradient of the {g['scalar']} w.r.t. {g['n_parameters']} car parameters: forward "
        f"{forward}, reverse-mode gradient {_fmt(1e3 * g['gradient_s'])} "
        f"ms, ratio {_fmt(g['ratio'])} (gradient first call {_fmt(g['gradient_first_call_s'])} "
        f"s; central-difference check along k_s: {_fmt(g['finite_difference_check_k_s'], '.1e')}"
        ").",
        "",
        f"Exact solution: {r['method']}; against DOP853 (rtol 1e-12) on the first "
        f"{r['dop853_check_intervals']} intervals: {_fmt(r['dop853_relative_difference'], '.1e')}"
        ".",
        "",
    ]
    nl = results["nonlinear_half_car"]
    for r in nl.get("runs", []):
        lines += [
            f"Nonlinear-geometry half car, kerb strike ({nl['samples']} samples, "
            f"{nl['duration_s']:g} s), rtol {r['rtol']:g}: bgjax {1e3 * r['bgjax_s']:.2f} ms "
            f"per run ({1e3 * r['bgjax_batched_s_per_run']:.2f} ms per run in a batch of "
            f"{r['batch_size']}), solve_ivp RK45 {1e3 * r['scipy_s']:.1f} ms: "
            f"{r['speedup']:.1f}x ({r['speedup_batched']:.1f}x batched); errors against DOP853 "
            f"(rtol 1e-12) {r['bgjax_error']:.1e} and {r['scipy_error']:.1e}.",
            "",
        ]
    gpu = results.get("gpu")
    if gpu is None:
        lines += ["GPU: none visible to JAX on this machine.", ""]
    elif "error" in gpu:
        lines += [f"GPU {gpu['device']}: failed ({gpu['error']}).", ""]
    else:
        lines += [
            f"GPU {gpu['device']}: {gpu['n_profiles']} profiles, "
            f"{_fmt(1e3 * gpu['time_per_profile_s'])} ms per profile, "
            f"{_fmt(gpu['state_steps_per_s'])} state-steps/s "
            f"({_fmt(gpu['profile_steps_per_s'])} profile-steps/s), first call "
            f"{_fmt(gpu['first_call_s'])} s.",
            "",
        ]
    pair = results["single_vs_lsim_paired"]
    lines += [
        f"Alternating rounds, one profile: {pair['pairs']} rounds of one lsim run and a block "
        f"of {pair['inner']} bgjax runs, each after an untimed warm-up call: bgjax "
        f"{_fmt(1e3 * pair['fast_s'])} ms, lsim {_fmt(1e3 * pair['slow_s'])} ms (medians), "
        f"speed-up "
        f"{_fmt(pair['speedup'])} (median of the rounds' ratios; range "
        f"{_fmt(pair['ratio_min'])}–{_fmt(pair['ratio_max'])}).",
        "",
    ]
    sw, vm = results["sweep"], results["vmap_vs_single_paired"]
    trajectory = ("not run (quick)" if sw["trajectory_s_per_member"] is None
                  else f"{_fmt(1e3 * sw['trajectory_s_per_member'])} ms")  # fmt: skip
    lines += [
        f"Sweep, {sw['n_members']} members ({sw['n_parameter_sets']} full cars x "
        f"{sw['n_roads']} roads, {sw['duration_s']:.3g} s at {1 / p['time_step_s']:g} Hz; "
        f"{sw['state']}): `bgjax.sweep` with `ride_metrics` "
        f"{_fmt(1e3 * sw['streaming_s_per_member'])} ms per member, the plain batched "
        f"recursion (the floor) {_fmt(1e3 * sw['floor_s_per_member'])} ms: ratio "
        f"{_fmt(sw['ratio'])} (median of {sw['rounds']} alternating rounds; range "
        f"{_fmt(sw['ratio_min'])}–{_fmt(sw['ratio_max'])}); with the floor's per-member "
        f"setup (step matrices, initial states) timed too, which the sweep does in its own "
        f"time: {_fmt(1e3 * sw['floor_with_setup_s_per_member'])} ms, ratio "
        f"{_fmt(sw['ratio_with_setup'])} (range {_fmt(sw['ratio_with_setup_min'])}–"
        f"{_fmt(sw['ratio_with_setup_max'])}). Trajectory route (simulate, then "
        f"ride_metrics with the FFT weighting) {trajectory} per member. Metrics, largest "
        f"relative difference: streaming against the trajectory "
        f"route {_fmt(sw['streaming_vs_trajectory'], '.1e')}, against the floor's "
        f"{_fmt(sw['streaming_vs_floor'], '.1e')}.",
        "",
        f"vmap of simulate over {vm['n_profiles']} profiles against one profile, "
        f"{vm['pairs']} alternating rounds (one batched call, {vm['inner']} single calls): "
        f"per profile {_fmt(vm['per_profile_ratio'])} x one profile (range "
        f"{_fmt(vm['per_profile_ratio_min'])}–{_fmt(vm['per_profile_ratio_max'])}). Of the "
        f"batched call, filling its output buffers in fresh memory alone (what one profile, "
        f"its buffers reused in cache, does not pay) is {_fmt(100 * vm['output_buffers_share'])} % "
        f"({_fmt(1e3 * vm['output_buffers_per_profile_s'])} ms per profile). A loop over the "
        f"records that keeps every result takes "
        f"{_fmt(1e3 * vm['loop_keeping_results_per_profile_s'])} ms per profile; the batched "
        f"call {_fmt(vm['vs_loop_keeping_results'])} x that loop's time (range "
        f"{_fmt(vm['vs_loop_keeping_results_min'])}–{_fmt(vm['vs_loop_keeping_results_max'])}).",
        "",
        "| target | measured | status |",
        "|---|---:|---|",
    ]
    for t in results["targets"]:
        lines.append(f"| {t['target']} | {_fmt(t['measured'])} | {t['status']} |")
    return "\n".join(lines) + "\n"


def main(quick: bool = False, out_dir: str | os.PathLike | None = None, *,
         force: bool = False) -> dict:  # fmt: skip
    """Run the benchmark and write `benchmark.json` and `benchmark.md`.

    **Arguments:**

    - `quick`: 1 s of road, 16 profiles, few repeats, no separate forward timing, compiled
      with most XLA optimisations off (`experiments._common.quick_compilation`): every
      method and its error against the exact solution, and the gradient's
      finite-difference check, in well under a minute; the timings are not representative.
    - `out_dir`: output folder; default a new timestamped folder under `out/benchmark/`
      (relative to the current directory). Existing result files there are never replaced
      unless `force=True`.
    - `force`: allow replacing `benchmark.json` / `benchmark.md` in `out_dir`.

    **Returns:** the results dict, with `"files"` naming the files written.

    Enables float64 in JAX (the benchmark is defined in float64).
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    out = default_out_dir("benchmark", quick) if out_dir is None else Path(out_dir)
    names = (out / "benchmark.json", out / "benchmark.md")
    refuse_existing(names, force)  # refuse before spending minutes on the run
    config = BenchmarkConfig.quick() if quick else BenchmarkConfig()
    with quick_compilation(quick):
        results = run_benchmark(config, progress=lambda s: print(f"[benchmark] {s}", flush=True))
    results["quick"] = quick
    check_finite(results, label="benchmark result ")
    table = markdown_table(results)
    texts = (json.dumps(results, indent=2, allow_nan=False) + "\n", table)
    files = write_outputs(names, texts, force=force)  # refuses again unless `force`
    print(table)
    print(f"written: {names[0]} and {names[1]}")
    results["files"] = files
    return results


if __name__ == "__main__":
    sys.exit(
        run_cli(
            main,
            "benchmark",
            __doc__,
            quick_help="1 s of road, 16 profiles",
            out_help="output folder (default: a new timestamped folder under out/benchmark/)",
            force_help="replace existing result files in --out",
        )
    )
