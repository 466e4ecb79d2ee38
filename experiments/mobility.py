"""Grübler–Kutzbach mobility and loop counts of the seed's mechanisms (eqs. 4.15–4.17).

The mechanisms of the seed's chapter 4, counted with `bgjax.mobility` (moving bodies `n_B`,
joints `n_G` and the freedoms each joint allows, seed Table 5):

- the swing axle (Figure 26): arm, damper rod and tube; revolute joints at L, E and D and the
  damper's sliding joint;
- the double wishbone (Figures 32–33): the swing axle plus the upper arm and the kingpin,
  revolute joints at J, B and G;
- the wheel-positioning 4-bar alone (Figure 33b): lower arm, kingpin, upper arm, four
  revolute joints;
- a spatial RSSR 4-bar (not in the seed), to exercise the spatial criterion (4.16);
- each joint of Table 5 alone, a single body on that joint (spatial: its freedoms, no loop).

Each count is checked against the expected value, written here from the figures (the
mobility of a suspension is 1, the wheel travel; one loop per closed chain). Outputs:
`mobility.json` and `mobility.md`.

Run: `python -m experiments.mobility [--quick] [--out DIR] [--force]`.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from experiments._common import default_out_dir, refuse_existing, run_cli, write_outputs

__all__ = ["MECHANISMS", "main", "mobility_table"]

NAME = "mobility"

#: (name, seed figure, moving bodies, joints, spatial, expected (f, n_loops), note).
MECHANISMS = (
    ("swing axle", "Figure 26", 3, ("revolute",) * 3 + ("prismatic",), False, (1, 1),
     "arm, damper rod, damper tube; revolute at L, E, D; damper slides"),
    ("double wishbone", "Figures 32-33", 5, ("revolute",) * 6 + ("prismatic",), False, (1, 2),
     "swing axle + upper arm + kingpin; revolute also at J, B, G"),
    ("wheel-positioning 4-bar", "Figure 33b", 3, ("revolute",) * 4, False, (1, 1),
     "lower arm, kingpin, upper arm between E and J"),
    ("spatial RSSR 4-bar", "not in the seed", 3,
     ("revolute", "spherical", "spherical", "revolute"), True, (2, 1),
     "two freedoms: the wheel travel and the coupler's idle spin about its axis"),
)  # fmt: skip

#: The seed's Table 5, in its order, with its Portuguese names.
TABLE_5 = (("revolute", "Revolução", 1), ("telescopic", "Telescópica", 2), ("planar", "Plana", 3),
           ("prismatic", "Translação", 1), ("universal", "Universal", 2),
           ("spherical", "Esférica", 3))  # fmt: skip


def mobility_table() -> dict:
    """Every mechanism's `(f, n_L)` from `bgjax.mobility`, its expected value, and Table 5."""
    import bgjax

    rows = []
    for name, figure, n_bodies, joints, spatial, expected, note in MECHANISMS:
        f, n_loops = bgjax.mobility(n_bodies, list(joints), spatial=spatial)
        joint_dofs = [bgjax.JOINT_DOFS[j] for j in joints]
        # The criterion by hand, as a second reading of (4.15)-(4.17).
        per_body = 6 if spatial else 3
        by_hand = (per_body * (n_bodies - len(joints)) + sum(joint_dofs), len(joints) - n_bodies)
        rows.append(dict(
            mechanism=name, seed_figure=figure, criterion="spatial (4.16)" if spatial
            else "planar (4.15)", n_bodies=n_bodies, n_joints=len(joints), joints=list(joints),
            sum_joint_freedoms=sum(joint_dofs), mobility=f, loops=n_loops,
            expected_mobility=expected[0], expected_loops=expected[1],
            by_hand=list(by_hand), agrees=(f, n_loops) == expected == by_hand, note=note,
        ))  # fmt: skip
    joints = []
    for key, seed_name, seed_dofs in TABLE_5:
        f, n_loops = bgjax.mobility(1, [key], spatial=True)
        joints.append(
            dict(
                joint=key,
                seed_name=seed_name,
                seed_freedoms=seed_dofs,
                library_freedoms=bgjax.JOINT_DOFS[key],
                one_body_mobility=f,
                one_body_loops=n_loops,
                agrees=bgjax.JOINT_DOFS[key] == seed_dofs == f and n_loops == 0,
            )
        )
    return dict(
        mechanisms=rows,
        table_5=joints,
        all_agree=all(r["agrees"] for r in rows) and all(j["agrees"] for j in joints),
    )


def markdown(results: dict) -> str:
    lines = [
        "# Mobility and loops of the seed's mechanisms (Grübler–Kutzbach, eqs. 4.15–4.17)",
        "",
        "| mechanism | seed | criterion | n_B | n_G | Σ f_G | f | n_L | expected (f, n_L) | agrees "
        "| note |",
        "|---|---|---|---:|---:|---:|---:|---:|---|---|---|",
    ]
    for r in results["mechanisms"]:
        lines.append(
            f"| {r['mechanism']} | {r['seed_figure']} | {r['criterion']} | {r['n_bodies']} "
            f"| {r['n_joints']} | {r['sum_joint_freedoms']} | {r['mobility']} | {r['loops']} "
            f"| ({r['expected_mobility']}, {r['expected_loops']}) | "
            f"{'yes' if r['agrees'] else '**no**'} | {r['note']} |"
        )
    lines += ["", "## Seed Table 5: joints and their freedoms", "",
              "| joint | seed name | seed freedoms | bgjax.JOINT_DOFS | one body on it: f, n_L "
              "| agrees |", "|---|---|---:|---:|---|---|"]  # fmt: skip
    for j in results["table_5"]:
        lines.append(
            f"| {j['joint']} | {j['seed_name']} | {j['seed_freedoms']} | {j['library_freedoms']} "
            f"| {j['one_body_mobility']}, {j['one_body_loops']} | "
            f"{'yes' if j['agrees'] else '**no**'} |"
        )
    lines += ["", f"All agree: {'yes' if results['all_agree'] else '**no**'}.", ""]
    return "\n".join(lines)


def main(quick: bool = False, out_dir: str | os.PathLike | None = None, *,
         force: bool = False) -> dict:  # fmt: skip
    """Count mobility and loops and write `mobility.json` and `mobility.md`.

    **Arguments:**

    - `quick`: accepted for the common interface; the counts take no time either way.
    - `out_dir`: output folder; default a new timestamped folder under `out/mobility/`.
      Existing result files are never replaced unless `force`.
    - `force`: allow replacing the result files in `out_dir`.

    **Returns:** the results dict, with `"files"` naming the files written.
    """
    out = default_out_dir(NAME, quick) if out_dir is None else Path(out_dir)
    names = [out / f"{NAME}.json", out / f"{NAME}.md"]
    refuse_existing(names, force)
    results = dict(quick=quick, **mobility_table())
    table = markdown(results)
    text = json.dumps(results, indent=1, allow_nan=False) + "\n"
    files = write_outputs(names, (text.encode(), table.encode()))
    print(table)
    print("written:", ", ".join(files))
    results["files"] = files
    return results


if __name__ == "__main__":
    sys.exit(run_cli(main, NAME, __doc__, quick_help="same as the full run"))
