"""Ride simulation of linear models: an exact first-order-hold discretisation and diffrax.

Both paths integrate the closed Lagrangian state space `ẋ = A x + B u`, `y = C x + D u`, with
`u = [F, z0, ż0]`, for the *same* input: the road elevation `z0(t)` is the piecewise-linear
interpolant of the samples of a [`bgjax.WheelInputs`][] and `ż0(t)` its (piecewise-constant)
slope; forces are piecewise linear too. Over one sample interval the input is therefore affine,
and the exact solution is

    x_{k+1} = Φ x_k + Γ₁ u⁺_k + Γ₂ (u⁻_{k+1} − u⁺_k),

with `Φ = e^{Ah}`, `Γ₁ = ∫₀ʰ e^{As} ds B`, `Γ₂ = (1/h) ∫₀ʰ e^{A(h−s)} s ds B`, all read off one
block matrix exponential (Van Loan), and `u⁺_k`, `u⁻_{k+1}` the input at the start and end of
the interval (they differ only in `z0` and `F`; `ż0` is the interval's slope). The recursion is
a `lax.scan` (or a parallel `lax.associative_scan`); no Python loop over time steps.
"""

import functools
from typing import TYPE_CHECKING, Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._types import Array, ArrayLike, Bool, Float, as_float

if TYPE_CHECKING:  # imported where it is used: the exact path never needs diffrax
    import diffrax

__all__ = ["foh_discretisation", "SimulationResult", "simulate_lti"]


def foh_discretisation(
    a: Float[Array, "n n"], b: Float[Array, "n m"], h: Float[ArrayLike, ""]
) -> tuple[Float[Array, "n n"], Float[Array, "n m"], Float[Array, "n m"]]:
    """`(Φ, Γ₁, Γ₂)` of the exact discretisation of `ẋ = A x + B u` for an input that is
    affine over each step of length `h` (first-order hold): one `expm` of the block matrix
    `[[A h, B h, 0], [0, 0, I], [0, 0, 0]]`."""
    n, m = b.shape
    h = as_float(h)
    block = jnp.zeros((n + 2 * m, n + 2 * m), dtype=a.dtype)
    block = block.at[:n, :n].set(a * h)
    block = block.at[:n, n : n + m].set(b * h)
    block = block.at[n : n + m, n + m :].set(jnp.eye(m, dtype=a.dtype))
    e = jax.scipy.linalg.expm(block)
    return e[:n, :n], e[:n, n : n + m], e[:n, n + m :]


class SimulationResult(eqx.Module):
    """A simulated ride on a time grid.

    - `ts`: the output times [s].
    - `outputs`: the named output channels, shape `(n_times, n_outputs)`; `result[name]`
      gives one channel.
    - `states`: the state trajectory `x = [q, q̇]`, shape `(n_times, n_states)`.
    - `success`: `True` when the solver finished and every value is finite. Under `vmap` it
      is per member, so a failing member does not hide the others.
    - `output_names`, `state_names` (static).
    """

    ts: Float[Array, " n_times"]
    outputs: Float[Array, "n_times n_outputs"]
    states: Float[Array, "n_times n_states"]
    success: Bool[Array, ""]
    output_names: tuple[str, ...] = eqx.field(static=True)
    state_names: tuple[str, ...] = eqx.field(static=True)

    def __getitem__(self, name: str) -> Float[Array, " n_times"]:
        if name not in self.output_names:
            raise KeyError(f"no output channel {name!r}; channels: {self.output_names}")
        return self.outputs[..., self.output_names.index(name)]


def _exact_scan(phi, g_now, g_next, c, d, parts, next_parts, x0, unroll, checkpoint_segment):
    """One sequential pass of the exact recursion, the input projection and the outputs in a
    single product per step, `[x_{k+1}; y_k] = [[Φ, G₀, G₁], [C, D, 0]] [x_k; u_k; u'_{k+1}]`
    (`u` the concatenated `parts`, `u'` those of `next_parts`, see `_stacked_inputs`).
    Measured on a CPU, this beats both a separate skinny product over the whole record
    (`(T, m) @ (m, n)`, slow in XLA) and several small products per step (each a kernel
    launch). Returns `(x_k, y_k)` for `k = 0..T−1` and the state after the last step;
    trajectories that are not used are removed by JAX's dead-code elimination.

    With `checkpoint_segment = L`, the record is scanned in segments of `L` samples whose
    inner states reverse mode recomputes (`jax.checkpoint`) instead of storing: memory for a
    gradient falls from `O(T)` to `O(T/L + L)` states, for one extra forward pass."""
    n = x0.shape[0]
    step_matrix = jnp.concatenate(
        [
            jnp.concatenate([phi, g_now, g_next], axis=1),
            jnp.concatenate([c, d, jnp.zeros((c.shape[0], g_next.shape[1]), c.dtype)], axis=1),
        ],
        axis=0,
    )
    if checkpoint_segment is None:
        return _recursion(step_matrix, parts, x0, unroll, next_parts)
    inputs = _stacked_inputs(parts, next_parts)
    step = _step_function(step_matrix, n)
    n_times, width = inputs.shape
    length = int(checkpoint_segment)
    if length < 1:
        raise ValueError(f"checkpoint_segment must be a positive number of samples, got {length}")
    n_segments = -(-n_times // length)
    # Zero inputs pad the last segment; the padded steps only move the state on after the
    # record ends (x_end serves the finiteness check, which they cannot change).
    padded = jnp.concatenate(
        [inputs, jnp.zeros((n_segments * length - n_times, width), inputs.dtype)], axis=0
    ).reshape(n_segments, length, width)

    @jax.checkpoint
    def segment(x, u_segment):
        return jax.lax.scan(step, x, u_segment, unroll=unroll)

    x_end, (xs, ys) = jax.lax.scan(segment, x0, padded)
    xs = xs.reshape(n_segments * length, n)[:n_times]
    ys = ys.reshape(n_segments * length, ys.shape[-1])[:n_times]
    return xs, ys, x_end


def _next_sample(p, axis=0):
    """`p` one sample on, its last sample repeated (the end of the last interval)."""
    n = p.shape[axis]
    return jnp.concatenate(
        [jax.lax.slice_in_dim(p, 1, n, axis=axis), jax.lax.slice_in_dim(p, n - 1, n, axis=axis)],
        axis=axis,
    )


def _stacked_inputs(parts, next_parts, axis=0):
    """The recursion's input rows `w_k = [u_k, u'_{k+1}]`: every part at sample `k`, then the
    parts numbered in `next_parts` at sample `k + 1` (the last sample repeated at the end)."""
    return jnp.concatenate(
        list(parts) + [_next_sample(parts[j], axis) for j in next_parts], axis=-1
    )


def _step_function(step_matrix, n):
    """The scan step `(x_k, w_k) -> (x_{k+1}, (x_k, y_k))` of `[x_{k+1}; y_k] = S [x_k; w_k]`
    (`n` states), as a row-vector product `z Sᵀ`: under vmap the batch stacks as rows, one
    plain matrix product per step with no transposes."""
    step_matrix_t = step_matrix.T

    def step(x, w):
        r = jnp.concatenate([x, w]) @ step_matrix_t
        return r[:n], (x, r[n:])

    return step


@functools.partial(jax.custom_jvp, nondiff_argnums=(3, 4))
def _recursion(step_matrix, parts, x0, unroll, next_parts):
    """`[x_{k+1}; y_k] = S [x_k; w_k]` for the input rows `w_k` of
    `_stacked_inputs(parts, next_parts)`: `(x_k, y_k, x_T)`. The rows are formed where they
    are used: a whole-record array for one record (small, in cache); block by block for a
    batch that shares one system, whose stacked inputs would be the size of its outputs.

    Its derivative (the rule below) moves everything that is not the recursion itself out of
    the loop: the tangent is `ẋ_{k+1} = Φ ẋ_k + f_k` with the forcing `f = Z Ṡᵀ + Ẇ S_wᵀ`
    (`Z` the stacked `[x_k; w_k]`) computed as whole-record products, and JAX transposes
    that linear recursion into a backward scan of `Φᵀ` alone. Differentiating the scan
    directly would instead accumulate `Ṡ`'s cotangent as an outer product inside every
    step, several times the cost of the forward pass."""
    return _primal_recursion(step_matrix, parts, x0, unroll, next_parts)


def _plain_recursion(step_matrix, inputs, x0, unroll, blocks=False):
    step = _step_function(step_matrix, x0.shape[0])
    if blocks:
        x_end, (xs, ys) = _scan_in_blocks(step, x0, inputs, unroll)
    else:
        x_end, (xs, ys) = jax.lax.scan(step, x0, inputs, unroll=unroll)
    return xs, ys, x_end


def _primal_recursion(step_matrix, parts, x0, unroll, next_parts):
    """The recursion alone: one plain scan; under `vmap`, scanned in blocks (see
    `_scan_in_blocks`: a batch's trajectories come out in place instead of transposed)."""

    @jax.custom_batching.custom_vmap
    def run(step_matrix, parts, x0):
        return _plain_recursion(step_matrix, _stacked_inputs(parts, next_parts), x0, unroll)

    @run.def_vmap
    def run_batched(axis_size, in_batched, step_matrix, parts, x0):
        def batched(x, is_batched):
            return x if is_batched else jnp.broadcast_to(x, (axis_size,) + x.shape)

        parts = tuple(batched(p, b) for p, b in zip(parts, in_batched[1]))
        x0 = batched(x0, in_batched[2])
        out_batched = (True, True, True)
        if not in_batched[0]:  # one system for the whole batch (a car over many roads)
            return _shared_system_recursion(step_matrix, parts, x0, unroll, next_parts), out_batched

        def per_member():
            def one(step_matrix, parts, x0):
                inputs = _stacked_inputs(parts, next_parts)
                return _plain_recursion(step_matrix, inputs, x0, unroll, blocks=True)

            return jax.vmap(one)(step_matrix, parts, x0)

        def shared():
            return _shared_system_recursion(step_matrix[0], parts, x0, unroll, next_parts)

        # The members' systems are batched wherever their time grids are (each record
        # carries its own), and equal wherever one car runs on records of one step.
        same = jnp.all(step_matrix == step_matrix[:1])
        return jax.lax.cond(same, shared, per_member), out_batched

    return run(step_matrix, parts, x0)


def _shared_system_recursion(step_matrix, parts, x0, unroll, next_parts):
    """The recursion of one system `S` for a batch of input records (`parts` each
    `(B, T, m_i)`, `x0` `(B, n)`): `(xs (B, T, n), ys (B, T, p), x_T (B, n))`.

    Block by block (`_SHARED_BLOCK_ELEMENTS` samples × members per block): the block's input
    rows are assembled from the parts in cache (stacked for the whole batch they would be a
    copy of the size of its outputs, in fresh memory); their share of the next state, `W Γᵀ`,
    is one matrix product for the whole block before the loop; the loop carries only
    `x_{k+1} = x_k Φᵀ + f_k`, one `(B, n) × (n, n)` product per step; the outputs
    `y = x Cᵀ + W Dᵀ` are one product after it. Each block's trajectories go into their
    place of the batch-major outputs in cache. Fusing everything into one product per step,
    as a single record does best, would here copy `[x_k, w_k]` together at every step and
    multiply the inputs inside the loop; agrees with it to rounding."""
    batch, n_times = parts[0].shape[:2]
    n = x0.shape[1]
    phi_t = step_matrix[:n, :n].T
    g_t = step_matrix[:n, n:].T  # the inputs' columns, for x_{k+1}
    c_t, d_t = step_matrix[n:, :n].T, step_matrix[n:, n:].T
    block = max(16, min(_BLOCK, _SHARED_BLOCK_ELEMENTS // batch))

    def read(start, size):  # the block's input rows (B, size, w)
        now = [jax.lax.dynamic_slice_in_dim(p, start, size, axis=1) for p in parts]
        if isinstance(start, int) and start + size == n_times:  # the record's end
            after = [_next_sample(jax.lax.slice_in_dim(parts[j], start, n_times, axis=1), 1)
                     for j in next_parts]  # fmt: skip
        else:  # a block before the last sample: its next samples lie in the record
            after = [jax.lax.dynamic_slice_in_dim(parts[j], start + 1, size, axis=1)
                     for j in next_parts]  # fmt: skip
        return jnp.concatenate(now + after, axis=-1)

    def step(x, f):
        return x @ phi_t + f, x

    def run_block(x, w):
        forcing = jnp.einsum("blw,wn->lbn", w, g_t)  # time-major for the loop
        x, xs = jax.lax.scan(step, x, forcing, unroll=unroll)
        xs = jnp.moveaxis(xs, 0, 1)  # (B, block, n), in cache
        return x, (xs, xs @ c_t + w @ d_t)

    x_end, (xs, ys) = _in_blocks(run_block, x0, read, n_times, block, axis=1)
    return xs, ys, x_end


# Samples per block of `_scan_in_blocks`: a block's inputs and outputs stay in cache, and the
# loop over blocks is short.
_BLOCK = 250
# ... and of `_shared_system_recursion`, whose blocks hold the whole batch: samples × members.
_SHARED_BLOCK_ELEMENTS = 16384


def _scan_in_blocks(step, carry, xs, unroll, block=_BLOCK):
    """`lax.scan(step, carry, xs)`, its outputs written block by block into arrays laid out
    as they are returned.

    Under `vmap` a plain scan stacks its outputs time-major, `(T, batch, ...)`, and moving
    the batch axis to the front afterwards is a transpose of every trajectory, out of cache
    (measured: 40 % of a batch's time for 64 full-car records). Here each block of `block`
    samples is scanned and written into its place of the output (`dynamic_update_slice`,
    in place), so that under `vmap` only a block is reordered, in cache. Alone, it costs
    about what the plain scan costs; the results are the same bit for bit."""
    n_times = jax.tree.leaves(xs)[0].shape[0]
    if n_times < 2 * block:
        return jax.lax.scan(step, carry, xs, unroll=unroll)

    def read(start, size):
        return jax.tree.map(lambda x: jax.lax.dynamic_slice_in_dim(x, start, size), xs)

    return _in_blocks(lambda c, chunk: jax.lax.scan(step, c, chunk, unroll=unroll), carry, read,
                      n_times, block, axis=0)  # fmt: skip


def _in_blocks(run_block, carry, read, n_times, block, axis):
    """`run_block(carry, read(start, size)) -> (carry, outs)` over consecutive blocks of
    `block` samples (a traced `start`) and the rest of the record after them (a Python
    `start`, `1 <= size <= block`: every block inside the loop ends before the last sample),
    each block's `outs` written into its place of whole-record outputs along `axis`
    (`dynamic_update_slice`, in place)."""
    n_blocks = (n_times - 1) // block
    rest = n_times - n_blocks * block

    def whole(o):  # the shape of one block's output, stretched over the record
        shape = list(o.shape)
        shape[axis] = n_times
        return jnp.zeros(shape, o.dtype)

    first = (lambda: read(0, block)) if n_blocks else (lambda: read(0, rest))
    outs = jax.tree.map(whole, jax.eval_shape(lambda c: run_block(c, first()), carry)[1])

    def one_block(k, state):
        carry, outs = state
        carry, ys = run_block(carry, read(k * block, block))
        outs = jax.tree.map(
            lambda o, y: jax.lax.dynamic_update_slice_in_dim(o, y, k * block, axis), outs, ys
        )
        return carry, outs

    if n_blocks:
        carry, outs = jax.lax.fori_loop(0, n_blocks, one_block, (carry, outs))
    carry, ys = run_block(carry, read(n_blocks * block, rest))
    outs = jax.tree.map(
        lambda o, y: jax.lax.dynamic_update_slice_in_dim(o, y, n_blocks * block, axis), outs, ys
    )
    return carry, outs


@_recursion.defjvp
def _recursion_jvp(unroll, next_parts, primals, tangents):
    step_matrix, parts, x0 = primals
    d_step_matrix, d_parts, dx0 = tangents
    n = x0.shape[0]
    xs, ys, x_end = _recursion(step_matrix, parts, x0, unroll, next_parts)
    inputs, d_inputs = _stacked_inputs(parts, next_parts), _stacked_inputs(d_parts, next_parts)
    z = jnp.concatenate([xs, inputs], axis=1)
    forcing = z @ d_step_matrix.T + d_inputs @ step_matrix[:, n:].T
    phi, c = step_matrix[:n, :n], step_matrix[n:, :n]

    phi_t = phi.T

    def tangent_step(dx, f):
        return dx @ phi_t + f, dx

    dx_end, dxs = jax.lax.scan(tangent_step, dx0, forcing[:, :n], unroll=unroll)
    dys = dxs @ c.T + forcing[:, n:]
    return (xs, ys, x_end), (dxs, dys, dx_end)


def _associative_scan(phi, forcing, x0):
    """x_{k+1} = Φ x_k + c_k by a parallel prefix over the affine maps (for accelerators);
    returns x_0..x_{N}."""
    n = forcing.shape[0]
    phis = jnp.broadcast_to(phi, (n,) + phi.shape)

    def compose(first, second):
        p1, c1 = first
        p2, c2 = second
        return p2 @ p1, jnp.einsum("...ij,...j->...i", p2, c1) + c2

    p, cc = jax.lax.associative_scan(compose, (phis, forcing))
    xs = jnp.einsum("kij,j->ki", p, x0) + cc
    return jnp.concatenate([x0[None], xs], axis=0)


def piecewise_linear_input(
    ts: Float[Array, " T"], u_start: Float[Array, "T m"], u_end: Float[Array, "T m"]
):
    """The input `u(t)` that is affine over each interval `[ts[k], ts[k+1]]`, from its value
    `u_start[k]` at the start of the interval to the limit `u_end[k]` at its end (uniform
    `ts`). Returns a function of `t`, for a diffrax vector field.

    The interval is the one that holds `t` exactly (`ts[k] <= t < ts[k+1]`): the solver steps
    to just before a jump time, where `floor((t - t0) / h)` may round up to the next
    interval, and an input that switched its slope before the corner would put the corner
    inside the step (a spurious error that makes the controller reject and shrink its steps).
    """
    h = ts[1] - ts[0]
    last = ts.shape[0] - 2
    slope = (u_end[:-1] - u_start[:-1]) / h

    def u_of_t(t):
        k = jnp.clip(jnp.floor((t - ts[0]) / h).astype(int), 0, last)
        k = jnp.clip(k - (t < ts[k]) + (t >= ts[k + 1]), 0, last)
        return u_start[k] + slope[k] * (t - ts[k])

    return u_of_t


def diffeqsolve_on_grid(
    vector_field,
    ts: Float[Array, " T"],
    x0: Float[Array, " n"],
    *,
    solver: "diffrax.AbstractSolver | None" = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int | None = None,
    adjoint: "diffrax.AbstractAdjoint | None" = None,
    jump_ts: Float[Array, " J"] | None = None,
    every_sample_a_jump: bool = True,
    event: "diffrax.Event | None" = None,
) -> "diffrax.Solution":
    """`diffrax.diffeqsolve` of `vector_field(t, x, args)` from `x0` over the uniform grid
    `ts`, saved at `ts`. The step-size controller's jump times are every sample (the
    piecewise-linear input's slope changes there) and `jump_ts`; with
    `every_sample_a_jump=False` only `jump_ts` (the input's corners, for a caller that knows
    them), and no step is longer than a sample interval (at rest an explicit solver's steps
    would otherwise grow until stability, not accuracy, bounds them, and the state would
    wander at the `atol` level). Defaults: Tsit5, a PID controller at `rtol`/`atol`,
    `max_steps = 4·len(ts) + 4096`, recursive checkpointing; `throw=False`, so the caller reads
    `result`."""
    import diffrax

    h = ts[1] - ts[0]
    if every_sample_a_jump:
        jumps = ts if jump_ts is None else jnp.sort(jnp.concatenate([ts, jump_ts]))
        dtmax = None
    else:
        jumps, dtmax = jump_ts, h
    controller = diffrax.ClipStepSizeController(
        diffrax.PIDController(rtol=rtol, atol=atol, dtmax=dtmax), jump_ts=jumps
    )
    if max_steps is None:
        max_steps = 4 * ts.shape[0] + 4096
    return diffrax.diffeqsolve(
        diffrax.ODETerm(vector_field),
        diffrax.Tsit5() if solver is None else solver,
        ts[0],
        ts[-1],
        h,
        x0,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=controller,
        max_steps=max_steps,
        adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint,
        event=event,
        throw=False,
    )


def simulate_lti(
    a: Float[Array, "n n"],
    b: Float[Array, "n m"],
    c: Float[Array, "p n"],
    d: Float[Array, "p m"],
    ts: Float[Array, " T"],
    inputs: tuple[Float[Array, "T _"], ...],
    x0: Float[Array, " n"],
    *,
    held: tuple[bool, ...],
    method: Literal["exact", "diffrax"] = "exact",
    scan: Literal["scan", "associative"] = "scan",
    solver: "diffrax.AbstractSolver | None" = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int | None = None,
    adjoint: "diffrax.AbstractAdjoint | None" = None,
    jump_ts: Float[Array, " J"] | None = None,
    unroll: int = 1,
    checkpoint_segment: int | None = None,
) -> tuple[Float[Array, "T n"], Float[Array, "T p"], Bool[Array, ""]]:
    """Simulate `ẋ = A x + B u`, `y = C x + D u` on the uniform grid `ts`.

    `u` is the concatenation of the `inputs`' columns, each part sampled on `ts`: a part
    whose `held` flag is false is piecewise linear between its samples (it reaches the next
    sample at the end of each interval, e.g. the road elevation), one whose flag is true is
    held over each interval (e.g. the elevation's slope). Outputs use the samples.
    `unroll` is passed to `lax.scan` on the exact path (more unrolling: fewer loop
    iterations, longer compiles); `checkpoint_segment` (exact path) trades one extra forward
    pass for reverse-mode memory on long records, see [`bgjax.simulate`][].

    **Returns:** `(states, outputs, success)`.
    """
    inputs = tuple(inputs)
    if len(held) != len(inputs):
        raise ValueError(f"held has {len(held)} flags for {len(inputs)} input parts")
    next_parts = tuple(i for i, h in enumerate(held) if not h)
    h = ts[1] - ts[0]
    if method == "exact":
        phi, g1, g2 = foh_discretisation(a, b, h)
        # Γ₁ u⁺_k + Γ₂ (u⁻_{k+1} − u⁺_k): a piecewise-linear part (u⁻_{k+1} = u_{k+1}) takes
        # Γ₁ − Γ₂ on its sample and Γ₂ on the next one; a held part (u⁻_{k+1} = u_k), Γ₁.
        bounds = np.cumsum([0] + [p.shape[-1] for p in inputs])
        linear = np.concatenate([np.full(p.shape[-1], not f) for p, f in zip(inputs, held)])
        g_now = g1 - g2 * linear[None, :].astype(g2.dtype)
        g_next = jnp.concatenate(
            [g2[:, bounds[j] : bounds[j + 1]] for j in next_parts], axis=1
        ) if next_parts else g2[:, :0]  # fmt: skip
        if scan == "scan":
            xs, ys, x_end = _exact_scan(
                phi, g_now, g_next, c, d, inputs, next_parts, x0, unroll, checkpoint_segment
            )
        elif scan == "associative":
            w = _stacked_inputs(inputs, next_parts)
            forcing = w[:-1] @ jnp.concatenate([g_now, g_next], axis=1).T
            xs = _associative_scan(phi, forcing, x0)
            ys = xs @ c.T + w[:, : bounds[-1]] @ d.T
            x_end = xs[-1]
        else:
            raise ValueError(f"unknown scan {scan!r}; use 'scan' or 'associative'")
        success = jnp.asarray(True)
    elif method == "diffrax":
        import diffrax

        u_start = jnp.concatenate(inputs, axis=-1)
        u_end = jnp.concatenate([p if f else _next_sample(p) for p, f in zip(inputs, held)],
                                axis=-1)  # fmt: skip
        u_of_t = piecewise_linear_input(ts, u_start, u_end)

        def vector_field(t, x, args):
            return a @ x + b @ u_of_t(t)

        sol = diffeqsolve_on_grid(
            vector_field, ts, x0, solver=solver, rtol=rtol, atol=atol, max_steps=max_steps,
            adjoint=adjoint, jump_ts=jump_ts,
        )  # fmt: skip
        xs = sol.ys
        ys = xs @ c.T + u_start @ d.T
        x_end = xs[-1]
        success = sol.result == diffrax.RESULTS.successful
    else:
        raise ValueError(f"unknown method {method!r}; use 'exact' or 'diffrax'")
    # A non-finite state never becomes finite again in a linear recursion (NaN and inf spread
    # through Φ), so the last state stands for the whole trajectory; checking it rather than
    # every state lets unused state trajectories be dropped.
    success = success & jnp.all(jnp.isfinite(x_end)) & jnp.all(jnp.isfinite(ys))
    return xs, ys, success
