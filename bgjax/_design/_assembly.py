"""Assembly margins: how far a design is from a suspension that cannot be built.

**Assemblability.** A geometry step can leave the region where the suspension can be built (a
wheel out of the arm's reach, a 4-bar that no longer closes, a singular `I − Y_D`), where the
kinematics layer raises. The design never evaluates the model there. It keeps every iterate
assemblable with a margin ([`assembly_margins`][]) in two ways:

1. a barrier `ω Σ φ(m / width)`, `φ(s) = −log s + s − 1` for `s < 1` and 0 beyond (smooth,
   zero and flat away from the boundary), so the optimiser feels the boundary coming; and
2. backtracking: the optimiser's update is halved (up to `backtracking` times) until the
   candidate's margins are all positive, and rejected (step scale 0) if none is. Margins are
   cheap (no simulation), so all halvings are tested at once.

An optimum that lies outside the assemblable region therefore ends on its boundary, inside
by the tolerance, with the history's `step_scale` showing the rejected or shortened steps.
"""

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import optimistix as optx

from .._junction import DoubleWishboneSuspension, SwingAxleSuspension
from .._kinematics import (
    DOUBLE_WISHBONE_LOOPS,
    SWING_AXLE_LOOPS,
    DoubleWishboneState,
    SwingAxleState,
)
from .._models import CORNERS, HalfCar
from .._types import Array, Float

__all__ = ["AssemblyGuard", "assembly_margins"]


def _unit(angle):
    return jnp.stack([jnp.cos(angle), jnp.sin(angle)])


def _sqrt_or_self(x):
    """`sqrt(x)` where `x > 0`, `x` itself below: continuous, negative out of reach, and with
    finite gradients everywhere (the plain `sqrt` has an infinite slope at 0)."""
    positive = x > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), x)


def _safe_norm(d):
    sq = jnp.sum(d**2)
    positive = sq > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, sq, 1.0)), 0.0)


def _column(r1, L, E, beta5):
    """The damper column D → L without raising: `(β6, |D − L|)`."""
    d = E + r1 * _unit(beta5) - L
    rho = _safe_norm(d)
    safe = jnp.where(rho > 0, d, jnp.ones_like(d))
    return jnp.arctan2(safe[1], safe[0]), rho


def _flag(ok):
    return jnp.where(ok, 1.0, -1.0)


def _swing_axle_margins(s: SwingAxleSuspension, tolerance, loop_tolerance):
    g = s.geometry
    sine = (s.G_z - s.E[1]) / g.r4
    cos5 = _sqrt_or_self(1.0 - sine**2)
    beta5 = jnp.arcsin(jnp.clip(sine, -1.0 + 1e-9, 1.0 - 1e-9))
    beta6, rho = _column(g.r1, s.L, s.E, beta5)
    state = SwingAxleState(
        beta5=beta5, beta6=beta6, beta1=rho - g.r2, G_y=s.E[0] + g.r4 * jnp.cos(beta5)
    )
    rcond = SWING_AXLE_LOOPS((g, state), check=False).reciprocal_condition
    return {
        "lower arm reach (cos beta5)": cos5 - tolerance,
        "damper column length / r4": rho / g.r4 - tolerance,
        "loop conditioning (rcond of I - Y_D)": rcond - loop_tolerance,
    }


def _double_wishbone_margins(s: DoubleWishboneSuspension, tolerance, loop_tolerance):
    g = s.geometry
    guess = g.default_guess(s.J, s.E, s.R_z) if s.guess is None else s.guess
    args = (s.J, s.E, s.R_z)
    # The same Newton solve as DoubleWishbone.solve_position, with its verdict kept as a number.
    sol = optx.root_find(
        g._closure, optx.Newton(rtol=1e-12, atol=1e-12), guess, args=args, max_steps=64, throw=False
    )
    angles = sol.value
    residual = jnp.max(jnp.abs(g._closure(angles, args)))
    closed = (
        (sol.result == optx.RESULTS.successful)
        & (residual < 1e-9 * (g.r4 + g.r5 + g.r8 + g.r7))
        & jnp.all(jnp.isfinite(angles))
    )
    angles = jnp.where(closed, angles, guess)
    beta5, beta7, beta8 = angles[0], angles[1], angles[2]
    beta6, rho = _column(g.r1, s.L, s.E, beta5)
    g_y = s.E[0] + g.r4 * jnp.cos(beta5)
    state = DoubleWishboneState(
        beta5=beta5,
        beta6=beta6,
        beta7=beta7,
        beta8=beta8,
        beta1=rho - g.r2,
        R_y=g_y + g.r7 * jnp.cos(beta8 + g.rho4),
    )
    jac = jax.jacfwd(g._closure)(angles, args)
    dead_centre = jnp.abs(jnp.linalg.det(jac)) / (g.r4 * g.r5 * jnp.maximum(g.r8, g.r7))
    rcond = DOUBLE_WISHBONE_LOOPS((g, state), check=False).reciprocal_condition
    margins = {
        "lower arm (cos beta5)": jnp.cos(beta5) - tolerance,
        "upper arm (cos beta7)": jnp.cos(beta7) - tolerance,
        "kingpin (|sin beta8|)": jnp.abs(jnp.sin(beta8)) - tolerance,
        "damper column length / r4": rho / g.r4 - tolerance,
        "4-bar away from dead centre (normalised det)": dead_centre - tolerance,
        "loop conditioning (rcond of I - Y_D)": rcond - loop_tolerance,
    }
    # A 4-bar that does not close has no pose: every other quantity is then meaningless.
    margins = {k: jnp.where(closed, v, -1.0) for k, v in margins.items()}
    return {"4-bar closes": _flag(closed), **margins}


def assembly_margins(
    vehicle, *, tolerance: float = 0.05, loop_tolerance: float = 1e-6
) -> dict[str, Float[Array, ""]]:
    """How far a vehicle is from a suspension pose that cannot be assembled, without raising.

    The kinematics layer raises (`equinox.error_if`) at a pose that cannot be built; this
    gives the same verdicts as numbers, so an optimiser can test a step before taking it.
    Every margin is dimensionless with its threshold already subtracted:

    - every vehicle: its own parameter checks (positive masses, stiffnesses ...), as ±1;
    - half car: `|sin(alpha)| − tolerance` (a horizontal spring axis carries nothing);
    - swing-axle corner: `cos β5 − tolerance` (negative when `|G_z − E_z| > r4`), the damper
      column length over `r4`, and the reciprocal condition number of the loop matrix
      `I − Y_D` minus `loop_tolerance`;
    - double-wishbone corner: whether Newton closes the 4-bar J-B-G-E (±1); `cos β5`,
      `cos β7`, `|sin β8|` (lower arm, upper arm, kingpin causality); the column length over
      `r4`; the closure Jacobian's determinant over `r4·r5·max(r8, r7)` (zero at a dead-centre
      pose, where the 4-bar locks); the loop conditioning.

    **Arguments:**

    - `vehicle`: a [`bgjax.QuarterCar`][], [`bgjax.HalfCar`][] or [`bgjax.FullCar`][] (any
      corner modules).
    - `tolerance`: least acceptable geometric value; 0.05 keeps an arm 3° from vertical.
    - `loop_tolerance`: least acceptable reciprocal condition number of `I − Y_D`.

    **Returns:** name → margin; the vehicle is assemblable with margin when every value is
    positive. jit, vmap and grad compatible; it never raises for a bad pose (its purpose).
    """
    out = {}
    for name, bad, message in vehicle.parameter_checks():
        out[f"{message} ({name})"] = _flag(~jnp.any(bad))
    if isinstance(vehicle, HalfCar):
        out["spring axis (|sin alpha|)"] = jnp.abs(jnp.sin(vehicle.alpha)) - tolerance
    for corner, s in zip(CORNERS, getattr(vehicle, "suspensions", None) or ()):
        if isinstance(s, SwingAxleSuspension):
            margins = _swing_axle_margins(s, tolerance, loop_tolerance)
        elif isinstance(s, DoubleWishboneSuspension):
            margins = _double_wishbone_margins(s, tolerance, loop_tolerance)
        else:
            continue
        out.update({f"{corner} {k}": v for k, v in margins.items()})
    return out


def _all_positive(margins: dict) -> jax.Array:
    values = jnp.stack([jnp.asarray(v, float) for v in margins.values()])
    return jnp.all(values > 0)  # NaN counts as a failure


def _lowest(margins: dict) -> jax.Array:
    values = jnp.stack([jnp.asarray(v, float) for v in margins.values()])
    return jnp.min(jnp.where(jnp.isnan(values), -jnp.inf, values))


def _barrier(margins: dict, width: float) -> jax.Array:
    """`Σ φ(m / width)`, `φ(s) = −log s + s − 1` below 1, 0 above (C¹ at s = 1)."""
    s = jnp.stack([jnp.asarray(v, float) for v in margins.values()]) / width
    inside = jnp.clip(s, 1e-300, 1.0)
    return jnp.sum(jnp.where(s < 1.0, -jnp.log(inside) + inside - 1.0, 0.0))


@dataclass(frozen=True)
class AssemblyGuard:
    """How a design keeps its geometry assemblable (see the module notes).

    - `tolerance`, `loop_tolerance`: the thresholds of [`assembly_margins`][].
    - `barrier_weight`: `ω`, the barrier's weight relative to the normalised objective (0: no
      barrier, backtracking only).
    - `barrier_width`: where the barrier starts, in margin units.
    - `backtracking`: how many halvings of a step to try before rejecting it.
    """

    tolerance: float = 0.05
    loop_tolerance: float = 1e-6
    barrier_weight: float = 1e-2
    barrier_width: float = 0.05
    backtracking: int = 8

    def __post_init__(self):
        for name in ("tolerance", "loop_tolerance", "barrier_weight"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"AssemblyGuard.{name} must be finite and >= 0, got {value}")
        if not (math.isfinite(self.barrier_width) and self.barrier_width > 0):
            raise ValueError(
                f"AssemblyGuard.barrier_width must be positive, got {self.barrier_width}"
            )
        if not (isinstance(self.backtracking, int) and self.backtracking >= 1):
            raise ValueError(
                f"AssemblyGuard.backtracking must be an integer >= 1, got {self.backtracking!r}"
            )

    def margins(self, vehicle) -> dict[str, jax.Array]:
        return assembly_margins(
            vehicle, tolerance=self.tolerance, loop_tolerance=self.loop_tolerance
        )
