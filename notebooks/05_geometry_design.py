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
# # 5 · Kinematic curves, and a geometry designed to target them
#
# A corner suspension's kinematic curves over its wheel travel (damper length and motion
# ratio, camber and camber gain, track change, roll-centre height) come from its poses and
# the Kinematic Constraint Matrix `A_m` of each pose, every travel point in one batched
# solve (`bgjax.kinematic_curves`). Because they are differentiable in the link lengths and
# hardpoints, a geometry can be designed to targets by least squares through them
# (`bgjax.design_geometry`), assemblable with a margin over the whole travel.

# %%
import jax
import matplotlib.pyplot as plt
import numpy as np

import bgjax

# float64 before any array is made: bgjax never changes JAX's global configuration itself.
jax.config.update("jax_enable_x64", True)

# %% [markdown]
# ## 1. The curves of the example corners
#
# The example full car's corner modules: a swing axle and a double wishbone, chassis points
# from the vehicle's centre plane. Travel is measured from each module's static wheel height.

# %%
travel = np.linspace(-0.08, 0.08, 17)  # [m], bump positive
wheel_radius = 0.3  # [m]
corners = {name: bgjax.example_full_car(name).suspensions[0]
           for name in ("swing-axle", "double-wishbone")}  # fmt: skip


def curves(module):
    base = float(module.G_z if isinstance(module, bgjax.SwingAxleSuspension) else module.R_z)
    points = {p: module.anchor_points()[p] for p in module.anchor_points()}
    return bgjax.kinematic_curves(module.geometry, travel=base + travel, **points,
                                  wheel_radius=wheel_radius, design_travel=base)  # fmt: skip


datasets = {name: curves(module) for name, module in corners.items()}
PANELS = [("camber", "camber [deg]", np.degrees),
          ("camber_gain", "camber gain [deg/10 mm]", lambda x: np.degrees(x) * 0.01),
          ("roll_centre_height", "roll-centre height [mm]", lambda x: 1e3 * x),
          ("motion_ratio", "motion ratio [-]", lambda x: x)]  # fmt: skip


def plot(sets, title, targets=None):
    fig, axes = plt.subplots(1, 4, figsize=(14, 3.4), sharex=True)
    for ax, (name, label, scale) in zip(axes, PANELS):
        for i, (key, ds) in enumerate(sets.items()):
            ax.plot(1e3 * travel, scale(ds[name].values), color=f"C{i}", label=key)
        if targets and name in targets:
            ax.plot([0.0], [scale(targets[name])], "k*", ms=10, label="target")
        ax.set(xlabel="wheel travel [mm]", title=label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    plt.show()


plot(datasets, "Kinematic curves of the example corners")

# %% [markdown]
# The swing arm gains camber fast (it turns about its one pivot) with a high roll centre;
# the example double wishbone's arms are nearly parallel at the design position: almost no
# camber gain, and the roll centre on the ground.
#
# ## 2. Designing the double wishbone
#
# Targets at the design position: −0.5° of camber per 10 mm of bump (−0.873 rad/m) and a
# roll centre 60 mm above the ground. Free: the upper-arm pivot J and the lower-arm pivot E
# (two coordinates each). Every trial geometry must assemble with the design layer's
# margins (`bgjax.assembly_margins`: arms away from vertical, the 4-bar away from dead
# centre, a well-conditioned loop) at every travel point.

# %%
targets = {"camber_gain": np.radians(-0.5) / 0.01, "roll_centre_height": 0.06}
result = bgjax.design_geometry(corners["double-wishbone"], targets=targets, free=["J", "E"],
                               travel=travel, wheel_radius=wheel_radius)  # fmt: skip
print(result.format_table())

# %%
plot({"start": result.curves_before, "designed": result.curves_after},
     "Double wishbone: curves before and after the design", targets)  # fmt: skip

# %% [markdown]
# The designed module drops into a full car as it is (`dataclasses.replace(car,
# suspensions=[result.suspension] * 4)`); `experiments/geometry_to_ride.py` compares the
# ride of both cars, and `bgjax kinematics --design targets.json` runs the same design from
# the command line, writing its report with `bgjax.write_geometry_report`.
