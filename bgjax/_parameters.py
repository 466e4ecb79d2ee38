"""Free parameters: paths into a vehicle module, and their reparameterisation.

A free parameter is named by its path in the vehicle's module tree, as a Python expression
relative to the vehicle: `"k_s"`, `"alpha"`, `"suspensions[0].geometry.r4"`. Positivity and
bounds are imposed by reparameterisation, never by clipping: a positive parameter is
`p = exp(θ)·p_ref`, a bounded one `p = lo + (hi − lo)·sigmoid(θ)`, a free-signed one
`p = p_ref + θ·scale`.
"""

import dataclasses
import re
from collections.abc import Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._models._files import _rebuilt, runtime_message
from ._types import ArrayLike

__all__ = ["FreeParameter", "ParameterSpace", "parameter_paths", "resolve_path", "with_parameters"]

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


def parameter_paths(vehicle: eqx.Module) -> tuple[str, ...]:
    """Every numeric parameter of a vehicle, by the path that [`bgjax.fit`][]'s `free`,
    [`bgjax.design`][]'s `free` and [`bgjax.with_parameters`][] name it with.

    **Arguments:**

    - `vehicle`: a vehicle (any equinox module tree of arrays).

    **Returns:**

    The paths in field order, nested modules included: `("m_s", "I_xx", ...,
    "suspensions[0].geometry.r1", ...)`. An array is one parameter (a full car's `k_s` holds
    all four corners); a field that is `None` (a double wishbone's `guess`) is left out.
    """
    out: list[str] = []

    def walk(node, path):
        if hasattr(node, "dtype"):
            out.append(path)
        elif isinstance(node, eqx.Module):
            for field in dataclasses.fields(node):
                if not field.metadata.get("static", False):
                    walk(getattr(node, field.name), f"{path}.{field.name}" if path else field.name)
        elif isinstance(node, list | tuple):
            for i, item in enumerate(node):
                walk(item, f"{path}[{i}]")

    walk(vehicle, "")
    return tuple(out)


def with_parameters(vehicle: eqx.Module, values: Mapping[str, ArrayLike]) -> eqx.Module:
    """The vehicle with some parameters set by path, checked as its constructor checks them.

    `eqx.tree_at` replaces a leaf and nothing else; this also broadcasts each value to the
    parameter's shape and dtype (a number sets every corner of a full car's `k_s`), and builds
    the vehicle again through its constructors, so a value that the model refuses (a negative
    mass, a link length of zero) is an error here and not a wrong result later.

    **Arguments:**

    - `vehicle`: a [`bgjax.QuarterCar`][], [`bgjax.HalfCar`][], [`bgjax.FullCar`][] or
        [`bgjax.NonlinearHalfCar`][].
    - `values`: path -> value, paths as [`bgjax.parameter_paths`][] lists them (`"k_s"`,
        `"suspensions[0].geometry.r4"`); a value is a number or an array of the parameter's
        shape.

    **Returns:**

    A new vehicle; `vehicle` is unchanged.

    **Raises:**

    `ValueError` naming the path: not a parameter of the vehicle, a value of the wrong type or
    shape, or a value the model refuses.
    """
    if not isinstance(values, Mapping):
        raise ValueError(f"values must map parameter paths to values, got {values!r}")
    if not values:
        return vehicle
    known = parameter_paths(vehicle)
    getters, new = [], []
    for path, value in values.items():
        if path not in known:
            raise ValueError(
                f"{path!r} is not a parameter of the {type(vehicle).__name__}; "
                f"its parameters are {', '.join(known)}"
            )
        getter = resolve_path(path)
        old = getter(vehicle)
        try:
            value = jnp.broadcast_to(jnp.asarray(value, dtype=old.dtype), old.shape)
        except (TypeError, ValueError):
            raise ValueError(
                f"the value of {path!r} must be a number or an array of shape "
                f"{old.shape}, got {value!r}"
            ) from None
        getters.append(getter)
        new.append(value)
    changed = eqx.tree_at(lambda m: [g(m) for g in getters], vehicle, new)
    try:
        return _rebuilt(changed)
    except ValueError as error:
        raise ValueError(f"setting {', '.join(map(repr, values))}: {error}") from None
    except eqx.EquinoxRuntimeError as error:  # a geometry that no longer assembles
        raise ValueError(
            f"setting {', '.join(map(repr, values))}: {runtime_message(error)}"
        ) from None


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
    transforms and bounds are static; the reference values are array leaves), as
    [`bgjax.fit`][] and [`bgjax.design`][] build it.

    Positive parameters are `p = exp(θ)·p_ref`, bounded ones `p = lo + (hi − lo)·sigmoid(θ)`,
    others `p = p_ref + θ·max(|p_ref|, 1)`, with `p_ref` the vehicle's value (the start).
    Building one checks `free` as a fit does, which makes it a cheap check of a command line.

    **Arguments:**

    - `model`: the vehicle, holding the start values.
    - `free`: the free parameters' paths ([`bgjax.parameter_paths`][]), as a sequence, a
        comma-separated string, or a mapping path -> `(lo, hi)` bounds or `None`.

    **Raises:**

    `ValueError`: a path that is not a field of the vehicle, a non-finite start value, bounds
    that are not a pair `lo < hi` or that do not hold the start value, a repeated path, or no
    free parameter at all.
    """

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
                    raise ValueError(
                        f"bounds of {path!r} must be a pair (lo, hi) of numbers, got {bounds!r}"
                    ) from None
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
            params.append(
                FreeParameter(path, transform, None if bounds is None else (lo, hi), value)
            )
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
