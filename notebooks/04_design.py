# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.7
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 4 · Suspension design: comfort against road holding
#
# Every ride metric in bgjax is a differentiable function of the suspension parameters, so a
# design can be optimised by gradient descent through the simulation. This notebook takes a
# quarter car over ISO 8608 class B, C and D roads at 36 and 90 km/h and
#
# 1. traces the comfort / road-holding Pareto front with the RMS suspension working space
#    limited to 25 mm on every road and speed, all weights in one batched optimisation
#    (`bgjax.pareto_front`: augmented Lagrangian, optax Adam); its comfort-only end is the
#    most comfortable design within the limit, the one `bgjax.design` finds on its own,
# 2. checks both against a brute-force map of the design space (`bgjax.sweep` over a grid).
#
# Road holding is the dynamic tyre-load ratio: RMS dynamic tyre load over the static load.

# %%
import equinox as eqx
import jax
import matplotlib.pyplot as plt
import numpy as np

import bgjax

# float64 before any array is made: bgjax never changes JAX's global configuration itself.
jax.config.update("jax_enable_x64", True)

# %% [markdown]
# ## The problem
#
# Start: `bgjax.example_quarter_car()` (20 kN/m spring, 1.5 kN s/m damper). Free: the spring
# stiffness between 10 and 40 kN/m (a body frequency of about 0.9 to 1.8 Hz) and the
# damping (any positive value, moved in log space). Three 60 m roads, one per class, each
# driven at both speeds: six runs per design evaluation, simulated exactly.

# %%
car = bgjax.example_quarter_car()
classes = ["B", "C", "D"]
roads = [bgjax.iso8608_profile(jax.random.key(i), length=60.0, spacing=0.05, road_class=c)
         for i, c in enumerate(classes)]  # fmt: skip
road_labels = [f"class {c}" for c in classes]
speeds = [10.0, 25.0]  # [m/s]
free = {"k_s": (1.0e4, 4.0e4), "b_s": None}
limits = {"working_space_rms": 0.025}  # [m], on every road and speed

# %% [markdown]
# ## 1. The Pareto front, and the most comfortable design within the working space
#
# Design `i` minimises `(1 − w_i)·a_w/a_w,0 + w_i·τ/τ_0` under the limit. Five weights,
# optimised together: one compilation, one loop. The `w = 0` design minimises comfort alone:
# `bgjax.design(car, roads, speeds, free=free, limits=limits, steps=250)` returns the same
# design by itself, at the price of compiling its own optimiser step.

# %%
weights = np.linspace(0.0, 1.0, 5)
front = bgjax.pareto_front(
    car,
    roads,
    speeds,
    free=free,
    weights=weights,
    limits=limits,
    steps=250,
    road_labels=road_labels,
)
print(front.format_table())

best = 0  # the w = 0 design: comfort only
limit = front.limits["working_space_rms"]
print(
    f"\ncomfort only (w = 0): k_s {front.start[0]:.0f} -> {front.parameters[best, 0]:.0f} N/m, "
    f"b_s {front.start[1]:.0f} -> {front.parameters[best, 1]:.0f} N s/m"
)
print(
    f"  comfort a_w {front.comfort[best]:.4f} m/s², tyre-load ratio "
    f"{front.road_holding[best]:.4f} (batch means over the six runs)"
)
print(
    f"  worst working space RMS {1e3 * front.worst['working_space_rms'][best]:.2f} mm "
    f"(limit {1e3 * limit:.0f} mm): {'ok' if front.satisfied[best] else 'VIOLATED'}"
)

# %%
history = {k: v[:, best] for k, v in front.history.items()}
steps = np.arange(history["objective"].size)
fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 3.8))
ax0.plot(steps, history["comfort"], color="tab:blue")
ax0.set(
    xlabel="optimiser step",
    ylabel="comfort a_w [m/s²]",
    title="w = 0: comfort (minimised) and road holding (not)",
)
ax0.tick_params(axis="y", colors="tab:blue")
twin = ax0.twinx()
twin.plot(steps, history["road_holding"], color="tab:orange")
twin.set_ylabel("tyre-load ratio [-]", color="tab:orange")
twin.tick_params(axis="y", colors="tab:orange")
ax1.plot(steps, 100 * history["max_violation"], color="tab:red")
ax1.set(
    xlabel="optimiser step",
    ylabel="worst run above the limit [%]",
    title="Working-space limit (augmented Lagrangian)",
)
ax1.tick_params(axis="y", colors="tab:red")
twin = ax1.twinx()
twin.semilogy(steps, history["penalty"], color="tab:purple")
twin.set_ylabel("penalty μ", color="tab:purple")
twin.tick_params(axis="y", colors="tab:purple")
for ax in (ax0, ax1):
    ax.grid(alpha=0.3)
fig.tight_layout()
plt.show()

# %% [markdown]
# ## 2. A brute-force map of the design space
#
# One `bgjax.sweep` evaluates a 14 × 14 grid of `(k_s, b_s)` on all six runs, plus the
# start and the Pareto designs (to check the optimiser's numbers against an independent
# evaluation). The hatched region breaks the working-space limit on at least one run.

# %%
k_grid = np.geomspace(1.0e4, 4.0e4, 14)
b_grid = np.geomspace(300.0, 5000.0, 14)
K, B = np.meshgrid(k_grid, b_grid)
designs = front.parameters  # (n_weights, 2): k_s, b_s
parameters = {
    "k_s": np.concatenate([K.ravel(), designs[:, 0], [float(car.k_s)]]),
    "b_s": np.concatenate([B.ravel(), designs[:, 1], [float(car.b_s)]]),
}


def build(p):
    return eqx.tree_at(lambda c: (c.k_s, c.b_s), car, (p["k_s"], p["b_s"]))


mapped = bgjax.sweep(
    build, parameters, roads, speeds, layout="quarter_car", road_labels=road_labels
)
comfort = mapped.metrics["comfort_wk"].mean(axis=(1, 2))  # the design's batch means
road_holding = mapped.metrics["tyre_load_ratio"].mean(axis=(1, 2))
working_space = mapped.metrics["working_space_rms"].max(axis=(1, 2))  # worst run
n_grid = K.size
pareto = slice(n_grid, n_grid + weights.size)
check = np.abs(comfort[pareto] - front.comfort).max()
check_ws = np.abs(working_space[pareto] - front.worst["working_space_rms"]).max()
print(
    f"{mapped.shape[0]} designs × {mapped.shape[1]} roads × {mapped.shape[2]} speeds; "
    f"max |comfort(sweep) − comfort(pareto_front)| = {check:.1e} m/s², "
    f"max |worst working space(sweep) − pareto_front.worst| = {check_ws:.1e} m"
)

# the comfort-only design against the start (the sweep's last design), run by run
start_run, best_run = -1, n_grid + best
runs = mapped.metrics
print(
    f"\nbatch means, start -> w = 0: comfort a_w {comfort[start_run]:.4f} -> "
    f"{comfort[best_run]:.4f} m/s², tyre-load ratio {road_holding[start_run]:.4f} -> "
    f"{road_holding[best_run]:.4f}"
)
print(f"{'run':<10} {'speed':>8}  {'comfort a_w [m/s²]':>20}  {'working space RMS [mm]':>24}")
for j, label in enumerate(road_labels):
    for k, v in enumerate(speeds):
        print(
            f"{label:<10} {3.6 * v:5.0f} km/h {runs['comfort_wk'][start_run, j, k]:8.3f} -> "
            f"{runs['comfort_wk'][best_run, j, k]:5.3f}   "
            f"{1e3 * runs['working_space_rms'][start_run, j, k]:8.1f} -> "
            f"{1e3 * runs['working_space_rms'][best_run, j, k]:5.1f}"
        )

# %%
grid = (slice(0, n_grid),)
fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(13, 5))

ax0.plot(front.road_holding, front.comfort, "-", color="0.6", zorder=1)
points = ax0.scatter(
    front.road_holding,
    front.comfort,
    c=weights,
    cmap="viridis",
    vmin=0,
    vmax=1,
    s=60,
    zorder=2,
    edgecolors="k",
    label="Pareto designs",
)
fig.colorbar(points, ax=ax0, label="road-holding weight w")
ax0.plot(road_holding[-1], comfort[-1], "s", color="k", ms=8, label="start design")
ax0.plot(
    front.road_holding[best],
    front.comfort[best],
    "*",
    color="tab:red",
    ms=16,
    mec="k",
    label="w = 0: comfort only",
)
feasible = working_space[grid] <= limits["working_space_rms"]
ax0.plot(
    road_holding[grid][feasible],
    comfort[grid][feasible],
    ".",
    color="0.8",
    ms=3,
    zorder=0,
    label="grid designs within the limit",
)
ax0.set(
    xlabel="road holding: dynamic tyre-load ratio [-]  (better ←)",
    ylabel="comfort: Wk-weighted RMS body acceleration [m/s²]  (better ↓)",
    title="Comfort / road-holding trade-off, working space ≤ 25 mm RMS",
    xlim=(0.195, 0.30),
    ylim=(0.75, 1.6),
)
ax0.grid(alpha=0.3)
ax0.legend(fontsize=8, loc="upper right")

shape = K.shape
levels = [0.7, 0.8, 0.9, 1.0, 1.2, 1.4]
lines = ax1.contour(
    K / 1e3, B, comfort[grid].reshape(shape), levels=levels, colors="tab:blue", linewidths=1
)
ax1.clabel(lines, fontsize=7, fmt="%.1f m/s²")
lines = ax1.contour(K / 1e3, B, road_holding[grid].reshape(shape),
                    levels=[0.205, 0.21, 0.22, 0.24, 0.27], colors="tab:orange",
                    linewidths=1, linestyles="--")  # fmt: skip
ax1.clabel(lines, fontsize=7, fmt="%.3f")
ax1.contourf(
    K / 1e3,
    B,
    working_space[grid].reshape(shape),
    levels=[limits["working_space_rms"], np.inf],
    colors="none",
    hatches=["///"],
)
ax1.contour(
    K / 1e3,
    B,
    working_space[grid].reshape(shape),
    levels=[limits["working_space_rms"]],
    colors="k",
    linewidths=1.5,
)
ax1.scatter(
    designs[:, 0] / 1e3,
    designs[:, 1],
    c=weights,
    cmap="viridis",
    vmin=0,
    vmax=1,
    s=60,
    zorder=3,
    edgecolors="k",
)
ax1.plot(float(car.k_s) / 1e3, float(car.b_s), "s", color="k", ms=8)
ax1.plot(designs[best, 0] / 1e3, designs[best, 1], "*", color="tab:red", ms=16, mec="k")
ax1.plot([], [], color="tab:blue", label="comfort a_w [m/s²]")
ax1.plot([], [], "--", color="tab:orange", label="tyre-load ratio [-]")
ax1.plot([], [], color="k", label="working-space limit (hatched: violated)")
ax1.set(
    xscale="log",
    yscale="log",
    xlabel="spring stiffness k_s [kN/m]",
    ylabel="damping b_s [N s/m]",
    title="Design space: batch means over the six runs",
)
ax1.set_xticks([10, 15, 20, 30, 40], ["10", "15", "20", "30", "40"])
ax1.set_yticks([300, 500, 1000, 2000, 5000], ["300", "500", "1000", "2000", "5000"])
ax1.minorticks_off()
ax1.legend(fontsize=8, loc="lower right", framealpha=0.95)
fig.tight_layout()
plt.show()

# %% [markdown]
# Comfort wants a soft spring and little damping; road holding wants damping near
# 2 kN s/m and barely cares about the spring; the working-space limit stops the soft,
# lightly damped corner. The Pareto designs run from the limit (comfort) to the tyre-load
# minimum (road holding), and the sweep's brute-force numbers at the designs agree with
# the optimiser's.
