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
# # 6 · Spectral ride metrics against the time domain
#
# On a stationary random road the standard ride metrics (Wk-weighted RMS body acceleration,
# RMS working space, RMS dynamic tyre load) are expectations that the vehicle's frequency
# response and the road's ISO 8608 PSD give exactly. A simulation over one realisation of
# the road only estimates them, with a sampling error that shrinks like one over the square
# root of the record's length. This notebook
#
# 1. computes the exact values (`bgjax.spectral_ride_metrics`) for the example full car on a
#    class C road at 20 m/s, the rear wheels on the front wheels' tracks `wheelbase/speed`
#    later;
# 2. simulates many realisations of that road of two lengths (`bgjax.simulate` +
#    `bgjax.ride_metrics`, vmapped) and shows their spread around the exact value;
# 3. compares the body's heave-acceleration PSD with an averaged periodogram of a simulation;
# 4. designs a quarter car on the spectral metrics (`bgjax.design` with `bgjax.ISO8608Road`)
#    and checks the designed car on simulated roads.

# %%
import equinox as eqx
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import bgjax

# float64 before any array is made: bgjax never changes JAX's global configuration itself.
jax.config.update("jax_enable_x64", True)

# %% [markdown]
# ## 1. The exact values
#
# One call, no simulation: the metrics of the linear model driven by the road's PSD,
# integrated over the ISO 8608 band on 64 frequencies graded around the car's modes.

# %%
car = bgjax.example_full_car()
speed = 20.0  # m/s
road = bgjax.ISO8608Road("C", tracks=bgjax.IndependentTracks())
exact, spectra = eqx.filter_jit(road.ride_metrics)(car, speed, return_psd=True)
names = ["comfort_wk", "heave_acceleration_rms", "working_space_rms_FL", "tyre_load_ratio_RL"]
for name in names:
    print(f"{name:24s} {float(exact[name]):.5g}")

# %% [markdown]
# ## 2. Simulations of one realisation each
#
# 32 realisations of 10 s (200 m) and 8 of 40 s (800 m), each simulated exactly (the linear
# model's exact discretisation) from static equilibrium; the first 2 s, the start transient,
# are left out.


# %%
def simulated_metrics(seconds, count, seed):
    length = seconds * speed + 2.0 * speed
    profiles = [
        road.profile(jax.random.key(seed + i), length=length, spacing=0.05) for i in range(count)
    ]
    stacked = bgjax.stack_profiles(profiles)
    skip = int(round(2.0 * speed / 0.05))  # samples in 2 s: one per grid point

    @jax.jit
    @jax.vmap
    def one(profile):
        inputs = bgjax.wheel_inputs(profile, speed, layout="full_car", wheelbase=car.a + car.b)
        result = bgjax.simulate(car, inputs)
        kept = eqx.tree_at(lambda r: (r.ts, r.outputs), result,
                           (result.ts[skip:], result.outputs[skip:]))  # fmt: skip
        heave = kept.outputs[:, 0]  # the first channel: heave_acceleration
        metrics = dict(bgjax.ride_metrics(car, kept), heave_acceleration_rms=jnp.sqrt(
            jnp.mean(heave**2)))  # fmt: skip
        return metrics, heave

    return one(stacked)


short, _ = simulated_metrics(10.0, 32, 0)
long, heave = simulated_metrics(40.0, 8, 100)

fig, axes = plt.subplots(1, len(names), figsize=(14, 3.4))
for ax, name in zip(axes, names):
    for x, (label, values) in enumerate((("10 s runs", short), ("40 s runs", long))):
        v = np.asarray(values[name])
        ax.plot(np.full(v.size, x) + np.linspace(-0.15, 0.15, v.size), v, ".", alpha=0.6)
        se = v.std(ddof=1) / np.sqrt(v.size)
        ax.errorbar(x + 0.3, v.mean(), yerr=2 * se, fmt="o", color="k", ms=4, capsize=3)
        print(f"{name:24s} {label}: spread {100 * v.std(ddof=1) / v.mean():4.1f} % per run, "
              f"mean {100 * (v.mean() / float(exact[name]) - 1):+5.2f} % off exact "
              f"(±{200 * se / v.mean():.2f} % at 2 SE)")  # fmt: skip
    ax.axhline(float(exact[name]), color="tab:red", lw=1.5, label="spectral (exact)")
    ax.set_xticks([0, 1], ["10 s", "40 s"])
    ax.set_title(name, fontsize=9)
    ax.grid(alpha=0.3)
axes[0].legend(fontsize=8)
fig.suptitle("Time-domain estimates (dots; mean ± 2 SE in black) against the spectral value")
fig.tight_layout()
plt.show()

# %% [markdown]
# Each 10 s run misses the expectation by a few per cent; the means of the runs agree with
# the spectral value within their standard errors (the piecewise-linear profile between its
# 5 cm grid points removes a little of the band's top, so the simulations read slightly low).
#
# ## 3. The PSD itself
#
# The spectral route gives the output PSD at its quadrature nodes (`return_psd=True`); an
# averaged periodogram of the simulated heave acceleration (8 records × 40 s, 4 s Hann
# segments) estimates the same curve.

# %%
y = np.asarray(heave)
dt = 0.05 / speed  # the simulation's step: one road grid point
segment = int(round(4.0 / dt))
window = np.hanning(segment)
pieces = [r[i : i + segment] for r in y for i in range(0, r.size - segment + 1, segment // 2)]
periodogram = (
    np.mean([np.abs(np.fft.rfft(window * (p - p.mean()))) ** 2 for p in pieces], axis=0)
    * 2
    * dt
    / np.sum(window**2)
)
f_sim = np.fft.rfftfreq(segment, dt)
column = spectra.output_names.index("heave_acceleration")

fig, ax = plt.subplots(figsize=(7, 4))
ax.loglog(f_sim[1:], periodogram[1:], color="0.6", lw=1, label="simulation: averaged periodogram")
ax.loglog(spectra.frequencies, spectra.psd[:, column], "o-", ms=3, color="tab:red",
          label="spectral: PSD at the quadrature nodes")  # fmt: skip
ax.set(
    xlabel="frequency [Hz]",
    ylabel="heave acceleration PSD [(m/s²)²/Hz]",
    xlim=(0.2, 60),
    ylim=(1e-7, None),
)
ax.grid(alpha=0.3, which="both")
ax.legend(fontsize=8)
fig.tight_layout()
plt.show()

# %% [markdown]
# ## 4. Design on the exact metrics
#
# `bgjax.design` evaluates an `ISO8608Road` spectrally: a smooth objective without sampling
# error, at the cost of 64 frequencies per road and speed. The quarter car's spring and
# damper are optimised for comfort under a working-space and a tyre-load limit and the
# physical limits (static sag at most 0.2 m, body bounce 1 to 2 Hz, on by default); the
# designed car is then checked on simulated realisations it has never seen.

# %%
quarter = bgjax.example_quarter_car()
roads = [bgjax.ISO8608Road(c) for c in ("B", "C")]
result = bgjax.design(
    quarter,
    roads,
    [10.0, 20.0, 30.0],
    free=["k_s", "b_s"],
    limits={"working_space_rms": 0.015, "tyre_load_ratio": 0.3},
    steps=150,
)
print(result.format_table())

profiles = bgjax.stack_profiles(
    [bgjax.ISO8608Road("C").profile(jax.random.key(7 + i), length=400.0, spacing=0.05)
     for i in range(8)]
)  # fmt: skip


@jax.jit
def simulated_comfort(k_s, b_s):
    q = eqx.tree_at(lambda c: (c.k_s, c.b_s), quarter, (k_s, b_s))

    def one(profile):
        result = bgjax.simulate(q, bgjax.wheel_inputs(profile, 20.0, layout="quarter_car"))
        return bgjax.ride_metrics(q, result)["comfort_wk"]

    return jax.vmap(one)(profiles)


before = np.asarray(simulated_comfort(quarter.k_s, quarter.b_s))
after = np.asarray(simulated_comfort(*(jnp.asarray(p) for p in result.parameters)))
print(f"class C at 20 m/s, 8 simulated 20 s runs: comfort {before.mean():.4f} -> "
      f"{after.mean():.4f} m/s² (better on {np.sum(after < before)} of 8 runs)")  # fmt: skip
