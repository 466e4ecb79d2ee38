"""Metrics layer: ISO 2631-1 frequency weightings and ride metrics of time series.

The time-series metrics know nothing of vehicle models: they take sampled records and a
sample interval. The spectral ones (`_spectral`) take a linear vehicle and a road PSD.
"""

from ._ride import (
    SuspensionWorkingSpace as SuspensionWorkingSpace,
    crest_factor as crest_factor,
    dynamic_tyre_load as dynamic_tyre_load,
    mtvv as mtvv,
    rms as rms,
    running_rms as running_rms,
    suspension_working_space as suspension_working_space,
    vdv as vdv,
    weighted_rms as weighted_rms,
)
from ._spectral import (
    ISO8608Road as ISO8608Road,
    RideSpectra as RideSpectra,
    SpectralQuadrature as SpectralQuadrature,
    frequency_response as frequency_response,
    spectral_ride_metrics as spectral_ride_metrics,
)
from ._weighting import (
    ISO2631_WEIGHTINGS as ISO2631_WEIGHTINGS,
    FrequencyWeighting as FrequencyWeighting,
    frequency_weighted_acceleration as frequency_weighted_acceleration,
    iso2631_weighting as iso2631_weighting,
    weighting_response as weighting_response,
)
