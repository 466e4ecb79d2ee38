"""The interface every linear vehicle model shares: its closed forms come from its
[`bgjax.LinearRideModel`][], so each vehicle only says how to build that."""

import abc

from .._programs import stored_eval_shape, stored_jit
from ._base import AbstractVehicle
from ._linear import LinearRideModel

__all__ = ["AbstractLinearVehicle"]


def _linear_model(vehicle) -> LinearRideModel:
    return vehicle.linear_model()


class AbstractLinearVehicle(AbstractVehicle):
    """A vehicle with a linear closed model (`QuarterCar`, `HalfCar`, `FullCar`).

    Its closed forms are compiled once per vehicle structure (`eqx.filter_jit`): repeated
    calls with new parameter values reuse them."""

    @abc.abstractmethod
    def linear_model(self) -> LinearRideModel:
        """The vehicle's junction structure with its fields attached."""

    @stored_jit
    def mbk(self):
        """`(M, B, K)` of `M q̈ + B q̇ + K q = E F + K̄_p z0 + B̄_p ż0` (seed 4.53–4.57)."""
        return self.linear_model().mbk()

    @stored_jit
    def input_matrices(self):
        """`(E, K̄_p, B̄_p)`; see [`bgjax.LinearRideModel.input_matrices`][]."""
        return self.linear_model().input_matrices()

    @stored_jit
    def state_space(self):
        """Lagrangian state space `(A, B, C, D)`, `x = [q, q̇]`, `u = [F, z0, ż0]`
        (seed 4.58–4.61)."""
        return self.linear_model().state_space()

    @stored_jit
    def power_variable_state_space(self):
        """Power-variable state space `(A, B, C, D)`, `x = [p, δ]` (momenta, deflections)."""
        return self.linear_model().power_variable_state_space()

    def _structure(self) -> LinearRideModel:
        # Abstractly: the names are static, and building the model would cost a compilation
        # of its own (the parameters' run-time checks come with the first simulation).
        return stored_eval_shape(_linear_model, self)

    @property
    def output_names(self) -> tuple[str, ...]:
        """The output channel names, in the order of the rows of `C` and `D`."""
        return self._structure().output_names

    @property
    def road_inputs(self) -> tuple[str, ...]:
        """The road inputs (one per wheel), in the order of the columns of `K̄_p`, `B̄_p`."""
        return self._structure().road_inputs
