"""The half car's M, B, K from its junction structure against the seed's (4.53)–(4.57),
and a numerical check of each of the seed's other known typos.

**Half car.** `bgjax.HalfCar(...).mbk()` assembles `M`, `B`, `K` from the swing axle's `A_m`
by the analytic coupling. Each entry is compared with the seed's printed (4.56) (stiffness)
and (4.57) (damping), transcribed here twice:

- *as printed*: both lateral distances are typeset `l_s`, so the right side's roll lever reads
  `l_s − (1 − l_m/l)·l_s` and the left side's `1 − (l_m/l)·l_s − l_s`;
- *corrected*: the right lever `l_s − (1 − l_m/l)·l_i`, the left `(1 − l_m/l)·l_i − l_s`
  (METHOD.md §4: `l_i` is the arm pivot's lateral distance).

An entry is "seed correct" when the printed form matches the library, "seed typo (corrected
form matches)" when only the corrected one does. With sympy installed both forms are also
compared symbolically with `K = Σ k_j T_jᵀ T_j + K_p` derived from the spring rate
`sin α·(−v_s + (1 − l_m/l)·v_i + (l_m/l)·v_j)`; without it (the default environment) the
comparison is numerical only, at many random parameter points, and the output says so.

**Other typos** (METHOD.md), each checked against physics at random poses:

- eq. (4.18), the telescopic column `Φ_CT`: printed 3×4 with a numerator row and a
  denominator row; the column's `ω_s` row is their quotient;
- eq. (4.44), column 3 (`v_Ly`), row 5 (`β̇1`): printed `cos β6`, the Jacobian is `−cos β6`;
- eq. (4.45), row 2 (`ω_s`): its `v_L` columns are labelled `A25 A26`, those of `v_E`; they
  are `A23 A24`, different numbers;
- eqs. (4.8)/(4.9), `M1` of a spatial rigid body: the `−1` printed in the `v_Sy` equation's
  row belongs to the `v_Sz` equation's row (as (4.5) has it).

Outputs: `half_car_matrices.json`, `half_car_matrices.md`.

Run: `python -m experiments.half_car_matrices [--quick] [--out DIR] [--force]`.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np

from experiments._common import (
    check_finite,
    default_out_dir,
    quick_compilation,
    refuse_existing,
    run_cli,
    write_outputs,
)

__all__ = ["main", "seed_matrix", "spring_rate_matrix", "check_half_car", "check_other_typos"]

NAME = "half_car_matrices"
SEED = 20260417
COORDINATES = ("z", "phi", "z_1", "z_2")
#: Two transcriptions agree at a point when they differ by less than this, relative.
MATCH_TOLERANCE = 1e-10

# Sampling ranges of the half car's parameters (SI units).
RANGES = dict(
    m=(400.0, 900.0), J=(150.0, 400.0), m_1=(25.0, 60.0), m_2=(25.0, 60.0),
    k_1=(1e4, 6e4), k_2=(1e4, 6e4), b_1=(500.0, 4000.0), b_2=(500.0, 4000.0),
    k_p1=(1e5, 3e5), k_p2=(1e5, 3e5), b_p1=(0.0, 300.0), b_p2=(0.0, 300.0),
    alpha=(0.4, 2.7), l=(0.3, 0.5), l_s=(0.3, 0.7), l_i=(0.1, 0.4),
)  # fmt: skip


# --------------------------------------------------------------------------------------------
# The seed's (4.56)-(4.57), written once for numpy arrays and sympy symbols alike


def printed_levers(p):
    """The roll levers as typeset in (4.56)–(4.57): `l_s` twice, and in the left side's the
    parenthesis after the `1` is missing."""
    r = p["l_m"] / p["l"]
    return p["l_s"] - (1 - r) * p["l_s"], 1 - r * p["l_s"] - p["l_s"]


def corrected_levers(p):
    """The roll levers with the arm pivot's lateral distance `l_i` where it belongs."""
    r = p["l_m"] / p["l"]
    return p["l_s"] - (1 - r) * p["l_i"], (1 - r) * p["l_i"] - p["l_s"]


def seed_matrix(p, element: str, levers, sin) -> list[list]:
    """(4.56) for `element="k"` (with `k_p`), (4.57) for `"b"` (with `b_p`), entry by entry.

    `levers` is `(lever_1, lever_2)` (printed or corrected), `sin` the sine to use
    (`numpy.sin` or `sympy.sin`).
    """
    c1, c2 = p[f"{element}_1"], p[f"{element}_2"]
    cp1, cp2 = p[f"{element}_p1"], p[f"{element}_p2"]
    s2, r = sin(p["alpha"]) ** 2, p["l_m"] / p["l"]
    a1, a2 = levers
    zero = 0 * c1
    return [
        [(c1 + c2) * s2 * r**2, (c1 * a1 + c2 * a2) * s2 * r, -c1 * s2 * r**2, -c2 * s2 * r**2],
        [(c1 * a1 + c2 * a2) * s2 * r, (c1 * a1**2 + c2 * a2**2) * s2, -c1 * s2 * r * a1,
         -c2 * s2 * r * a2],
        [-c1 * s2 * r**2, -c1 * s2 * r * a1, c1 * s2 * r**2 + cp1, zero],
        [-c2 * s2 * r**2, -c2 * s2 * r * a2, zero, c2 * s2 * r**2 + cp2],
    ]  # fmt: skip


def spring_rate_matrix(p, element: str, sin) -> list[list]:
    """`Σ c_j T_jᵀ T_j + diag(0, 0, c_p1, c_p2)` from the spring rate of side `j`,
    `sin α·(−v_s + (1 − l_m/l)·v_i + (l_m/l)·v_j)`, `v_s = ż ± l_s φ̇`, `v_i = ż ± l_i φ̇`
    (+ on the right, side 1): the rows `T_j` are the coefficients of `q̇ = [ż, φ̇, ż_1, ż_2]`.
    """
    r = p["l_m"] / p["l"]
    one, zero = 1 + 0 * p["l"], 0 * p["l"]
    result = [[zero] * 4 for _ in range(4)]
    for j, side in ((1, 1), (2, -1)):
        v_s = [one, side * p["l_s"], zero, zero]
        v_i = [one, side * p["l_i"], zero, zero]
        v_wheel = [zero, zero, one if j == 1 else zero, one if j == 2 else zero]
        row = [sin(p["alpha"]) * (-a + (1 - r) * b + r * c) for a, b, c in zip(v_s, v_i, v_wheel)]
        for u in range(4):
            for v in range(4):
                result[u][v] = result[u][v] + p[f"{element}_{j}"] * row[u] * row[v]
    result[2][2] = result[2][2] + p[f"{element}_p1"]
    result[3][3] = result[3][3] + p[f"{element}_p2"]
    return result


def _typo_of_entry(i: int, j: int) -> str:
    """Which of the levers an entry of (4.56)/(4.57) contains."""
    uses_1 = (i, j) in {(0, 1), (1, 0), (1, 1), (1, 2), (2, 1)}
    uses_2 = (i, j) in {(0, 1), (1, 0), (1, 1), (1, 3), (3, 1)}
    parts = []
    if uses_1:
        parts.append("right lever: l_s printed for l_i")
    if uses_2:
        parts.append("left lever: l_s printed for l_i and the parenthesis misplaced, "
                     "'1 - (l_m/l) l_s - l_s' for '(1 - l_m/l) l_i - l_s'")  # fmt: skip
    return "; ".join(parts)


# --------------------------------------------------------------------------------------------
# The half car


def random_parameters(n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """`n` random half cars in `RANGES`, with `l_m` between 0.3 l and 0.95 l."""
    p = {k: rng.uniform(lo, hi, n) for k, (lo, hi) in RANGES.items()}
    p["l_m"] = p["l"] * rng.uniform(0.3, 0.95, n)
    return p


def _relative_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """`|a − b|` per entry and point, relative to `|b|` (or to the matrix's largest entry
    where the entry is zero), worst over the points: shape `(4, 4)`."""
    scale = np.maximum(np.abs(b), 1e-300 + 1e-14 * np.max(np.abs(b), axis=(1, 2), keepdims=True))
    return np.max(np.abs(a - b) / scale, axis=0)


def _symbolic_check():
    """Compare both transcriptions with the spring-rate derivation in sympy, if present."""
    try:
        import sympy
    except ImportError:
        return dict(done=False, reason="sympy is not installed: the check is numerical only")
    names = list(RANGES) + ["l_m"]
    p = {n: sympy.Symbol(n, positive=True) for n in names}
    out = dict(done=True, sympy_version=sympy.__version__, K={}, B={})
    for element, key in (("k", "K"), ("b", "B")):
        derived = spring_rate_matrix(p, element, sympy.sin)
        printed = seed_matrix(p, element, printed_levers(p), sympy.sin)
        corrected = seed_matrix(p, element, corrected_levers(p), sympy.sin)
        for i in range(4):
            for j in range(4):
                out[key][f"{COORDINATES[i]},{COORDINATES[j]}"] = dict(
                    printed_equals_derivation=bool(
                        sympy.simplify(printed[i][j] - derived[i][j]) == 0),
                    corrected_equals_derivation=bool(
                        sympy.simplify(corrected[i][j] - derived[i][j]) == 0),
                )  # fmt: skip
    return out


def check_half_car(n_points: int) -> dict:
    """`HalfCar.mbk()` against (4.53), (4.56), (4.57) at `n_points` random parameter sets."""
    import jax

    import bgjax

    rng = np.random.default_rng(SEED)
    p = random_parameters(n_points, rng)
    mass, damping, stiffness = jax.tree.map(
        np.asarray, jax.jit(jax.vmap(lambda q: bgjax.HalfCar(**q).mbk()))(p)
    )
    library = {"K": stiffness, "B": damping}
    symbolic = _symbolic_check()
    mass_ref = np.zeros((n_points, 4, 4))
    for i, name in enumerate(("m", "J", "m_1", "m_2")):
        mass_ref[:, i, i] = p[name]
    result = dict(
        method=("symbolic (sympy) and numerical" if symbolic["done"] else "numerical")
        + f" at {n_points} random parameter points",
        n_points=n_points,
        parameter_ranges={k: list(v) for k, v in RANGES.items()} | {"l_m": "0.3 l to 0.95 l"},
        mass_4_53=dict(max_abs_difference=float(np.max(np.abs(mass - mass_ref))),
                       verdict="seed correct" if np.array_equal(mass, mass_ref) else "differs"),
        symbolic=symbolic,
        entries=[],
    )  # fmt: skip
    for element, key, equation in (("k", "K", "4.56"), ("b", "B", "4.57")):
        printed = np.moveaxis(np.array(seed_matrix(p, element, printed_levers(p), np.sin)), -1, 0)
        corrected = np.moveaxis(
            np.array(seed_matrix(p, element, corrected_levers(p), np.sin)), -1, 0
        )
        derived = np.moveaxis(np.array(spring_rate_matrix(p, element, np.sin)), -1, 0)
        vs_printed = _relative_difference(library[key], printed)
        vs_corrected = _relative_difference(library[key], corrected)
        vs_derived = _relative_difference(library[key], derived)
        for i in range(4):
            for j in range(4):
                if vs_printed[i, j] < MATCH_TOLERANCE:
                    verdict = "seed correct"
                elif vs_corrected[i, j] < MATCH_TOLERANCE:
                    verdict = "seed typo (corrected form matches)"
                else:
                    verdict = "seed wrong (the corrected form does not match either)"
                entry = dict(
                    matrix=key, equation=equation, row=COORDINATES[i], column=COORDINATES[j],
                    verdict=verdict,
                    typo=_typo_of_entry(i, j) if verdict.startswith("seed typo") else "",
                    max_rel_difference_vs_printed=float(vs_printed[i, j]),
                    max_rel_difference_vs_corrected=float(vs_corrected[i, j]),
                    max_rel_difference_vs_spring_rate_derivation=float(vs_derived[i, j]),
                )  # fmt: skip
                if symbolic["done"]:
                    entry["symbolic"] = symbolic[key][f"{COORDINATES[i]},{COORDINATES[j]}"]
                result["entries"].append(entry)
    verdicts = [e["verdict"] for e in result["entries"]]
    result["counts"] = {v: verdicts.count(v) for v in sorted(set(verdicts))}
    return result


# --------------------------------------------------------------------------------------------
# The other typos


def _rigid_motion_check(rng, n: int) -> dict:
    """(4.8)/(4.9): `M0⁻¹ M1` applied to random rigid motions `v_S = v_E + ω × r`."""
    import jax

    import bgjax

    offsets = rng.uniform(0.1, 1.0, (n, 3)) * rng.choice([-1.0, 1.0], (n, 3))
    libraries = np.asarray(jax.jit(jax.vmap(
        lambda r: bgjax.rigid_body_constraint(r, ("v_Sx", "v_Sy", "w_x")).kinematic_matrix()
    ))(offsets))  # fmt: skip
    worst = dict(printed=0.0, corrected=0.0, library=0.0)
    for r, library in zip(offsets, libraries):
        rx, ry, rz = r
        m0 = np.array([[1, 0, 0], [0, 1, rz], [0, 0, -ry]])  # (4.10), as printed
        printed = np.array([[1, 0, 0, 0, rz, -ry], [0, 1, 0, -1, 0, rx], [0, 0, 1, 0, -rx, 0]])
        corrected = np.array([[1, 0, 0, 0, rz, -ry], [0, 1, 0, 0, 0, rx], [0, 0, 1, -1, -rx, 0]])
        v_E, w = rng.normal(size=3), rng.normal(size=3)
        v_S = v_E + np.cross(w, r)
        inputs = np.array([*v_E, v_S[2], w[1], w[2]])  # [v_Ex, v_Ey, v_Ez, v_Sz, ω_y, ω_z]
        truth = np.array([v_S[0], v_S[1], w[0]])
        for name, m1 in (("printed", printed), ("corrected", corrected)):
            worst[name] = max(worst[name], float(np.max(np.abs(np.linalg.solve(m0, m1) @ inputs
                                                               - truth))))  # fmt: skip
        worst["library"] = max(worst["library"], float(np.max(np.abs(library @ inputs - truth))))
    return dict(
        equation="4.8/4.9",
        what="M1 of a spatial rigid body, outputs [v_Sx, v_Sy, w_x], inputs [v_Ex, v_Ey, v_Ez, "
             "v_Sz, w_y, w_z]",
        printed="[[1,0,0,0,r_Sz,-r_Sy], [0,1,0,-1,0,r_Sx], [0,0,1,0,-r_Sx,0]]",
        correction="the -1 (coefficient of v_Sz) moves from row 2 to row 3, the v_Sz equation "
                   "of (4.5): [[1,0,0,0,r_Sz,-r_Sy], [0,1,0,0,0,r_Sx], [0,0,1,-1,-r_Sx,0]]",
        check=f"max |M0^-1 M1 u - [v_Sx, v_Sy, w_x]| over {n} random rigid motions "
              "v_S = v_E + w x r",
        max_error_printed=worst["printed"], max_error_corrected=worst["corrected"],
        max_error_library=worst["library"],
        verdict="seed typo (corrected form matches)"
        if worst["printed"] > 1e-3 and worst["corrected"] < 1e-12 and worst["library"] < 1e-12
        else "unexpected",
    )  # fmt: skip


def _telescopic_column_check(rng, n: int) -> dict:
    """(4.18): the printed Φ_CT against central differences of the column's geometry."""
    import jax

    import bgjax

    # Columns 0.2-0.6 m long at any angle, so that the differences stay accurate.
    lengths, angles = rng.uniform(0.2, 0.6, n), rng.uniform(-np.pi, np.pi, n)
    L = rng.uniform(-0.3, 0.3, (n, 2))
    ends = np.concatenate(
        [L, L + lengths[:, None] * np.stack([np.cos(angles), np.sin(angles)], 1)], 1
    )
    libraries = np.asarray(jax.jit(jax.vmap(
        lambda rho, beta: bgjax.telescopic_constraint(rho, beta).kinematic_matrix()
    ))(lengths, angles))  # fmt: skip
    worst = dict(row1=0.0, row2_literal=0.0, row2_over_row3=0.0, second_print=0.0, library=0.0)
    h = 1e-6
    for (L_y, L_z, D_y, D_z), rho, beta6, library in zip(ends, lengths, angles, libraries):
        L, D = np.array([L_y, L_z]), np.array([D_y, D_z])

        def geometry(x):  # [ρ, β6] from [L_y, L_z, D_y, D_z]
            e = x[2:4] - x[0:2]
            return np.array([np.hypot(*e), np.arctan2(e[1], e[0])])

        x0 = np.concatenate([L, D])
        truth = np.stack([(geometry(x0 + h * e) - geometry(x0 - h * e)) / (2 * h)
                          for e in np.eye(4)], axis=1)  # fmt: skip
        c, s = np.cos(beta6), np.sin(beta6)
        printed = np.array([[-c, -s, c, s], [s, c, s, c], [rho, -rho, -rho, rho]])
        second = np.array([[-c, -s, c, s], [s, -c, -s, c], [rho, rho, rho, rho]])  # before 4.41
        worst["row1"] = max(worst["row1"], float(np.max(np.abs(printed[0] - truth[0]))))
        worst["row2_literal"] = max(
            worst["row2_literal"], float(np.max(np.abs(printed[1] - truth[1])))
        )
        worst["row2_over_row3"] = max(
            worst["row2_over_row3"], float(np.max(np.abs(printed[1] / printed[2] - truth[1])))
        )
        worst["second_print"] = max(
            worst["second_print"], float(np.max(np.abs(second[1] / second[2] - truth[1])))
        )
        worst["library"] = max(worst["library"], float(np.max(np.abs(library - truth))))
    ok = (worst["row1"] < 1e-8 and worst["row2_literal"] > 1e-3 and worst["row2_over_row3"] < 1e-8
          and worst["library"] < 1e-8)  # fmt: skip
    return dict(
        equation="4.18",
        what="Phi_CT, [beta1_dot, w_s] over [v_Ly, v_Lz, v_Dy, v_Dz]",
        printed="3x4: [[-cos b6, -sin b6, cos b6, sin b6], [sin b6, cos b6, sin b6, cos b6], "
                "[(b1+r2), -(b1+r2), -(b1+r2), (b1+r2)]]",
        correction="2x4: the w_s row is row 2 divided by row 3 (a fraction typeset as two rows): "
                   "[sin b6, -cos b6, -sin b6, cos b6] / (b1 + r2)",
        check=f"against central differences of [|D - L|, atan2(D - L)] at {n} random columns",
        max_error_row_1=worst["row1"], max_error_row_2_as_printed=worst["row2_literal"],
        max_error_row_2_over_row_3=worst["row2_over_row3"],
        max_error_second_printing_before_4_41=worst["second_print"],
        max_error_library=worst["library"],
        verdict="seed typo (corrected form matches)" if ok else "unexpected",
    )  # fmt: skip


def _double_wishbone_checks(n: int) -> list[dict]:
    """(4.44) column 3 row 5 and (4.45) row 2, at `n` poses of the tour's double wishbone."""
    import jax
    import jax.numpy as jnp

    import bgjax

    dw = bgjax.DoubleWishbone(r1=0.25, r2=0.2, r4=0.4, r5=0.3, r7=0.1, r8=0.304, rho4=-1.736)
    J, L, E = jnp.array([0.05, 0.3]), jnp.array([0.25, 0.45]), jnp.zeros(2)

    def at(R_z):
        st = dw.solve_position(J, L, E, R_z)
        return dw.kinematic_matrix(st), st.beta5, st.beta6, st.beta1

    a_m, beta5, beta6, beta1 = jax.tree.map(
        np.asarray, jax.jit(jax.vmap(at))(jnp.linspace(-0.15, 0.3, n))
    )
    # Independent: the damper column's geometry only. L moves neither the arm nor D, so
    # ∂β1/∂L and ∂β6/∂L follow from D − L alone (central differences in numpy).
    h, worst_fd, printed_col3, printed_col4 = 1e-6, 0.0, [], []
    for k in range(n):
        D = np.asarray(E) + 0.25 * np.array([np.cos(beta5[k]), np.sin(beta5[k])])

        def column(Lp):
            d = D - Lp
            return np.array([np.arctan2(d[1], d[0]), np.hypot(*d) - 0.2])  # [β6, β1]

        fd = np.stack([(column(np.asarray(L) + h * e) - column(np.asarray(L) - h * e)) / (2 * h)
                       for e in np.eye(2)], axis=1)  # rows β6, β1; columns L_y, L_z  # fmt: skip
        worst_fd = max(worst_fd, float(np.max(np.abs(a_m[k][[1, 4]][:, 2:4] - fd))))
        c, s, q = np.cos(beta6[k]), np.sin(beta6[k]), 0.2 + beta1[k]
        printed_col3.append([0, s / q, 0, 0, c, 0])
        printed_col4.append([0, -c / q, 0, 0, -s, 0])
    col3, col4 = np.array(printed_col3), np.array(printed_col4)
    diff3 = np.max(np.abs(a_m[:, :, 2] - col3), axis=0)
    diff4 = np.max(np.abs(a_m[:, :, 3] - col4), axis=0)
    minus_cos = float(np.max(np.abs(a_m[:, 4, 2] + np.cos(beta6))))
    rows = list(bgjax.DoubleWishbone.output_names)
    wrong = [f"row {i + 1} ({rows[i]})" for i in range(6) if diff3[i] > 1e-9]
    check_44 = dict(
        equation="4.44",
        what="A_m of the double wishbone, columns 3 and 4 (v_Ly, v_Lz)",
        printed="column 3: [0, sin b6/(r2+b1), 0, 0, cos b6, 0]; column 4: [0, -cos b6/(r2+b1), "
                "0, 0, -sin b6, 0]",
        correction="column 3, row 5 (beta1_dot) is -cos b6",
        check=f"library A_m at {n} poses R_z in [-0.15, 0.3] m, its L columns against central "
              "differences of the damper column's geometry",
        max_error_library_vs_numpy_differences=worst_fd,
        column_3_max_difference_per_row=diff3.tolist(),
        column_4_max_difference_per_row=diff4.tolist(),
        column_3_rows_that_differ=wrong,
        max_error_row_5_vs_minus_cos_beta6=minus_cos,
        verdict="seed typo (corrected form matches)"
        if wrong == ["row 5 (beta1_dot)"] and float(np.max(diff4)) < 1e-9 and minus_cos < 1e-12
        and worst_fd < 1e-7 else "unexpected",
    )  # fmt: skip
    a23_a25 = float(np.min(np.max(np.abs(a_m[:, 1, 2:4] - a_m[:, 1, 4:6]), axis=1)))
    zeros = float(np.max(np.abs(a_m[:, [0, 2, 3, 5]][:, :, 2:4])))
    check_45 = dict(
        equation="4.45",
        what="the structure of A_m (4.45): row 2 (w_s)",
        printed="row 2: [A21 A22] [A25 A26] [A25 A26] [A27]",
        correction="row 2: [A21 A22] [A23 A24] [A25 A26] [A27]: the v_L entries are not the "
                   "v_E entries (the same misprint recurs in (4.46))",
        check=f"at {n} poses: min over poses of max |A_2,3:4 - A_2,5:6|; the structural zeros of "
              "rows 1, 3, 4, 6 in the v_L columns",
        min_difference_A23_A24_vs_A25_A26=a23_a25,
        max_structural_zero=zeros,
        verdict="seed typo (corrected form matches)" if a23_a25 > 1e-3 and zeros < 1e-12
        else "unexpected",
    )  # fmt: skip
    return [check_44, check_45]


def check_other_typos(n: int) -> list[dict]:
    """Each other known typo of the seed, checked numerically at `n` random points or poses."""
    rng = np.random.default_rng(SEED + 1)
    return [_telescopic_column_check(rng, n), *_double_wishbone_checks(min(n, 16)),
            _rigid_motion_check(rng, n)]  # fmt: skip


# --------------------------------------------------------------------------------------------
# Output


def markdown(results: dict) -> str:
    hc = results["half_car"]
    lines = [
        "# The half car's M, B, K against the seed's (4.53)–(4.57), and the seed's typos",
        "",
        f"Check: {hc['method']}" + ("" if hc["symbolic"]["done"]
                                    else f" ({hc['symbolic']['reason']})") + ". "
        f"Match: relative difference below {MATCH_TOLERANCE:g}." + (
            " **Quick mode.**" if results["quick"] else ""),
        "",
        f"M (4.53): {hc['mass_4_53']['verdict']} (max difference "
        f"{hc['mass_4_53']['max_abs_difference']:.1e}).",
        "",
        "| matrix | eq. | entry | verdict | rel. diff. vs printed | vs corrected "
        "| vs spring-rate derivation | typo |",
        "|---|---|---|---|---:|---:|---:|---|",
    ]  # fmt: skip
    for e in hc["entries"]:
        lines.append(
            f"| {e['matrix']} | {e['equation']} | ({e['row']}, {e['column']}) | {e['verdict']} "
            f"| {e['max_rel_difference_vs_printed']:.1e} "
            f"| {e['max_rel_difference_vs_corrected']:.1e} "
            f"| {e['max_rel_difference_vs_spring_rate_derivation']:.1e} | {e['typo']} |"
        )
    lines += ["", "Counts: " + ", ".join(f"{v}: {n}" for v, n in hc["counts"].items()) + ".", "",
              "## The seed's other typos, checked numerically", ""]  # fmt: skip
    for t in results["other_typos"]:
        numbers = {k: v for k, v in t.items() if k.startswith(("max_", "min_"))}
        lines += [
            f"### Eq. ({t['equation']}): {t['verdict']}",
            "",
            f"- {t['what']}",
            f"- printed: {t['printed']}",
            f"- correction: {t['correction']}",
            f"- check: {t['check']}",
        ]
        lines += [f"- {k.replace('_', ' ')}: {v:.2e}" for k, v in numbers.items()]
        if "column_3_rows_that_differ" in t:
            lines.append(f"- column 3 rows that differ from the print: "
                         f"{', '.join(t['column_3_rows_that_differ'])}")  # fmt: skip
        lines.append("")
    return "\n".join(lines)


def main(quick: bool = False, out_dir: str | os.PathLike | None = None, *,
         force: bool = False) -> dict:  # fmt: skip
    """Check the half car's matrices and the seed's typos; write `half_car_matrices.{json,md}`.

    **Arguments:**

    - `quick`: 64 random parameter points (and 64 poses/motions for the other typos) instead
      of 2000, compiled with most XLA optimisations off
      (`experiments._common.quick_compilation`).
    - `out_dir`: output folder; default a new timestamped folder under
      `out/half_car_matrices/`. Existing result files are never replaced unless `force`.
    - `force`: allow replacing the result files in `out_dir`.

    **Returns:** the results dict, with `"files"` naming the files written.

    Enables float64 in JAX.
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    out = default_out_dir(NAME, quick) if out_dir is None else Path(out_dir)
    names = [out / f"{NAME}.json", out / f"{NAME}.md"]
    refuse_existing(names, force)
    n = 64 if quick else 2000
    with quick_compilation(quick):
        results = dict(quick=quick, half_car=check_half_car(n), other_typos=check_other_typos(n))
    check_finite(results)
    table = markdown(results)
    text = json.dumps(results, indent=1, allow_nan=False) + "\n"
    files = write_outputs(names, (text.encode(), table.encode()))
    print(table)
    print("written:", ", ".join(files))
    results["files"] = files
    return results


if __name__ == "__main__":
    sys.exit(run_cli(main, NAME, __doc__, quick_help="64 random points instead of 2000"))
