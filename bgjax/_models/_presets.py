"""Typical passenger-car parameter sets: starting points for fits, examples and notebooks."""

from .._junction import DirectSuspension, DoubleWishboneSuspension, SwingAxleSuspension
from .._kinematics import DoubleWishbone, SwingAxle
from ._full_car import FullCar
from ._half_car import HalfCar
from ._nonlinear_half_car import NonlinearHalfCar
from ._quarter_car import QuarterCar

__all__ = [
    "example_full_car",
    "example_half_car",
    "example_nonlinear_half_car",
    "example_quarter_car",
    "PARAMETER_UNITS",
]

PARAMETER_UNITS = {
    "m_s": "kg", "m_u": "kg", "m": "kg", "m_1": "kg", "m_2": "kg",
    "I_xx": "kg m^2", "I_yy": "kg m^2", "J": "kg m^2",
    "k_s": "N/m", "k_t": "N/m", "k_1": "N/m", "k_2": "N/m", "k_p1": "N/m", "k_p2": "N/m",
    "b_s": "N s/m", "b_t": "N s/m", "b_1": "N s/m", "b_2": "N s/m", "b_p1": "N s/m",
    "b_p2": "N s/m",
    "alpha": "rad", "rho4": "rad",
    "l": "m", "l_m": "m", "l_s": "m", "l_i": "m", "a": "m", "b": "m", "t_f": "m", "t_r": "m",
    "r1": "m", "r2": "m", "r4": "m", "r5": "m", "r7": "m", "r8": "m",
    "L": "m", "E": "m", "G_z": "m", "R_z": "m", "g": "m/s^2",
}  # fmt: skip
"""The SI unit of each parameter name, for reports."""
# Not "J" for a double wishbone's upper-arm pivot [m]: the name is the half car's inertia here.


def example_quarter_car() -> QuarterCar:
    """A mid-size car's corner: 1.2 Hz body, 11 Hz wheel hop, ~0.3 damping ratio."""
    return QuarterCar(m_s=320.0, m_u=40.0, k_s=20000.0, b_s=1500.0, k_t=180000.0, b_t=50.0)


def example_half_car() -> HalfCar:
    """A roll-plane half car with swing arms (seed 4.4.1.1 parameterisation)."""
    return HalfCar(
        m=620.0, J=260.0, m_1=42.0, m_2=38.0, k_1=31000.0, k_2=29000.0, b_1=2100.0,
        b_2=1900.0, k_p1=210000.0, k_p2=190000.0, b_p1=100.0, b_p2=100.0, alpha=1.25,
        l=0.42, l_m=0.31, l_s=0.52, l_i=0.21,
    )  # fmt: skip


def example_full_car(suspensions: str = "direct") -> FullCar:
    """A 1.2 t saloon on four direct (no-geometry) suspensions, or on geometry.

    **Arguments:**

    - `suspensions`: `"direct"` (no geometry, the default), `"swing-axle"` or
        `"double-wishbone"`: the same module at every corner, mirrored by the full car. The
        geometries are examples that assemble, with the wheel point about half a track out;
        `k_s` and `b_s` then act along the spring-damper axis, so the ride frequencies differ
        from the direct car's.

    **Returns:** the [`bgjax.FullCar`][].
    """
    if suspensions == "direct":
        corner = DirectSuspension()
    elif suspensions == "swing-axle":
        corner = SwingAxleSuspension(
            SwingAxle(r1=0.25, r2=0.2, r4=0.4), L=(0.55, 0.35), E=(0.35, -0.1), G_z=-0.08
        )
    elif suspensions == "double-wishbone":
        geometry = DoubleWishbone(r1=0.25, r2=0.2, r4=0.4, r5=0.3, r7=0.1, r8=0.30414, rho4=-1.7359)
        corner = DoubleWishboneSuspension(
            geometry, J=(0.40, 0.20), L=(0.62, 0.40), E=(0.35, -0.1), R_z=-0.1
        )
    else:
        raise ValueError(
            f"suspensions must be 'direct', 'swing-axle' or 'double-wishbone', got {suspensions!r}"
        )
    return FullCar(
        m_s=1200.0, I_xx=420.0, I_yy=1800.0, m_u=[40.0, 40.0, 36.0, 36.0],
        k_s=[30000.0, 30000.0, 26000.0, 26000.0], b_s=[2200.0, 2200.0, 2000.0, 2000.0],
        k_t=200000.0, b_t=60.0, a=1.1, b=1.5, t_f=1.5, t_r=1.48, suspensions=[corner] * 4,
    )  # fmt: skip


def example_nonlinear_half_car() -> NonlinearHalfCar:
    """The example half car's masses, springs and tyres on swing axles that move through their
    nonlinear kinematics: arms 0.4 m long, pivot 4 cm below the CM, damper slanted."""
    return NonlinearHalfCar(
        SwingAxle(r1=0.25, r2=0.20, r4=0.40), L=(0.52, 0.36), E=(0.21, -0.04),
        m=620.0, J=260.0, m_1=42.0, m_2=38.0, k_1=31000.0, k_2=29000.0, b_1=2100.0,
        b_2=1900.0, k_p1=210000.0, k_p2=190000.0, b_p1=100.0, b_p2=100.0,
    )  # fmt: skip
