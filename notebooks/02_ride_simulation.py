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
# # 2 · Ride simulation and batched road sweeps
#
# A 7-DOF full car (heave, roll, pitch and four wheels) on four suspensions, driven over a
# random ISO 8608 road. This notebook
#
# 1. lists the car's modes and its frequency response from road to body,
# 2. simulates one ride over a class C road at 72 km/h and rates it with the ISO 2631-1
#    frequency-weighted RMS accelerations,
# 3. sweeps speeds × road classes × damper settings in one batched, compiled call
#    (`bgjax.sweep`) and maps comfort and road holding.
#
# Sign conventions: `q = [z, φ, θ, z_FL, z_FR, z_RL, z_RR]`, z up, roll φ > 0 raises the
# right side, pitch θ > 0 lowers the nose; per-corner arrays are ordered FL, FR, RL, RR.
# Deflections are measured from static equilibrium.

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
# ## The car and its modes
#
# `bgjax.example_full_car()` is a 1.2 t saloon on direct (no-geometry) suspensions. The
# modal analysis solves `K φ = ω² M φ` and projects the damping on the modes; the table
# gives each mode's share of kinetic energy per coordinate, which names the mode.

# %%
car = bgjax.example_full_car()


# Eager JAX dispatches operation by operation; compiling the whole analysis once is faster.
@eqx.filter_jit
def linear_analysis(car):
    return bgjax.modal_analysis(car), car.mbk(), car.state_space()


modes, (mass, damping, stiffness), (A, Bu, C, D) = linear_analysis(car)
# names are static: read them from an abstract evaluation, without computing anything
structure = eqx.filter_eval_shape(car.linear_model)
coordinates, names = structure.coordinates, structure.output_names
# kinetic-energy share of each coordinate in each (mass-normalised) mode: M_ii φ_ij²
energy = np.diag(np.asarray(mass))[:, None] * np.asarray(modes.mode_shapes) ** 2

print(f"{'mode':>4} {'f_n [Hz]':>9} {'zeta [-]':>9}  dominant coordinates (energy share)")
for j in range(len(coordinates)):
    order = np.argsort(energy[:, j])[::-1]
    main = ", ".join(f"{coordinates[i]} {100 * energy[i, j]:.0f}%" for i in order[:2]
                     if energy[i, j] > 0.05)  # fmt: skip
    print(f"{j + 1:>4} {modes.natural_frequencies[j]:9.2f} {modes.damping_ratios[j]:9.3f}  {main}")

# %% [markdown]
# The frequency response from the road to the body follows from the state space
# `ẋ = A x + B u`, `y = C x + D u` with `u = [F, z0, ż0]`: a road displacement
# `z0 = Z e^{jωt}` under every wheel also drives `ż0 = jω Z`. Shown for heave acceleration,
# with all four wheels in phase (pure heave input) and with the rear wheels in anti-phase
# (a pitch input); the ISO 2631-1 `Wk` weighting shows which frequencies passengers feel.

# %%
n_force = 7  # u = [F (7), z0 (4), ż0 (4)]
heave = names.index("heave_acceleration")
frequency = jnp.logspace(-1, 1.5, 400)  # [Hz]


def response(f, pattern):
    """Heave acceleration per unit road displacement, wheels moving with `pattern`."""
    s = 2j * jnp.pi * f
    road = jnp.concatenate([pattern, s * pattern])  # z0 and ż0 columns
    b = Bu[:, n_force:] @ road
    d = D[heave, n_force:] @ road
    return C[heave] @ jnp.linalg.solve(s * jnp.eye(A.shape[0]) - A, b) + d


responses = jax.jit(jax.vmap(response, (0, None)))
in_phase = np.abs(responses(frequency, jnp.array([1.0, 1.0, 1.0, 1.0])))
pitching = np.abs(responses(frequency, jnp.array([1.0, 1.0, -1.0, -1.0])))
wk = np.abs(bgjax.weighting_response(frequency, "Wk"))

fig, ax = plt.subplots(figsize=(8, 4.2))
ax.loglog(frequency, in_phase, label="all wheels in phase (heave input)")
ax.loglog(frequency, pitching, label="front and rear in anti-phase (pitch input)")
ax.loglog(
    frequency, in_phase * wk, "--", color="tab:blue", alpha=0.7, label="in phase, Wk-weighted"
)
for f_n in modes.natural_frequencies:
    ax.axvline(f_n, color="0.8", lw=0.8, zorder=0)
ax.set(
    xlabel="frequency [Hz]",
    ylabel="|heave acceleration / road| [(m/s²)/m]",
    title="Road-to-body frequency response (grey: natural frequencies)",
)
ax.grid(which="both", alpha=0.3)
ax.legend(fontsize=8)
plt.show()

# %% [markdown]
# ## One ride: ISO 8608 class C at 72 km/h
#
# Two independent wheel tracks (left, right) of a class C road (average), 120 m on a 0.1 m
# grid. `wheel_inputs` turns the road into per-wheel inputs at the speed (the rear axle sees
# the same track a wheelbase later); `simulate` discretises the car exactly for the
# piecewise-linear input and runs one `lax.scan`.

# %%
speed = 20.0  # [m/s]
road = bgjax.iso8608_profile(
    jax.random.key(0), length=120.0, spacing=0.1, road_class="C", tracks=bgjax.IndependentTracks()
)
inputs = bgjax.wheel_inputs(road, speed, layout="full_car", wheelbase=float(car.a + car.b))
ride = eqx.filter_jit(bgjax.simulate)(car, inputs)
dt = float(inputs.ts[1] - inputs.ts[0])
print(
    f"{inputs.ts.size} samples at {1 / dt:.0f} Hz, {float(inputs.ts[-1]):.1f} s; "
    f"success: {bool(ride.success)}"
)

# %% [markdown]
# ISO 2631-1 rates comfort by frequency-weighted RMS accelerations: `Wk` for vertical,
# `We` for rotational motion. Its Annex C gives the likely reaction of passengers.


# %%
def comfort_reaction(a_w):
    """ISO 2631-1 Annex C, likely reactions (the bands overlap; the upper one is given)."""
    for limit, words in [(0.315, "not uncomfortable"), (0.63, "a little uncomfortable"),
                         (1.0, "fairly uncomfortable"), (1.6, "uncomfortable"),
                         (2.5, "very uncomfortable")]:  # fmt: skip
        if a_w < limit:
            return words
    return "extremely uncomfortable"


channels = {"heave_acceleration": ("Wk", "m/s²"), "roll_acceleration": ("We", "rad/s²"),
            "pitch_acceleration": ("We", "rad/s²")}  # fmt: skip


@eqx.filter_jit
def ride_ratings(car, ride):
    weighted = {name: bgjax.weighted_rms(ride[name], dt, w) for name, (w, _) in channels.items()}
    unweighted = {name: bgjax.rms(ride[name]) for name in channels}
    static = bgjax.static_tyre_loads(car)
    tyres = {
        c: bgjax.dynamic_tyre_load(ride[f"tyre_load_{c}"] + static[i], static[i])
        for i, c in enumerate(bgjax.CORNERS)
    }
    # the Wk-weighted heave signal itself, for the plot below (its RMS is the weighted a_w)
    heave_wk = bgjax.frequency_weighted_acceleration(ride["heave_acceleration"], dt, "Wk")
    return weighted, unweighted, static, tyres, heave_wk


weighted_rms, unweighted_rms, static, tyres, heave_wk = ride_ratings(car, ride)
for name, (weighting, unit) in channels.items():
    print(
        f"{name:<19} {weighting}-weighted RMS {weighted_rms[name]:.3f} {unit}, unweighted "
        f"{unweighted_rms[name]:.3f} {unit}"
    )
a_w = float(weighted_rms["heave_acceleration"])
print(f"\nvertical comfort: a_w = {a_w:.2f} m/s², {comfort_reaction(a_w)} (ISO 2631-1 Annex C)")
for i, corner in enumerate(bgjax.CORNERS):
    print(
        f"tyre {corner}: static load {float(static[i]):6.0f} N, dynamic load ratio "
        f"{float(tyres[corner]):.3f}"
    )

# %%
ts = np.asarray(ride.ts)
elevation, outputs = np.asarray(inputs.elevation), np.asarray(ride.outputs)


def channel(name):
    return outputs[:, ride.output_names.index(name)]


fig, axes = plt.subplots(4, 1, figsize=(10, 9), sharex=True)
ax = axes[0]
ax.plot(ts, 1e3 * elevation[:, 0], lw=1, label="front left")
ax.plot(ts, 1e3 * elevation[:, 1], lw=1, label="front right")
ax.set(ylabel="road under the wheel [mm]", title=f"Class C road at {3.6 * speed:.0f} km/h")
ax.legend(fontsize=8, ncol=2)
ax = axes[1]
ax.plot(ts, channel("heave_acceleration"), lw=0.8, color="0.5", label="heave")
ax.plot(ts, heave_wk, lw=1.2, color="tab:red", label=f"Wk-weighted, RMS {a_w:.2f} m/s²")
ax.set(ylabel="heave acc. [m/s²]")
ax.legend(fontsize=8, ncol=2)
axes[2].plot(ts, channel("roll_acceleration"), lw=0.8, color="tab:green")
axes[2].set(ylabel="roll acc. [rad/s²]")
axes[3].plot(ts, 1e3 * channel("suspension_deflection_FL"), lw=0.8, label="FL")
axes[3].plot(ts, 1e3 * channel("suspension_deflection_RL"), lw=0.8, label="RL")
axes[3].set(ylabel="suspension\ncompression [mm]", xlabel="time [s]")
axes[3].legend(fontsize=8, ncol=2)
for ax in axes:
    ax.grid(alpha=0.3)
fig.tight_layout()
plt.show()

# %% [markdown]
# ## A batched sweep: speeds × road classes × damper settings
#
# `bgjax.sweep` builds the car from each parameter set, drives every road at every speed
# and reduces each run to ride metrics (`bgjax.ride_metrics`: Wk-weighted comfort, working
# space and tyre-load ratio per corner), all in one `jit`-compiled, `vmap`ped function.
# Here: three damper settings (60 %, 100 % and 170 % of the nominal dampers) × four road
# classes (A very good … D poor) × six speeds, 72 rides.

# %%
classes = ["A", "B", "C", "D"]
roads = [bgjax.iso8608_profile(jax.random.key(i), length=120.0, spacing=0.1, road_class=c,
                               tracks=bgjax.IndependentTracks())
         for i, c in enumerate(classes)]  # fmt: skip
speeds = np.array([10.0, 15.0, 20.0, 25.0, 30.0, 35.0])
damper_scale = np.array([0.6, 1.0, 1.7])


def build(p):
    return eqx.tree_at(lambda c: c.b_s, car, car.b_s * p["damper_scale"])


result = bgjax.sweep(
    build,
    {"damper_scale": damper_scale},
    roads,
    speeds,
    layout="full_car",
    wheelbase=float(car.a + car.b),
    road_labels=[f"class {c}" for c in classes],
)
print(
    f"sweep shape (parameter sets, roads, speeds) = {result.shape}, "
    f"all succeeded: {bool(result.success.all())}"
)
result.to_xarray()

# %%
comfort = result.metrics["comfort_wk"]
tyre = np.mean([result.metrics[f"tyre_load_ratio_{c}"] for c in bgjax.CORNERS], axis=0)
kmh = 3.6 * speeds
colours = plt.cm.viridis(np.linspace(0.0, 0.85, len(classes)))
fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
for j, c in enumerate(classes):
    for i, style in zip(range(3), [":", "-", "--"]):
        label = f"class {c}" if i == 1 else None
        axes[0].semilogy(kmh, comfort[i, j], style, color=colours[j], label=label, marker="o", ms=3)
        axes[1].plot(kmh, tyre[i, j], style, color=colours[j], label=label, marker="o", ms=3)
bands = [
    (0.0, 0.315, "not uncomfortable"),
    (0.315, 0.63, "a little uncomfortable"),
    (0.63, 1.0, "fairly uncomfortable"),
    (1.0, 1.6, "uncomfortable"),
    (1.6, 2.5, "very uncomfortable"),
]  # ISO 2631-1 Annex C, simplified to disjoint bands
for i, (low, high, words) in enumerate(bands):
    axes[0].axhspan(max(low, 0.05), high, color=plt.cm.Greys(0.04 + 0.07 * i), zorder=0)
    axes[0].text(
        kmh[-1] + 2, np.sqrt(max(low, 0.08) * high), words, fontsize=7, va="center", color="0.3"
    )
axes[0].set_xlim(kmh[0] - 3, kmh[-1] + 40)
axes[0].set_ylim(0.08, 2.5)
axes[0].set(
    xlabel="speed [km/h]",
    ylabel="Wk-weighted RMS heave acceleration [m/s²]",
    title="Comfort (ISO 2631-1)",
)
axes[1].set(
    xlabel="speed [km/h]",
    ylabel="dynamic tyre load / static load [-]",
    title="Road holding (mean of the four tyres)",
)
for ax in axes:
    ax.grid(which="both", alpha=0.3)
axes[1].plot([], [], ":", color="k", label="dampers 60 %")
axes[1].plot([], [], "-", color="k", label="dampers 100 %")
axes[1].plot([], [], "--", color="k", label="dampers 170 %")
axes[1].legend(fontsize=8, ncol=2)
axes[0].legend(fontsize=8, loc="upper left")
fig.tight_layout()
plt.show()

# %% [markdown]
# Comfort scales with the road's roughness (each class doubles the amplitude) and grows with
# speed; on rough roads at speed the car is well into the "uncomfortable" band. Softer
# dampers help comfort and cost road holding; stiffer ones cost comfort and, past the
# nominal setting, road holding too. The design notebook (4) optimises this trade-off.
