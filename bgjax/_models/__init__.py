"""Ride models: the junction-structure core, the quarter, half and full cars, the nonlinear
half car, modes, presets and vehicle files."""

from ._base import AbstractVehicle as AbstractVehicle, ParameterCheck as ParameterCheck
from ._files import (
    VehicleFileError as VehicleFileError,
    load_vehicle as load_vehicle,
    save_vehicle as save_vehicle,
    vehicle_to_json as vehicle_to_json,
)
from ._full_car import CORNERS as CORNERS, FullCar as FullCar
from ._half_car import HalfCar as HalfCar
from ._linear import (
    AbstractOutputChannel as AbstractOutputChannel,
    AccelerationOutput as AccelerationOutput,
    DisplacementOutput as DisplacementOutput,
    ElementDeflectionOutput as ElementDeflectionOutput,
    ElementForceOutput as ElementForceOutput,
    LinearRideModel as LinearRideModel,
    OutputCoefficients as OutputCoefficients,
)
from ._modal import ModalAnalysis as ModalAnalysis, modal_analysis as modal_analysis
from ._nonlinear_half_car import (
    REACH_LIMIT as REACH_LIMIT,
    NonlinearHalfCar as NonlinearHalfCar,
    NonlinearHalfCarStatics as NonlinearHalfCarStatics,
)
from ._presets import (
    PARAMETER_UNITS as PARAMETER_UNITS,
    example_full_car as example_full_car,
    example_half_car as example_half_car,
    example_nonlinear_half_car as example_nonlinear_half_car,
    example_quarter_car as example_quarter_car,
)
from ._quarter_car import QuarterCar as QuarterCar
from ._static import (
    STANDARD_GRAVITY as STANDARD_GRAVITY,
    static_element_forces as static_element_forces,
    static_tyre_loads as static_tyre_loads,
)
from ._vehicle import AbstractLinearVehicle as AbstractLinearVehicle
