"""Helpers shared by the scripts in `experiments/`: output folders, safe writes, the CLI.

Not a script: it has no `main`, and its name starts with `_`, so the experiment tests' discovery
(every `experiments/<name>.py` not starting with `_` that defines `main`) skips it.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import io
import math
import os
import tempfile
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

__all__ = [
    "check_finite",
    "median_time",
    "pass_fail",
    "timed",
    "default_out_dir",
    "figure_png",
    "jit_if_quick",
    "quick_compilation",
    "refuse_existing",
    "relative_error",
    "run_cli",
    "write_atomic",
    "write_outputs",
]

#: The message of `refuse_existing`; `{path}` is the existing path.
EXISTS_MESSAGE = "{path} exists; pass force=True (--force) to replace it"


def default_out_dir(name: str, quick: bool) -> Path:
    """A new timestamped folder `out/<name>/<UTC time>[-quick][-i]`, relative to the cwd.

    The folder is not created. A suffix `-1`, `-2`, ... is added while the name is taken, so a
    folder is never reused, even within the same second.
    """
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    base = Path("out") / name / (stamp + ("-quick" if quick else ""))
    out, i = base, 1
    while out.exists():
        out, i = Path(f"{base}-{i}"), i + 1
    return out


def refuse_existing(paths: Iterable[Path], force: bool, message: str = EXISTS_MESSAGE) -> None:
    """Raise `FileExistsError(message.format(path=path))` for the first of `paths` that exists.

    Does nothing when `force`. Called before the work starts, so that a run is never spent on
    results that could not be written.
    """
    if force:
        return
    for path in paths:
        if path.exists():
            raise FileExistsError(message.format(path=path))


def write_atomic(path: Path, data: bytes | str) -> None:
    """Write `data` to `path` through a temporary file in the same folder and `os.replace`.

    Bytes are written as they are, a string in text mode. Readers see the old file or the new
    one, never a partial write; on any error the temporary file is removed.
    """
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb" if isinstance(data, bytes) else "w") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_outputs(paths: Sequence[Path], datas: Iterable[bytes | str], *,
                  force: bool = True) -> list[str]:  # fmt: skip
    """Write `datas[i]` to `paths[i]` with `write_atomic`, creating their folders.

    With `force=False` each path is checked with `refuse_existing` again just before it is
    written (a file may have appeared while the results were computed).

    **Returns:** the paths written, as strings (the `"files"` entry of a script's results).
    """
    for path, data in zip(paths, datas, strict=True):
        path.parent.mkdir(parents=True, exist_ok=True)
        refuse_existing([path], force)
        write_atomic(path, data)
    return [str(p) for p in paths]


def figure_png(fig, dpi: int = 110) -> bytes:
    """The matplotlib figure `fig` as PNG bytes; the figure is closed."""
    import matplotlib.pyplot as plt

    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=dpi)
    plt.close(fig)
    return png.getvalue()


@contextlib.contextmanager
def quick_compilation(quick: bool):
    """While `quick`, compile with most of XLA's optimisations off; otherwise do nothing.

    A quick run exists to prove that a script runs and writes well-formed results, and its
    time goes almost entirely into compiling (the programs themselves run for milliseconds):
    `jax_disable_most_optimizations` (XLA's backend optimisation level 0, no expensive LLVM
    passes) cuts the big compilations by about 40 %, and by about a fifth on top of the test
    suite's own `--xla_backend_optimization_level=0` (tests/conftest.py); the compiled
    programs may run slower, and their floating-point results can differ in the last bits.
    The timings a quick run reports are not representative anyway. The flag is restored on
    exit; what was compiled meanwhile stays in JAX's in-memory caches (a later call of the
    same function with the same shapes in the same process reuses it). A full run
    (`quick=False`) compiles with the defaults.
    """
    if not quick:
        yield
        return
    import jax

    before = jax.config.read("jax_disable_most_optimizations")
    jax.config.update("jax_disable_most_optimizations", True)
    try:
        yield
    finally:
        jax.config.update("jax_disable_most_optimizations", before)


def jit_if_quick(quick: bool, fn: Callable) -> Callable:
    """`jax.jit(fn)` while `quick`, else `fn` itself (for setup code such as road synthesis).

    Run eagerly, JAX compiles every operation on its first use, one by one, which in a quick
    run costs more than compiling `fn` once; a full run keeps the eager code as it is.
    """
    if not quick:
        return fn
    import jax

    return jax.jit(fn)


def timed(fn: Callable[[], object]) -> float:
    """Wall time of one call of `fn`, until its (JAX) results are ready."""
    import time

    import jax

    start = time.perf_counter()
    jax.block_until_ready(fn())
    return time.perf_counter() - start


def median_time(fn: Callable[[], object], repeats: int) -> tuple[float, list[float]]:
    """Median wall time of `repeats` calls of an already warmed-up `fn` (each until its
    results are ready), and all the times. For a speed-up, `paired_speedup` is the measure:
    medians taken one after the other see different machine loads."""
    import statistics

    times = [timed(fn) for _ in range(max(1, repeats))]
    return statistics.median(times), times


def relative_error(x, reference) -> float:
    """`max |x − x_ref| / max |x_ref|` per state (the last axis; over time and batch), the
    worst state; a state that is zero throughout the reference counts absolutely."""
    import numpy as np

    reference = np.asarray(reference)
    x = np.asarray(x).reshape(-1, reference.shape[-1])
    reference = reference.reshape(-1, reference.shape[-1])
    scale = np.max(np.abs(reference), axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    return float(np.max(np.max(np.abs(x - reference), axis=0) / scale))


def pass_fail(ok: bool) -> str:
    """A target's verdict as the reports print it."""
    return "PASS" if ok else "FAIL"


def paired_speedup(fast: Callable[[], object], slow: Callable[[], object], pairs: int, *,
                   inner: int | None = None, warmup: int = 1) -> dict:  # fmt: skip
    """The speed-up of `fast` over `slow` from alternating blocks of steady-state calls.

    Each of `pairs` rounds runs one block per side, in alternating order: `warmup` untimed
    calls, then timed ones (one call of `slow`; `inner` back-to-back calls of `fast`, by
    default as many as last about as long as one slow call, at least five, so that both
    blocks span comparable times). A block's time is the mean of its timed calls, so an
    interruption costs either side alike, and each side runs in a loop of its own, the way a
    user calls it (a fast call right after a slow one runs slower than in its own loop: caches,
    idle threads). A round's ratio is slow over fast and the speed-up is the median over
    rounds. Both blocks of a round see the same machine load, so a load that drifts during
    the run moves both, where medians taken minutes apart would credit the drift to one side.
    Both callables must already be compiled and block until done.

    **Returns:** `speedup`, `ratio_min`, `ratio_max`, `fast_s` and `slow_s` (medians over
    rounds of the block times), `ratio_of_medians` (`slow_s / fast_s`, a cross-check),
    `pairs`, `inner` and `warmup`.
    """
    import statistics
    import time

    def block(fn, n):
        for _ in range(warmup):
            fn()
        t = time.perf_counter()
        for _ in range(n):
            fn()
        return (time.perf_counter() - t) / n

    if inner is None:  # from one timing of each side
        inner = min(max(5, round(block(slow, 1) / block(fast, 1))), 1000)
    n_fast = max(1, int(inner))
    ratios, fast_times, slow_times = [], [], []
    for i in range(max(1, pairs)):
        if i % 2 == 0:
            slow_times.append(block(slow, 1))
            fast_times.append(block(fast, n_fast))
        else:
            fast_times.append(block(fast, n_fast))
            slow_times.append(block(slow, 1))
        ratios.append(slow_times[-1] / fast_times[-1])
    fast_s, slow_s = statistics.median(fast_times), statistics.median(slow_times)
    return {
        "speedup": statistics.median(ratios),
        "ratio_min": min(ratios),
        "ratio_max": max(ratios),
        "fast_s": fast_s,
        "slow_s": slow_s,
        "ratio_of_medians": slow_s / fast_s,
        "pairs": len(ratios),
        "inner": n_fast,
        "warmup": warmup,
    }


def check_finite(tree, where: str = "results", label: str = "") -> None:
    """Raise `ValueError(f"{label}{where} is not finite (...)")` at a non-finite float.

    `tree` is nested dicts, lists and tuples; `where` names its root in the message (entries
    are appended as `.key` and `[i]`).
    """
    if isinstance(tree, dict):
        for k, v in tree.items():
            check_finite(v, f"{where}.{k}", label)
    elif isinstance(tree, list | tuple):
        for i, v in enumerate(tree):
            check_finite(v, f"{where}[{i}]", label)
    elif isinstance(tree, float) and not math.isfinite(tree):
        raise ValueError(f"{label}{where} is not finite ({tree})")


def run_cli(main: Callable[..., object], name: str | None, doc: str, *,
            quick_help: str | None = None, out_help: str | None = None,
            force_help: str | None = None, print_result: bool = False,
            argv: list[str] | None = None) -> int:  # fmt: skip
    """Parse `--quick`, `--out DIR`, `--force` and call `main(quick=, out_dir=, force=)`.

    - `name`: the script's module name: the parser's prog is `python -m experiments.<name>`,
      and `--out` / `--force` get default help texts (`out_help`, `force_help` replace them).
      `None` keeps argparse's default prog and leaves the options without a default help.
    - `doc`: the script's docstring; its first line is the parser's description.
    - `quick_help`: the help text of `--quick`.
    - `print_result`: print what `main` returns.
    - `argv`: the arguments (default: `sys.argv[1:]`).

    **Returns:** 0, the exit status.
    """
    if name is None:
        parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    else:
        parser = argparse.ArgumentParser(prog=f"python -m experiments.{name}",
                                         description=doc.splitlines()[0])  # fmt: skip
        out_help = out_help or f"output folder (default: out/{name}/...)"
        force_help = force_help or "replace existing result files"
    parser.add_argument("--quick", action="store_true", help=quick_help)
    parser.add_argument("--out", default=None, help=out_help)
    parser.add_argument("--force", action="store_true", help=force_help)
    args = parser.parse_args(argv)
    result = main(quick=args.quick, out_dir=args.out, force=args.force)
    if print_result:
        print(result)
    return 0
