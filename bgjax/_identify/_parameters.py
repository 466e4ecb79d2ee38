"""Free parameters: paths into a vehicle module, and their reparameterisation.

A free parameter is named by its path in the vehicle's module tree, as a Python expression
relative to the vehicle: `"k_s"`, `"alpha"`, `"suspensions[0].geometry.r4"`. Positivity and
bounds are imposed by reparameterisation, never by clipping: a positive parameter is
`p = exp(θ)·p_ref`, a bounded one `p = lo + (hi − lo)·sigmoid(θ)`, a free-signed one
`p = p_ref + θ·scale`.
"""

import re
from collections.abc import Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["FreeParameter", "ParameterSpace", "resolve_path"]

_TOKEN = re.compile(r"\.?([A-Za-z_]\w*)|\[(\d+)\]")


def _tokens(path: str) -> list[str | int]:
    out, pos = [], 0
    while pos < len(path):
        m = _TOKEN.match(path, pos)
        if m is None or m.end() == pos:
            raise ValueError(f"cannot parse parameter path {path!r} at {path[pos:]!r}")
        out.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
        pos = m.end()
    return out


def resolve_path(path: str):
    """`path -> (getter)` for `eqx.tree_at`: `"suspensions[0].geometry.r4"` ->
    `lambda m: m.suspensions[0].geometry.r4`."""
    tokens = _tokens(path)

    def get(module):
        x = module
        for t in tokens:
            x = x[t] if isinstance(t, int) else getattr(x, t)
        return x

    return get


class FreeParameter(eqx.Module):
    """One free parameter (or array of them) and its transform.

    - `path`: where it lives in the vehicle.
    - `transform`: `"log"` (positive), `"logistic"` (between `bounds`) or `"linear"`.
    - `bounds`: `(lo, hi)` for `"logistic"`.
    - `reference`: the starting value, which scales the transform (an array leaf: a new
      start value is new data to a compiled fit, not a new program).
    """

    path: str = eqx.field(static=True)
    transform: str = eqx.field(static=True)
    bounds: tuple[float, float] | None = eqx.field(static=True)
    reference: np.ndarray


class ParameterSpace(eqx.Module):
    """The map between an unconstrained vector θ and a vehicle's free parameters (paths,
    transforms and bounds are static; the reference values are array leaves)."""

    parameters: tuple[FreeParameter, ...]
    sizes: tuple[int, ...] = eqx.field(static=True)

    def __init__(self, model, free: Sequence[str] | Mapping[str, tuple[float, float] | None]):
        if isinstance(free, str):
            free = [p.strip() for p in free.split(",") if p.strip()]
        items = free.items() if isinstance(free, Mapping) else [(p, None) for p in free]
        params, sizes = [], []
        for path, bounds in items:
            try:
                value = np.asarray(resolve_path(path)(model), dtype=float)
            except (AttributeError, IndexError, TypeError) as e:
                raise ValueError(
                    f"free parameter {path!r} is not a field of {type(model).__name__}"
                ) from e
            if not np.all(np.isfinite(value)):
                raise ValueError(f"free parameter {path!r} has a non-finite start value")
            if bounds is not None:
                try:
                    lo, hi = (float(b) for b in bounds)
                except (TypeError, ValueError):
                    raise ValueError(f"bounds of {path!r} must be a pair (lo, hi) of numbers, "
                                     f"got {bounds!r}") from None
                if not lo < hi:
                    raise ValueError(f"bounds of {path!r} must satisfy lo < hi, got {bounds}")
                if np.any(value <= lo) or np.any(value >= hi):
                    raise ValueError(f"start value of {path!r} ({value}) is outside {bounds}")
                transform = "logistic"
            elif np.all(value > 0):
                transform = "log"
            else:
                transform = "linear"
            # Plain floats: the bounds are static (hashed by the compiled functions), so a
            # list or an array given by the user must not reach the module.
            params.append(FreeParameter(path, transform, None if bounds is None else (lo, hi),
                                        value))
            sizes.append(int(value.size))
        if not params:
            raise ValueError("no free parameters given")
        paths = [p.path for p in params]
        if len(set(paths)) != len(paths):
            raise ValueError(f"free parameters repeat: {paths}")
        self.parameters = tuple(params)
        self.sizes = tuple(sizes)

    @property
    def size(self) -> int:
        return sum(self.sizes)

    @property
    def labels(self) -> tuple[str, ...]:
        """One label per scalar: `k_s[0]`, ..., or the path itself for scalars."""
        out = []
        for p in self.parameters:
            if p.reference.ndim == 0:
                out.append(p.path)
            else:
                out += [f"{p.path}[{i}]" for i in range(p.reference.size)]
        return tuple(out)

    def _split(self, flat):
        parts, start = [], 0
        for n in self.sizes:
            parts.append(flat[start : start + n])
            start += n
        return parts

    def to_physical(self, theta) -> jax.Array:
        """θ -> the flat vector of physical values."""
        out = []
        for p, t in zip(self.parameters, self._split(theta)):
            ref = jnp.asarray(p.reference, dtype=t.dtype).reshape(-1)
            if p.transform == "log":
                out.append(ref * jnp.exp(t))
            elif p.transform == "logistic":
                lo, hi = p.bounds
                out.append(lo + (hi - lo) * jax.nn.sigmoid(t))
            else:
                scale = jnp.maximum(jnp.abs(ref), 1.0)
                out.append(ref + t * scale)
        return jnp.concatenate(out)

    def to_theta(self, physical) -> jax.Array:
        """The physical flat vector -> θ (the inverse of `to_physical`)."""
        out = []
        physical = jnp.asarray(physical, dtype=float)
        for p, v in zip(self.parameters, self._split(physical)):
            ref = jnp.asarray(p.reference, dtype=v.dtype).reshape(-1)
            if p.transform == "log":
                out.append(jnp.log(v / ref))
            elif p.transform == "logistic":
                lo, hi = p.bounds
                s = (v - lo) / (hi - lo)
                out.append(jnp.log(s) - jnp.log1p(-s))
            else:
                out.append((v - ref) / jnp.maximum(jnp.abs(ref), 1.0))
        return jnp.concatenate(out)

    def initial_physical(self) -> np.ndarray:
        return np.concatenate([p.reference.reshape(-1) for p in self.parameters])

    def apply(self, model, physical):
        """The vehicle with its free parameters set to the flat physical vector."""
        values = []
        for p, v in zip(self.parameters, self._split(physical)):
            values.append(v.reshape(p.reference.shape))
        getters = [resolve_path(p.path) for p in self.parameters]
        return eqx.tree_at(lambda m: [g(m) for g in getters], model, values)
