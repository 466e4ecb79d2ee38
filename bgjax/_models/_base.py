"""What every vehicle model declares to the layers above it (simulation, identification,
design, metrics): its parameters' value checks, its road inputs and its output channels.
Those layers ask a vehicle through this interface, never by probing its attributes."""

import abc
from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp

from .._types import Array, Bool

__all__ = ["AbstractVehicle", "ParameterCheck"]


class ParameterCheck(NamedTuple):
    """One value check of a vehicle's parameters.

    - `name`: the parameter (a field, or a path into a module such as `geometry.r1`).
    - `bad`: true where the value is invalid (any shape; traced values give a traced flag).
    - `message`: what a valid value is, e.g. `"k_s must be positive"`.
    """

    name: str
    bad: Bool[Array, "..."]
    message: str


class AbstractVehicle(eqx.Module):
    """A ride model that bgjax simulates, fits and designs: [`bgjax.QuarterCar`][],
    [`bgjax.HalfCar`][], [`bgjax.FullCar`][] (through [`bgjax.AbstractLinearVehicle`][]),
    [`bgjax.NonlinearHalfCar`][] and a bare [`bgjax.LinearRideModel`][].

    Concrete invalid values raise when a vehicle is built; traced ones (an optimiser's trial
    point, a sweep's member) cannot, so the layers above read
    [`bgjax.AbstractVehicle.parameter_checks`][] or [`bgjax.AbstractVehicle.parameters_valid`][]
    instead and treat an invalid member as a failed evaluation."""

    @abc.abstractmethod
    def parameter_checks(self) -> list[ParameterCheck]:
        """Every value check of the parameters, as [`bgjax.ParameterCheck`][]s."""

    #: The road heights that drive the model, one per wheel, in input order.
    road_inputs: eqx.AbstractVar[tuple[str, ...]]
    #: The output channel names, in order.
    output_names: eqx.AbstractVar[tuple[str, ...]]

    def parameters_valid(self) -> Bool[Array, ""]:
        """Whether every parameter check passes: a (traced) boolean that never raises."""
        bad = [jnp.any(check.bad) for check in self.parameter_checks()]
        return ~jnp.any(jnp.stack(bad)) if bad else jnp.asarray(True)
