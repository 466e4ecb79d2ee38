"""Design reports: the JSON record, the text table and the plots."""

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .._io import replacing_folder
from ._results import DesignResult, ParetoResult

__all__ = ["write_design_report"]


def _finite_json(tree):
    if isinstance(tree, dict):
        return {k: _finite_json(v) for k, v in tree.items()}
    if isinstance(tree, list | tuple):
        return [_finite_json(v) for v in tree]
    if isinstance(tree, float | np.floating):
        return float(tree) if math.isfinite(tree) else None
    if isinstance(tree, np.integer | np.bool_):
        return tree.item()
    return tree


def _plot_history(path: Path, result: DesignResult):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = result.history
    k = np.arange(result.n_steps)
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    axes[0].plot(k, h["objective"], label="objective J")
    axes[0].plot(k, h["lagrangian"], lw=0.8, ls="--", label="with penalty and barrier")
    axes[0].set_ylabel("normalised")
    axes[0].legend(fontsize=8)
    axes[1].plot(k, h["comfort"], color="C2")
    axes[1].set_ylabel("comfort a_w [m/s²]")
    axes[2].semilogy(
        k, np.maximum(h["max_violation"], 1e-12), color="C3", label="worst limit violation"
    )
    axes[2].semilogy(
        k, np.maximum(h["lowest_margin"], 1e-12), color="C4", label="lowest assembly margin"
    )
    axes[2].set_ylabel("normalised")
    axes[2].set_xlabel("optimiser step")
    axes[2].legend(fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    fig.suptitle(f"design history ({result.method})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_pareto_history(path: Path, pareto: ParetoResult):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for i, w in enumerate(pareto.weights):
        ax.plot(pareto.history["objective"][:, i], lw=1.0, label=f"w_road = {w:.2g}")
    ax.set_xlabel("optimiser step")
    ax.set_ylabel("normalised objective J")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.suptitle("Pareto sweep: every design's history (one batched run)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_pareto(path: Path, pareto: ParetoResult, design_result: DesignResult | None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    order = np.argsort(pareto.weights)
    ax.plot(
        pareto.road_holding[order],
        pareto.comfort[order],
        "-o",
        ms=4,
        label="Pareto front (weighted sum)",
    )
    for i in order:
        ax.annotate(
            f"w={pareto.weights[i]:.2g}",
            (pareto.road_holding[i], pareto.comfort[i]),
            fontsize=7,
            xytext=(4, 4),
            textcoords="offset points",
        )
    ax.plot([pareto.start_road_holding], [pareto.start_comfort], "ks", label="start design")
    if design_result is not None:
        ax.plot([design_result.road_holding], [design_result.comfort], "r*", ms=10, label="design")
    bad = ~pareto.satisfied
    if np.any(bad):
        ax.plot(
            pareto.road_holding[bad], pareto.comfort[bad], "x", color="C3", label="limit violated"
        )
    ax.set_xlabel("road holding: dynamic tyre-load ratio [-]  (lower is better)")
    ax.set_ylabel("comfort: Wk-weighted RMS body acceleration [m/s²]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_design_report(
    out: str | os.PathLike,
    result: DesignResult | None = None,
    pareto: ParetoResult | None = None,
    *,
    force: bool = False,
    extra: Mapping | None = None,
) -> Path:
    """Write `design.json`, `table.txt` and the plots (`history.png`, `pareto_front.png`) of a
    design and/or a Pareto front into the folder `out`.

    Atomic: everything is written into a fresh folder beside `out`, which then replaces it;
    an existing `out` is kept unless `force=True`.

    **Returns:** the folder.
    """
    if result is None and pareto is None:
        raise ValueError("nothing to report: pass a DesignResult and/or a ParetoResult")
    with replacing_folder(out, force) as tmp:
        record = dict(extra or {})
        text = []
        if result is not None:
            record["design"] = result.record()
            text += ["Design", "======", result.format_table(), ""]
            _plot_history(tmp / "history.png", result)
        if pareto is not None:
            record["pareto_front"] = pareto.record()
            if result is None:
                _plot_pareto_history(tmp / "history.png", pareto)
            text += ["Pareto front (comfort vs road holding)", "=" * 39, pareto.format_table(), ""]
            _plot_pareto(tmp / "pareto_front.png", pareto, result)
        (tmp / "design.json").write_text(
            json.dumps(_finite_json(record), indent=2, allow_nan=False) + "\n"
        )
        (tmp / "table.txt").write_text("\n".join(text))
    return Path(out)
