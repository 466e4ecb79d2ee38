"""The program store: traced programs kept between processes give the same results as
tracing them again, are keyed by everything the trace depended on, and anything that cannot
be stored runs as plain `eqx.filter_jit`."""

import os
import subprocess
import sys
import textwrap

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bgjax
from bgjax import _programs

jax.config.update("jax_enable_x64", True)

TRACES = []


@bgjax.stored_jit
def _scaled(x, factor, *, offset=None):
    TRACES.append(factor)
    out = x * factor
    return out if offset is None else out + offset


@bgjax.stored_jit
def _applied(x, fn):
    return fn(x)


class _Spring(eqx.Module):
    k: jax.Array
    name: str = eqx.field(static=True)

    @bgjax.stored_jit
    def force(self, x):
        TRACES.append(self.name)
        return {"force": -self.k * x, "name": self.name}


@pytest.fixture
def store(tmp_path):
    bgjax.enable_program_store(tmp_path)
    TRACES.clear()
    _scaled._loaded.clear()
    _Spring.force._loaded.clear()
    yield tmp_path / "programs"
    bgjax.enable_program_store(None)


def _programs_in(folder):
    return sorted(p.name for p in folder.glob("*.bin")) if folder.exists() else []


def _run_script(script: str, *args, env: dict) -> None:
    """`script` in a new Python process with `args` as its `sys.argv[1:]`; it must succeed."""
    done = subprocess.run([sys.executable, "-c", script, *map(str, args)], env=env,
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]


def test_off_by_default_nothing_is_written():
    assert bgjax.program_store() is None
    np.testing.assert_array_equal(_scaled(jnp.arange(3.0), 2.0), [0.0, 2.0, 4.0])


def test_a_stored_program_gives_the_traced_result_and_is_reused(store):
    x = jnp.linspace(0.0, 1.0, 5)
    out = _scaled(x, 3.0)
    np.testing.assert_array_equal(out, x * 3.0)
    assert len(_programs_in(store)) == 1
    assert TRACES == [3.0]
    _scaled(x + 1.0, 3.0)  # new values, same shapes: the same program
    assert TRACES == [3.0] and len(_programs_in(store)) == 1
    _scaled._loaded.clear()  # as a new process: loaded from the file, not traced
    np.testing.assert_array_equal(_scaled(x, 3.0), out)
    assert TRACES == [3.0]


def test_the_key_holds_static_values_shapes_dtypes_and_keywords(store):
    x = jnp.ones(4)
    _scaled(x, 2.0)
    _scaled(x, 5.0)  # another static value
    _scaled(jnp.ones(6), 2.0)  # another shape
    _scaled(jnp.ones(4, dtype=jnp.float32), 2.0)  # another dtype
    out = _scaled(x, 2.0, offset=jnp.ones(4))  # another argument structure
    np.testing.assert_array_equal(out, 3.0 * np.ones(4))
    assert len(_programs_in(store)) == 5
    assert TRACES == [2.0, 5.0, 2.0, 2.0, 2.0]


def test_a_method_keys_on_its_module_static_fields_included(store):
    a, b = _Spring(jnp.asarray(2.0), "front"), _Spring(jnp.asarray(3.0), "rear")
    fa, fb = a.force(jnp.asarray(0.5)), b.force(jnp.asarray(0.5))
    assert fa["name"] == "front" and fb["name"] == "rear"
    np.testing.assert_allclose([fa["force"], fb["force"]], [-1.0, -1.5], rtol=0, atol=0)
    assert len(_programs_in(store)) == 2


def test_under_a_transformation_the_call_is_part_of_the_outer_trace(store):
    grad = jax.grad(lambda x: jnp.sum(_scaled(x, 3.0) ** 2))(jnp.arange(3.0))
    np.testing.assert_allclose(grad, 18.0 * np.arange(3.0), rtol=1e-15)
    batched = jax.vmap(lambda x: _scaled(x, 2.0))(jnp.ones((4, 3)))
    np.testing.assert_array_equal(batched, 2.0 * np.ones((4, 3)))
    assert _programs_in(store) == []


def test_what_cannot_be_stored_runs_as_filter_jit(store):
    # An argument that does not pickle (a lambda as a static value): no key can name it.
    out = _applied(jnp.ones(2), lambda v: 2.0 * v)
    np.testing.assert_array_equal(out, [2.0, 2.0])
    assert _programs_in(store) == []

    # A program with a host callback: JAX cannot serialise it.
    @bgjax.stored_jit
    def printed(x):
        jax.debug.callback(lambda v: None, x)
        return x + 1.0

    np.testing.assert_array_equal(printed(jnp.zeros(2)), [1.0, 1.0])
    assert _programs_in(store) == []


def test_a_damaged_file_is_traced_again_and_replaced(store):
    x = jnp.arange(4.0)
    _scaled(x, 2.0)
    (path,) = store.glob("*.bin")
    path.write_bytes(b"not a program")
    _scaled._loaded.clear()
    np.testing.assert_array_equal(_scaled(x, 2.0), 2.0 * x)
    assert TRACES == [2.0, 2.0]
    _scaled._loaded.clear()
    np.testing.assert_array_equal(_scaled(x, 2.0), 2.0 * x)  # the replacement loads
    assert TRACES == [2.0, 2.0]


def test_a_function_with_a_closure_is_refused():
    factor = 2.0
    with pytest.raises(TypeError, match="closure"):
        bgjax.stored_jit(lambda x: x * factor)


def test_a_store_that_cannot_be_written_costs_speed_not_results(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    bgjax.enable_program_store(blocker)  # "programs" cannot be made below a file
    _scaled._loaded.clear()
    try:
        with pytest.warns(UserWarning, match="could not store"):
            out = _scaled(jnp.ones(3), 4.0)
    finally:
        bgjax.enable_program_store(None)
    np.testing.assert_array_equal(out, 4.0 * np.ones(3))


def test_a_new_process_loads_the_vehicle_programs_without_tracing(tmp_path):
    """Two processes compute a car's state space and a simulation; the second must load
    every program (exporting is made to fail there) and agree bit for bit. Run-time checks
    as the command line has them (equinox's host callbacks cannot be stored)."""
    script = textwrap.dedent(
        """
        import sys
        import jax
        jax.config.update("jax_enable_x64", True)
        import numpy as np
        import bgjax
        from bgjax import _programs

        bgjax.enable_program_store(sys.argv[1])
        if sys.argv[2] == "load":
            def refuse(*args):
                raise AssertionError("traced again")
            _programs._StoredJit._export = refuse
        car = bgjax.example_quarter_car()
        bump = bgjax.bump(0.05, 0.5, start=2.0, road_length=10.0, spacing=0.01)
        road = bgjax.wheel_inputs(bump, 10.0, layout="quarter_car")
        a = car.state_space()[0]
        y = bgjax.simulate(car, road).outputs
        np.save(sys.argv[3], np.concatenate([np.ravel(a), np.ravel(y)]))
        """
    )
    env = dict(os.environ, JAX_PLATFORMS="cpu", EQX_ON_ERROR="nan")
    for mode in ("export", "load"):
        _run_script(script, tmp_path, mode, tmp_path / f"{mode}.npy", env=env)
    assert _programs_in(tmp_path / "programs")
    np.testing.assert_array_equal(np.load(tmp_path / "export.npy"), np.load(tmp_path / "load.npy"))


# For a script run as a second process: every route by which a stored program could be
# traced, lowered or compiled again fails there.
_REFUSE_TO_COMPILE = textwrap.dedent(
    """
    def refuse_to_compile(programs):
        import jax

        def refuse(*args, **kwargs):
            raise AssertionError("traced, lowered or compiled again")

        programs._StoredJit._export = refuse
        jax.export.deserialize = refuse
        jax.stages.Lowered.compile = refuse
    """
)


def test_a_new_process_runs_the_kept_executable_of_a_program_with_lapack_kernels(tmp_path):
    """On the CPU the compiled executable is kept: a second process runs it without tracing,
    lowering or compiling (each is made to fail there), including the LAPACK kernels a
    linear solve, a QR solve and an eigenvalue problem call, and agrees bit for bit."""
    script = _REFUSE_TO_COMPILE + textwrap.dedent(
        """
        import sys
        import jax
        jax.config.update("jax_enable_x64", True)
        import jax.numpy as jnp
        import lineax as lx
        import numpy as np
        import bgjax
        from bgjax import _programs

        @bgjax.stored_jit
        def kernels(a, b):
            qr = lx.linear_solve(lx.MatrixLinearOperator(a[:, :3]), b, lx.QR()).value
            return jnp.linalg.solve(a, b), qr, jnp.sort(jnp.linalg.eigvals(a).real)

        bgjax.enable_program_store(sys.argv[1])
        if sys.argv[2] == "load":
            refuse_to_compile(_programs)
        rng = np.random.default_rng(0)
        a = jnp.asarray(rng.normal(size=(5, 5)) + 5.0 * np.eye(5))
        out = kernels(a, jnp.arange(5.0))
        np.save(sys.argv[3], np.concatenate([np.ravel(x) for x in out]))
        """
    )
    # Run-time checks as the command line has them (equinox's host callbacks cannot be kept).
    env = dict(os.environ, JAX_PLATFORMS="cpu", EQX_ON_ERROR="nan")
    for mode in ("export", "load"):
        _run_script(script, tmp_path, mode, tmp_path / f"{mode}.npy", env=env)
        assert len(_programs_in(tmp_path / "programs")) == 1
    np.testing.assert_array_equal(np.load(tmp_path / "export.npy"), np.load(tmp_path / "load.npy"))


def test_an_executable_kept_after_a_compilation_cache_hit_runs(tmp_path):
    """A program kept again (here: under another key, as after an edit to bgjax) whose compiled
    code the compilation cache already holds: the executable kept is a fresh compilation, and
    a later process runs it without lowering or compiling."""
    script = _REFUSE_TO_COMPILE + textwrap.dedent(
        """
        import sys
        import jax
        jax.config.update("jax_enable_x64", True)
        jax.config.update("jax_compilation_cache_dir", sys.argv[1] + "/jax")
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
        import jax.numpy as jnp
        import numpy as np
        import bgjax
        from bgjax import _programs

        @bgjax.stored_jit
        def fused(x):
            return jnp.concatenate([jnp.log(x), jnp.exp(x)]) * 2.0

        bgjax.enable_program_store(sys.argv[1])
        _programs._environment_fingerprint()
        _programs._fingerprint = sys.argv[2]  # as bgjax's source would
        if sys.argv[3] == "load":
            refuse_to_compile(_programs)
        np.save(sys.argv[4], fused(jnp.linspace(1.0, 2.0, 5)))
        """
    )
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    for version, mode in [("a", "export"), ("b", "export"), ("b", "load")]:
        _run_script(script, tmp_path, version, mode, tmp_path / f"{version}{mode}.npy", env=env)
    assert len(_programs_in(tmp_path / "programs")) == 2
    expected = np.load(tmp_path / "aexport.npy")
    np.testing.assert_array_equal(np.load(tmp_path / "bload.npy"), expected)


def test_an_executable_kept_for_another_machine_is_not_loaded(store, monkeypatch):
    x = jnp.arange(3.0)
    _scaled(x, 6.0)
    _scaled._loaded.clear()
    monkeypatch.setattr(_programs, "_machine_fingerprint", lambda: "another processor")
    monkeypatch.setattr(_programs, "_loaded_executable", pytest.fail)
    np.testing.assert_array_equal(_scaled(x, 6.0), 6.0 * x)  # lowered from the program
    assert TRACES == [6.0]


def test_equal_arguments_give_one_key_whatever_their_identity():
    name = "".join(["front", "_left"])
    shared = (name, name, np.dtype("float64"), np.dtype("float64"))
    separate = (name, "".join(["front", "_left"]), np.dtype("float64"), np.dtype("<f8"))
    assert _programs._key_bytes(shared) == _programs._key_bytes(separate)


def test_the_key_changes_with_the_package_source(monkeypatch):
    before = _programs._environment_fingerprint()
    monkeypatch.setattr(_programs, "_fingerprint", None)
    monkeypatch.setattr(_programs.Path, "read_bytes", lambda self: b"edited")
    assert _programs._environment_fingerprint() != before


def test_the_key_changes_with_the_settings_a_trace_depends_on():
    before = _programs._environment_fingerprint()
    jax.config.update("jax_default_matmul_precision", "highest")
    try:
        assert _programs._environment_fingerprint() != before
    finally:
        jax.config.update("jax_default_matmul_precision", None)
    assert _programs._environment_fingerprint() == before
