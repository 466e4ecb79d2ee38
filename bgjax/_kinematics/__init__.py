"""Kinematics layer: joint table and mobility, body constraints, loop elimination, suspensions,
kinematic curves."""

from ._constraints import (
    VelocityConstraint as VelocityConstraint,
    rigid_body_constraint as rigid_body_constraint,
    telescopic_constraint as telescopic_constraint,
)
from ._curves import kinematic_curves as kinematic_curves
from ._loops import Body as Body, LoopElimination as LoopElimination, LoopSolution as LoopSolution
from ._mobility import JOINT_DOFS as JOINT_DOFS, mobility as mobility
from ._suspensions import (
    DOUBLE_WISHBONE_LOOPS as DOUBLE_WISHBONE_LOOPS,
    SWING_AXLE_LOOPS as SWING_AXLE_LOOPS,
    DoubleWishbone as DoubleWishbone,
    DoubleWishboneState as DoubleWishboneState,
    SwingAxle as SwingAxle,
    SwingAxleState as SwingAxleState,
    reduce_to_swing_axle as reduce_to_swing_axle,
)
