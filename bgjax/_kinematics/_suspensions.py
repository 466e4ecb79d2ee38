"""The swing axle and the double wishbone (seed 4.3.1–4.3.2; conventions of METHOD.md §3).

Planar, in the y–z plane: y lateral outboard, z up, `u(t) = (cos t, sin t)`.

Swing axle ("semi-eixo oscilante"), chassis points L (damper top) and E (axle pivot):

    G = E + r4·u(β5)      D = E + r1·u(β5)      D − L = (β1 + r2)·u(β6)

Double wishbone ("braços sobrepostos"): the swing axle plus the upper arm J→B and the kingpin
G→B, with the wheel point R on the kingpin:

    B = J + r5·u(β7) = G + r8·u(β8)        R = G + r7·u(β8 + ρ4)

Each suspension's Kinematic Constraint Matrix `A_m` is assembled by the generic loop
elimination ([`LoopElimination`][]) from body matrices that are themselves derived from the
bodies' velocity constraints (`M0⁻¹ M1`), none typed in by hand.
"""

from collections.abc import Sequence

import equinox as eqx
import jax.numpy as jnp
import optimistix as optx

from .._types import Array, ArrayLike, Bool, Float, as_float, is_concrete
from ._constraints import rigid_body_constraint, telescopic_constraint
from ._loops import Body, LoopElimination

__all__ = [
    "SwingAxle",
    "SwingAxleState",
    "DoubleWishbone",
    "DoubleWishboneState",
    "reduce_to_swing_axle",
]


def _unit(angle):
    return jnp.stack([jnp.cos(angle), jnp.sin(angle)])


def _point(p: ArrayLike, name: str) -> Float[Array, "2"]:
    p = as_float(p)
    if p.shape != (2,):
        raise ValueError(f"point {name} must have shape (2,) as (y, z), got {p.shape}")
    return p


def _scalar(x: ArrayLike, name: str) -> Float[Array, ""]:
    x = as_float(x)
    if x.shape != ():
        raise ValueError(f"{name} must be a scalar, got shape {x.shape}")
    return x


def _check_lengths(lengths: dict, allow_zero: tuple[str, ...] = ()):
    """Module-invariant check of link lengths, on concrete values only."""
    for name, value in lengths.items():
        if jnp.shape(value) != ():
            raise ValueError(f"{name} must be a scalar length, got shape {jnp.shape(value)}")
        if is_concrete(value):
            ok = value >= 0 if name in allow_zero else value > 0
            if not bool(jnp.isfinite(value)) or not bool(ok):
                need = "non-negative" if name in allow_zero else "positive"
                raise ValueError(f"link length {name} must be finite and {need}, got {value}")


def _runtime_lengths(x, lengths: dict, allow_zero: tuple[str, ...] = ()):
    """The same check for traced values (inside jit/vmap), as a run-time error."""
    for name, value in lengths.items():
        bad = ~(value >= 0) if name in allow_zero else ~(value > 0)
        need = "non-negative" if name in allow_zero else "positive"
        x = eqx.error_if(x, bad, f"link length {name} must be {need}")
    return x


def _damper_unchecked(r1, r2, L, E, beta5):
    """Damper column from the lower arm's mount D to L: `(β6, β1, ok)`, `ok` false where D = L
    (the column's axis is undefined there and β6, β1 are meaningless)."""
    D = E + r1 * _unit(beta5)
    d = D - L
    rho = jnp.sqrt(jnp.sum(d**2))
    ok = rho > 1e-9 * (1.0 + r1 + r2)
    return jnp.arctan2(d[1], d[0]), rho - r2, ok


def _damper(r1, r2, L, E, beta5, name: str):
    """Damper column from the lower arm's mount D to L: (β6, β1), with a clear error if D = L."""
    beta6, beta1, ok = _damper_unchecked(r1, r2, L, E, beta5)
    beta1 = eqx.error_if(
        beta1,
        ~ok,
        f"{name}: the damper mount D coincides with the chassis point L, so the spring-damper "
        "axis is undefined; this pose cannot be assembled",
    )
    return beta6, beta1


# ----------------------------------------------------------------------------------------
# Body matrices, each from its velocity constraint. `pose` is (suspension, state), or
# (suspension, state, check) with `check=False` to skip the singular-M0 run-time checks.


def _unpack(pose):
    if len(pose) == 3:
        return pose
    suspension, state = pose
    return suspension, state, True


def _lower_arm(pose):  # Φ_SE (4.19): (v_Ey, v_Ez, v_Gz) -> (v_Gy, ω_h)
    s, st, check = _unpack(pose)
    c = rigid_body_constraint(
        s.r4 * _unit(st.beta5),
        ("v_Gy", "w_h"),
        points=("E", "G"),
        planar=True,
        angular_velocity="w_h",
    )
    return c.kinematic_matrix(check=check)


def _damper_mount(pose):  # Φ_D (4.20): (v_Ey, v_Ez, ω_h) -> (v_Dy, v_Dz)
    s, st, check = _unpack(pose)
    c = rigid_body_constraint(
        s.r1 * _unit(st.beta5),
        ("v_Dy", "v_Dz"),
        points=("E", "D"),
        planar=True,
        angular_velocity="w_h",
    )
    return c.kinematic_matrix(check=check)


def _telescopic_column(pose):  # Φ_CT: (v_Ly, v_Lz, v_Dy, v_Dz) -> (β̇1, ω_s)
    s, st, check = _unpack(pose)
    c = telescopic_constraint(st.beta1 + s.r2, st.beta6, points=("L", "D"), angular_velocity="w_s")
    return c.kinematic_matrix(check=check)


def _upper_arm(pose):  # Φ_BS: (v_Jy, v_Jz, v_Bz) -> (v_By, ω_b)
    s, st, check = _unpack(pose)
    c = rigid_body_constraint(
        s.r5 * _unit(st.beta7),
        ("v_By", "w_b"),
        points=("J", "B"),
        planar=True,
        angular_velocity="w_b",
    )
    return c.kinematic_matrix(check=check)


def _kingpin(pose):  # Φ_PM: (v_Rz, v_By, v_Gy) -> (v_Bz, v_Gz, v_Ry, ω_k)
    s, st, check = _unpack(pose)
    offsets = jnp.stack([s.r8 * _unit(st.beta8), s.r7 * _unit(st.beta8 + s.rho4)])
    c = rigid_body_constraint(
        offsets,
        ("v_Bz", "v_Gz", "v_Ry", "w_k"),
        points=("G", "B", "R"),
        planar=True,
        angular_velocity="w_k",
        inputs=("v_Rz", "v_By", "v_Gy"),
    )
    return c.kinematic_matrix(check=check)


_LOWER_ARM = Body("lower arm", ("v_Ey", "v_Ez", "v_Gz"), ("v_Gy", "w_h"), _lower_arm)
_DAMPER_MOUNT = Body("damper mount", ("v_Ey", "v_Ez", "w_h"), ("v_Dy", "v_Dz"), _damper_mount)
_COLUMN = Body(
    "telescopic column", ("v_Ly", "v_Lz", "v_Dy", "v_Dz"), ("beta1_dot", "w_s"), _telescopic_column
)
_UPPER_ARM = Body("upper arm", ("v_Jy", "v_Jz", "v_Bz"), ("v_By", "w_b"), _upper_arm)
_KINGPIN = Body("kingpin", ("v_Rz", "v_By", "v_Gy"), ("v_Bz", "v_Gz", "v_Ry", "w_k"), _kingpin)

#: Swing-axle topology (4.21–4.36): inputs [v_Ly, v_Lz, v_Ey, v_Ez, v_Gz],
#: outputs [ω_s, ω_h, β̇1, v_Gy] (4.37).
SWING_AXLE_LOOPS = LoopElimination(
    bodies=(_LOWER_ARM, _DAMPER_MOUNT, _COLUMN),
    independent=("v_Ly", "v_Lz", "v_Ey", "v_Ez", "v_Gz"),
    intermediate=("v_Dy", "v_Dz"),
    outputs=("w_s", "w_h", "beta1_dot", "v_Gy"),
)

#: Double-wishbone topology (4.38–4.44): inputs [v_Jy, v_Jz, v_Ly, v_Lz, v_Ey, v_Ez, v_Rz],
#: outputs [ω_h, ω_s, ω_b, ω_k, β̇1, v_Ry].
DOUBLE_WISHBONE_LOOPS = LoopElimination(
    bodies=(_LOWER_ARM, _DAMPER_MOUNT, _COLUMN, _UPPER_ARM, _KINGPIN),
    independent=("v_Jy", "v_Jz", "v_Ly", "v_Lz", "v_Ey", "v_Ez", "v_Rz"),
    intermediate=("v_By", "v_Bz", "v_Dy", "v_Dz", "v_Gy", "v_Gz"),
    outputs=("w_h", "w_s", "w_b", "w_k", "beta1_dot", "v_Ry"),
)


# ----------------------------------------------------------------------------------------
# Swing axle


class SwingAxleState(eqx.Module):
    """A swing-axle pose: arm angle `beta5`, damper angle `beta6`, damper extension `beta1`
    (the column's length is `beta1 + r2`) and the wheel point's lateral position `G_y`."""

    beta5: Float[Array, ""]
    beta6: Float[Array, ""]
    beta1: Float[Array, ""]
    G_y: Float[Array, ""]


class SwingAxle(eqx.Module):
    """Swing-axle suspension geometry (seed Figure 26).

    **Arguments:**

    - `r1`: pivot E to the damper's lower mount D, along the arm.
    - `r2`: the column's length offset: L→D has length `β1 + r2`.
    - `r4`: pivot E to the wheel point G (the arm length).

    All lengths in metres, positive.
    """

    r1: Float[Array, ""] = eqx.field(converter=as_float)
    r2: Float[Array, ""] = eqx.field(converter=as_float)
    r4: Float[Array, ""] = eqx.field(converter=as_float)

    #: Names of `kinematic_matrix`'s rows and columns.
    output_names = ("w_s", "w_h", "beta1_dot", "v_Gy")
    input_names = ("v_Ly", "v_Lz", "v_Ey", "v_Ez", "v_Gz")

    def __check_init__(self):
        _check_lengths({"r1": self.r1, "r2": self.r2, "r4": self.r4})

    @eqx.filter_jit
    def solve_position(self, L: ArrayLike, E: ArrayLike, G_z: ArrayLike) -> SwingAxleState:
        """Assemble the mechanism for chassis points `L`, `E` (each `(y, z)`) and wheel height
        `G_z`, on the branch with the arm pointing outboard (`cos β5 > 0`).

        Raises if `|G_z − E_z| ≥ r4` (the arm cannot reach) or the damper mount meets `L`.
        """
        L, E, G_z = _point(L, "L"), _point(E, "E"), _scalar(G_z, "G_z")
        r4 = _runtime_lengths(self.r4, {"r1": self.r1, "r2": self.r2, "r4": self.r4})
        s = (G_z - E[1]) / r4
        s = eqx.error_if(
            s,
            ~(jnp.abs(s) < 1.0),
            "swing axle cannot be assembled: the wheel point is out of the arm's reach, "
            "|G_z - E_z| >= r4",
        )
        beta5 = jnp.arcsin(s)
        G_y = E[0] + r4 * jnp.cos(beta5)
        beta6, beta1 = _damper(self.r1, self.r2, L, E, beta5, "swing axle")
        return SwingAxleState(beta5=beta5, beta6=beta6, beta1=beta1, G_y=G_y)

    def _assemble(
        self, L: ArrayLike, E: ArrayLike, G_z: ArrayLike
    ) -> tuple[SwingAxleState, Bool[Array, ""]]:
        """[`SwingAxle.solve_position`][] without run-time errors: `(state, ok)`.

        `ok` is false where `solve_position` would raise (a link length that is not positive,
        the wheel point out of the arm's reach, the damper mount on `L`); the state is then
        meaningless (it may hold NaN). For solvers that must treat such a point as a failed
        trial rather than stop (fitting, sweeps); read `ok` and select on it.
        """
        L, E, G_z = _point(L, "L"), _point(E, "E"), _scalar(G_z, "G_z")
        r4 = self.r4
        lengths_ok = (self.r1 > 0) & (self.r2 > 0) & (r4 > 0)
        s = (G_z - E[1]) / r4
        beta5 = jnp.arcsin(s)
        G_y = E[0] + r4 * jnp.cos(beta5)
        beta6, beta1, mount_ok = _damper_unchecked(self.r1, self.r2, L, E, beta5)
        state = SwingAxleState(beta5=beta5, beta6=beta6, beta1=beta1, G_y=G_y)
        return state, lengths_ok & (jnp.abs(s) < 1.0) & mount_ok

    @eqx.filter_jit
    def position_outputs(self, L: ArrayLike, E: ArrayLike, G_z: ArrayLike) -> Float[Array, "4"]:
        """The position kinematics whose Jacobian `A_m` is: `[β6, β5, β1, G_y]` as a function
        of `[L_y, L_z, E_y, E_z, G_z]` (so `ω_s = β̇6`, `ω_h = β̇5`)."""
        st = self.solve_position(L, E, G_z)
        return jnp.stack([st.beta6, st.beta5, st.beta1, st.G_y])

    @eqx.filter_jit
    def kinematic_matrix(
        self, state: SwingAxleState, *, check: bool = True, inputs: Sequence[str] | None = None
    ) -> Float[Array, "4 n_inputs"]:
        """`A_m` of eq. (4.37): `[ω_s, ω_h, β̇1, v_Gy] = A_m [v_Ly, v_Lz, v_Ey, v_Ez, v_Gz]`.

        With `check` (default) a singular pose (arm vertical, zero-length column, an
        unresolvable loop) raises at run time; `check=False` skips those checks (and their
        cost), for solvers' inner loops that keep the pose away from singularities themselves
        and report non-finite results as failures. `inputs` (names of `input_names`) keeps
        only those columns, in that order: e.g. `("v_Gz",)` for the rates over wheel travel.
        """
        loops = SWING_AXLE_LOOPS((self, state, check), check=check, inputs=inputs)
        return loops.kinematic_matrix

    def causality_determinants(self, state: SwingAxleState) -> dict[str, Float[Array, ""]]:
        """`det M0` of each body at this pose: a zero marks a singular pose (arm vertical,
        `cos β5 = 0`; zero-length column)."""
        return {
            "lower arm": self.r4 * jnp.cos(state.beta5),
            "telescopic column": state.beta1 + self.r2,
        }


# ----------------------------------------------------------------------------------------
# Double wishbone


class DoubleWishboneState(eqx.Module):
    """A double-wishbone pose: lower-arm angle `beta5`, damper angle `beta6`, upper-arm angle
    `beta7`, kingpin angle `beta8`, damper extension `beta1` and the wheel point's `R_y`."""

    beta5: Float[Array, ""]
    beta6: Float[Array, ""]
    beta7: Float[Array, ""]
    beta8: Float[Array, ""]
    beta1: Float[Array, ""]
    R_y: Float[Array, ""]


class DoubleWishbone(eqx.Module):
    """Double-wishbone suspension geometry (seed Figures 32–33).

    **Arguments:**

    - `r1`, `r2`, `r4`: as in [`SwingAxle`][] (the lower arm E→G and the damper).
    - `r5`: upper arm, J→B.
    - `r7`: kingpin G to the wheel point R (may be 0: R at the lower ball joint).
    - `r8`: kingpin G→B.
    - `rho4`: angle of G→R relative to the kingpin axis G→B [rad].
    """

    r1: Float[Array, ""] = eqx.field(converter=as_float)
    r2: Float[Array, ""] = eqx.field(converter=as_float)
    r4: Float[Array, ""] = eqx.field(converter=as_float)
    r5: Float[Array, ""] = eqx.field(converter=as_float)
    r7: Float[Array, ""] = eqx.field(converter=as_float)
    r8: Float[Array, ""] = eqx.field(converter=as_float)
    rho4: Float[Array, ""] = eqx.field(converter=as_float)

    output_names = ("w_h", "w_s", "w_b", "w_k", "beta1_dot", "v_Ry")
    input_names = ("v_Jy", "v_Jz", "v_Ly", "v_Lz", "v_Ey", "v_Ez", "v_Rz")

    def __check_init__(self):
        _check_lengths(self._lengths(), allow_zero=("r7",))
        if jnp.shape(self.rho4) != ():
            raise ValueError(f"rho4 must be a scalar angle, got shape {jnp.shape(self.rho4)}")

    def _lengths(self):
        return {
            "r1": self.r1,
            "r2": self.r2,
            "r4": self.r4,
            "r5": self.r5,
            "r7": self.r7,
            "r8": self.r8,
        }

    def lower_swing_axle(self) -> SwingAxle:
        """The swing axle left when the upper arm and kingpin are removed (4.45–4.46)."""
        return SwingAxle(self.r1, self.r2, self.r4)

    def _closure(self, angles, args):
        """The 4-bar closure and the wheel height: zero when the mechanism is assembled."""
        J, E, R_z = args
        beta5, beta7, beta8 = angles[0], angles[1], angles[2]
        G = E + self.r4 * _unit(beta5)
        loop = G + self.r8 * _unit(beta8) - (J + self.r5 * _unit(beta7))
        height = G[1] + self.r7 * jnp.sin(beta8 + self.rho4) - R_z
        return jnp.concatenate([loop, height[None]])

    def default_guess(self, J: ArrayLike, E: ArrayLike, R_z: ArrayLike) -> Float[Array, "3"]:
        """A start `(β5, β7, β8)` on the usual branch: kingpin upright, both arms outboard."""
        J, E, R_z = _point(J, "J"), _point(E, "E"), _scalar(R_z, "R_z")
        beta8 = jnp.asarray(jnp.pi / 2, J.dtype)
        G_z = R_z - self.r7 * jnp.sin(beta8 + self.rho4)
        beta5 = jnp.arcsin(jnp.clip((G_z - E[1]) / self.r4, -0.95, 0.95))
        B = E + self.r4 * _unit(beta5) + self.r8 * _unit(beta8)
        beta7 = jnp.arctan2(B[1] - J[1], B[0] - J[0])
        return jnp.stack([beta5, beta7, beta8])

    @eqx.filter_jit
    def solve_position(
        self,
        J: ArrayLike,
        L: ArrayLike,
        E: ArrayLike,
        R_z: ArrayLike,
        guess: ArrayLike | None = None,
        *,
        rtol: float = 1e-12,
        atol: float = 1e-12,
        max_steps: int = 64,
    ) -> DoubleWishboneState:
        """Assemble the mechanism for chassis points `J`, `L`, `E` (each `(y, z)`) and wheel
        height `R_z`.

        Newton's method on the 4-bar closure (optimistix), differentiated by the implicit-function
        theorem rather than through the iterations. `guess = (β5, β7, β8)` picks the assembly
        branch (default: [`DoubleWishbone.default_guess`][]). A 4-bar that cannot close, or a
        wheel height out of reach, raises a clear error.
        """
        J, L, E, R_z = _point(J, "J"), _point(L, "L"), _point(E, "E"), _scalar(R_z, "R_z")
        guess = self._guess(J, E, R_z, guess)
        guess = _runtime_lengths(guess, self._lengths(), allow_zero=("r7",))
        angles, closed = self._solve_angles(J, E, R_z, guess, rtol, atol, max_steps)
        angles = eqx.error_if(
            angles,
            ~closed,
            "double wishbone cannot be assembled at this wheel height: the 4-bar J-B-G-E does "
            "not close (upper arm r5 and kingpin r8 cannot meet), or Newton did not converge from "
            "the guess",
        )
        beta5, beta7, beta8 = angles[0], angles[1], angles[2]
        beta6, beta1 = _damper(self.r1, self.r2, L, E, beta5, "double wishbone")
        G_y = E[0] + self.r4 * jnp.cos(beta5)
        R_y = G_y + self.r7 * jnp.cos(beta8 + self.rho4)
        return DoubleWishboneState(
            beta5=beta5, beta6=beta6, beta7=beta7, beta8=beta8, beta1=beta1, R_y=R_y
        )

    def _guess(self, J, E, R_z, guess) -> Float[Array, "3"]:
        if guess is None:
            return self.default_guess(J, E, R_z)
        guess = as_float(guess)
        if guess.shape != (3,):
            raise ValueError(f"guess must be (beta5, beta7, beta8), shape (3,), got {guess.shape}")
        return guess

    def _solve_angles(
        self, J, E, R_z, guess, rtol=1e-12, atol=1e-12, max_steps=64
    ) -> tuple[Float[Array, "3"], Bool[Array, ""]]:
        """Newton on the 4-bar closure from `guess`: `(angles, closed)`, `closed` false where
        it did not converge or the closure's residual is not small (the 4-bar cannot close)."""
        sol = optx.root_find(
            self._closure,
            optx.Newton(rtol=rtol, atol=atol),
            guess,
            args=(J, E, R_z),
            max_steps=max_steps,
            throw=False,
        )
        angles = sol.value
        scale = self.r4 + self.r5 + self.r8 + self.r7
        residual = jnp.max(jnp.abs(self._closure(angles, (J, E, R_z))))
        closed = (sol.result == optx.RESULTS.successful) & (residual < 1e-9 * scale)
        return angles, closed

    def _assemble(
        self, J: ArrayLike, L: ArrayLike, E: ArrayLike, R_z: ArrayLike, guess=None
    ) -> tuple[DoubleWishboneState, Bool[Array, ""]]:
        """[`DoubleWishbone.solve_position`][] without run-time errors: `(state, ok)`.

        `ok` is false where `solve_position` would raise (a link length that is not positive,
        the 4-bar not closing or Newton not converging from the guess, the damper mount on
        `L`); the state is then meaningless (it may hold NaN). As
        [`SwingAxle._assemble`][], for callers that mask such points instead of stopping.
        """
        J, L, E, R_z = _point(J, "J"), _point(L, "L"), _point(E, "E"), _scalar(R_z, "R_z")
        lengths = self._lengths()
        lengths_ok = self.r7 >= 0
        for name, value in lengths.items():
            if name != "r7":
                lengths_ok = lengths_ok & (value > 0)
        angles, closed = self._solve_angles(J, E, R_z, self._guess(J, E, R_z, guess))
        state, mount_ok = self._state_from_angles(L, E, angles)
        return state, lengths_ok & closed & mount_ok

    def _state_from_angles(self, L, E, angles) -> tuple[DoubleWishboneState, Bool[Array, ""]]:
        """The pose whose 4-bar angles are `angles = (β5, β7, β8)`: `(state, mount_ok)`,
        `mount_ok` false where the damper mount meets `L`."""
        beta5, beta7, beta8 = angles[0], angles[1], angles[2]
        beta6, beta1, mount_ok = _damper_unchecked(self.r1, self.r2, L, E, beta5)
        G_y = E[0] + self.r4 * jnp.cos(beta5)
        R_y = G_y + self.r7 * jnp.cos(beta8 + self.rho4)
        state = DoubleWishboneState(
            beta5=beta5, beta6=beta6, beta7=beta7, beta8=beta8, beta1=beta1, R_y=R_y
        )
        return state, mount_ok

    @eqx.filter_jit
    def position_outputs(
        self, J: ArrayLike, L: ArrayLike, E: ArrayLike, R_z: ArrayLike, guess=None
    ) -> Float[Array, "6"]:
        """`[β5, β6, β7, β8, β1, R_y]` as a function of `[J_y, J_z, L_y, L_z, E_y, E_z, R_z]`:
        the position kinematics whose Jacobian `A_m` is."""
        st = self.solve_position(J, L, E, R_z, guess)
        return jnp.stack([st.beta5, st.beta6, st.beta7, st.beta8, st.beta1, st.R_y])

    @eqx.filter_jit
    def kinematic_matrix(
        self,
        state: DoubleWishboneState,
        *,
        check: bool = True,
        inputs: Sequence[str] | None = None,
    ) -> Float[Array, "6 n_inputs"]:
        """`A_m` of eq. (4.44):
        `[ω_h, ω_s, ω_b, ω_k, β̇1, v_Ry] = A_m [v_Jy, v_Jz, v_Ly, v_Lz, v_Ey, v_Ez, v_Rz]`.

        `check` and `inputs` as in [`SwingAxle.kinematic_matrix`][]: `check=False` skips the
        run-time checks of singular poses; `inputs` keeps only those columns."""
        loops = DOUBLE_WISHBONE_LOOPS((self, state, check), check=check, inputs=inputs)
        return loops.kinematic_matrix

    def causality_determinants(self, state: DoubleWishboneState) -> dict[str, Float[Array, ""]]:
        """`det M0`-type quantities whose zeros are singular poses: lower/upper arm vertical,
        kingpin horizontal, zero-length column."""
        return {
            "lower arm": self.r4 * jnp.cos(state.beta5),
            "upper arm": self.r5 * jnp.cos(state.beta7),
            "kingpin": self.r8 * jnp.sin(state.beta8),
            "telescopic column": state.beta1 + self.r2,
        }


_REDUCED_ROWS = (1, 0, 4, 5)  # ω_s, ω_h, β̇1, v_Ry of the double wishbone's A_m
_REDUCED_COLS = (2, 3, 4, 5, 6)  # v_Ly, v_Lz, v_Ey, v_Ez, v_Rz


def reduce_to_swing_axle(double_wishbone_matrix: Float[Array, "6 7"]) -> Float[Array, "4 5"]:
    """The reduction (4.45–4.46): drop J's columns and the ω_b, ω_k rows of the double
    wishbone's `A_m` and reorder the rest into the swing axle's `A_m` layout,
    `[ω_s, ω_h, β̇1, v_Gy]` over `[v_Ly, v_Lz, v_Ey, v_Ez, v_Gz]` (R plays the role of G).

    With the wheel point on the lower ball joint (`r7 = 0`) the result equals the swing axle's
    `A_m` exactly; otherwise the columns of L always agree (the damper column is shared).
    """
    a = jnp.asarray(double_wishbone_matrix)
    if a.shape != (6, 7):
        raise ValueError(f"expected the 6x7 double-wishbone A_m, got shape {a.shape}")
    return a[jnp.array(_REDUCED_ROWS)][:, jnp.array(_REDUCED_COLS)]
