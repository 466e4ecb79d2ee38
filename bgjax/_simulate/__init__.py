"""Simulation layer: exact and diffrax ride simulation of the closed models.

`simulate_nonlinear` lives in `._nonlinear`, imported where it is used: it imports diffrax,
which the exact path never needs."""

from ._lti import (
    SimulationResult as SimulationResult,
    foh_discretisation as foh_discretisation,
    simulate_lti as simulate_lti,
)
from ._simulate import linear_model_of as linear_model_of, simulate as simulate
from ._sweep import (
    SweepResult as SweepResult,
    ride_metrics as ride_metrics,
    stack_profiles as stack_profiles,
    sweep as sweep,
)
