"""A griffe extension: the constructor signature of every `equinox.Module` in bgjax.

An `eqx.Module` is a dataclass made by a metaclass, and a `typing.NamedTuple` gets its
constructor from a metaclass too; griffe's static analysis sees neither, so a model's
reference entry would show `FullCar()` with no arguments. This extension imports each class
of the package, and where the class is a dataclass or a named tuple without an `__init__` of
its own in the source, gives it the constructor that Python actually calls: the parameters
of `inspect.signature` (names, order, kinds and defaults), with each field's annotation as
written in the source (`Float[Array, "n"]`, not its evaluated form).
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
from typing import Any

import griffe

_KINDS = {
    inspect.Parameter.POSITIONAL_ONLY: griffe.ParameterKind.positional_only,
    inspect.Parameter.POSITIONAL_OR_KEYWORD: griffe.ParameterKind.positional_or_keyword,
    inspect.Parameter.VAR_POSITIONAL: griffe.ParameterKind.var_positional,
    inspect.Parameter.KEYWORD_ONLY: griffe.ParameterKind.keyword_only,
    inspect.Parameter.VAR_KEYWORD: griffe.ParameterKind.var_keyword,
}


def _classes(obj: griffe.Module | griffe.Class):
    for member in obj.members.values():
        if member.is_alias:
            continue
        if member.is_class:
            yield member
            yield from _classes(member)
        elif member.is_module:
            yield from _classes(member)


def _runtime(cls: griffe.Class) -> Any:
    module = cls.module
    value: Any = importlib.import_module(module.path)
    for part in cls.path[len(module.path) + 1 :].split("."):
        value = getattr(value, part)
    return value


def _annotation(cls: griffe.Class, name: str):
    try:
        member = cls.all_members.get(name)
    except Exception:  # an unresolvable base: no inherited annotation
        member = cls.members.get(name)
    if member is not None and not member.is_alias and member.is_attribute:
        return member.annotation
    return None


class EquinoxModules(griffe.Extension):
    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        for cls in _classes(pkg):
            if "__init__" in cls.members:
                continue
            try:
                runtime = _runtime(cls)
            except (ImportError, AttributeError):
                continue
            if not inspect.isclass(runtime):
                continue
            named_tuple = issubclass(runtime, tuple) and hasattr(runtime, "_fields")
            if not (dataclasses.is_dataclass(runtime) or named_tuple):
                continue
            signature = inspect.signature(runtime)
            parameters = [
                griffe.Parameter(
                    "self", annotation=None, kind=griffe.ParameterKind.positional_or_keyword
                )
            ]
            for parameter in signature.parameters.values():
                default = None
                if parameter.default is not inspect.Parameter.empty:
                    default = repr(parameter.default)
                parameters.append(
                    griffe.Parameter(
                        parameter.name,
                        annotation=_annotation(cls, parameter.name),
                        kind=_KINDS[parameter.kind],
                        default=default,
                    )
                )
            init = griffe.Function(
                "__init__",
                lineno=0,
                endlineno=0,
                parent=cls,
                parameters=griffe.Parameters(*parameters),
                returns="None",
            )
            cls.set_member("__init__", init)
