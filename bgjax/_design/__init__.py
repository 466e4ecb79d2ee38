"""Design layer: gradient-based suspension optimisation, comfort / road-holding Pareto fronts,
and suspension geometry designed to target kinematic curves."""

from ._design import (
    AssemblyGuard as AssemblyGuard,
    DesignProblem as DesignProblem,
    DesignResult as DesignResult,
    ParetoResult as ParetoResult,
    assembly_margins as assembly_margins,
    design as design,
    pareto_front as pareto_front,
    write_design_report as write_design_report,
)
from ._geometry import (
    CurveTarget as CurveTarget,
    GeometryDesignResult as GeometryDesignResult,
    design_geometry as design_geometry,
    plot_kinematic_curves as plot_kinematic_curves,
    write_geometry_report as write_geometry_report,
)
