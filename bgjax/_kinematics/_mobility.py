"""Joint table and Grübler–Kutzbach mobility (seed Table 5, eqs. 4.15–4.17)."""

from collections.abc import Sequence

__all__ = ["JOINT_DOFS", "mobility"]

JOINT_DOFS: dict[str, int] = {
    "revolute": 1,
    "prismatic": 1,
    "cylindrical": 2,
    "telescopic": 2,
    "universal": 2,
    "planar": 3,
    "spherical": 3,
}
"""Degrees of freedom each joint allows (seed Table 5). "telescopic" is the seed's
"telescópica" (a cylindrical joint: slide plus turn about the same axis)."""

# A joint in a planar mechanism can leave at most 2 of the 3 planar freedoms free
# (e.g. a pin in a slot); a spatial joint at most 5 of 6.
_MAX_JOINT_DOFS = {False: 2, True: 5}
# Spatial-only joints: their freedoms do not live in a plane.
_SPATIAL_ONLY = {"cylindrical", "telescopic", "universal", "spherical", "planar"}


def _joint_dof(joint: int | str, spatial: bool, index: int) -> int:
    if isinstance(joint, str):
        key = joint.strip().lower()
        if key not in JOINT_DOFS:
            raise ValueError(
                f"joint {index}: unknown joint type {joint!r}; known types: {sorted(JOINT_DOFS)}"
            )
        if not spatial and key in _SPATIAL_ONLY:
            raise ValueError(
                f"joint {index}: a {key!r} joint has no meaning in a planar mechanism; "
                "use spatial=True"
            )
        return JOINT_DOFS[key]
    if isinstance(joint, bool) or not isinstance(joint, int):
        raise ValueError(f"joint {index}: expected a joint name or an integer, got {joint!r}")
    limit = _MAX_JOINT_DOFS[spatial]
    if not 1 <= joint <= limit:
        kind = "spatial" if spatial else "planar"
        raise ValueError(
            f"joint {index}: a {kind} joint allows between 1 and {limit} freedoms, got {joint}"
        )
    return joint


def mobility(
    n_bodies: int, joint_dofs: Sequence[int | str], spatial: bool = False
) -> tuple[int, int]:
    """Grübler–Kutzbach mobility and the number of independent kinematic loops.

    Planar: `f = 3 (n_B − n_G) + Σ f_Gi` (4.15); spatial: `f = 6 (n_B − n_G) + Σ f_Gi` (4.16);
    loops: `n_L = n_G − n_B` (4.17).

    **Arguments:**

    - `n_bodies`: number of moving bodies `n_B` (the ground/chassis is not counted).
    - `joint_dofs`: one entry per joint, either its degrees of freedom or its name from
      `JOINT_DOFS` (seed Table 5).
    - `spatial`: use the spatial criterion (4.16) instead of the planar one (4.15).

    **Returns:** `(f, n_loops)`. A negative `f` means an over-constrained structure; it is
    returned, not raised, since it is a property of the mechanism.
    """
    if isinstance(n_bodies, bool) or not isinstance(n_bodies, int) or n_bodies < 1:
        raise ValueError(f"n_bodies must be a positive integer, got {n_bodies!r}")
    if isinstance(joint_dofs, (str, bytes)):
        raise ValueError("joint_dofs must be a sequence of joints, not a single string")
    dofs = [_joint_dof(j, spatial, i) for i, j in enumerate(joint_dofs)]
    n_joints = len(dofs)
    freedoms_per_body = 6 if spatial else 3
    f = freedoms_per_body * (n_bodies - n_joints) + sum(dofs)
    return f, n_joints - n_bodies
