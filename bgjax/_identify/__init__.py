"""Identification layer: ride data files, fitting and uncertainty."""

from .._parameters import (
    ParameterSpace as ParameterSpace,
    parameter_paths as parameter_paths,
    with_parameters as with_parameters,
)
from ._data import RideRun as RideRun
from ._fit import (
    FitResult as FitResult,
    IdentifiabilityWarning as IdentifiabilityWarning,
    fit as fit,
)
from ._formats import (
    RIDE_DATA_UNITS as RIDE_DATA_UNITS,
    RideDataError as RideDataError,
    ride_data_columns as ride_data_columns,
)
from ._loading import load_ride_data as load_ride_data, ride_data_layout as ride_data_layout

# The fit report's table as text, under its public name (its own module calls it
# `format_table`); an import, so that it is the function itself for the reference, too.
from ._report import (
    format_table as format_fit_table,  # noqa: F401 (re-exported by bgjax)
    write_fit_report as write_fit_report,
)
from ._road_free_fit import RoadEstimateResult as RoadEstimateResult
from ._saving import save_ride_data as save_ride_data
