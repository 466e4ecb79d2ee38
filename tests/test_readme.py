"""The tour of the documentation's getting-started page (`docs/index.md`) runs as printed, and
every Python example of the README is a part of it (so it runs too, once)."""

import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _python_blocks(path):
    return re.findall(r"```python\n(.*?)```", path.read_text(encoding="utf-8"), flags=re.S)


def test_readme_examples_are_part_of_the_tour():
    tour = "\n".join(_python_blocks(ROOT / "docs" / "index.md"))
    for block in _python_blocks(ROOT / "README.md"):
        assert block in tour, f"a README example that the tour lacks:\n{block}"


def test_the_tour_runs():
    blocks = _python_blocks(ROOT / "docs" / "index.md")
    assert blocks, "the getting-started page has no python example"
    namespace: dict = {}
    exec(compile("\n".join(blocks), "docs/index.md", "exec"), namespace)
    assert np.isfinite(float(namespace["comfort"])) and float(namespace["comfort"]) > 0
    assert bool(namespace["ride"].success)
