"""bgjax: differentiable vehicle ride dynamics in JAX, by the bond-graph junction-structure method.

The whole public API is re-exported here; the implementation lives in private modules.
Nothing here changes JAX's global configuration: enable float64 yourself
(`jax.config.update("jax_enable_x64", True)`), as the tests, experiments and CLI do.

Each name is imported on first use (PEP 562): `import bgjax` imports nothing else, and
a command that needs the kinematics does not import the ride models, the optimisers or
diffrax. The imports below name every export for type checkers and the documentation.
"""

import ast as _ast
import importlib as _importlib
import typing as _typing
from pathlib import Path as _Path

if _typing.TYPE_CHECKING:
    from ._design import (
        AssemblyGuard as AssemblyGuard,
        CurveTarget as CurveTarget,
        DesignProblem as DesignProblem,
        DesignResult as DesignResult,
        GeometryDesignResult as GeometryDesignResult,
        ParetoResult as ParetoResult,
        assembly_margins as assembly_margins,
        design as design,
        design_geometry as design_geometry,
        pareto_front as pareto_front,
        plot_kinematic_curves as plot_kinematic_curves,
        write_design_report as write_design_report,
        write_geometry_report as write_geometry_report,
    )
    from ._identify import (
        RIDE_DATA_UNITS as RIDE_DATA_UNITS,
        FitResult as FitResult,
        IdentifiabilityWarning as IdentifiabilityWarning,
        ParameterSpace as ParameterSpace,
        RideDataError as RideDataError,
        RideRun as RideRun,
        RoadEstimateResult as RoadEstimateResult,
        fit as fit,
        format_fit_table as format_fit_table,
        load_ride_data as load_ride_data,
        parameter_paths as parameter_paths,
        ride_data_columns as ride_data_columns,
        ride_data_layout as ride_data_layout,
        save_ride_data as save_ride_data,
        with_parameters as with_parameters,
        write_fit_report as write_fit_report,
    )
    from ._junction import (
        PORT_KINDS as PORT_KINDS,
        AbstractCornerSuspension as AbstractCornerSuspension,
        Corner as Corner,
        DirectSuspension as DirectSuspension,
        DoubleWishboneSuspension as DoubleWishboneSuspension,
        JunctionStructure as JunctionStructure,
        SwingArmSuspension as SwingArmSuspension,
        SwingAxleSuspension as SwingAxleSuspension,
        anchor_velocity_rows as anchor_velocity_rows,
        couple_modules as couple_modules,
        mechanism_junction_structure as mechanism_junction_structure,
        power_residual as power_residual,
        vehicle_transformers as vehicle_transformers,
    )
    from ._kinematics import (
        JOINT_DOFS as JOINT_DOFS,
        Body as Body,
        DoubleWishbone as DoubleWishbone,
        DoubleWishboneState as DoubleWishboneState,
        LoopElimination as LoopElimination,
        LoopSolution as LoopSolution,
        SwingAxle as SwingAxle,
        SwingAxleState as SwingAxleState,
        VelocityConstraint as VelocityConstraint,
        kinematic_curves as kinematic_curves,
        mobility as mobility,
        reduce_to_swing_axle as reduce_to_swing_axle,
        rigid_body_constraint as rigid_body_constraint,
        telescopic_constraint as telescopic_constraint,
    )
    from ._metrics import (
        ISO2631_WEIGHTINGS as ISO2631_WEIGHTINGS,
        FrequencyWeighting as FrequencyWeighting,
        ISO8608Road as ISO8608Road,
        RideSpectra as RideSpectra,
        SpectralQuadrature as SpectralQuadrature,
        SuspensionWorkingSpace as SuspensionWorkingSpace,
        crest_factor as crest_factor,
        dynamic_tyre_load as dynamic_tyre_load,
        frequency_response as frequency_response,
        frequency_weighted_acceleration as frequency_weighted_acceleration,
        iso2631_weighting as iso2631_weighting,
        mtvv as mtvv,
        rms as rms,
        running_rms as running_rms,
        spectral_ride_metrics as spectral_ride_metrics,
        suspension_working_space as suspension_working_space,
        vdv as vdv,
        weighted_rms as weighted_rms,
        weighting_response as weighting_response,
    )
    from ._models import (
        CORNERS as CORNERS,
        PARAMETER_UNITS as PARAMETER_UNITS,
        STANDARD_GRAVITY as STANDARD_GRAVITY,
        AbstractLinearVehicle as AbstractLinearVehicle,
        AbstractOutputChannel as AbstractOutputChannel,
        AbstractVehicle as AbstractVehicle,
        AccelerationOutput as AccelerationOutput,
        DisplacementOutput as DisplacementOutput,
        ElementDeflectionOutput as ElementDeflectionOutput,
        ElementForceOutput as ElementForceOutput,
        FullCar as FullCar,
        HalfCar as HalfCar,
        LinearRideModel as LinearRideModel,
        ModalAnalysis as ModalAnalysis,
        NonlinearHalfCar as NonlinearHalfCar,
        NonlinearHalfCarStatics as NonlinearHalfCarStatics,
        OutputCoefficients as OutputCoefficients,
        ParameterCheck as ParameterCheck,
        QuarterCar as QuarterCar,
        VehicleFileError as VehicleFileError,
        example_full_car as example_full_car,
        example_half_car as example_half_car,
        example_nonlinear_half_car as example_nonlinear_half_car,
        example_quarter_car as example_quarter_car,
        load_vehicle as load_vehicle,
        modal_analysis as modal_analysis,
        save_vehicle as save_vehicle,
        static_element_forces as static_element_forces,
        static_tyre_loads as static_tyre_loads,
        vehicle_to_json as vehicle_to_json,
    )
    from ._programs import (
        enable_program_store as enable_program_store,
        program_store as program_store,
        stored_jit as stored_jit,
    )
    from ._results import RESULTS as RESULTS
    from ._roads import (
        ISO8608_ROUGHNESS as ISO8608_ROUGHNESS,
        AbstractTrackCoherence as AbstractTrackCoherence,
        ExponentialCoherence as ExponentialCoherence,
        IdenticalTracks as IdenticalTracks,
        IndependentTracks as IndependentTracks,
        RoadProfile as RoadProfile,
        WheelInputs as WheelInputs,
        WheelLayout as WheelLayout,
        bump as bump,
        cosine_bump as cosine_bump,
        iri as iri,
        iso8608_displacement_psd as iso8608_displacement_psd,
        iso8608_profile as iso8608_profile,
        iso8608_roughness as iso8608_roughness,
        kerb as kerb,
        load_profile as load_profile,
        pothole as pothole,
        sine_sweep as sine_sweep,
        sine_sweep_in_time as sine_sweep_in_time,
        wheel_inputs as wheel_inputs,
    )
    from ._simulate import (
        SimulationResult as SimulationResult,
        SweepResult as SweepResult,
        foh_discretisation as foh_discretisation,
        ride_metrics as ride_metrics,
        simulate as simulate,
        stack_profiles as stack_profiles,
        sweep as sweep,
    )
    from ._simulate._nonlinear import simulate_nonlinear as simulate_nonlinear


def _export_table() -> dict[str, str]:
    """`{name: private module}`, read from the imports above (one list of the exports)."""
    tree = _ast.parse(_Path(__file__).read_text(encoding="utf-8"))
    block = next(node for node in tree.body if isinstance(node, _ast.If))
    return {alias.asname or alias.name: "." + node.module
            for node in block.body if isinstance(node, _ast.ImportFrom)
            for alias in node.names}  # fmt: skip


_EXPORTS = _export_table()
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'bgjax' has no attribute {name!r}")
    value = getattr(_importlib.import_module(module, __name__), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


__version__ = "0.1.0"
