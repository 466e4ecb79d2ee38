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
# # 1 · Building a suspension mechanism and eliminating its kinematic loops
#
# A suspension is a planar mechanism: chassis points go in, the wheel and the spring-damper
# come out. bgjax describes it by its **Kinematic Constraint Matrix** `A_m(β)`, the map from
# the velocities of the independent inputs to the output velocities at a pose `β`. This
# notebook
#
# 1. counts the mechanisms' freedoms and loops (Grübler–Kutzbach),
# 2. builds a swing axle, solves a pose and draws it,
# 3. rebuilds its `A_m` body by body with the public loop elimination
#    (`bgjax.Body`, `bgjax.LoopElimination`) and checks it against `jax.jacfwd` of the
#    position kinematics,
# 4. sweeps the wheel through its travel: motion ratio, camber and track change of a swing
#    axle against a double wishbone,
# 5. closes with the mechanism as a power-conserving junction structure.
#
# Conventions: the y–z plane, y lateral outboard, z up, `u(t) = (cos t, sin t)`; lengths in
# metres, angles in radians (degrees in the plots).

# %%
import equinox as eqx
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import bgjax

# float64 before any array is made: bgjax never changes JAX's global configuration itself.
jax.config.update("jax_enable_x64", True)
np.set_printoptions(precision=4, suppress=True, linewidth=100)

# %% [markdown]
# ## Freedoms and loops
#
# The swing axle has three moving bodies (arm, damper rod, damper tube), revolute joints at
# the pivot E, the damper top L and the damper mount D, and the damper's sliding joint. The
# double wishbone adds the upper arm and the kingpin with three more revolute joints
# (J, B, G). Both keep one freedom, the wheel travel; each closed chain is one algebraic loop
# of the velocity equations.

# %%
mechanisms = {
    "swing axle": (3, ["revolute"] * 3 + ["prismatic"]),
    "double wishbone": (5, ["revolute"] * 6 + ["prismatic"]),
}
print(f"{'mechanism':<16} {'bodies':>6} {'joints':>6} {'freedoms f':>10} {'loops':>5}")
for name, (n_bodies, joints) in mechanisms.items():
    f, n_loops = bgjax.mobility(n_bodies, joints)
    print(f"{name:<16} {n_bodies:>6} {len(joints):>6} {f:>10} {n_loops:>5}")

# %% [markdown]
# ## A swing axle at one pose
#
# `G = E + r4·u(β5)` is the wheel point on the arm, `D = E + r1·u(β5)` the damper's lower
# mount, and the damper column runs from L to D with length `β1 + r2`. Given the chassis
# points and the wheel height `G_z`, `solve_position` returns the pose. (Eager JAX dispatches
# operation by operation; `jax.jit` compiles each computation once, which is faster here.)

# %%
axle = bgjax.SwingAxle(r1=0.25, r2=0.20, r4=0.40)
L = jnp.array([0.25, 0.45])  # damper top (y, z) [m]
E = jnp.array([0.0, 0.0])  # arm pivot (y, z) [m]


@jax.jit
def solve_swing_axle(L, E, G_z):
    return axle.solve_position(L, E, G_z)


pose = solve_swing_axle(L, E, 0.02)
print(f"arm angle     beta5 = {np.degrees(pose.beta5):7.3f} deg")
print(f"damper angle  beta6 = {np.degrees(pose.beta6):7.3f} deg")
print(f"extension     beta1 = {1e3 * pose.beta1:7.2f} mm (column length beta1 + r2)")
print(f"wheel point   G_y   = {1e3 * pose.G_y:7.2f} mm outboard of the pivot")


# %%
def unit(angle):
    return np.array([np.cos(angle), np.sin(angle)])


def draw_swing_axle(ax, state, colour, label):
    """Arm E-G, damper L-D and a wheel fixed to the arm (its camber is the arm angle)."""
    e, l_top = np.asarray(E), np.asarray(L)
    g = e + float(axle.r4) * unit(state.beta5)
    d = e + float(axle.r1) * unit(state.beta5)
    ax.plot(*np.stack([e, g]).T, "-", color=colour, lw=3, label=label)
    ax.plot(*np.stack([l_top, d]).T, "--", color=colour, lw=2)
    # the tyre seen from the front: 0.56 m diameter, 0.19 m wide, centred 0.1 m outboard of G
    up, out = unit(state.beta5 + np.pi / 2), unit(state.beta5)
    centre = g + 0.10 * out
    corners = [
        centre + a * 0.28 * up + b * 0.095 * out
        for a, b in [(1, 1), (-1, 1), (-1, -1), (1, -1), (1, 1)]
    ]
    ax.fill(*np.stack(corners).T, color=colour, alpha=0.12)
    ax.plot(*np.stack(corners).T, color=colour, lw=1.2)
    ax.plot(*np.stack([e, l_top, d, g]).T, "o", color=colour, ms=5)


fig, ax = plt.subplots(figsize=(7, 5.5))
for G_z, colour, label in [(-0.10, "tab:blue", "rebound, G_z = -100 mm"),
                           (0.02, "black", "design, G_z = +20 mm"),
                           (0.12, "tab:red", "bump, G_z = +120 mm")]:  # fmt: skip
    draw_swing_axle(ax, solve_swing_axle(L, E, G_z), colour, label)
for name, point, offset in [("E (pivot)", E, (-10, 8)), ("L (damper top)", L, (6, 2))]:
    ax.annotate(name, np.asarray(point), textcoords="offset points", xytext=offset)
ax.set(
    xlabel="y, lateral outboard [m]",
    ylabel="z, up [m]",
    aspect="equal",
    xlim=(-0.1, 0.8),
    ylim=(-0.45, 0.55),
    title="Swing axle through its travel (arm solid, damper dashed)",
)
ax.legend(loc="lower left", fontsize=8)
ax.grid(alpha=0.3)
plt.show()

# %% [markdown]
# ## `A_m` by loop elimination, body by body
#
# Each rigid body gives `M0 · outputs = M1 · inputs` from `v_P = v_E + ω × r_EP`, so its
# own matrix is `Φ_b = M0⁻¹ M1`; `det M0 = 0` marks a pose where that causality is singular.
# Three bodies make the swing axle: the lower arm (E → G), the damper mount on the arm
# (E → D) and the telescopic column (L → D). The column needs `v_D`, which the damper mount
# computes from `ω_h`, which the lower arm computes: the bodies are coupled through shared
# variables. `LoopElimination` resolves the coupling by variable names,
# `Ψ = (I − Y_D)⁻¹ Y_I = [Ψ_Int ; A_m]`, whether it is a chain, as here, or a true algebraic
# loop, as in the double wishbone, whose 4-bar closes on itself.


# %%
def lower_arm(pose):  # (v_Ey, v_Ez, v_Gz) -> (v_Gy, w_h)
    axle, state = pose
    offset = axle.r4 * jnp.stack([jnp.cos(state.beta5), jnp.sin(state.beta5)])
    constraint = bgjax.rigid_body_constraint(
        offset, ("v_Gy", "w_h"), points=("E", "G"), planar=True, angular_velocity="w_h"
    )
    return constraint.kinematic_matrix()


def damper_mount(pose):  # (v_Ey, v_Ez, w_h) -> (v_Dy, v_Dz)
    axle, state = pose
    offset = axle.r1 * jnp.stack([jnp.cos(state.beta5), jnp.sin(state.beta5)])
    constraint = bgjax.rigid_body_constraint(
        offset, ("v_Dy", "v_Dz"), points=("E", "D"), planar=True, angular_velocity="w_h"
    )
    return constraint.kinematic_matrix()


def column(pose):  # (v_Ly, v_Lz, v_Dy, v_Dz) -> (beta1_dot, w_s)
    axle, state = pose
    constraint = bgjax.telescopic_constraint(
        state.beta1 + axle.r2, state.beta6, points=("L", "D"), angular_velocity="w_s"
    )
    return constraint.kinematic_matrix()


loops = bgjax.LoopElimination(
    bodies=[
        bgjax.Body("lower arm", ("v_Ey", "v_Ez", "v_Gz"), ("v_Gy", "w_h"), lower_arm),
        bgjax.Body("damper mount", ("v_Ey", "v_Ez", "w_h"), ("v_Dy", "v_Dz"), damper_mount),
        bgjax.Body("column", ("v_Ly", "v_Lz", "v_Dy", "v_Dz"), ("beta1_dot", "w_s"), column),
    ],
    independent=("v_Ly", "v_Lz", "v_Ey", "v_Ez", "v_Gz"),
    intermediate=("v_Dy", "v_Dz"),
    outputs=("w_s", "w_h", "beta1_dot", "v_Gy"),
)


@eqx.filter_jit
def eliminate(pose):
    """The loop elimination and, for the figure below, the stacked body matrices Φ_m."""
    return loops(pose), loops.body_matrix(pose)


solution, body_matrices = eliminate((axle, pose))
print("A_m, rows [w_s, w_h, beta1_dot, v_Gy] over [v_Ly, v_Lz, v_Ey, v_Ez, v_Gz]:")
print(solution.kinematic_matrix)
print(f"reciprocal condition of I - Y_D: {solution.reciprocal_condition:.3f}")
# A chain, not a loop: Y_D is nilpotent, so (I - Y_D)^-1 = I + Y_D + Y_D^2 + ... terminates.
powers = [np.abs(np.linalg.matrix_power(np.asarray(solution.y_dependent), k)).max()
          for k in range(1, 4)]  # fmt: skip
print("max |Y_D^k| for k = 1, 2, 3:", np.array(powers))


@jax.jit
def lower_arm_determinant(pose):
    axle, state = pose
    arm = bgjax.rigid_body_constraint(axle.r4 * jnp.stack([jnp.cos(state.beta5),
                                                           jnp.sin(state.beta5)]),
                                      ("v_Gy", "w_h"), points=("E", "G"), planar=True,
                                      angular_velocity="w_h")  # fmt: skip
    return arm.determinant()


print(
    f"lower arm: det M0 = {lower_arm_determinant((axle, pose)):.4f} m  (r4 cos beta5 = "
    f"{float(axle.r4) * np.cos(pose.beta5):.4f} m; zero with the arm vertical)"
)

# %% [markdown]
# **Physics check.** `A_m` must be the Jacobian of the position kinematics
# `[β6, β5, β1, G_y](L_y, L_z, E_y, E_z, G_z)`. Forward-mode autodiff of `position_outputs`
# gives it independently of the body matrices; the library's own `kinematic_matrix` uses the
# same loop elimination as above.

# %%
x = jnp.concatenate([L, E, jnp.array([0.02])])


@jax.jit
def jacobian_and_library(x, pose):
    jacobian = jax.jacfwd(lambda x: axle.position_outputs(x[0:2], x[2:4], x[4]))(x)
    return jacobian, axle.kinematic_matrix(pose)


jacobian, library = jacobian_and_library(x, pose)
print(
    f"max |A_m (this notebook) - jacfwd|          = "
    f"{jnp.max(jnp.abs(solution.kinematic_matrix - jacobian)):.2e}"
)
print(
    f"max |A_m (this notebook) - kinematic_matrix| = "
    f"{jnp.max(jnp.abs(solution.kinematic_matrix - library)):.2e}"
)

fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), gridspec_kw={"width_ratios": [5, 7, 5]})
panels = [(body_matrices, "Φ_m: body matrices, block diagonal",
           [f"{n}" for b in loops.bodies for n in b.inputs],
           [f"{n}" for b in loops.bodies for n in b.outputs]),
          (jnp.concatenate([solution.y_independent, solution.y_dependent], axis=1),
           "Y = [Y_I  Y_D]", loops.independent + loops.intermediate + loops.outputs,
           loops.intermediate + loops.outputs),
          (solution.psi, "Ψ = (I − Y_D)⁻¹ Y_I = [Ψ_Int ; A_m]", loops.independent,
           loops.intermediate + loops.outputs)]  # fmt: skip
for ax, (matrix, title, columns, rows) in zip(axes, panels):
    matrix = np.asarray(matrix)
    limit = np.max(np.abs(matrix))
    ax.imshow(matrix, cmap="RdBu_r", vmin=-limit, vmax=limit)
    ax.set_xticks(range(len(columns)), columns, rotation=90, fontsize=7)
    ax.set_yticks(range(len(rows)), rows, fontsize=7)
    ax.set_title(title, fontsize=9)
fig.suptitle("Loop elimination of the swing axle (red > 0, blue < 0)")
fig.tight_layout()
plt.show()

# %% [markdown]
# ## Through the wheel travel: swing axle against double wishbone
#
# `A_m` changes with the pose. Its entries over the wheel's vertical velocity are the
# installation quantities an engineer asks for: the damper's **motion ratio**
# `∂β1/∂G_z` (extension per wheel travel), the **camber rate** (the wheel turns with the arm
# of a swing axle and with the kingpin of a double wishbone) and the **track change**
# `∂G_y/∂G_z`. The double wishbone below shares the swing axle's lower arm and damper and
# adds an upper arm J → B and a kingpin G → B carrying the wheel point R. One compiled,
# vmapped function evaluates both at every wheel height; the double wishbone is one of its
# arguments, so another double wishbone of the same form reuses the compilation.

# %%
design = 24  # travel[24] is the design height, +20 mm
travel = jnp.asarray(0.02 + 0.005 * np.arange(-design, 21))  # wheel height above pivot [m]
dw = bgjax.DoubleWishbone(r1=0.25, r2=0.2, r4=0.4, r5=0.3, r7=0.1, r8=0.304, rho4=-1.736)
J = jnp.array([0.05, 0.3])  # upper-arm pivot (y, z) [m]


def at_height(dw, height):
    """Both mechanisms at one wheel height: poses, A_m, and jacfwd of the position kinematics.
    The double wishbone's A_m rows [w_h, w_s, w_b, w_k, beta1_dot, v_Ry] are the rates of its
    position outputs [beta5, beta6, beta7, beta8, beta1, R_y], in the same order."""
    sa_state = axle.solve_position(L, E, height)
    dw_state = dw.solve_position(J, L, E, height)
    sa_x = jnp.concatenate([L, E, height[None]])
    dw_x = jnp.concatenate([J, L, E, height[None]])
    sa_jac = jax.jacfwd(lambda x: axle.position_outputs(x[0:2], x[2:4], x[4]))(sa_x)
    dw_jac = jax.jacfwd(lambda x: dw.position_outputs(x[0:2], x[2:4], x[4:6], x[6]))(dw_x)
    return (
        sa_state,
        axle.kinematic_matrix(sa_state),
        sa_jac,
        dw_state,
        dw.kinematic_matrix(dw_state),
        dw_jac,
    )


through_travel = jax.jit(jax.vmap(at_height, in_axes=(None, 0)))
# jax.device_get: the results as NumPy arrays, for the checks and plots below
results = jax.device_get(through_travel(dw, travel))
sa_states, sa_matrices, sa_jac, dw_states, dw_matrices, dw_jac = results
print(
    f"swing axle:      max |A_m - jacfwd| over {travel.size} poses = "
    f"{np.max(np.abs(sa_matrices - sa_jac)):.2e}"
)
print(
    f"double wishbone: max |A_m - jacfwd| over {travel.size} poses = "
    f"{np.max(np.abs(dw_matrices - dw_jac)):.2e}"
)

# %%
mm = 1e3 * np.asarray(travel)
sa_camber = np.degrees(sa_states.beta5 - float(pose.beta5))
dw_design = jax.tree.map(lambda v: v[design], dw_states)  # the pose at +20 mm
dw_camber = np.degrees(dw_states.beta8 - dw_design.beta8)
# motion ratio from A_m, and independently from finite differences of the extension beta1
sa_ratio = sa_matrices[:, 2, 4]
dw_ratio = dw_matrices[:, 4, 6]
sa_ratio_fd = np.gradient(sa_states.beta1, np.asarray(travel))
dw_ratio_fd = np.gradient(dw_states.beta1, np.asarray(travel))

fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
ax = axes[0]
ax.plot(mm, -sa_ratio, color="tab:blue", label="swing axle, −A_m[β̇1, v_Gz]")
ax.plot(mm, -dw_ratio, color="tab:orange", label="double wishbone, −A_m[β̇1, v_Rz]")
ax.plot(
    mm[::4], -sa_ratio_fd[::4], "o", mfc="none", color="tab:blue", label="finite differences of β1"
)
ax.plot(mm[::4], -dw_ratio_fd[::4], "s", mfc="none", color="tab:orange")
ax.set(
    xlabel="wheel travel, bump + [mm]",
    ylabel="damper compression per wheel travel [-]",
    title="Motion ratio",
)
ax.legend(fontsize=7)
ax = axes[1]
ax.plot(mm, sa_camber, color="tab:blue", label="swing axle (arm angle β5)")
ax.plot(mm, dw_camber, color="tab:orange", label="double wishbone (kingpin angle β8)")
ax.set(
    xlabel="wheel travel, bump + [mm]",
    ylabel="wheel inclination change [deg]",
    title="Camber change from the design pose",
)
ax.legend(fontsize=7)
ax = axes[2]
ax.plot(mm, 1e3 * (sa_states.G_y - float(pose.G_y)), color="tab:blue", label="swing axle, G_y")
ax.plot(mm, 1e3 * (dw_states.R_y - dw_design.R_y), color="tab:orange", label="double wishbone, R_y")
ax.set(
    xlabel="wheel travel, bump + [mm]",
    ylabel="lateral wheel-point shift [mm]",
    title="Track change (half track)",
)
ax.legend(fontsize=7)
for ax in axes:
    ax.axvline(20, color="0.7", lw=0.8)
    ax.grid(alpha=0.3)
fig.tight_layout()
plt.show()

# %% [markdown]
# The double wishbone trades the swing axle's large camber change for a small one, which is
# why it is the usual front suspension. Removing the upper arm and the kingpin reduces its
# `A_m` to the swing axle's (seed 4.45–4.46); with the wheel point on the lower ball joint
# (`r7 = 0`) the two agree exactly, at every pose of the travel.

# %%
dw_on_ball_joint = bgjax.DoubleWishbone(
    r1=0.25, r2=0.2, r4=0.4, r5=0.3, r7=0.0, r8=0.304, rho4=-1.736
)
ball_matrices = through_travel(dw_on_ball_joint, travel)[4]  # the same compiled function
reduced = np.asarray(jax.jit(jax.vmap(bgjax.reduce_to_swing_axle))(ball_matrices))
print(
    f"max |reduced double wishbone - swing axle| over {travel.size} poses = "
    f"{np.max(np.abs(reduced - sa_matrices)):.2e}"
)
print(f"at the design pose: {np.max(np.abs(reduced[design] - np.asarray(library))):.2e}")

# %% [markdown]
# ## The mechanism as a junction structure
#
# Efforts travel back through the transpose, `e_E = A_mᵀ e_S`, so the mechanism is the
# skew-symmetric junction structure `[[0, −A_mᵀ], [A_m, 0]]`: it neither stores nor
# dissipates power, for every port vector.

# %%
structure = bgjax.mechanism_junction_structure(library)
ports = np.random.default_rng(0).standard_normal((1000, structure.shape[0]))
power = bgjax.power_residual(structure, ports)
print(
    f"junction structure {structure.shape}, skew defect "
    f"{np.max(np.abs(structure + structure.T)):.1e}"
)
print(f"net power over 1000 random port vectors: max |x^T S x| = {np.max(np.abs(power)):.1e}")
