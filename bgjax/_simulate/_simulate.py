"""`simulate`: the one entry point of the simulation layer."""

from collections.abc import Sequence
from typing import TYPE_CHECKING, Literal

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._models import AbstractLinearVehicle, LinearRideModel, NonlinearHalfCar
from .._programs import stored_jit
from .._roads import WheelInputs
from .._types import ArrayLike, as_float
from ._lti import SimulationResult, simulate_lti

if TYPE_CHECKING:  # imported where they are used: the exact path never needs diffrax
    import diffrax

__all__ = ["simulate", "linear_model_of"]


def linear_model_of(model) -> LinearRideModel:
    """The [`bgjax.LinearRideModel`][] of a vehicle (or the model itself)."""
    if isinstance(model, LinearRideModel):
        return model
    if isinstance(model, AbstractLinearVehicle):
        return model.linear_model()
    raise TypeError(
        f"cannot simulate a {type(model).__name__} as a linear model: expected a bgjax "
        "AbstractLinearVehicle (QuarterCar, HalfCar, FullCar) or a LinearRideModel"
    )


def simulate(
    model,
    road: WheelInputs,
    *,
    forces: ArrayLike | None = None,
    initial_state: ArrayLike | None = None,
    outputs: Sequence[str] | None = None,
    method: Literal["auto", "exact", "diffrax"] = "auto",
    scan: Literal["scan", "associative"] = "scan",
    solver: "diffrax.AbstractSolver | None" = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int | None = None,
    adjoint: "diffrax.AbstractAdjoint | None" = None,
    checkpoint_segment: int | None = None,
    throw: bool = True,
) -> SimulationResult:
    """Simulate a ride over a road and return the model's named output channels.

    **Arguments:**

    - `model`: a vehicle ([`bgjax.QuarterCar`][], [`bgjax.HalfCar`][], [`bgjax.FullCar`][]) or
      a [`bgjax.LinearRideModel`][].
    - `road`: the per-wheel road input, [`bgjax.wheel_inputs`][]; its wheels must match the
      model's road inputs in number and order. The output grid is `road.ts`.
    - `forces`: optional generalised forces sampled on `road.ts`, shape `(n_times, n_f)`,
      piecewise linear in between (default zero).
    - `initial_state`: `x0 = [q, q̇]`; default: static equilibrium on the road at `t = 0`.
    - `outputs`: the output channels to compute (default: all of the model's); fewer
      channels mean less work and memory in large sweeps.
    - `method`: `"exact"` (first-order-hold matrix-exponential discretisation, exact for the
      piecewise-linear input), `"diffrax"` (adaptive integration of the same input), or
      `"auto"`, which picks `"exact"` for linear time-invariant models and diffrax for the
      nonlinear-geometry half car ([`bgjax.NonlinearHalfCar`][]).
    - `scan`: `"scan"` (sequential, best on a CPU) or `"associative"` (parallel prefix).
    - `solver`, `rtol`, `atol`, `max_steps`, `adjoint`: for `method="diffrax"` (default
      `Tsit5`; the samples where the input's slope changes are jump times: every sample for
      the linear models, only the corners of the input for the nonlinear-geometry half car,
      which steps across the samples in between).
    - `checkpoint_segment`: for `method="exact"` and long records: scan in segments of this
      many samples and let reverse mode recompute each segment's states instead of storing
      them (memory `O(T/L + L)` instead of `O(T)` states, one extra forward pass). For
      diffrax, pass `adjoint=diffrax.RecursiveCheckpointAdjoint(checkpoints=...)`.
    - `throw`: raise when the solver fails or the result is not finite. In vmapped sweeps
      pass `throw=False` and read `result.success` per member.

    **Returns:** a [`bgjax.SimulationResult`][].

    The call is compiled once per model structure, road length and options (arrays are
    traced, everything else is static), so repeated calls with new parameter values or new
    roads of the same length reuse the compiled function.
    """
    return _simulate(
        model, road, forces=forces, initial_state=initial_state,
        outputs=None if outputs is None else tuple(outputs), method=method, scan=scan,
        solver=solver, rtol=rtol, atol=atol, max_steps=max_steps, adjoint=adjoint,
        checkpoint_segment=checkpoint_segment, throw=throw,
    )  # fmt: skip


@stored_jit
def _simulate(
    model, road, *, forces, initial_state, outputs, method, scan, solver, rtol, atol,
    max_steps, adjoint, checkpoint_segment, throw,
) -> SimulationResult:  # fmt: skip
    if checkpoint_segment is not None and (
        isinstance(model, NonlinearHalfCar) or method == "diffrax"
    ):
        raise ValueError(
            "checkpoint_segment applies to the exact path only; for diffrax pass "
            "adjoint=diffrax.RecursiveCheckpointAdjoint(checkpoints=...)"
        )
    if isinstance(model, NonlinearHalfCar):
        from ._nonlinear import simulate_nonlinear

        if method == "exact":
            raise ValueError(
                "the nonlinear-geometry half car has no exact path; use method='auto' or 'diffrax'"
            )
        result = simulate_nonlinear(
            model, road, forces=forces, initial_state=initial_state, solver=solver,
            rtol=rtol, atol=atol, max_steps=max_steps, adjoint=adjoint, throw=throw,
        )  # fmt: skip
        if outputs is not None:
            unknown = [o for o in outputs if o not in result.output_names]
            if unknown:
                raise ValueError(
                    f"unknown output channels {unknown}; the model has {result.output_names}"
                )
            rows = np.array([result.output_names.index(o) for o in outputs], dtype=int)
            result = SimulationResult(
                ts=result.ts,
                outputs=result.outputs[:, rows],
                states=result.states,
                success=result.success,
                output_names=outputs,
                state_names=result.state_names,
            )
        return result
    lm = linear_model_of(model)
    a, b, c, d = lm.state_space()
    names = lm.output_names
    if outputs is not None:
        unknown = [o for o in outputs if o not in names]
        if unknown:
            raise ValueError(f"unknown output channels {unknown}; the model has {names}")
        rows = np.array([names.index(o) for o in outputs], dtype=int)
        c, d, names = c[rows], d[rows], outputs
    n_q, _, n_f, n_r = lm.sizes
    if not isinstance(road, WheelInputs):
        raise TypeError(f"road must be a WheelInputs (bgjax.wheel_inputs), got {type(road)}")
    if road.n_wheels != n_r:
        raise ValueError(
            f"the road has {road.n_wheels} wheels {road.wheel_names} but the model has "
            f"{n_r} road inputs {lm.road_inputs}: pick the matching wheel layout"
        )
    n_t = road.ts.shape[0]
    if forces is None:
        f = jnp.zeros((n_t, n_f), dtype=a.dtype)
    else:
        f = as_float(forces)
        if f.shape != (n_t, n_f):
            raise ValueError(f"forces must have shape ({n_t}, {n_f}), got {f.shape}")
    z0, slope = road.elevation, road.elevation_rate
    # Forces and elevation are piecewise linear between their samples; the slope is held
    # over each interval.
    if forces is None:
        # No force input: drop its (zero) columns rather than carry them through the solve.
        b_used, d_used = b[:, n_f:], d[:, n_f:]
        parts, held = (z0, slope), (False, True)
    else:
        b_used, d_used = b, d
        parts, held = (f, z0, slope), (False, False, True)
    if initial_state is None:
        m, _, k = lm.mbk()
        e, k_road, _ = lm.input_matrices()
        q0 = jnp.linalg.solve(k, e @ f[0] + k_road @ z0[0])
        x0 = jnp.concatenate([q0, jnp.zeros_like(q0)])
    else:
        x0 = as_float(initial_state)
        if x0.shape != (2 * n_q,):
            raise ValueError(f"initial_state must have shape ({2 * n_q},), got {x0.shape}")
    if method == "auto":
        method = "exact"
    xs, ys, success = simulate_lti(
        a, b_used, c, d_used, road.ts, parts, x0, held=held,
        method=method, scan=scan, solver=solver, rtol=rtol, atol=atol,
        max_steps=max_steps, adjoint=adjoint, checkpoint_segment=checkpoint_segment,
    )  # fmt: skip
    if throw:
        ys = eqx.error_if(
            ys,
            ~success,
            "simulation failed: the solver stopped early (e.g. max_steps reached) or the "
            "state became non-finite; raise max_steps, loosen tolerances or check the model",
        )
    state_names = tuple(lm.coordinates) + tuple(f"{q}_dot" for q in lm.coordinates)
    return SimulationResult(
        ts=road.ts,
        outputs=ys,
        states=xs,
        success=success,
        output_names=names,
        state_names=state_names,
    )
