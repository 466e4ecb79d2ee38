"""Free parameters: paths into a vehicle module, and their reparameterisation.

A free parameter is named by its path in the vehicle's module tree, as a Python expression
relative to the vehicle: `"k_s"`, `"alpha"`, `"suspensions[0].geometry.r4"`. Positivity and
bounds are imposed by reparameterisation, never by clipping: a positive parameter is
`p = exp(θ)·p_ref`, a bounded one `p = lo + (hi − lo)·sigmoid(θ)`, a free-signed one
`p = p_ref + θ·scale`.
"""

import abc
import dataclasses
import re
from collections.abc import Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._models._files import _rebuilt, runtime_message
from ._types import Array, ArrayLike, Float

__all__ = [
    "AbstractTransform",
    "FreeParameter",
    "LinearTransform",
    "LogTransform",
    "LogisticTransform",
    "ParameterSpace",
    "parameter_paths",
    "resolve_path",
    "with_parameters",
]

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


class AbstractTransform(eqx.Module):
    """How a free parameter moves: its physical value `p` from an unconstrained `θ` and its
    reference value `p_ref` (the start, which scales the move), and back."""

    @abc.abstractmethod
    def to_physical(self, theta, reference) -> Array:
        """`θ -> p`."""

    @abc.abstractmethod
    def to_theta(self, value, reference) -> Array:
        """`p -> θ`, the inverse of `to_physical` (non-finite outside the transform's range)."""

    @property
    @abc.abstractmethod
    def requirement(self) -> str:
        """What a start value must be, for error messages."""


class LogTransform(AbstractTransform):
    """A positive parameter: `p = p_ref·exp(θ)`."""

    def to_physical(self, theta, reference):
        return reference * jnp.exp(theta)

    def to_theta(self, value, reference):
        return jnp.log(value / reference)

    @property
    def requirement(self) -> str:
        return "positive (it is fitted in log space)"


class LogisticTransform(AbstractTransform):
    """A parameter between bounds: `p = lower + (upper − lower)·sigmoid(θ)`."""

    # Plain floats: the bounds are static (hashed by the compiled functions).
    lower: float = eqx.field(static=True)
    upper: float = eqx.field(static=True)

    def to_physical(self, theta, reference):
        return self.lower + (self.upper - self.lower) * jax.nn.sigmoid(theta)

    def to_theta(self, value, reference):
        share = (value - self.lower) / (self.upper - self.lower)
        return jnp.log(share) - jnp.log1p(-share)

    @property
    def requirement(self) -> str:
        return f"inside the bounds {(self.lower, self.upper)}"


class LinearTransform(AbstractTransform):
    """A parameter of either sign: `p = p_ref + θ·scale`, the scale `max(|p_ref|, 1)` unless
    given (an array leaf: a new scale is new data to a compiled solve, not a new program)."""

    scale: Float[Array, ""] | None = None

    def _scale(self, reference):
        return jnp.maximum(jnp.abs(reference), 1.0) if self.scale is None else self.scale

    def to_physical(self, theta, reference):
        return reference + theta * self._scale(reference)

    def to_theta(self, value, reference):
        return (value - reference) / self._scale(reference)

    @property
    def requirement(self) -> str:
        return "finite"


class FreeParameter(eqx.Module):
    """One free parameter (or array of them) and its transform.

    - `path`: where it lives in the vehicle.
    - `transform`: a `LogTransform` (positive), a `LogisticTransform` (between bounds) or a
      `LinearTransform`.
    - `reference`: the starting value, which scales the transform (an array leaf: a new
      start value is new data to a compiled fit, not a new program).
    """

    path: str = eqx.field(static=True)
    transform: AbstractTransform
    reference: np.ndarray

    @property
    def bounds(self) -> tuple[float, float] | None:
        """`(lower, upper)` of a bounded parameter, else `None`."""
        t = self.transform
        return (t.lower, t.upper) if isinstance(t, LogisticTransform) else None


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
                # Plain floats, not the user's list or array: the bounds are static.
                transform = LogisticTransform(lo, hi)
            elif np.all(value > 0):
                transform = LogTransform()
            else:
                transform = LinearTransform()
            params.append(FreeParameter(path, transform, value))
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
            out.append(p.transform.to_physical(t, ref))
        return jnp.concatenate(out)

    def to_theta(self, physical) -> jax.Array:
        """The physical flat vector -> θ (the inverse of `to_physical`)."""
        out = []
        physical = jnp.asarray(physical, dtype=float)
        for p, v in zip(self.parameters, self._split(physical)):
            ref = jnp.asarray(p.reference, dtype=v.dtype).reshape(-1)
            out.append(p.transform.to_theta(v, ref))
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
