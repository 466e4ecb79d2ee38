"""Traced programs kept between processes: a second run of the command line traces nothing.

JAX's persistent compilation cache keeps compiled code, but every new process still traces
and lowers each program in Python before it can look the code up, and for bgjax's models
that tracing costs more than the lookup. `stored_jit` is `eqx.filter_jit` that, once a
program store is enabled (`enable_program_store`, which the command line calls), keeps each
program it traces as a serialised `jax.export.Exported` (StableHLO) beside the compilation
cache, keyed by everything the trace depended on:

- the function (module and qualified name) and the source of the whole bgjax package, with
  the versions of JAX and of the libraries traced through, and JAX's precision setting;
- the arguments' structure and every non-array part of them (pickled: static fields, option
  values), and each array's shape, dtype and weak type.

A later process with the same key loads the program and calls it: no tracing. On the CPU the
compiled executable is kept beside it (keyed as well by the processor's instruction set and
the XLA flags), so a later process neither lowers nor compiles it; where that executable
cannot be kept or loaded, the program is lowered again and its compiled code comes from the
compilation cache. Anything that cannot be stored (an
argument that does not pickle, a program holding a host callback, a function with a
closure, a call under a transformation) runs through `eqx.filter_jit` as before. Off by
default: a library user's process stores nothing.
"""

import contextlib
import functools
import hashlib
import io
import os
import pickle
import sys
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path

import equinox as eqx
import jax
import numpy as np

_store: Path | None = None
_fingerprint: str | None = None


def enable_program_store(folder: str | os.PathLike | None) -> None:
    """Keep traced programs in `folder` (created when first written); `None` turns it off."""
    global _store
    _store = None if folder is None else Path(folder)


def program_store() -> Path | None:
    """The folder programs are kept in, or `None` (the default)."""
    return _store


# JAX settings that change what a trace produces.
_TRACE_SETTINGS = (
    "jax_enable_x64",
    "jax_default_matmul_precision",
    "jax_numpy_dtype_promotion",
    "jax_numpy_rank_promotion",
    "jax_default_prng_impl",
    "jax_threefry_partitionable",
)


def _environment_fingerprint() -> str:
    """What every stored program depends on beyond its own arguments: bgjax's source (any
    edit invalidates every program), the libraries' versions, the precision and the
    equinox error mode."""
    global _fingerprint
    if _fingerprint is None:
        digest = hashlib.sha256()
        root = Path(__file__).resolve().parent
        for path in sorted(root.rglob("*.py")):
            digest.update(str(path.relative_to(root)).encode())
            digest.update(path.read_bytes())
        versions = []
        for name in ("jax", "jaxlib", "equinox", "lineax", "optimistix", "diffrax", "optax"):
            module = sys.modules.get(name)
            versions.append(f"{name}={getattr(module, '__version__', None)}")
        import equinox._errors as errors

        versions.append(f"EQX_ON_ERROR={getattr(errors, 'EQX_ON_ERROR', None)}")
        digest.update(";".join(versions).encode())
        _fingerprint = digest.hexdigest()
    # Read at each call: a process may change these settings after its first program.
    settings = [getattr(jax.config, name, None) for name in _TRACE_SETTINGS]
    return f"{_fingerprint}-{settings}-{jax.default_backend()}"


def _skeleton(tree):
    """`tree` with each array replaced by its shape, dtype and weak type."""

    def leaf(x):
        if isinstance(x, jax.core.Tracer):
            aval = x.aval
            return jax.ShapeDtypeStruct(aval.shape, aval.dtype, weak_type=aval.weak_type)
        if eqx.is_array(x):
            weak = bool(getattr(x, "weak_type", False))
            return jax.ShapeDtypeStruct(np.shape(x), x.dtype, weak_type=weak)
        return x

    return jax.tree.map(leaf, tree)


def _key_bytes(tree) -> bytes:
    """`tree` pickled without the memo: equal values give equal bytes whatever their
    identity (with the memo, a dtype or a string shared by two leaves in one process and
    held twice in another would give another key, and the program would be traced again)."""
    buffer = io.BytesIO()
    pickler = pickle.Pickler(buffer, protocol=5)
    pickler.fast = True  # raises on a cyclic structure, which no key can name either
    pickler.dump(tree)
    return buffer.getvalue()


def _fill(skeleton, arrays):
    """Put `arrays`, in order, where `skeleton` holds shapes."""
    leaves, structure = jax.tree.flatten(skeleton)
    arrays = iter(arrays)
    filled = [next(arrays) if isinstance(x, jax.ShapeDtypeStruct) else x for x in leaves]
    return jax.tree.unflatten(structure, filled)


class _Program:
    """A stored program, loaded: called with the arguments' arrays, returns the output.
    `call` is the compiled executable, or the exported program (compiled at its first call)."""

    def __init__(self, call, out_skeleton, exported: bytes | None = None):
        self._call = call
        self._out_skeleton = out_skeleton
        self._exported = exported  # with an executable: lowered again for other placements

    def __call__(self, arrays):
        try:
            out = self._call(*arrays)
        except (TypeError, ValueError, jax.errors.JaxRuntimeError):
            # An executable refuses arrays placed or typed otherwise than it was compiled
            # for (another device, say), or one kept by another version is incomplete; the
            # exported program lowers for them.
            if self._exported is None:
                raise
            self._call = jax.jit(jax.export.deserialize(self._exported).call)
            self._exported = None
            out = self._call(*arrays)
        return _fill(self._out_skeleton, out)


@functools.cache
def _machine_fingerprint() -> str:
    """What a compiled CPU executable depends on beyond its program: the processor's
    instruction set (XLA compiles for the host's features) and the XLA flags."""
    cpu = ""
    with contextlib.suppress(OSError):
        with open("/proc/cpuinfo") as f:
            info = f.read()
        cpu = "".join(line for line in info.splitlines()
                      if line.startswith(("model name", "flags")))[:4096]  # fmt: skip
    import platform

    return hashlib.sha256(
        f"{platform.machine()};{platform.processor()};{cpu};{os.environ.get('XLA_FLAGS')}".encode()
    ).hexdigest()


@functools.cache
def _executables_supported() -> bool:
    """Compiled executables are kept on the CPU only, and only where the LAPACK kernels they
    may call can be registered before one is loaded (JAX registers them while lowering,
    which a loaded executable skips; calling an unregistered kernel crashes the process)."""
    if jax.default_backend() != "cpu":
        return False
    try:
        from jax._src.lax.linalg import initialize_lapack
        from jax.experimental import serialize_executable  # noqa: F401
    except ImportError:
        return False
    initialize_lapack()
    return True


@contextlib.contextmanager
def _without_compilation_cache():
    """Compile afresh: an executable that JAX loaded from its persistent compilation cache
    serialises without its kernels (XLA:CPU in jaxlib 0.10 then fails at the first call
    with "Function ... not found"), so a kept executable is never one read from that cache."""
    from jax.experimental.compilation_cache import compilation_cache

    before = jax.config.jax_enable_compilation_cache
    jax.config.update("jax_enable_compilation_cache", False)
    compilation_cache.reset_cache()  # JAX decides once per process whether to use it
    try:
        yield
    finally:
        jax.config.update("jax_enable_compilation_cache", before)
        compilation_cache.reset_cache()  # the next compilation decides again, with it on


def _serialized_executable(compiled):
    """`compiled` as bytes with its trees, or `None` where it cannot be kept."""
    from jax.experimental import serialize_executable

    try:
        return serialize_executable.serialize(compiled)
    except Exception:  # constants held as arguments, a backend without serialisation
        return None


def _loaded_executable(stored: dict):
    from jax.experimental import serialize_executable

    payload, in_tree, out_tree = stored["executable"]
    return serialize_executable.deserialize_and_load(payload, in_tree, out_tree)


class _StoredJit:
    def __init__(self, fn: Callable):
        if getattr(fn, "__closure__", None):
            raise TypeError(
                f"stored_jit: {fn.__qualname__} has a closure, whose values no key could name"
            )
        self._fn = fn
        self._jit = eqx.filter_jit(fn)
        self._name = f"{fn.__module__}.{fn.__qualname__}"
        self._loaded: dict[str, _Program | None] = {}
        functools.update_wrapper(self, fn)

    def __get__(self, instance, owner):
        # As a method: bind the instance as the first argument (it is then part of the key).
        return self if instance is None else functools.partial(self, instance)

    def __call__(self, *args, **kwargs):
        if _store is None:
            return self._jit(*args, **kwargs)
        arrays = [x for x in jax.tree.leaves((args, kwargs)) if eqx.is_array(x)]
        if any(isinstance(x, jax.core.Tracer) for x in arrays):
            return self._jit(*args, **kwargs)  # inside another trace: part of that program
        try:
            skeleton = _key_bytes(_skeleton((args, kwargs)))
        except Exception:  # an argument that does not pickle: no key can name it
            return self._jit(*args, **kwargs)
        key = hashlib.sha256(
            self._name.encode() + _environment_fingerprint().encode() + skeleton
        ).hexdigest()
        if key not in self._loaded:
            self._loaded[key] = self._load(key)
            if self._loaded[key] is None and not self._path(key, ".none").exists():
                self._loaded[key] = self._export(key, args, kwargs)
        program = self._loaded[key]
        if program is None:
            return self._jit(*args, **kwargs)
        return program(arrays)

    def _path(self, key: str, suffix: str = ".bin") -> Path:
        return _store / "programs" / f"{self._fn.__name__}-{key[:32]}{suffix}"

    def _load(self, key: str) -> _Program | None:
        path = self._path(key)
        try:
            with open(path, "rb") as f:
                stored = pickle.load(f)
            if stored["key"] != key:
                return None
        except Exception:  # absent, damaged or foreign: trace again (and replace it)
            return None
        if stored.get("machine") == _machine_fingerprint() and _executables_supported():
            try:
                return _Program(_loaded_executable(stored), stored["out_skeleton"],
                                stored["exported"])  # fmt: skip
            except Exception:  # lower the program again, as without an executable
                pass
        try:
            exported = jax.export.deserialize(stored["exported"])
        except Exception:
            return None
        return _Program(jax.jit(exported.call), stored["out_skeleton"])

    def _export(self, key: str, args, kwargs) -> _Program | None:
        dynamic, static = eqx.partition((args, kwargs), eqx.is_array)
        leaves, structure = jax.tree.flatten(dynamic)
        out_skeleton = []

        def flat(*arrays):
            a, k = eqx.combine(jax.tree.unflatten(structure, arrays), static)
            out = self._fn(*a, **k)
            out_skeleton.append(_skeleton(out))
            return [x for x in jax.tree.leaves(out) if eqx.is_array(x)]

        try:
            specs = _skeleton(leaves)
            # A stored program is loaded by the same JAX and jaxlib only (both are in the
            # key), so the cross-version guarantee JAX asks of custom calls (the LAPACK
            # kernels of a QR solve, say) is not needed.
            checks = [jax.export.DisabledSafetyCheck.custom_call("ALL")]
            serialized = jax.export.export(jax.jit(flat), disabled_checks=checks)(*specs)
            serialized = serialized.serialize()
            # Called as a later process will call it (its outputs' weak types are those the
            # serialised form keeps): the first run and the next give the same types.
            exported = jax.export.deserialize(serialized)
            stored = {"key": key, "exported": serialized, "out_skeleton": out_skeleton[0]}
            call = jax.jit(exported.call)
            if _executables_supported():
                # Compiled here once, for this process's calls and for the next process.
                with _without_compilation_cache():
                    call = call.lower(*specs).compile()
                executable = _serialized_executable(call)
                if executable is not None:
                    stored.update(executable=executable, machine=_machine_fingerprint())
            data = pickle.dumps(stored, protocol=5)
        except Exception:  # a host callback, an unserialisable output: not stored
            # ... and not tried again by later processes (a failed export costs a trace).
            with contextlib.suppress(OSError):
                _write(self._path(key, ".none"), b"")
            return None
        path = self._path(key)
        try:
            _write(path, data)
        except OSError as error:  # a store that cannot be written costs speed, not results
            warnings.warn(f"could not store a traced program in {path.parent}: {error}",
                          stacklevel=3)  # fmt: skip
        return _Program(call, out_skeleton[0], serialized if "executable" in stored else None)


_shapes: dict[bytes, object] = {}


def stored_eval_shape(fn: Callable, *args):
    """`eqx.filter_eval_shape(fn, *args)`, remembered: in this process by the arguments'
    skeleton (tracing a vehicle's model again only to read its static names costs as much as
    the first time), and in the program store when one is enabled."""
    if getattr(fn, "__closure__", None):
        raise TypeError(f"stored_eval_shape: {fn.__qualname__} has a closure")
    try:
        name = f"{fn.__module__}.{fn.__qualname__}"
        skeleton = _key_bytes((name, jax.config.jax_enable_x64, _skeleton(args)))
    except Exception:
        return eqx.filter_eval_shape(fn, *args)
    if skeleton in _shapes:
        return _shapes[skeleton]
    key = hashlib.sha256(_environment_fingerprint().encode() + skeleton).hexdigest()
    path = None if _store is None else _store / "programs" / f"{fn.__name__}-{key[:32]}.shape"
    out = None
    if path is not None:
        try:
            with open(path, "rb") as f:
                stored = pickle.load(f)
            out = stored["out"] if stored["key"] == key else None
        except Exception:  # absent, damaged or foreign: evaluate again
            out = None
    if out is None:
        out = eqx.filter_eval_shape(fn, *args)
        if path is not None:
            try:
                _write(path, pickle.dumps({"key": key, "out": out}, protocol=5))
            except Exception:  # an output that does not pickle, a store not writable
                pass
    if len(_shapes) > 256:  # bounded: a long session of many structures
        _shapes.clear()
    _shapes[skeleton] = out
    return out


def _write(path: Path, data: bytes) -> None:
    """Write `data` to `path` in one rename (a reader never sees half a file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=path.parent, delete=False) as f:
        f.write(data)
    os.replace(f.name, path)


def stored_jit(fn: Callable) -> Callable:
    """`eqx.filter_jit(fn)`, whose traced programs are kept in the program store when one is
    enabled. `fn` must be a module-level function or method (no closure)."""
    return _StoredJit(fn)
