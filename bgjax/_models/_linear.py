"""The linear ride-model core: a closed linear model assembled from a junction structure.

Bond-graph view (seed §4.4, eqs. 4.53–4.61). The generalised velocities `q̇` sit on
1-junctions (the inertias, mass matrix `M`). Every compliant element `e` (a suspension
spring and damper pair, a tyre spring and damper pair) sits on a 0-junction whose deflection
rate is one row of the junction structure:

    δ̇_e = T[e] · q̇ − T_road[e] · ż0,        f_e = k_e δ_e + b_e δ̇_e.

Deflections are measured from static equilibrium, so gravity and preload drop out. The
element efforts go back through `Tᵀ` (power conservation, `f · δ̇ = (Tᵀ f) · q̇` for a fixed
road), so that

    M q̈ + B q̇ + K q = E F + K̄_p z0 + B̄_p ż0,
    K = Tᵀ diag(k) T,   B = Tᵀ diag(b) T,   K̄_p = Tᵀ diag(k) T_road,   B̄_p = Tᵀ diag(b) T_road.
"""

from __future__ import annotations

import abc
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

from .._types import as_float, is_concrete
from ._base import AbstractVehicle, ParameterCheck

__all__ = [
    "AbstractOutputChannel",
    "AccelerationOutput",
    "DisplacementOutput",
    "ElementDeflectionOutput",
    "ElementForceOutput",
    "LinearRideModel",
    "OutputCoefficients",
]


# ----------------------------------------------------------------------------------------
# Shared validation helpers (also used by the vehicle models).


_as_float_array = as_float


def _is_traced(*xs) -> bool:
    return not is_concrete(*xs)


def _raise_if_concrete(bad: Bool[ArrayLike, "..."], message: str) -> None:
    """Invariant check for `__check_init__`: raises for concrete values, skips tracers."""
    if not _is_traced(bad) and bool(np.any(np.asarray(bad))):
        raise ValueError(message)


def _error_if_traced(x: Array, bad: Bool[ArrayLike, "..."], message: str) -> Array:
    """Run-time check of a traced value; concrete values were checked by `__check_init__`.

    `x` may be a plain number where a leaf was replaced without `__init__` (`eqx.tree_at`):
    `eqx.error_if` needs an array to attach its check to."""
    if _is_traced(x, bad):
        return eqx.error_if(jnp.asarray(x), bad, message)
    return x


def _check_value(x: Array, bad: Bool[ArrayLike, "..."], message: str) -> Array:
    """A value check outside `__init__`: `ValueError` now if concrete, else at run time."""
    _raise_if_concrete(bad, message)
    return _error_if_traced(x, bad, message)


def _not_positive(x: Array) -> Bool[Array, "..."]:
    # Written as `not (x > 0)` so that NaN counts as bad too.
    return ~(jax.lax.stop_gradient(x) > 0)


def _negative(x: Array) -> Bool[Array, "..."]:
    return ~(jax.lax.stop_gradient(x) >= 0)


def _suspension_row(
    chassis_row: Float[ArrayLike, " n_q"],
    wheel_row: Float[ArrayLike, " n_q"],
    chassis_coefficient: Float[ArrayLike, ""] = -1.0,
    wheel_coefficient: Float[ArrayLike, ""] = 1.0,
) -> Float[Array, " n_q"]:
    """The junction-structure row of one corner's suspension element.

    The suspension deflection rate is a linear combination of the chassis attachment's
    vertical velocity and the wheel's vertical velocity,
    `δ̇ = chassis_coefficient · v_chassis + wheel_coefficient · v_wheel`, where `v_chassis =
    chassis_row · q̇` and `v_wheel = wheel_row · q̇`. A suspension without geometry has
    `(−1, 1)`: the element compresses when the wheel rises towards the body. A corner
    suspension mechanism (swing axle, double wishbone) linearised at its static pose supplies
    its own pair (a motion ratio), read off its kinematic constraint matrix `A_m`.

    **Arguments:**

    - `chassis_row`: velocity of the chassis attachment point in terms of `q̇`.
    - `wheel_row`: velocity of the wheel in terms of `q̇`.
    - `chassis_coefficient`, `wheel_coefficient`: the two entries of `A_m` for this corner.

    **Returns:** the row `T[e]` of the junction structure, shape `(n_q,)`.
    """
    chassis_row = _as_float_array(chassis_row)
    wheel_row = _as_float_array(wheel_row)
    return chassis_coefficient * chassis_row + wheel_coefficient * wheel_row


# ----------------------------------------------------------------------------------------
# Output channels.


class OutputCoefficients(NamedTuple):
    """One output channel as a linear function of the model's variables.

    `y = position·q + deflection·δ + velocity·q̇ + acceleration·q̈
    + force·F + road_displacement·z0 + road_velocity·ż0`, where `δ = T q − T_road z0` are the
    element deflections and `q̈` comes from the equations of motion. Each field is a vector
    over the corresponding variable.
    """

    position: Float[Array, " n_q"]
    deflection: Float[Array, " n_e"]
    velocity: Float[Array, " n_q"]
    acceleration: Float[Array, " n_q"]
    force: Float[Array, " n_f"]
    road_displacement: Float[Array, " n_r"]
    road_velocity: Float[Array, " n_r"]


def _zero_coefficients(model: LinearRideModel) -> OutputCoefficients:
    n_q, n_e, n_f, n_r = model.sizes
    dtype = model.mass.dtype
    zq = jnp.zeros(n_q, dtype)
    return OutputCoefficients(
        position=zq,
        deflection=jnp.zeros(n_e, dtype),
        velocity=zq,
        acceleration=zq,
        force=jnp.zeros(n_f, dtype),
        road_displacement=jnp.zeros(n_r, dtype),
        road_velocity=jnp.zeros(n_r, dtype),
    )


class AbstractOutputChannel(eqx.Module):
    """A named output of a [`bgjax.LinearRideModel`][]: a linear function of `(q, q̇, u)`.

    Concrete channels say what they measure; the model turns them into rows of the state
    space's `C` and `D`. The name is static; any coefficients are arrays, so that they may
    depend on differentiable parameters (corner positions, for example).
    """

    name: eqx.AbstractVar[str]

    @abc.abstractmethod
    def coefficients(self, model: LinearRideModel) -> OutputCoefficients:
        """The channel's coefficients over the variables of `model`.

        **Arguments:**

        - `model`: the [`bgjax.LinearRideModel`][] the channel reads.

        **Returns:** an [`bgjax.OutputCoefficients`][].
        """

    @abc.abstractmethod
    def check(self, model: LinearRideModel) -> None:
        """Structural check against `model`; raises `ValueError` naming what is wrong."""


class AccelerationOutput(AbstractOutputChannel):
    """Acceleration of a linear combination of coordinates, `c · q̈`.

    **Arguments:**

    - `name`: the channel's name.
    - `coordinates`: the combination `c`, shape `(n_q,)`.
    """

    name: str = eqx.field(static=True)
    coordinates: Float[Array, " n_q"] = eqx.field(converter=_as_float_array)

    def coefficients(self, model: LinearRideModel) -> OutputCoefficients:
        return _zero_coefficients(model)._replace(acceleration=self.coordinates)

    def check(self, model: LinearRideModel) -> None:
        _check_vector(self.coordinates, model.sizes[0], f"output {self.name!r} coordinates")


class DisplacementOutput(AbstractOutputChannel):
    """A relative displacement, `c · q − d · z0`.

    **Arguments:**

    - `name`: the channel's name.
    - `coordinates`: the combination `c`, shape `(n_q,)`.
    - `road`: the combination `d` of road displacements, shape `(n_r,)`; `None` means zero.
    """

    name: str = eqx.field(static=True)
    coordinates: Float[Array, " n_q"] = eqx.field(converter=_as_float_array)
    road: Float[Array, " n_r"] | None = eqx.field(
        default=None, converter=lambda x: None if x is None else _as_float_array(x)
    )

    def coefficients(self, model: LinearRideModel) -> OutputCoefficients:
        out = _zero_coefficients(model)._replace(position=self.coordinates)
        if self.road is not None:
            out = out._replace(road_displacement=-self.road)
        return out

    def check(self, model: LinearRideModel) -> None:
        _check_vector(self.coordinates, model.sizes[0], f"output {self.name!r} coordinates")
        if self.road is not None:
            _check_vector(self.road, model.sizes[3], f"output {self.name!r} road")


class ElementForceOutput(AbstractOutputChannel):
    """The force of one compliant element, `f_e = k_e δ_e + b_e δ̇_e`.

    Positive in the direction in which the element's deflection is positive (compression for
    every element bgjax's vehicles build). For a tyre this is the dynamic tyre load: the
    change of the wheel load from its static value.

    **Arguments:**

    - `name`: the channel's name.
    - `element`: the name of the element, one of the model's `elements`.
    """

    name: str = eqx.field(static=True)
    element: str = eqx.field(static=True)

    def coefficients(self, model: LinearRideModel) -> OutputCoefficients:
        e = model.elements.index(self.element)
        out = _zero_coefficients(model)
        return out._replace(
            deflection=out.deflection.at[e].set(model.stiffness[e]),
            velocity=model.damping[e] * model.transformer[e],
            road_velocity=-model.damping[e] * model.road_transformer[e],
        )

    def check(self, model: LinearRideModel) -> None:
        _check_element(self.element, model, self.name)


class ElementDeflectionOutput(AbstractOutputChannel):
    """The deflection `δ_e` of one compliant element from static equilibrium.

    **Arguments:**

    - `name`: the channel's name.
    - `element`: the name of the element, one of the model's `elements`.
    """

    name: str = eqx.field(static=True)
    element: str = eqx.field(static=True)

    def coefficients(self, model: LinearRideModel) -> OutputCoefficients:
        e = model.elements.index(self.element)
        out = _zero_coefficients(model)
        return out._replace(deflection=out.deflection.at[e].set(1.0))

    def check(self, model: LinearRideModel) -> None:
        _check_element(self.element, model, self.name)


def _check_vector(x: Array, n: int, what: str) -> None:
    if x.shape != (n,):
        raise ValueError(f"{what} must have shape ({n},), got {x.shape}")


def _check_element(element: str, model: LinearRideModel, channel: str) -> None:
    if element not in model.elements:
        raise ValueError(
            f"output {channel!r} reads element {element!r}, which is not one of the model's "
            f"elements {model.elements}"
        )


def _check_names(names: tuple[str, ...], n: int, what: str, size_from: str) -> None:
    if len(names) != n:
        raise ValueError(f"{what} has {len(names)} names but {size_from} implies {n}")
    if len(set(names)) != len(names):
        raise ValueError(f"{what} must be unique, got {names}")


# ----------------------------------------------------------------------------------------
# The model.


class LinearRideModel(AbstractVehicle):
    """A closed linear ride model built from a junction structure (seed eqs. 4.53–4.61).

    `M q̈ + B q̇ + K q = E F + K̄_p z0 + B̄_p ż0` with `K = Tᵀ diag(k) T`, `B = Tᵀ diag(b) T`,
    `K̄_p = Tᵀ diag(k) T_road`, `B̄_p = Tᵀ diag(b) T_road`. Element `e` deflects at
    `δ̇_e = T[e] · q̇ − T_road[e] · ż0` and pushes with `f_e = k_e δ_e + b_e δ̇_e`.

    The inputs are always ordered `u = [F, z0, ż0]`. Road displacements and road velocities
    are separate inputs, as in the seed; for a road profile they are not independent
    (`ż0 = d z0 / dt`).

    **Arguments:**

    - `mass`: the mass matrix `M`, symmetric positive definite, shape `(n_q, n_q)`.
    - `transformer`: the junction structure `T`, one row per element, shape `(n_e, n_q)`.
    - `road_transformer`: `T_road`, how road velocities enter each element, shape
      `(n_e, n_r)`.
    - `stiffness`: the element stiffnesses `k > 0`, shape `(n_e,)`.
    - `damping`: the element damping coefficients `b ≥ 0`, shape `(n_e,)`.
    - `force_input`: the force input matrix `E`, shape `(n_q, n_f)`.
    - `coordinates`, `elements`, `road_inputs`, `force_inputs`: names (static) of the
      coordinates, elements, road inputs and force inputs, in order.
    - `outputs`: the named output channels, a tuple of [`bgjax.AbstractOutputChannel`][].

    Parameter batches: build the model inside a `jax.vmap`-ped function. Values are checked
    when the model is built from concrete arrays (`ValueError`) and at run time when they
    are traced (`eqx.error_if`).
    """

    mass: Float[Array, "n_q n_q"] = eqx.field(converter=_as_float_array)
    transformer: Float[Array, "n_e n_q"] = eqx.field(converter=_as_float_array)
    road_transformer: Float[Array, "n_e n_r"] = eqx.field(converter=_as_float_array)
    stiffness: Float[Array, " n_e"] = eqx.field(converter=_as_float_array)
    damping: Float[Array, " n_e"] = eqx.field(converter=_as_float_array)
    force_input: Float[Array, "n_q n_f"] = eqx.field(converter=_as_float_array)
    coordinates: tuple[str, ...] = eqx.field(static=True, converter=tuple)
    elements: tuple[str, ...] = eqx.field(static=True, converter=tuple)
    road_inputs: tuple[str, ...] = eqx.field(static=True, converter=tuple)
    force_inputs: tuple[str, ...] = eqx.field(static=True, converter=tuple)
    outputs: tuple[AbstractOutputChannel, ...] = eqx.field(default=(), converter=tuple)

    def __check_init__(self):
        # Tier 1: shapes and structure, always known at trace time.
        if self.mass.ndim != 2 or self.mass.shape[0] != self.mass.shape[1]:
            raise ValueError(f"mass must be a square matrix, got shape {self.mass.shape}")
        n_q = self.mass.shape[0]
        if self.transformer.ndim != 2 or self.transformer.shape[1] != n_q:
            raise ValueError(
                f"transformer must have shape (n_elements, {n_q}) to match mass, "
                f"got {self.transformer.shape}"
            )
        n_e = self.transformer.shape[0]
        if self.road_transformer.ndim != 2 or self.road_transformer.shape[0] != n_e:
            raise ValueError(
                f"road_transformer must have shape ({n_e}, n_road_inputs) to match "
                f"transformer, got {self.road_transformer.shape}"
            )
        for name in ("stiffness", "damping"):
            if getattr(self, name).shape != (n_e,):
                raise ValueError(
                    f"{name} must have shape ({n_e},), one per element, "
                    f"got {getattr(self, name).shape}"
                )
        if self.force_input.ndim != 2 or self.force_input.shape[0] != n_q:
            raise ValueError(
                f"force_input must have shape ({n_q}, n_force_inputs), got {self.force_input.shape}"
            )
        _check_names(self.coordinates, n_q, "coordinates", "mass")
        _check_names(self.elements, n_e, "elements", "transformer")
        _check_names(
            self.road_inputs, self.road_transformer.shape[1], "road_inputs", "road_transformer"
        )
        _check_names(self.force_inputs, self.force_input.shape[1], "force_inputs", "force_input")
        for channel in self.outputs:
            if not isinstance(channel, AbstractOutputChannel):
                raise ValueError(f"outputs must be output channels, got {type(channel)}")
            channel.check(self)
        _check_names(self.output_names, len(self.outputs), "output names", "outputs")
        # Tier 2: value invariants, for concrete values (traced ones: see `_checked`).
        for _, bad, message in self.parameter_checks():
            _raise_if_concrete(bad, message)

    def parameter_checks(self) -> list[ParameterCheck]:
        """The mass matrix symmetric positive definite, stiffnesses positive, damping
        non-negative."""
        mass = jax.lax.stop_gradient(self.mass)
        scale = jnp.max(jnp.abs(mass))
        asymmetric = jnp.max(jnp.abs(mass - mass.T)) > 1e-12 * scale
        not_definite = jnp.any(jnp.isnan(jnp.linalg.cholesky(0.5 * (mass + mass.T))))
        checks = [
            (
                "mass",
                _not_positive(jnp.diagonal(mass)),
                "mass matrix diagonal entries (masses and inertias) must be positive",
            ),
            ("mass", asymmetric, "mass matrix must be symmetric"),
            ("mass", not_definite, "mass matrix must be positive definite"),
            ("stiffness", _not_positive(self.stiffness), "element stiffnesses must be positive"),
            ("damping", _negative(self.damping), "element damping must be non-negative"),
        ]
        return [ParameterCheck(*check) for check in checks]

    def _checked(self) -> LinearRideModel:
        # Tier 3: run-time checks of traced values; the returned arrays carry them.
        model = self
        for field, bad, message in self.parameter_checks():
            checked = _error_if_traced(getattr(model, field), bad, message)
            model = eqx.tree_at(lambda m, f=field: getattr(m, f), model, checked)
        return model

    @property
    def sizes(self) -> tuple[int, int, int, int]:
        """`(n_coordinates, n_elements, n_force_inputs, n_road_inputs)`."""
        return (
            self.mass.shape[0],
            self.transformer.shape[0],
            self.force_input.shape[1],
            self.road_transformer.shape[1],
        )

    @property
    def output_names(self) -> tuple[str, ...]:
        """The output channel names, in the order of the rows of `C` and `D`."""
        return tuple(channel.name for channel in self.outputs)

    @property
    def input_names(self) -> tuple[str, ...]:
        """The input names in the order of `u = [F, z0, ż0]`."""
        return (
            self.force_inputs
            + self.road_inputs
            + tuple(f"{name}_velocity" for name in self.road_inputs)
        )

    @eqx.filter_jit
    def mbk(
        self,
    ) -> tuple[Float[Array, "n_q n_q"], Float[Array, "n_q n_q"], Float[Array, "n_q n_q"]]:
        """The mass, damping and stiffness matrices (seed eqs. 4.54–4.55).

        **Returns:** `(M, B, K)` with `B = Tᵀ diag(b) T` and `K = Tᵀ diag(k) T`, each of
        shape `(n_q, n_q)` and exactly symmetric.
        """
        return self._checked()._mbk()

    def _mbk(self):
        T = self.transformer
        damping = T.T @ (self.damping[:, None] * T)
        stiffness = T.T @ (self.stiffness[:, None] * T)
        # Symmetrise: the products are symmetric in exact arithmetic only.
        return self.mass, _symmetric(damping), _symmetric(stiffness)

    @eqx.filter_jit
    def input_matrices(
        self,
    ) -> tuple[Float[Array, "n_q n_f"], Float[Array, "n_q n_r"], Float[Array, "n_q n_r"]]:
        """The input matrices of `M q̈ + B q̇ + K q = E F + K̄_p z0 + B̄_p ż0`.

        **Returns:** `(E, K̄_p, B̄_p)` with `K̄_p = Tᵀ diag(k) T_road` and
        `B̄_p = Tᵀ diag(b) T_road`.
        """
        return self._checked()._input_matrices()

    def _input_matrices(self):
        T, T_road = self.transformer, self.road_transformer
        return (
            self.force_input,
            T.T @ (self.stiffness[:, None] * T_road),
            T.T @ (self.damping[:, None] * T_road),
        )

    def _output_matrices(self) -> OutputCoefficients:
        n_q, n_e, n_f, n_r = self.sizes
        rows = [channel.coefficients(self) for channel in self.outputs]
        if not rows:
            dtype = self.mass.dtype
            return OutputCoefficients(
                *(jnp.zeros((0, n), dtype) for n in (n_q, n_e, n_q, n_q, n_f, n_r, n_r))
            )
        return OutputCoefficients(*(jnp.stack(column) for column in zip(*rows)))

    @eqx.filter_jit
    def state_space(
        self,
    ) -> tuple[
        Float[Array, "n_x n_x"],
        Float[Array, "n_x n_u"],
        Float[Array, "n_y n_x"],
        Float[Array, "n_y n_u"],
    ]:
        """The Lagrangian state space (seed eqs. 4.58–4.61).

        State `x = [q, q̇]`, input `u = [F, z0, ż0]`, outputs in the order of
        `output_names`:

            A = [[0, I], [−M⁻¹K, −M⁻¹B]],   B_u = [[0, 0, 0], [M⁻¹E, M⁻¹K̄_p, M⁻¹B̄_p]].

        **Returns:** `(A, B_u, C, D)` with shapes `(2n_q, 2n_q)`, `(2n_q, n_f + 2n_r)`,
        `(n_y, 2n_q)`, `(n_y, n_f + 2n_r)`.
        """
        model = self._checked()
        n_q, _, n_f, n_r = model.sizes
        mass, damping, stiffness = model._mbk()
        force, road_stiffness, road_damping = model._input_matrices()
        # One Cholesky solve for every right-hand side of M⁻¹[K, B, E, K̄_p, B̄_p].
        solved = jsl.cho_solve(
            jsl.cho_factor(mass),
            jnp.concatenate([stiffness, damping, force, road_stiffness, road_damping], axis=1),
        )
        m_k, m_b, m_e, m_kp, m_bp = jnp.split(solved, np.cumsum([n_q, n_q, n_f, n_r]), axis=1)
        eye, zeros = jnp.eye(n_q, dtype=mass.dtype), jnp.zeros((n_q, n_q), mass.dtype)
        a = jnp.block([[zeros, eye], [-m_k, -m_b]])
        b = jnp.concatenate(
            [jnp.zeros((n_q, n_f + 2 * n_r), mass.dtype), jnp.concatenate([m_e, m_kp, m_bp], 1)]
        )
        out = model._output_matrices()
        T, T_road = model.transformer, model.road_transformer
        position = out.position + out.deflection @ T
        c = jnp.concatenate(
            [position - out.acceleration @ m_k, out.velocity - out.acceleration @ m_b], axis=1
        )
        d = jnp.concatenate(
            [
                out.force + out.acceleration @ m_e,
                out.road_displacement - out.deflection @ T_road + out.acceleration @ m_kp,
                out.road_velocity + out.acceleration @ m_bp,
            ],
            axis=1,
        )
        return a, b, c, d

    @eqx.filter_jit
    def power_variable_state_space(
        self,
    ) -> tuple[
        Float[Array, "n_x n_x"],
        Float[Array, "n_x n_u"],
        Float[Array, "n_y n_x"],
        Float[Array, "n_y n_u"],
    ]:
        """The power-variable state space: momenta and element deflections as states.

        State `x = [p, δ]` with `p = M q̇` (one momentum per inertia) and `δ` the element
        deflections (one per compliance); same inputs `u = [F, z0, ż0]` and outputs as
        [`bgjax.LinearRideModel.state_space`][]:

            ṗ = −B M⁻¹ p − Tᵀ diag(k) δ + E F + B̄_p ż0,
            δ̇ = T M⁻¹ p − T_road ż0.

        Road displacements `z0` do not drive this form (they enter through `ż0` into `δ`);
        their columns of `B_u` are zero.

        When there are more elements than coordinates (the 7-DOF car: 8 elements, 7
        coordinates), the deflections are not independent: for `w` with `wᵀ T = 0` (the
        chassis warp combination), `wᵀ(δ + T_road z0)` is constant, zero from any consistent
        initial state `δ = T q − T_road z0`. This form then has `n_e − rank T` extra
        structural eigenvalues at zero. Its other eigenvalues, and its input-output response
        from consistent initial states (with `ż0 = d z0 / dt`), equal those of the Lagrangian
        form.

        Displacement outputs read `q`, which is not a state here; it is recovered as the
        stiffness-weighted least-squares fit `q = K⁻¹ (Tᵀ diag(k) δ + K̄_p z0)`, which is
        exact on consistent states and needs `K` positive definite (no free rigid-body mode).

        **Returns:** `(A, B_u, C, D)` with shapes `(n_q + n_e, n_q + n_e)`,
        `(n_q + n_e, n_f + 2n_r)`, `(n_y, n_q + n_e)`, `(n_y, n_f + 2n_r)`.
        """
        model = self._checked()
        n_q, n_e, n_f, n_r = model.sizes
        mass, damping, stiffness = model._mbk()
        force, road_stiffness, road_damping = model._input_matrices()
        T, T_road = model.transformer, model.road_transformer
        dtype = mass.dtype
        mass_factor = jsl.cho_factor(mass)
        # Right products with M⁻¹, through M's symmetry: X M⁻¹ = (M⁻¹ Xᵀ)ᵀ.
        b_minv = jsl.cho_solve(mass_factor, damping).T
        t_minv = jsl.cho_solve(mass_factor, T.T).T
        spring_effort = T.T * model.stiffness[None, :]  # Tᵀ diag(k)
        a = jnp.block([[-b_minv, -spring_effort], [t_minv, jnp.zeros((n_e, n_e), dtype)]])
        b = jnp.block(
            [
                [force, jnp.zeros((n_q, n_r), dtype), road_damping],
                [jnp.zeros((n_e, n_f + n_r), dtype), -T_road],
            ]
        )
        out = model._output_matrices()
        # q̈ = M⁻¹ ṗ; ṗ is the first block row of (A, B_u).
        minv_a = jsl.cho_solve(mass_factor, a[:n_q])
        minv_b = jsl.cho_solve(mass_factor, b[:n_q])
        stiffness_factor = jsl.cho_factor(stiffness)
        stiffness_factor = (
            _check_value(
                stiffness_factor[0],
                jnp.any(jnp.isnan(jax.lax.stop_gradient(stiffness_factor[0]))),
                "stiffness matrix K must be positive definite (no free rigid-body mode) for "
                "the power-variable state space to recover displacements",
            ),
            stiffness_factor[1],
        )
        # q = R δ + R_road z0
        recover = jsl.cho_solve(stiffness_factor, spring_effort)
        recover_road = jsl.cho_solve(stiffness_factor, road_stiffness)
        c = out.acceleration @ minv_a + jnp.concatenate(
            [
                jsl.cho_solve(mass_factor, out.velocity.T).T,  # q̇ = M⁻¹ p
                out.position @ recover + out.deflection,
            ],
            axis=1,
        )
        d = out.acceleration @ minv_b + jnp.concatenate(
            [out.force, out.road_displacement + out.position @ recover_road, out.road_velocity],
            axis=1,
        )
        return a, b, c, d


def _symmetric(x: Float[Array, "n n"]) -> Float[Array, "n n"]:
    return 0.5 * (x + x.T)
