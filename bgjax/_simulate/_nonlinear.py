"""Ride simulation of the nonlinear-geometry half car with diffrax.

The input is the one the linear paths see ([`bgjax.simulate`][]): the road elevation `z0(t)`
is the piecewise-linear interpolant of the samples of a [`bgjax.WheelInputs`][], `ż0(t)` its
piecewise-constant slope, forces piecewise linear. Every sample where the input's slope
changes (a corner of the interpolant: on a kerb or a pothole a few, on a rough road all of
them) is a jump time of the step-size controller; between corners the input is affine and the
solver steps across samples, saving by dense interpolation. A wheel that reaches the end of its
arm's travel
(`NonlinearHalfCar`'s `REACH_LIMIT`) stops the solve (a diffrax event) and is reported as a
failure, never as NaN.
"""

import diffrax
import equinox as eqx
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import optimistix as optx

from .._models._nonlinear_half_car import REACH_LIMIT, NonlinearHalfCar
from .._roads import WheelInputs
from .._types import Array, ArrayLike, Float, as_float
from ._lti import SimulationResult, diffeqsolve_on_grid, piecewise_linear_input

__all__ = ["simulate_nonlinear"]

_FAILURES = (
    "nonlinear simulation failed: a wheel went out of its arm's reach (|G_z - E_z| >= "
    f"{REACH_LIMIT} r4, the arm nearly vertical), where the swing axle cannot follow; the "
    "stroke is too large for this geometry",
    "nonlinear simulation failed: the solver stopped early (e.g. max_steps reached) or the "
    "state became non-finite; raise max_steps, loosen tolerances or check the model",
    "nonlinear simulation failed: no static equilibrium found on the road at t = 0; pass "
    "initial_state",
    "nonlinear simulation failed: invalid parameters (a non-positive mass, stiffness or link "
    "length, or a spring-damper axis that cannot carry the body at the static pose)",
)


def _input_samples(road: WheelInputs, forces: ArrayLike | None, dtype):
    """`(u_start, u_end)` over the road's grid, `u = [F, z0, ż0]`: the input at the start of
    each interval and its limit at the end (the next samples of F and z0, the interval's own
    slope)."""
    n_t = road.ts.shape[0]
    if forces is None:
        f = jnp.zeros((n_t, 4), dtype=dtype)
    else:
        f = as_float(forces)
        if f.shape != (n_t, 4):
            raise ValueError(
                f"forces must have shape ({n_t}, 4) (heave force, roll moment, wheel forces "
                f"on the road's time grid), got {f.shape}"
            )
    z0, slope = road.elevation, road.elevation_rate
    u_start = jnp.concatenate([f, z0, slope], axis=1)
    f_next = jnp.concatenate([f[1:], f[-1:]], axis=0)
    z_next = jnp.concatenate([z0[1:], z0[-1:]], axis=0)
    u_end = jnp.concatenate([f_next, z_next, slope], axis=1)
    return u_start, u_end


def _prepare(model: NonlinearHalfCar, checks: bool):
    """`(model, statics, valid)`. With `checks`, invalid parameters or a static pose that cannot
    carry the body raise, naming what is wrong; without, they are reported in `valid` (and
    the statics hold finite placeholders), so that an optimiser's trial point becomes a failed
    evaluation instead of stopping the program."""
    if checks:
        model = model._checked()
        return model, model._statics(), jnp.asarray(True)
    statics, ok = model._statics_and_validity()
    return model, statics, ok & model.parameters_valid()


@eqx.filter_jit
def _rest_state(model: NonlinearHalfCar, u0: Float[Array, " 8"], checks: bool = True):
    """`(x0, ok)`: the static equilibrium under the forces and road heights of `u0` (road
    velocity ignored), by Newton's method from the flat-road rest state `q = 0`."""
    model, statics, valid = _prepare(model, checks)
    u_static = u0.at[6:].set(0.0)

    def residual(q, args):
        x = jnp.concatenate([q, jnp.zeros_like(q)])
        # An invalid model is not solved (its residual is held at zero); `valid` reports it.
        return jnp.where(valid, model._vector_field(x, u_static, statics)[4:], 0.0)

    sol = optx.root_find(
        residual, optx.Newton(rtol=1e-12, atol=1e-14), jnp.zeros(4, dtype=u0.dtype),
        max_steps=32, throw=False,
    )  # fmt: skip
    q0 = sol.value
    ok = valid & (sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(q0))
    q0 = jnp.where(ok, q0, 0.0)
    return jnp.concatenate([q0, jnp.zeros_like(q0)]), ok


def _corners(ts, u_start, u_end):
    """The samples where the piecewise-linear input is not smooth (its value or its slope
    changes), as a sorted array of `ts`' length: the other entries hold the previous corner
    (or `ts[0]`, where the controller has nothing to clip), so the shape does not depend on
    the values."""
    # Sample k (inside the record) against the interval before it, k − 1.
    slope = u_end - u_start
    corner = jnp.any((u_start[1:-1] != u_end[:-2]) | (slope[1:-1] != slope[:-2]), axis=1)
    corner = jnp.concatenate([jnp.zeros(1, bool), corner, jnp.zeros(1, bool)])
    return jax.lax.stop_gradient(jax.lax.cummax(jnp.where(corner, ts, ts[0])))


class _Tsit5(diffrax.Tsit5):
    """diffrax's Tsit5 (its tableau, error estimate, FSAL and dense output) with the stages
    written out instead of diffrax's generic stage loop: for a vector field this small, each
    pass of that inner loop costs more than the evaluation it wraps. The same arithmetic: the
    results agree with `diffrax.Tsit5` to rounding."""

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        tableau = self.tableau
        dt = terms.contr(t0, t1)
        first_step, f_last = solver_state
        # The stored last stage is the first one, except on the first step or after a jump
        # (decided once for a whole vmapped batch, as diffrax does).
        fresh = eqxi.unvmap_any(first_step | made_jump)
        f = jax.lax.cond(fresh, lambda: terms.vf(t0, y0, args), lambda: f_last)
        ks = [terms.prod(f, dt)]
        for c, a_row in zip(tableau.c, tableau.a_lower):
            y = y0 + sum(float(a) * k for a, k in zip(a_row, ks))
            t = t1 if c == 1 else t0 + float(c) * (t1 - t0)
            f = terms.vf(t, y, args)
            ks.append(terms.prod(f, dt))
        # The last stage is at the solution (b_sol is the last row of the tableau).
        y_error = sum(float(b) * k for b, k in zip(tableau.b_error, ks))
        dense_info = dict(y0=y0, y1=y, k=jnp.stack(ks))
        return y, y_error, dense_info, (jnp.array(False), f), diffrax.RESULTS.successful


# Compiled once per model structure, grid size and solver options, whatever the values: a
# repeated call (another road of the same length, another parameter set) does not recompile.
@eqx.filter_jit
def _integrate(model, ts, u_start, u_end, x0, solver, rtol, atol, max_steps, adjoint,
               checks=True):  # fmt: skip
    model, statics, valid = _prepare(model, checks)
    u_of_t = piecewise_linear_input(ts, u_start, u_end)

    def vector_field(t, x, args):
        # An invalid model (checks=False only) is not integrated: its state is held.
        return jnp.where(valid, model._vector_field(x, u_of_t(t), statics), 0.0)

    def out_of_reach(t, x, args, **kwargs):
        return jnp.max(model.arm_reach(x[:4])) >= REACH_LIMIT

    sol = diffeqsolve_on_grid(
        vector_field, ts, x0, solver=_Tsit5() if solver is None else solver, rtol=rtol,
        atol=atol, max_steps=max_steps, adjoint=adjoint, event=diffrax.Event(out_of_reach),
        jump_ts=_corners(ts, u_start, u_end), every_sample_a_jump=False,
    )  # fmt: skip
    xs = sol.ys
    # After a stop the saved states are inf: evaluate the outputs on finite rows only.
    finite = jnp.all(jnp.isfinite(xs), axis=1)
    safe = jnp.where(finite[:, None], xs, 0.0)
    ys = jax.vmap(model._output, in_axes=(0, 0, None))(safe, u_start, statics)
    ys = jnp.where(finite[:, None], ys, jnp.inf)
    out_of_reach = sol.result == diffrax.RESULTS.event_occurred
    solver_ok = (sol.result == diffrax.RESULTS.successful) & jnp.all(finite)
    solver_ok = solver_ok & jnp.all(jnp.isfinite(ys))
    # An invalid model (checks=False) was not simulated: its outputs are not results.
    xs = jnp.where(valid, xs, jnp.inf)
    ys = jnp.where(valid, ys, jnp.inf)
    return xs, ys, out_of_reach, solver_ok, valid


def simulate_nonlinear(
    model: NonlinearHalfCar,
    road: WheelInputs,
    *,
    forces: ArrayLike | None = None,
    initial_state: ArrayLike | None = None,
    solver: diffrax.AbstractSolver | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int | None = None,
    adjoint: diffrax.AbstractAdjoint | None = None,
    throw: bool = True,
    checks: bool = True,
) -> SimulationResult:
    """Simulate the nonlinear-geometry half car over a road (diffrax).

    **Arguments:**

    - `model`: a [`bgjax.NonlinearHalfCar`][].
    - `road`: the road under the two wheels, [`bgjax.wheel_inputs`][] with
      `layout="roll_half_car"` (right, left). The output grid is `road.ts`.
    - `forces`: optional generalised forces `[heave force, roll moment, wheel force 1,
      wheel force 2]` sampled on `road.ts`, shape `(n_times, 4)`, piecewise linear in between
      (default zero).
    - `initial_state`: `x0 = [q, q̇]`; default: static equilibrium on the road (and under the
      forces) at `t = 0`, found by Newton's method.
    - `solver`, `rtol`, `atol`, `max_steps`, `adjoint`: diffrax's (default `Tsit5`, a PID
      controller, `max_steps = 4·n_times + 4096`, recursive checkpointing).
    - `throw`: raise when the simulation fails (a wheel out of its arm's reach, the solver
      stopping early, a non-finite state). In vmapped sweeps pass `throw=False` and read
      `result.success` per member; the states after a failure are `inf`.
    - `checks`: check the parameters at run time (non-positive masses, stiffnesses or link
      lengths, a spring-damper axis that cannot carry the body) and raise, naming the
      parameter, whatever `throw` says. With `checks=False` such a model is not simulated
      and is reported as `result.success = False` (with `inf` outputs), never raised: the
      route for an optimiser's trial points ([`bgjax.fit`][] takes it) and for sweeps over
      parameter sets that may hold invalid members.

    **Returns:** a [`bgjax.SimulationResult`][] with the model's `output_names`.
    """
    if not isinstance(model, NonlinearHalfCar):
        raise TypeError(f"model must be a NonlinearHalfCar, got {type(model).__name__}")
    if not isinstance(road, WheelInputs):
        raise TypeError(f"road must be a WheelInputs (bgjax.wheel_inputs), got {type(road)}")
    if road.n_wheels != 2:
        raise ValueError(
            f"the road has {road.n_wheels} wheels {road.wheel_names} but the half car has 2 "
            "(right, left): use bgjax.wheel_inputs(..., layout='roll_half_car')"
        )
    u_start, u_end = _input_samples(road, forces, model.m.dtype)
    if initial_state is None:
        x0, rest_ok = _rest_state(model, u_start[0], checks)
    else:
        x0 = as_float(initial_state)
        if x0.shape != (8,):
            raise ValueError(f"initial_state must be [q, q̇] of shape (8,), got {x0.shape}")
        rest_ok = jnp.asarray(True)
    xs, ys, out_of_reach, solver_ok, valid = _integrate(
        model, road.ts, u_start, u_end, x0, solver, rtol, atol, max_steps, adjoint, checks
    )
    success = solver_ok & rest_ok & valid
    if throw:
        index = jnp.where(~valid, 3, jnp.where(out_of_reach, 0, jnp.where(~solver_ok, 1, 2)))
        ys = eqx.branched_error_if(ys, ~success, index, _FAILURES)
    state_names = model.coordinates + tuple(f"{q}_dot" for q in model.coordinates)
    return SimulationResult(
        ts=road.ts,
        outputs=ys,
        states=xs,
        success=success,
        output_names=model.output_names,
        state_names=state_names,
    )
