"""Physical limits of a design: static sag under gravity and the body bounce frequency.

A ride objective alone pulls a spring towards zero: a softer spring isolates the body better
on every road, until the car sits on its bump stops. These limits are what keeps a design a
car. They are properties of the vehicle, not of a run, and enter the design as constraints
(the same augmented Lagrangian as the ride limits), never by clipping a parameter:

- `static_sag`: the static deflection of each suspension under the car's weight [m], the
  `suspension_deflection` channels at the static equilibrium `q_s = K⁻¹ G` (for a direct
  suspension `m g / k_s` of its corner's load), at most the limit;
- `body_bounce_frequency`: the undamped natural frequency of the body's heave mode [Hz] (the
  mode with the largest share of its kinetic energy in the heave coordinate), within the
  range.
"""

import math
from collections.abc import Mapping

import jax
import jax.numpy as jnp

from .._models import STANDARD_GRAVITY, modal_analysis

__all__ = ["DEFAULT_PHYSICAL_LIMITS", "check_physical_limits", "physical_metrics"]

#: On by default: a sag of 0.2 m is a body frequency of about 1.1 Hz on a direct suspension
#: (the example cars sag 0.10 to 0.16 m); 1 to 2 Hz spans comfort-tuned to sporty cars.
DEFAULT_PHYSICAL_LIMITS = {"static_sag": 0.2, "body_bounce_frequency": (1.0, 2.0)}

SAG_PREFIX = "static_sag"
BOUNCE = "body_bounce_frequency"


def check_physical_limits(limits: Mapping | None) -> dict:
    """`{"static_sag": max, "body_bounce_frequency": (lo, hi)}` (either may be absent),
    checked; `None` is the defaults."""
    limits = DEFAULT_PHYSICAL_LIMITS if limits is None else limits
    if not isinstance(limits, Mapping):
        raise ValueError(
            f"physical_limits must be a mapping (or None for the defaults "
            f"{DEFAULT_PHYSICAL_LIMITS}, {{}} for none), got {limits!r}"
        )
    out = {}
    for key, value in limits.items():
        if key == SAG_PREFIX:
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"physical limit 'static_sag' must be a number [m], got {value!r}")
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"physical limit 'static_sag' must be positive [m], got {value}")
            out[key] = value
        elif key == BOUNCE:
            try:
                lo, hi = (float(v) for v in value)
            except (TypeError, ValueError):
                raise ValueError(
                    "physical limit 'body_bounce_frequency' must be a range (lo, hi) [Hz], "
                    f"got {value!r}"
                ) from None
            if not (0 < lo < hi < math.inf):
                raise ValueError(
                    f"physical limit 'body_bounce_frequency' must satisfy 0 < lo < hi [Hz], "
                    f"got ({lo}, {hi})"
                )
            out[key] = (lo, hi)
        else:
            raise ValueError(
                f"unknown physical limit {key!r}; the physical limits are 'static_sag' (max, m) "
                "and 'body_bounce_frequency' ((lo, hi), Hz)"
            )
    return out


def physical_metrics(vehicle, g: float = STANDARD_GRAVITY) -> dict[str, jax.Array]:
    """`static_sag<suffix>` per suspension [m] and `body_bounce_frequency` [Hz] of a
    vehicle (module notes); jit, vmap and grad compatible."""
    model = vehicle.linear_model()
    _, _, stiffness = model.mbk()
    q_static = jnp.linalg.solve(stiffness, vehicle.gravity_force(g))
    coefficients = model._output_matrices()
    position = coefficients.position + coefficients.deflection @ model.transformer
    out = {}
    for i, name in enumerate(model.output_names):
        if name.startswith("suspension_deflection"):
            out[SAG_PREFIX + name[len("suspension_deflection") :]] = jnp.abs(position[i] @ q_static)
    modes = modal_analysis(model)
    mass, _, _ = model.mbk()
    shapes = jax.lax.stop_gradient(modes.mode_shapes)
    # kinetic-energy share of each mode in coordinate 0 (heave; the quarter car's body)
    share = shapes[0, :] * (mass[0, :] @ shapes)
    heave = jnp.argmax(share)
    out[BOUNCE] = modes.natural_frequencies[heave]
    return out
