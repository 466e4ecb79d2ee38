"""Vehicle files: a user's own car on disk, as JSON (or TOML), read with validation.

The format is documented in `docs/vehicle-files.md`. In short: a JSON object with the model's
class name (`"model": "FullCar"`) and a `"parameters"` mapping from each constructor argument's
own name to its value in SI units, either bare (`1200.0`, `[40.0, 40.0, 36.0, 36.0]`) or as an
entry `{"value": ..., "unit": ..., "meaning": ...}` (what `save_vehicle` writes). Modules nest:
a full car's `"suspensions"` maps each corner (`FL`, `FR`, `RL`, `RR`) to its suspension
module, `{"type": "SwingAxleSuspension", "geometry": {"type": "SwingAxle", ...}, ...}`.

Floats are written with `repr`, the shortest text that reads back to the same float, so a
saved vehicle loads back with every array bit for bit. Every problem raises `VehicleFileError`
naming the file and the key.
"""

import json
import math
import os
import re
import tomllib
from pathlib import Path
from typing import Any, NamedTuple

import equinox as eqx
import numpy as np

from .._io import write_atomically
from .._junction import (
    DirectSuspension,
    DoubleWishboneSuspension,
    SwingArmSuspension,
    SwingAxleSuspension,
)
from .._kinematics import DoubleWishbone, SwingAxle
from .._types import as_float
from ._full_car import CORNERS, FullCar
from ._half_car import HalfCar
from ._nonlinear_half_car import NonlinearHalfCar
from ._quarter_car import QuarterCar

__all__ = [
    "VEHICLE_FILE_VERSION",
    "VehicleFileError",
    "load_vehicle",
    "save_vehicle",
    "vehicle_to_json",
]

VEHICLE_FILE_VERSION = 1
_TOP_KEYS = ("format_version", "model", "description", "parameters")
_ENTRY_KEYS = ("value", "unit", "meaning")


class VehicleFileError(ValueError):
    """A vehicle file breaks the format (see `docs/vehicle-files.md`).

    The message starts with the file, then the key where one applies. The same are
    attributes, for programs:

    - `path`: the file at fault.
    - `key`: the key at fault, dotted from the `parameters` mapping
        (`"m_s"`, `"suspensions.FL.geometry.r4"`), or a top-level key (`"model"`), or `None`.
    - `reason`: the message without the file and the key.
    """

    def __init__(self, path: str | os.PathLike, message: str, *, key: str | None = None):
        self.path = str(path)
        self.key = key
        self.reason = message
        where = self.path if key is None else f"{self.path}, key {key!r}"
        super().__init__(f"{where}: {message}")


# ----------------------------------------------------------------------------------------------
# What each module holds: every constructor argument with its unit, meaning, shape and check


class _Field(NamedTuple):
    unit: str
    meaning: str
    shape: str = "scalar"  # scalar | corners | point | angles | module | corner modules
    check: str = "finite"  # finite | positive | non-negative
    types: tuple[type, ...] = ()  # the module types a module field accepts
    optional: bool = False  # the constructor has a default: the key may be left out


def _scalars(check, unit, **meanings):
    return {name: _Field(unit, meaning, check=check) for name, meaning in meanings.items()}


_SWING_AXLE = {
    "r1": _Field("m", "arm pivot E to the damper's lower mount D, along the arm", check="positive"),
    "r2": _Field(
        "m", "the damper column's length offset: L to D is beta1 + r2 long", check="positive"
    ),
    "r4": _Field("m", "arm length, pivot E to the wheel point G", check="positive"),
}

_CORNER_MODULES = (
    DirectSuspension,
    SwingAxleSuspension,
    DoubleWishboneSuspension,
    SwingArmSuspension,
)

_SPECS: dict[type, dict[str, _Field]] = {
    QuarterCar: {
        "m_s": _Field("kg", "sprung mass (the body's share over this corner)", check="positive"),
        "m_u": _Field("kg", "unsprung (wheel) mass", check="positive"),
        "k_s": _Field("N/m", "suspension stiffness", check="positive"),
        "b_s": _Field("N s/m", "suspension damping", check="non-negative"),
        "k_t": _Field("N/m", "tyre vertical stiffness", check="positive"),
        "b_t": _Field("N s/m", "tyre vertical damping", check="non-negative"),
    },
    HalfCar: {
        "m": _Field("kg", "sprung mass", check="positive"),
        "J": _Field(
            "kg m^2", "roll moment of inertia of the sprung mass about its CM", check="positive"
        ),
        **_scalars(
            "positive", "kg", m_1="right wheel (unsprung) mass", m_2="left wheel (unsprung) mass"
        ),
        **_scalars(
            "positive",
            "N/m",
            k_1="right spring stiffness, along the spring-damper axis",
            k_2="left spring stiffness, along the spring-damper axis",
        ),
        **_scalars(
            "non-negative",
            "N s/m",
            b_1="right damping, along the spring-damper axis",
            b_2="left damping, along the spring-damper axis",
        ),
        **_scalars(
            "positive",
            "N/m",
            k_p1="right tyre vertical stiffness",
            k_p2="left tyre vertical stiffness",
        ),
        **_scalars(
            "non-negative",
            "N s/m",
            b_p1="right tyre vertical damping",
            b_p2="left tyre vertical damping",
        ),
        "alpha": _Field("rad", "angle of the spring-damper axis to the horizontal"),
        "l": _Field("m", "swing-arm length, pivot to wheel", check="positive"),
        "l_m": _Field("m", "swing-arm pivot to the spring's lower mount", check="positive"),
        "l_s": _Field(
            "m", "lateral distance, CM to the spring's upper anchor", check="non-negative"
        ),
        "l_i": _Field("m", "lateral distance, CM to the swing-arm pivot", check="non-negative"),
    },
    FullCar: {
        "m_s": _Field("kg", "sprung mass", check="positive"),
        "I_xx": _Field(
            "kg m^2", "roll moment of inertia of the sprung mass about its CM", check="positive"
        ),
        "I_yy": _Field(
            "kg m^2", "pitch moment of inertia of the sprung mass about its CM", check="positive"
        ),
        "m_u": _Field(
            "kg", "unsprung (wheel) mass, per corner FL, FR, RL, RR", "corners", "positive"
        ),
        "k_s": _Field(
            "N/m",
            "suspension stiffness along the module's spring-damper axis, per corner",
            "corners",
            "positive",
        ),
        "b_s": _Field(
            "N s/m",
            "suspension damping along the module's spring-damper axis, per corner",
            "corners",
            "non-negative",
        ),
        "k_t": _Field("N/m", "tyre vertical stiffness, per corner", "corners", "positive"),
        "b_t": _Field("N s/m", "tyre vertical damping, per corner", "corners", "non-negative"),
        "a": _Field("m", "CM to the front axle, along the car", check="positive"),
        "b": _Field("m", "CM to the rear axle, along the car", check="positive"),
        "t_f": _Field("m", "front track width (full width)", check="positive"),
        "t_r": _Field("m", "rear track width (full width)", check="positive"),
        "suspensions": _Field(
            "",
            "the suspension module of each corner FL, FR, RL, RR",
            "corner modules",
            types=_CORNER_MODULES,
            optional=True,
        ),
    },
    NonlinearHalfCar: {
        "geometry": _Field("", "the swing axle both sides share", "module", types=(SwingAxle,)),
        "L": _Field(
            "m",
            "right damper top (y, z) from the CM at the static pose (mirrored for the left)",
            "point",
        ),
        "E": _Field(
            "m",
            "right swing-arm pivot (y, z) from the CM at the static pose (mirrored for the left)",
            "point",
        ),
        "m": _Field("kg", "sprung mass", check="positive"),
        "J": _Field(
            "kg m^2", "roll moment of inertia of the sprung mass about its CM", check="positive"
        ),
        **_scalars(
            "positive", "kg", m_1="right wheel (unsprung) mass", m_2="left wheel (unsprung) mass"
        ),
        **_scalars(
            "positive",
            "N/m",
            k_1="right spring stiffness, along the damper column",
            k_2="left spring stiffness, along the damper column",
        ),
        **_scalars(
            "non-negative",
            "N s/m",
            b_1="right damping, along the damper column",
            b_2="left damping, along the damper column",
        ),
        **_scalars(
            "positive",
            "N/m",
            k_p1="right tyre vertical stiffness",
            k_p2="left tyre vertical stiffness",
        ),
        **_scalars(
            "non-negative",
            "N s/m",
            b_p1="right tyre vertical damping",
            b_p2="left tyre vertical damping",
        ),
        "g": _Field("m/s^2", "gravitational acceleration", check="non-negative", optional=True),
    },
    DirectSuspension: {
        "motion_ratio": _Field(
            "1",
            "spring travel per wheel travel (1: the spring-damper acts vertically at the wheel)",
            optional=True,
        ),
    },
    SwingAxleSuspension: {
        "geometry": _Field("", "the swing axle's link lengths", "module", types=(SwingAxle,)),
        "L": _Field("m", "damper top (y outboard, z) from the CM", "point"),
        "E": _Field("m", "arm pivot (y outboard, z) from the CM", "point"),
        "G_z": _Field("m", "static height of the wheel point G from the CM"),
    },
    DoubleWishboneSuspension: {
        "geometry": _Field(
            "",
            "the double wishbone's link lengths and kingpin angle",
            "module",
            types=(DoubleWishbone,),
        ),
        "J": _Field("m", "upper arm's chassis pivot (y outboard, z) from the CM", "point"),
        "L": _Field("m", "damper top (y outboard, z) from the CM", "point"),
        "E": _Field("m", "lower arm's chassis pivot (y outboard, z) from the CM", "point"),
        "R_z": _Field("m", "static height of the wheel point R from the CM"),
        "guess": _Field(
            "rad",
            "start (beta5, beta7, beta8) of the assembly's Newton solve, "
            "which picks the branch; null: the default (kingpin upright, arms "
            "outboard)",
            "angles",
            optional=True,
        ),
    },
    SwingArmSuspension: {  # the module checks only what its row needs (the half car more)
        "alpha": _Field("rad", "angle of the spring-damper axis to the horizontal"),
        "l": _Field("m", "swing-arm length, pivot to wheel", check="positive"),
        "l_m": _Field("m", "swing-arm pivot to the spring's lower mount", check="positive"),
        "l_s": _Field("m", "lateral distance, CM to the spring's upper anchor"),
        "l_i": _Field("m", "lateral distance, CM to the swing-arm pivot"),
    },
    SwingAxle: _SWING_AXLE,
    DoubleWishbone: {
        **_SWING_AXLE,
        "r5": _Field("m", "upper arm length, J to B", check="positive"),
        "r7": _Field(
            "m",
            "kingpin point G to the wheel point R (0: R at the lower ball joint)",
            check="non-negative",
        ),
        "r8": _Field("m", "kingpin length, G to B", check="positive"),
        "rho4": _Field("rad", "angle of G to R from the kingpin axis G to B"),
    },
}

#: The models a vehicle file may hold, by the name the file gives (`"model"`).
_MODELS = {cls.__name__: cls for cls in (QuarterCar, HalfCar, FullCar, NonlinearHalfCar)}
_SHAPES = {
    "point": (2, "a list of 2 numbers (y, z)"),
    "angles": (3, "a list of 3 numbers (beta5, beta7, beta8)"),
}


# ----------------------------------------------------------------------------------------------
# writing


def vehicle_to_json(vehicle: eqx.Module, *, description: str | None = None) -> str:
    """The text of a vehicle file: what [`bgjax.save_vehicle`][] writes.

    **Arguments:**

    - `vehicle`: a [`bgjax.QuarterCar`][], [`bgjax.HalfCar`][], [`bgjax.FullCar`][] (any
        corner suspension modules) or [`bgjax.NonlinearHalfCar`][].
    - `description`: optional free text, kept in the file for people.

    **Returns:**

    The JSON text, every parameter as an entry `{"value", "unit", "meaning"}`.

    **Raises:**

    `ValueError` for a vehicle that no vehicle file can hold, naming the key (a module type
    the format does not know, a value of the wrong shape, a geometry that cannot be assembled):
    what is written always loads back.
    """
    return _checked_text(vehicle, description, "the vehicle")


def save_vehicle(
    path: str | os.PathLike,
    vehicle: eqx.Module,
    *,
    overwrite: bool = False,
    description: str | None = None,
) -> Path:
    """Write a vehicle as a vehicle file (JSON), atomically.

    Every parameter is written as an entry `{"value": ..., "unit": ..., "meaning": ...}`,
    values in SI units and floats with `repr`, so [`bgjax.load_vehicle`][] gives back a vehicle
    whose every array is bit for bit the same, with the same module types. The vehicle is
    checked as the loader checks it before anything touches the disk; the file goes to a
    temporary file in the same folder that is then moved into place.

    **Arguments:**

    - `path`: the file, ending in `.json`.
    - `vehicle`: as for [`bgjax.vehicle_to_json`][].
    - `overwrite`: replace an existing file; without it an existing file is an error
        (`FileExistsError`) and nothing is written.
    - `description`: optional free text, kept in the file for people.

    **Returns:**

    The path written.
    """
    path = Path(path)
    if path.suffix.lower() != ".json":
        raise ValueError(f"{path}: save_vehicle writes JSON; name the file .json")
    text = _checked_text(vehicle, description, str(path))
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; refusing to overwrite it (pass overwrite=True).")
    if not path.parent.is_dir():  # else the error would name the temporary file
        raise FileNotFoundError(f"{path.parent}: no such folder to write {path.name} into")
    write_atomically(path, text.encode("utf-8"), overwrite)
    return path


def _checked_text(vehicle, description, label: str) -> str:
    if type(vehicle) not in _MODELS.values():
        raise ValueError(
            f"cannot write {label}: a {type(vehicle).__name__} is not a vehicle a vehicle file "
            f"holds; those are {', '.join(_MODELS)}"
        )
    if description is not None and not isinstance(description, str):
        raise ValueError(f"description must be a string, got {description!r}")
    record = {"format_version": VEHICLE_FILE_VERSION, "model": type(vehicle).__name__}
    if description is not None:
        record["description"] = description
    try:
        record["parameters"] = _encode(vehicle, "")
        _decode_record(record, label)  # what is written must load back: checked as it will be
    except VehicleFileError as error:
        where = "" if error.key is None else f", key {error.key!r}"
        raise ValueError(f"cannot write {label}{where}: {error.reason}") from None
    return _dumps(record) + "\n"


def _dumps(obj, level: int = 0) -> str:
    """JSON with one line per parameter: objects that hold others are indented, an entry
    `{"value", "unit", "meaning"}` (and any other value) is written on one line."""
    if isinstance(obj, dict) and obj and "value" not in obj:
        pad = "  " * (level + 1)
        items = [f"{pad}{json.dumps(k)}: {_dumps(v, level + 1)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + "\n" + "  " * level + "}"
    return json.dumps(obj, ensure_ascii=False, allow_nan=False)


def _encode(module, prefix: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, field in _SPECS[type(module)].items():
        value, key = getattr(module, name), prefix + name
        if field.shape == "module":
            out[name] = _encode_module(value, field, key)
        elif field.shape == "corner modules":
            out[name] = {c: _encode_module(m, field, f"{key}.{c}") for c, m in zip(CORNERS, value)}
        else:
            plain = None if value is None else np.asarray(value).tolist()
            out[name] = {"value": plain, "unit": field.unit, "meaning": field.meaning}
    return out


def _encode_module(module, field: _Field, key: str) -> dict[str, Any]:
    if type(module) not in field.types:
        raise VehicleFileError(
            "",
            f"a {type(module).__name__} is not a module a vehicle file "
            f"holds here; it holds {_names(field.types)}",
            key=key,
        )
    return {"type": type(module).__name__, **_encode(module, key + ".")}


# ----------------------------------------------------------------------------------------------
# reading


def load_vehicle(path: str | os.PathLike) -> eqx.Module:
    """Read a vehicle file (JSON, or TOML for a `.toml` file), validating everything.

    The format is in `docs/vehicle-files.md`. Each parameter is a bare value or an entry
    `{"value": ..., "unit": ..., "meaning": ...}` (a `unit`, where given, must be the
    parameter's SI unit, since nothing is converted); parameters whose constructor argument
    has a default may be left out. Every suspension geometry is assembled at its static pose,
    so a vehicle that loads can be simulated. The file is only opened for reading.

    **Arguments:**

    - `path`: the file, ending in `.json` or `.toml`.

    **Returns:**

    The vehicle: a [`bgjax.QuarterCar`][], [`bgjax.HalfCar`][], [`bgjax.FullCar`][] or
    [`bgjax.NonlinearHalfCar`][], as the file's `model` says.

    **Raises:**

    `VehicleFileError` (a `ValueError`) naming the file and the key: a missing file, a file
    that is not JSON (TOML), an unknown or missing key, a value of the wrong type or shape, a
    unit other than the parameter's, a mass (stiffness, length ...) that is not positive, a
    geometry that cannot be assembled.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if not path.exists():
        raise VehicleFileError(path, "no such file or directory")
    if suffix not in (".json", ".toml"):
        raise VehicleFileError(path, "unknown file type; vehicle files are .json or .toml")
    if not path.is_file():
        raise VehicleFileError(path, "not a file")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as error:
        raise VehicleFileError(path, f"not UTF-8 text ({error})") from None
    if suffix == ".toml":
        try:
            record = tomllib.loads(text)
        except tomllib.TOMLDecodeError as error:
            raise VehicleFileError(path, f"not valid TOML: {error}") from None
    else:
        try:
            record = json.loads(text, object_pairs_hook=_no_repeats)
        except _RepeatedKey as error:
            raise VehicleFileError(
                path, "the key appears twice in one object", key=error.key
            ) from None
        except json.JSONDecodeError as error:
            raise VehicleFileError(
                path, f"not valid JSON: {error.msg} (line {error.lineno}, column {error.colno})"
            ) from None
    return _decode_record(record, path)


class _RepeatedKey(Exception):
    def __init__(self, key):
        self.key = key


def _no_repeats(pairs):
    out = {}
    for key, value in pairs:
        if key in out:  # json would keep the last silently
            raise _RepeatedKey(key)
        out[key] = value
    return out


def _decode_record(record, path):
    if not isinstance(record, dict):
        raise VehicleFileError(
            path, 'a vehicle file holds one object {"model": ..., "parameters": {...}}'
        )
    unknown = [key for key in record if key not in _TOP_KEYS]
    if unknown:
        raise VehicleFileError(
            path,
            f"unknown key; the keys of a vehicle file are {_quoted(_TOP_KEYS)}",
            key=unknown[0],
        )
    version = record.get("format_version", VEHICLE_FILE_VERSION)
    if isinstance(version, bool) or version != VEHICLE_FILE_VERSION:
        raise VehicleFileError(
            path,
            f"format version {version!r} is not supported (this is {VEHICLE_FILE_VERSION})",
            key="format_version",
        )
    if not isinstance(record.get("description", ""), str):
        raise VehicleFileError(path, "must be text", key="description")
    for key in ("model", "parameters"):
        if key not in record:
            raise VehicleFileError(
                path,
                f"missing; a vehicle file names its model (one of "
                f"{_quoted(_MODELS)}) and gives its parameters",
                key=key,
            )
    model = record["model"]
    if not isinstance(model, str) or model not in _MODELS:
        raise VehicleFileError(
            path, f"unknown model {model!r}; one of {_quoted(_MODELS)}", key="model"
        )
    parameters = record["parameters"]
    if not isinstance(parameters, dict):
        raise VehicleFileError(path, 'must be an object {"name": value, ...}', key="parameters")
    return _decode(_MODELS[model], parameters, "", path)


def _decode(cls, data: dict, prefix: str, path):
    spec = _SPECS[cls]
    where = prefix.rstrip(".") or None
    unknown = [key for key in data if key not in spec and not (prefix and key == "type")]
    if unknown:
        raise VehicleFileError(
            path,
            f"not a parameter of {cls.__name__}; its parameters are {', '.join(spec)}",
            key=prefix + unknown[0],
        )
    kwargs = {}
    for name, field in spec.items():
        key = prefix + name
        if name not in data or (data[name] is None and field.shape == "corner modules"):
            if field.optional:
                continue
            raise VehicleFileError(
                path, f"missing; {cls.__name__} needs {name} ({_described(field)})", key=key
            )
        raw = data[name]
        if field.shape == "module":
            kwargs[name] = _decode_module(raw, field, key, path)
        elif field.shape == "corner modules":
            kwargs[name] = _decode_corners(raw, field, key, path)
        else:
            kwargs[name] = _value(raw, field, key, path)
    try:
        module = cls(**kwargs)
    except ValueError as error:  # a check across fields, made by the module itself
        raise VehicleFileError(path, str(error), key=where) from None
    except eqx.EquinoxRuntimeError as error:  # its geometry does not assemble
        raise VehicleFileError(
            path, f"cannot be assembled at its static pose: {runtime_message(error)}", key=where
        ) from None
    if isinstance(module, _CORNER_MODULES):
        _check_assembles(module, where, path)
    return module


def _decode_module(raw, field: _Field, key: str, path):
    if not isinstance(raw, dict):
        raise VehicleFileError(
            path,
            f'must be an object {{"type": ..., ...}}: one of '
            f"{_names(field.types)} with its parameters",
            key=key,
        )
    if "type" not in raw:
        raise VehicleFileError(path, f"missing 'type': one of {_names(field.types)}", key=key)
    by_name = {cls.__name__: cls for cls in field.types}
    if not isinstance(raw["type"], str) or raw["type"] not in by_name:
        raise VehicleFileError(
            path,
            f"unknown module {raw['type']!r} here; one of {_names(field.types)}",
            key=f"{key}.type",
        )
    return _decode(by_name[raw["type"]], raw, key + ".", path)


def _decode_corners(raw, field: _Field, key: str, path):
    if not isinstance(raw, dict) or set(raw) != set(CORNERS):
        got = f"keys {_quoted(raw)}" if isinstance(raw, dict) else f"{type(raw).__name__}"
        raise VehicleFileError(
            path,
            f"must map each corner {_quoted(CORNERS)} to its suspension module, got {got}",
            key=key,
        )
    return tuple(_decode_module(raw[c], field, f"{key}.{c}", path) for c in CORNERS)


def _value(raw, field: _Field, key: str, path):
    if isinstance(raw, dict):
        unknown = [k for k in raw if k not in _ENTRY_KEYS]
        if unknown:
            raise VehicleFileError(
                path,
                f"unknown entry key {unknown[0]!r}; an entry holds {_quoted(_ENTRY_KEYS)}",
                key=key,
            )
        if "value" not in raw:
            raise VehicleFileError(path, "the entry has no 'value'", key=key)
        unit = raw.get("unit", field.unit)
        if unit != field.unit:
            raise VehicleFileError(
                path,
                f"unit {unit!r} is not the parameter's: values are in "
                f"SI units, here {field.unit!r}",
                key=key,
            )
        if not isinstance(raw.get("meaning", ""), str):
            raise VehicleFileError(path, "the entry's 'meaning' must be text", key=key)
        raw = raw["value"]
    if raw is None and field.optional:
        return None
    if field.shape == "scalar":
        return as_float(_checked(_number(raw, raw, key, path), raw, field, key, path))
    if field.shape == "corners":
        if _is_number(raw):  # the same at every corner
            return as_float(_checked(_number(raw, raw, key, path), raw, field, key, path))
        if not (isinstance(raw, list) and len(raw) == len(CORNERS)):
            raise VehicleFileError(
                path,
                f"must be a number or a list of 4 numbers, one per "
                f"corner {', '.join(CORNERS)}, got {_shown(raw)}",
                key=key,
            )
        values = [_number(x, raw, key, path) for x in raw]
        return as_float([_checked(v, raw, field, key, path, i) for i, v in enumerate(values)])
    size, wanted = _SHAPES[field.shape]
    if not (isinstance(raw, list) and len(raw) == size):
        raise VehicleFileError(path, f"must be {wanted}, got {_shown(raw)}", key=key)
    return as_float([_checked(_number(x, raw, key, path), raw, field, key, path) for x in raw])


def _is_number(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _number(x, raw, key: str, path) -> float:
    """`x`, one number of the value `raw` as read, as a finite float."""
    if not _is_number(x):
        wanted = "a number" if x is raw else "numbers only"
        raise VehicleFileError(path, f"must be {wanted}, got {_shown(raw)}", key=key)
    try:
        value = float(x)
    except OverflowError:
        raise VehicleFileError(
            path,
            f"must be finite, got an integer of {len(str(abs(x)))} digits, beyond the float range",
            key=key,
        ) from None
    if not math.isfinite(value):
        raise VehicleFileError(path, f"must be finite, got {_shown(raw)}", key=key)
    return value


def _checked(value: float, raw, field: _Field, key: str, path, corner: int | None = None):
    ok = {"positive": value > 0, "non-negative": value >= 0}.get(field.check, True)
    if not ok:
        at = "" if corner is None or not isinstance(raw, list) else f" at {CORNERS[corner]}"
        raise VehicleFileError(path, f"must be {field.check}{at}, got {_shown(raw)}", key=key)
    return value


def _check_assembles(module, key: str | None, path) -> None:
    """A corner module's spring-damper row at its static pose: the same solve the model makes,
    so that a geometry which cannot be built is reported now, by its key."""
    try:
        row = np.asarray(module.rate_row())
    except eqx.EquinoxRuntimeError as error:
        raise VehicleFileError(
            path, f"cannot be assembled at its static pose: {runtime_message(error)}", key=key
        ) from None
    if not np.all(np.isfinite(row)):
        raise VehicleFileError(
            path,
            "cannot be assembled at its static pose: its "
            "spring-damper row is not finite (a singular pose)",
            key=key,
        )


def runtime_message(error: BaseException) -> str:
    """The message of an `equinox.error_if` run-time error, without the traceback and the
    debugging advice equinox wraps around it."""
    match = re.search(r"EquinoxRuntimeError: (.+)", str(error))
    return match.group(1).strip() if match else "a run-time check failed"


def _shown(raw) -> str:
    if isinstance(raw, str):
        return repr(raw)
    if isinstance(raw, dict):
        return "an object"
    if raw is None:
        return "null"
    if isinstance(raw, bool):
        return "true" if raw else "false"
    if isinstance(raw, list):
        return "[" + ", ".join(_shown(x) for x in raw) + "]"
    return repr(raw)


def _described(field: _Field) -> str:
    return field.meaning + (f" [{field.unit}]" if field.unit else "")


def _names(types) -> str:
    return ", ".join(t.__name__ for t in types)


def _quoted(names) -> str:
    return ", ".join(repr(n) for n in names)


def _rebuilt(module):
    """The module tree rebuilt through its constructors, so that every converter and check
    runs again (after `eqx.tree_at`, which bypasses both). Modules a vehicle file does not know
    are kept as they are."""
    if isinstance(module, tuple | list):
        return type(module)(_rebuilt(m) for m in module)
    if type(module) not in _SPECS:
        return module
    return type(module)(**{name: _rebuilt(getattr(module, name)) for name in _SPECS[type(module)]})
