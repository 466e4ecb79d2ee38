"""Strict numerics for the whole suite: float64 and no silent rank promotion.

The suite compiles far more than it runs (hundreds of small programs, each run a few times),
so XLA's CPU backend is asked not to optimise the generated code: compiles take about a third
less time, results are the same to rounding. It must be set before JAX starts its backend;
child processes (the notebook kernels, the sharded sweep) inherit it. A user's own XLA_FLAGS
are kept.
"""

import os

_FAST_COMPILE = "--xla_backend_optimization_level=0"
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {_FAST_COMPILE}".strip()

import jax  # noqa: E402 (after the backend flags)

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")


# A test whose worker crashed runs once more alone (tests/_crash_rerun.py).
from _crash_rerun import (  # noqa: E402, F401 (hooks: pytest finds them by name)
    pytest_collectreport,
    pytest_runtest_logreport,
    pytest_sessionfinish,
    pytest_terminal_summary,
)
