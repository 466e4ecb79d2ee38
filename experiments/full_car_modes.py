"""The 7-DOF full car's state-space model (seed 4.58–4.61) and its modes, with rigid tyres too.

For `bgjax.example_full_car()`:

- the Lagrangian state space `A` (14×14), `B` (14×15), `C`, `D`, with the names of the
  states, inputs and outputs; `A` and `B` are checked against the same model assembled here
  in numpy, element by element from the documented corner geometry (suspension deflection
  rate `ż_wheel − (ż + y φ̇ − x θ̇)`, tyre `ż0 − ż_wheel`);
- the modal table of `bgjax.modal_analysis`: undamped natural frequency, damping ratio,
  damped frequency and the dominant coordinate of each mode shape (the coordinate holding the
  largest share of the mode's kinetic energy, `m_i φ_i²`), with the frequencies checked
  against `scipy.linalg.eigh(K, M)` and the exact (non-classically damped) eigenvalues of `A`;
- the same with the tyres rigid: the wheels clamped to the road, leaving the body's heave,
  roll and pitch on the suspension springs (the leading 3×3 blocks of `M`, `B`, `K`), checked
  against the 7-DOF model with ever stiffer tyres (which converges to it). This shows the
  decoupling: roll separates from heave and pitch exactly (left–right symmetry), heave and
  pitch stay coupled unless `a k_front = b k_rear`.

Outputs: `full_car_modes.json`, `full_car_modes.md`, `full_car_modes.png` (mode shapes).

Run: `python -m experiments.full_car_modes [--quick] [--out DIR] [--force]`.
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from experiments._common import (
    default_out_dir,
    figure_png,
    quick_compilation,
    refuse_existing,
    run_cli,
    write_outputs,
)

__all__ = ["main", "numpy_full_car", "modal_table"]

NAME = "full_car_modes"
#: Tyre stiffness multipliers of the convergence check towards rigid tyres.
TYRE_SCALES = (1.0, 10.0, 100.0, 1e4)


def numpy_full_car(car) -> dict[str, np.ndarray]:
    """`M`, `B`, `K`, `A`, `B_u` of the 7-DOF car from its parameters, in plain numpy.

    `q = [z, φ, θ, z_FL, z_FR, z_RL, z_RR]`; corner `c` at `x_c = a, a, −b, −b`,
    `y_c = −t_f/2, t_f/2, −t_r/2, t_r/2`; `u = [F (7), z0 (4), ż0 (4)]`, `E = I_7`.
    """
    p = {
        k: np.asarray(getattr(car, k), float)
        for k in ("m_s", "I_xx", "I_yy", "m_u", "k_s", "b_s", "k_t", "b_t", "a", "b", "t_f", "t_r")
    }
    x = np.array([p["a"], p["a"], -p["b"], -p["b"]])
    y = 0.5 * np.array([-p["t_f"], p["t_f"], -p["t_r"], p["t_r"]])
    mass = np.diag(np.concatenate([[p["m_s"], p["I_xx"], p["I_yy"]], p["m_u"]]))
    stiffness, damping = np.zeros((7, 7)), np.zeros((7, 7))
    road_stiffness, road_damping = np.zeros((7, 4)), np.zeros((7, 4))
    for c in range(4):
        wheel = np.eye(7)[3 + c]
        body = np.array([1.0, y[c], -x[c], 0, 0, 0, 0])
        spring = wheel - body  # suspension deflection rate row
        stiffness += p["k_s"][c] * np.outer(spring, spring) + p["k_t"][c] * np.outer(wheel, wheel)
        damping += p["b_s"][c] * np.outer(spring, spring) + p["b_t"][c] * np.outer(wheel, wheel)
        road_stiffness[:, c] = p["k_t"][c] * wheel
        road_damping[:, c] = p["b_t"][c] * wheel
    inv = np.linalg.inv(mass)
    a = np.block([[np.zeros((7, 7)), np.eye(7)], [-inv @ stiffness, -inv @ damping]])
    b = np.vstack([np.zeros((7, 15)), inv @ np.hstack([np.eye(7), road_stiffness, road_damping])])
    return dict(M=mass, B=damping, K=stiffness, A=a, B_u=b)


class _BodyOnRigidTyres:
    """The body's heave, roll and pitch with the wheels clamped: the leading 3×3 blocks."""

    def __init__(self, mass, damping, stiffness):
        self.matrices = (mass[:3, :3], damping[:3, :3], stiffness[:3, :3])

    def mbk(self):
        return self.matrices


def _dominant(shape: np.ndarray, energy: np.ndarray, coordinates: tuple[str, ...]) -> str:
    """The coordinate with the largest energy share; coordinates sharing it within 20% (a
    left–right pair of wheels) are joined by `+` in phase and `−` in anti-phase."""
    order = [int(k) for k in np.argsort(-energy) if energy[k] >= 0.8 * np.max(energy)]
    name = coordinates[order[0]]
    for k in order[1:]:
        sign = "+" if shape[k] * shape[order[0]] > 0 else "−"
        name += f" {sign} {coordinates[k]}"
    return name


def modal_table(modes, mass: np.ndarray, coordinates: tuple[str, ...]) -> list[dict]:
    """One row per mode: frequencies, damping ratio, dominant coordinate, energy shares."""
    shapes = np.asarray(modes.mode_shapes)
    energy = np.diag(mass)[:, None] * shapes**2
    energy = energy / energy.sum(axis=0, keepdims=True)
    rows = []
    for i in range(shapes.shape[1]):
        rows.append(dict(
            mode=i + 1,
            natural_frequency_hz=float(modes.natural_frequencies[i]),
            damping_ratio=float(modes.damping_ratios[i]),
            damped_frequency_hz=float(modes.damped_frequencies[i]),
            dominant_coordinate=_dominant(shapes[:, i], energy[:, i], coordinates),
            dominant_energy_share=float(np.max(energy[:, i])),
            energy_shares={c: float(e) for c, e in zip(coordinates, energy[:, i])},
            mode_shape={c: float(s) for c, s in zip(coordinates, shapes[:, i])},
        ))  # fmt: skip
    return rows


def _exact_eigenvalues(a: np.ndarray) -> list[dict]:
    """The eigenvalues of `A` with positive imaginary part (or real), sorted by `|λ|`:
    natural frequency `|λ|/2π` and damping ratio `−Re λ / |λ|` without the modal
    approximation."""
    lam = np.linalg.eigvals(a)
    lam = lam[lam.imag >= -1e-9 * np.abs(lam)]
    lam = lam[np.argsort(np.abs(lam))]
    return [dict(natural_frequency_hz=float(abs(v) / (2 * np.pi)),
                 damping_ratio=float(-v.real / abs(v)),
                 real=float(v.real), imag=float(v.imag)) for v in lam]  # fmt: skip


def analyse(n_tyre_scales: int) -> dict:
    import equinox as eqx
    import jax
    import scipy.linalg

    import bgjax

    car = bgjax.example_full_car()
    model = car.linear_model()
    scales = np.array(TYRE_SCALES[:n_tyre_scales])

    @eqx.filter_jit
    def library(car):
        """Everything bgjax computes here, in one compiled call."""
        mass, damping, stiffness = car.mbk()
        # Stiffer and stiffer tyres: the body modes approach the rigid-tyre ones.
        stiffer = jax.vmap(lambda s: eqx.tree_at(lambda v: v.k_t, car, car.k_t * s))(scales)
        return dict(
            state_space=car.state_space(), mbk=(mass, damping, stiffness),
            modes=bgjax.modal_analysis(car),
            rigid=bgjax.modal_analysis(_BodyOnRigidTyres(mass, damping, stiffness)),
            stiffer=jax.vmap(lambda v: bgjax.modal_analysis(v).natural_frequencies)(stiffer),
        )  # fmt: skip

    out = jax.tree.map(np.asarray, library(car))
    a, b, c, d = out["state_space"]
    mass, damping, stiffness = out["mbk"]
    modes, rigid, frequencies = out["modes"], out["rigid"], out["stiffer"]
    ref = numpy_full_car(car)
    coordinates = tuple(model.coordinates)
    states = [f"{q}" for q in coordinates] + [f"{q}_velocity" for q in coordinates]

    def rel(x, y):
        return float(np.max(np.abs(x - y)) / np.max(np.abs(y)))

    eigh = np.sqrt(scipy.linalg.eigh(ref["K"], ref["M"], eigvals_only=True)) / (2 * np.pi)
    exact = _exact_eigenvalues(a)
    table = modal_table(modes, mass, coordinates)
    for row, e in zip(table, exact):
        row["exact_from_A"] = e

    rigid_table = modal_table(rigid, mass[:3, :3], coordinates[:3])
    rigid_eigh = np.sqrt(scipy.linalg.eigh(ref["K"][:3, :3], ref["M"][:3, :3],
                                           eigvals_only=True)) / (2 * np.pi)  # fmt: skip
    rigid_f = np.asarray(rigid.natural_frequencies)
    convergence = [dict(tyre_stiffness_scale=float(s), body_mode_frequencies_hz=f[:3].tolist(),
                        max_rel_difference_to_rigid=float(np.max(np.abs(f[:3] - rigid_f)
                                                                 / rigid_f)))
                   for s, f in zip(scales, frequencies)]  # fmt: skip

    k_b = stiffness[:3, :3]
    roll_modes = [i for i, r in enumerate(table) if r["dominant_coordinate"] == "roll"]
    shapes = np.asarray(modes.mode_shapes)
    return dict(
        vehicle="bgjax.example_full_car()",
        parameters={
            k: np.asarray(getattr(car, k)).tolist()
            for k in (
                "m_s",
                "I_xx",
                "I_yy",
                "m_u",
                "k_s",
                "b_s",
                "k_t",
                "b_t",
                "a",
                "b",
                "t_f",
                "t_r",
            )
        },  # fmt: skip
        state_space=dict(
            A_shape=list(a.shape),
            B_shape=list(b.shape),
            C_shape=list(c.shape),
            D_shape=list(d.shape),
            states=states,
            inputs=list(model.input_names),
            outputs=list(car.output_names),
            A=a.tolist(),
            B=b.tolist(),
            A_rel_difference_vs_numpy=rel(a, ref["A"]),
            B_rel_difference_vs_numpy=rel(b, ref["B_u"]),
            M_K_B_rel_difference_vs_numpy=max(
                rel(mass, ref["M"]), rel(stiffness, ref["K"]), rel(damping, ref["B"])
            ),
        ),  # fmt: skip
        modes=table,
        modes_rel_difference_vs_scipy_eigh=float(
            np.max(np.abs(np.asarray(modes.natural_frequencies) - eigh) / eigh)
        ),
        rigid_tyres=dict(
            model="wheels clamped to the road: heave, roll, pitch on the suspension springs",
            modes=rigid_table,
            rel_difference_vs_scipy_eigh=float(np.max(np.abs(rigid_f - rigid_eigh) / rigid_eigh)),
            convergence_of_stiffer_tyres=convergence,
            coupling_stiffness=dict(
                heave_roll=float(k_b[0, 1]),
                roll_pitch=float(k_b[1, 2]),
                heave_pitch=float(k_b[0, 2]),
            ),
            heave_pitch_coupling_a_kf_minus_b_kr=float(
                car.a * np.sum(np.asarray(car.k_s)[:2]) - car.b * np.sum(np.asarray(car.k_s)[2:])
            ),
        ),  # fmt: skip
        scale_of_K=float(np.max(np.abs(stiffness))),
        decoupling=dict(
            roll_modes=[r["mode"] for r in table if r["dominant_coordinate"] == "roll"],
            max_heave_pitch_content_of_roll_modes=float(
                np.max(np.abs(shapes[[0, 2]][:, roll_modes]))
            )
            if roll_modes
            else None,
        ),  # fmt: skip
    )


def markdown(results: dict) -> str:
    ss = results["state_space"]
    lines = [
        "# The 7-DOF full car: state space and modes",
        "",
        f"{results['vehicle']}: A {ss['A_shape'][0]}×{ss['A_shape'][1]}, B "
        f"{ss['B_shape'][0]}×{ss['B_shape'][1]}, C {ss['C_shape'][0]}×{ss['C_shape'][1]}, D "
        f"{ss['D_shape'][0]}×{ss['D_shape'][1]}. Against the numpy model: A "
        f"{ss['A_rel_difference_vs_numpy']:.1e}, B {ss['B_rel_difference_vs_numpy']:.1e}, "
        f"M/K/B {ss['M_K_B_rel_difference_vs_numpy']:.1e} (relative)."
        + (" **Quick mode.**" if results["quick"] else ""),
        "",
        f"States: {', '.join(ss['states'])}.",
        "",
        f"Inputs: {', '.join(ss['inputs'])}.",
        "",
        f"Outputs: {', '.join(ss['outputs'])}.",
        "",
        "## Modes (undamped modes, modal damping; exact values from the eigenvalues of A)",
        "",
        "The exact columns list A's eigenvalues sorted by |λ| beside the modes in that order; "
        "nearly equal wheel-hop modes may pair crosswise.",
        "",
        f"Frequencies against scipy.linalg.eigh(K, M): "
        f"{results['modes_rel_difference_vs_scipy_eigh']:.1e} (relative).",
        "",
        "| mode | f_n [Hz] | ζ | f_d [Hz] | dominant coordinate (energy share) | exact f_n [Hz] "
        "| exact ζ |",
        "|---:|---:|---:|---:|---|---:|---:|",
    ]
    for r in results["modes"]:
        e = r.get("exact_from_A", {})
        lines.append(
            f"| {r['mode']} | {r['natural_frequency_hz']:.3f} | {r['damping_ratio']:.3f} "
            f"| {r['damped_frequency_hz']:.3f} | {r['dominant_coordinate']} "
            f"({r['dominant_energy_share']:.2f}) | {e.get('natural_frequency_hz', math.nan):.3f} "
            f"| {e.get('damping_ratio', math.nan):.3f} |"
        )
    rt = results["rigid_tyres"]
    lines += [
        "",
        "## Rigid tyres",
        "",
        f"{rt['model']}. Against scipy.linalg.eigh: {rt['rel_difference_vs_scipy_eigh']:.1e}.",
        "",
        "| mode | f_n [Hz] | ζ | dominant coordinate (energy share) | heave | roll | pitch |",
        "|---:|---:|---:|---|---:|---:|---:|",
    ]
    for r in rt["modes"]:
        s = r["mode_shape"]
        lines.append(
            f"| {r['mode']} | {r['natural_frequency_hz']:.3f} | {r['damping_ratio']:.3f} "
            f"| {r['dominant_coordinate']} ({r['dominant_energy_share']:.2f}) "
            f"| {s['heave']:.3e} | {s['roll']:.3e} | {s['pitch']:.3e} |"
        )
    cs = rt["coupling_stiffness"]
    lines += [
        "",
        f"Coupling stiffnesses of the body: heave–roll {cs['heave_roll']:.3g}, roll–pitch "
        f"{cs['roll_pitch']:.3g} (roll decouples), heave–pitch {cs['heave_pitch']:.6g} N "
        f"(= −(a Σk_front − b Σk_rear), with a Σk_front − b Σk_rear = "
        f"{rt['heave_pitch_coupling_a_kf_minus_b_kr']:.6g} N: heave and pitch "
        + (
            "stay coupled)."
            if abs(cs["heave_pitch"]) > 1e-9 * results["scale_of_K"]
            else "decouple)."
        ),  # fmt: skip
        "",
        "Stiffer tyres converge to the rigid-tyre modes:",
        "",
        "| tyre stiffness × | body-mode frequencies [Hz] | max rel. difference to rigid |",
        "|---:|---|---:|",
    ]
    for cv in rt["convergence_of_stiffer_tyres"]:
        lines.append(f"| {cv['tyre_stiffness_scale']:g} | "
                     + ", ".join(f"{f:.4f}" for f in cv["body_mode_frequencies_hz"])
                     + f" | {cv['max_rel_difference_to_rigid']:.1e} |")  # fmt: skip
    dc = results["decoupling"]
    worst = dc["max_heave_pitch_content_of_roll_modes"]
    lines += [
        "",
        f"Roll-dominant modes of the 7-DOF car: {dc['roll_modes']}; their largest heave "
        f"or pitch entry: {'—' if worst is None else format(worst, '.1e')}.",
        "",
    ]
    return "\n".join(lines)


def figure(results: dict):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = [("7-DOF", results["modes"]), ("rigid tyres", results["rigid_tyres"]["modes"])]
    n = max(len(g[1]) for g in groups)
    fig, axes = plt.subplots(2, n, figsize=(2.2 * n, 5.5), constrained_layout=True,
                             squeeze=False)  # fmt: skip
    for row, (label, modes) in enumerate(groups):
        for col in range(n):
            ax = axes[row, col]
            if col >= len(modes):
                ax.axis("off")
                continue
            m = modes[col]
            names = list(m["mode_shape"])
            values = np.array(list(m["mode_shape"].values()))
            ax.bar(range(len(names)), values / np.max(np.abs(values)), color="tab:blue")
            ax.set_xticks(range(len(names)), names, rotation=90, fontsize=7)
            ax.set_ylim(-1.1, 1.1)
            ax.axhline(0, color="k", lw=0.5)
            ax.set_title(f"{label} {m['mode']}: {m['natural_frequency_hz']:.2f} Hz\n"
                         f"{m['dominant_coordinate']}", fontsize=8)  # fmt: skip
    fig.suptitle("Mode shapes (mass-normalised, scaled to the largest entry)")
    return fig


def main(quick: bool = False, out_dir: str | os.PathLike | None = None, *,
         force: bool = False) -> dict:  # fmt: skip
    """Build the full car's state space and modal tables; write `full_car_modes.{json,md,png}`.

    **Arguments:**

    - `quick`: two tyre stiffnesses in the rigid-tyre convergence check instead of four,
      compiled with most XLA optimisations off (`experiments._common.quick_compilation`).
    - `out_dir`: output folder; default a new timestamped folder under `out/full_car_modes/`.
      Existing result files are never replaced unless `force`.
    - `force`: allow replacing the result files in `out_dir`.

    **Returns:** the results dict, with `"files"` naming the files written.

    Enables float64 in JAX.
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    out = default_out_dir(NAME, quick) if out_dir is None else Path(out_dir)
    names = [out / f"{NAME}.{ext}" for ext in ("json", "md", "png")]
    refuse_existing(names, force)
    with quick_compilation(quick):
        results = dict(quick=quick, **analyse(2 if quick else len(TYRE_SCALES)))
    text = json.dumps(results, indent=1, allow_nan=False) + "\n"
    table = markdown(results)
    png = figure_png(figure(results))
    files = write_outputs(names, (text.encode(), table.encode(), png))
    print(table)
    print("written:", ", ".join(files))
    results["files"] = files
    return results


if __name__ == "__main__":
    sys.exit(run_cli(main, NAME, __doc__, quick_help="shorter rigid-tyre convergence"))
