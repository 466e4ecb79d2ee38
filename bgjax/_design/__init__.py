"""Design layer: gradient-based suspension optimisation, comfort / road-holding Pareto fronts,
and suspension geometry designed to target kinematic curves."""

from ._assembly import AssemblyGuard as AssemblyGuard, assembly_margins as assembly_margins
from ._design import design as design, pareto_front as pareto_front
from ._geometry import (
    CurveTarget as CurveTarget,
    GeometryDesignResult as GeometryDesignResult,
    design_geometry as design_geometry,
    plot_kinematic_curves as plot_kinematic_curves,
    write_geometry_report as write_geometry_report,
)
from ._problem import DesignProblem as DesignProblem
from ._report import write_design_report as write_design_report
from ._results import DesignResult as DesignResult, ParetoResult as ParetoResult
