"""The package's layers: no module imports one of a layer above it or beside it (design and
identification both build on simulation and the parameter space, and not on each other)."""

import ast
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import bgjax

ROOT = Path(bgjax.__file__).resolve().parent

# Bottom to top. A unit is a subpackage (`_models`) or a top-level module (`_parameters`).
LAYERS = [
    {"_types", "_io", "_results", "_programs"},
    {"_kinematics"},
    {"_junction"},
    {"_models"},
    {"_parameters", "_roads"},
    {"_metrics"},
    {"_simulate"},
    {"_identify", "_design"},
    {"cli", "__init__"},
    {"__main__"},  # `python -m bgjax`: the command line
]
RANK = {unit: i for i, layer in enumerate(LAYERS) for unit in layer}


def _unit(path: Path) -> str:
    return path.relative_to(ROOT).parts[0].removesuffix(".py")


def _imported_units(path: Path):
    """`(line, unit)` of each import of another unit of the package (relative or absolute)."""
    depth = len(path.relative_to(ROOT).parts) - 1  # folders between bgjax/ and the file
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level == 0:
                parts = (node.module or "").split(".")
                if parts[0] == "bgjax" and len(parts) > 1:
                    yield node.lineno, parts[1]
            elif node.level > depth and node.module:
                yield node.lineno, node.module.split(".")[0]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] == "bgjax" and len(parts) > 1:
                    yield node.lineno, parts[1]


def test_every_unit_has_a_layer():
    units = {_unit(p) for p in ROOT.rglob("*.py")}
    assert units - {"data"} <= set(RANK), sorted(units - set(RANK))


def test_no_module_imports_a_layer_above_or_beside_it():
    wrong = []
    for path in sorted(ROOT.rglob("*.py")):
        unit = _unit(path)
        for line, target in _imported_units(path):
            if target != unit and RANK[target] >= RANK[unit]:
                wrong.append(f"{path.relative_to(ROOT)}:{line} imports {target}")
    assert not wrong, wrong


def test_each_name_is_imported_on_first_use():
    """`import bgjax` imports no layer; the kinematics pull in neither the ride models, the
    optimisers of the design nor diffrax; a name the package lacks is an AttributeError."""
    script = textwrap.dedent(
        """
        import sys
        import bgjax
        loaded = lambda: {m for m in ("jax", "diffrax", "optax", "bgjax._models",
                                      "bgjax._design", "bgjax._kinematics") if m in sys.modules}
        print(sorted(loaded()))
        bgjax.SwingAxle
        print(sorted(loaded()))
        try:
            bgjax.swing_axel
        except AttributeError as error:
            print(error)
        """
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120, check=True)  # fmt: skip
    first, after, error = done.stdout.splitlines()
    assert first == "[]"
    assert after == "['bgjax._kinematics', 'jax']"
    assert error == "module 'bgjax' has no attribute 'swing_axel'"
    namespace = {}
    exec("from bgjax import *", namespace)
    assert {"simulate", "fit", "SwingAxle", "RESULTS"} <= set(namespace)


def test_the_exact_path_and_the_fit_of_a_linear_model_do_not_import_diffrax():
    """diffrax is imported where it integrates (the nonlinear-geometry half car,
    `method="diffrax"`), not by the exact simulation, the sweep, the design or the fit's
    options for a linear model."""
    script = textwrap.dedent(
        """
        import sys
        import jax
        jax.config.update("jax_enable_x64", True)
        import numpy as np
        import bgjax
        car = bgjax.QuarterCar(m_s=300.0, m_u=40.0, k_s=2e4, b_s=1500.0, k_t=2e5, b_t=0.0)
        road = bgjax.wheel_inputs(bgjax.RoadProfile(0.0, 0.1, np.linspace(0.0, 0.01, 101)),
                                  10.0, layout="quarter_car")
        bgjax.simulate(car, road).outputs.block_until_ready()
        bgjax.fit, bgjax.sweep, bgjax.write_fit_report, bgjax.load_ride_data, bgjax.design
        from bgjax._identify._residuals import forward_mode_adjoint
        forward_mode_adjoint(car, {})  # the fit's options for a linear model
        print("diffrax" in sys.modules)
        bgjax.simulate(car, road, method="diffrax").outputs.block_until_ready()
        print("diffrax" in sys.modules)
        """
    )
    env = dict(os.environ, BGJAX_CACHE_DIR="off")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300, check=True, env=env)  # fmt: skip
    assert done.stdout.split() == ["False", "True"], done.stderr
