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
# # 3 · Identifying suspension parameters from ride data
#
# Given a measured run (road under the wheel, body acceleration, suspension travel),
# `bgjax.fit` finds the stiffness and damping that reproduce it, with honest uncertainty.
# Here the "measurement" is synthetic, so the truth is known and the fit can be judged:
#
# 1. simulate a quarter car with known parameters over an ISO 8608 class C road and add
#    sensor noise,
# 2. write the run as a ride-data file and load it back, as a real measurement would arrive,
# 3. fit spring stiffness `k_s` and damping `b_s` from a wrong start (Levenberg–Marquardt,
#    gradients through the simulation),
# 4. compare estimate, 95 % interval and truth; plot measured against fitted, the convergence
#    and the loss landscape with the confidence ellipse.

# %%
import json
import tempfile
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import bgjax

# float64 before any array is made: bgjax never changes JAX's global configuration itself.
jax.config.update("jax_enable_x64", True)

# %% [markdown]
# ## A synthetic measurement
#
# The truth is `bgjax.example_quarter_car()` (a 1.2 Hz body, 11 Hz wheel hop). A 6 s run at
# 15 m/s sampled at 200 Hz, with white sensor noise of 0.05 m/s² on the body accelerometer
# and 0.3 mm on the suspension travel sensor.

# %%
truth = bgjax.example_quarter_car()
road = bgjax.iso8608_profile(jax.random.key(1), length=90.0, spacing=0.075, road_class="C")
inputs = bgjax.wheel_inputs(road, 15.0, layout="quarter_car")  # 0.075 m / 15 m/s = 5 ms
channels = ("sprung_acceleration", "suspension_deflection")
units = ("m/s^2", "m")
noise_rms = np.array([0.05, 3e-4])

clean = eqx.filter_jit(bgjax.simulate)(truth, inputs, outputs=channels)
noise = noise_rms * np.random.default_rng(2).standard_normal(clean.outputs.shape)
measured = bgjax.RideRun(inputs, clean.outputs + noise, channels, units, name="synthetic run")
signal_rms = np.sqrt(np.mean(np.asarray(clean.outputs) ** 2, axis=0))
for name, unit, s, n in zip(channels, units, signal_rms, noise_rms):
    print(
        f"{name:<22} signal RMS {s:.4g} {unit}, noise RMS {n:.3g} {unit} "
        f"(SNR {20 * np.log10(s / n):.0f} dB)"
    )

# %% [markdown]
# ## Through a ride-data file
#
# Real runs come as files: a CSV (or NPZ, or MDF4 from a logger) with a JSON sidecar giving
# the layout and the units (`docs/ride-data.md`). `save_ride_data` writes that format and
# `load_ride_data` reads it, checking every column, unit and time step.

# %%
with tempfile.TemporaryDirectory() as folder:
    data_file = Path(folder) / "synthetic_run.csv"
    bgjax.save_ride_data(data_file, measured, description="quarter car, ISO 8608 class C")
    print("\n".join(data_file.read_text().splitlines()[:4]))
    print(json.dumps(json.loads(data_file.with_suffix(".json").read_text()), indent=1)[:400])
    (run,) = bgjax.load_ride_data(data_file)
print(f"\nloaded {run.name!r}: {run.measured.shape[0]} samples, channels {run.channels}")

# %% [markdown]
# ## The fit
#
# Start with the spring 40 % too stiff and 45 % too little damping. The loss is the
# least-squares misfit of both channels, each normalised by its own RMS; positive parameters
# move in log space. `progress` is called after every Levenberg–Marquardt iteration.

# %%
start = eqx.tree_at(lambda c: (c.k_s, c.b_s), truth, (1.4 * truth.k_s, 0.55 * truth.b_s))
steps = []
fitted = bgjax.fit(
    start, run, free=["k_s", "b_s"], progress=lambda step, loss: steps.append((step, loss))
)
print(
    f"{fitted.reason} after {fitted.n_steps} iterations; loss {fitted.history[0]:.3g} -> "
    f"{fitted.loss:.3g}"
)

true_values = {"k_s": float(truth.k_s), "b_s": float(truth.b_s)}
print(
    f"\n{'':5} {'truth':>9} {'start':>9} {'estimate':>9} {'95 % interval':>21} "
    f"{'error':>7}  truth inside"
)
for row, std in zip(fitted.table(), fitted.std):
    name = row["parameter"]
    t = true_values[name]
    inside = row["lower"] <= t <= row["upper"]
    print(
        f"{name:5} {t:9.1f} {row['start']:9.1f} {row['estimate']:9.1f} "
        f"[{row['lower']:8.1f}, {row['upper']:8.1f}] {100 * (row['estimate'] - t) / t:+6.2f}%"
        f"  {'yes' if inside else 'no'}"
    )
print(
    f"\ncorrelation of the estimates: {fitted.correlation[0, 1]:+.2f}; "
    f"unidentifiable combinations: {fitted.unidentifiable or 'none'}"
)

# %% [markdown]
# ## Measured against simulated
#
# The fitted model reproduces the measurement to within the sensor noise; the start model
# does not. The residual's RMS is compared with the noise that was added.

# %%
simulate = eqx.filter_jit(bgjax.simulate)
before = np.asarray(simulate(start, run.road, outputs=channels).outputs)
after = np.asarray(simulate(fitted.model, run.road, outputs=channels).outputs)
measured_outputs = np.asarray(run.measured)  # columns in the order of `channels`
ts = np.asarray(run.ts)
window = (ts >= 2.0) & (ts <= 4.0)
scale = {
    "sprung_acceleration": (1.0, "body acceleration [m/s²]"),
    "suspension_deflection": (1e3, "suspension compression [mm]"),
}

fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
for i, (ax, name) in enumerate(zip(axes, channels)):
    factor, label = scale[name]
    residual = after[:, i] - measured_outputs[:, i]
    ax.plot(
        ts[window],
        factor * measured_outputs[window, i],
        ".",
        ms=3,
        color="0.4",
        label="measured (with noise)",
    )
    ax.plot(ts[window], factor * before[window, i], color="tab:orange", lw=1, label="start model")
    ax.plot(
        ts[window],
        factor * after[window, i],
        color="tab:blue",
        lw=1.5,
        label=f"fitted model (residual RMS {factor * np.sqrt(np.mean(residual**2)):.3g})",
    )
    ax.set(ylabel=label)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
axes[1].set(xlabel="time [s]")
axes[0].set_title("A 2 s window of the run")
fig.tight_layout()
plt.show()

# %% [markdown]
# ## Convergence and the loss landscape
#
# Left: the loss after each iteration. Right: the loss over a grid of `(k_s, b_s)`, every
# grid point one simulation (900 calls of the `simulate` compiled above: on a CPU they take
# less time than compiling a batched, `vmap`ped simulation would), with the start, the truth,
# the estimate and its 95 % confidence ellipse from the Gauss–Newton covariance (enlarged in
# the inset: the data fix both parameters to a fraction of a percent).

# %%
scales = 1.0 / (np.sqrt(np.mean(np.asarray(run.measured) ** 2, axis=0)) * np.sqrt(ts.size))


def loss_at(k_s, b_s):
    """½‖r‖² of the run at (k_s, b_s); arrays, not Python floats, so that every call reuses
    the one compiled simulation."""
    car = eqx.tree_at(lambda c: (c.k_s, c.b_s), truth, (jnp.asarray(k_s), jnp.asarray(b_s)))
    outputs = np.asarray(simulate(car, run.road, outputs=channels).outputs)
    return 0.5 * np.sum(((outputs - measured_outputs) * scales) ** 2)


k_grid = np.linspace(0.6, 1.6, 30) * float(truth.k_s)
b_grid = np.linspace(0.4, 1.6, 30) * float(truth.b_s)
K, B = np.meshgrid(k_grid, b_grid)
landscape = np.array([loss_at(k, b) for k, b in zip(K.ravel(), B.ravel())]).reshape(K.shape)


def ellipse(centre, covariance, level=5.991):  # chi-square, 2 dof, 95 %
    angle = np.linspace(0, 2 * np.pi, 200)
    values, vectors = np.linalg.eigh(covariance)
    circle = np.stack([np.cos(angle), np.sin(angle)])
    return centre[:, None] + vectors @ (np.sqrt(level * values)[:, None] * circle)


fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 4.6))
history = np.array(fitted.history)
ax0.semilogy(np.arange(history.size), history, "o-")
ax0.axhline(
    0.5 * np.sum((noise * scales) ** 2),
    color="0.5",
    ls="--",
    label="noise floor: the loss of the true parameters",
)
ax0.set(xlabel="Levenberg–Marquardt iteration", ylabel="loss ½‖r‖²", title="Convergence")
ax0.grid(which="both", alpha=0.3)
ax0.legend(fontsize=8)

contours = ax1.contourf(K / 1e3, B, np.log10(landscape), levels=20, cmap="viridis_r")
fig.colorbar(contours, ax=ax1, label="log₁₀ loss")
estimate, cov = np.asarray(fitted.estimate), np.asarray(fitted.covariance)
ax1.plot(
    float(start.k_s) / 1e3,
    float(start.b_s),
    "s",
    color="tab:orange",
    mec="white",
    ms=10,
    label="start",
)
ax1.plot(
    true_values["k_s"] / 1e3, true_values["b_s"], "*", color="white", mec="k", ms=14, label="truth"
)
ax1.plot(estimate[0] / 1e3, estimate[1], "+", color="tab:red", ms=12, mew=2, label="estimate")
ax1.set(
    xlabel="spring stiffness k_s [kN/m]",
    ylabel="damping b_s [N s/m]",
    title="Loss landscape of the run",
)
ax1.legend(fontsize=8, loc="upper left")
inset = ax1.inset_axes([0.62, 0.06, 0.35, 0.35])
ring = ellipse(estimate, cov)
inset.fill(ring[0] / 1e3, ring[1], color="tab:red", alpha=0.25, label="95 % region")
inset.plot(estimate[0] / 1e3, estimate[1], "+", color="tab:red", ms=10, mew=2)
inset.plot(true_values["k_s"] / 1e3, true_values["b_s"], "*", color="white", mec="k", ms=12)
inset.set_title("95 % confidence region", fontsize=7)
inset.tick_params(labelsize=6)
inset.xaxis.set_major_locator(plt.MaxNLocator(3))
inset.yaxis.set_major_locator(plt.MaxNLocator(3))
fig.tight_layout()
plt.show()
