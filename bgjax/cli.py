"""The `bgjax` command: a thin face over the library's layers."""

import argparse
import contextlib
import os
import sys
import typing

import numpy as np

import bgjax


class _UsageError(Exception):
    """A mistake in the command line or in a file it names, found by the command itself."""


def _enable_x64():
    import jax

    jax.config.update("jax_enable_x64", True)


def _format_matrix(a, rows, cols) -> str:
    width = max(len(c) for c in cols) + 2
    head = " " * 11 + "".join(f"{c:>{max(width, 11)}}" for c in cols)
    lines = [head]
    for r, row in zip(rows, np.asarray(a)):
        lines.append(f"{r:>11}" + "".join(f"{v:>{max(width, 11)}.5f}" for v in row))
    return "\n".join(lines)


def kinematics(args: argparse.Namespace) -> int:
    """A_m of both suspensions at a default pose, checked against autodiff; with `--curves`
    the kinematic curves of a vehicle's corner modules, with `--design` a geometry design."""
    _enable_x64()
    if args.curves and args.design is not None:
        raise _UsageError("--curves and --design are two tasks; give one of them")
    if args.curves:
        return _curves_command(args)
    if args.design is not None:
        return _geometry_command(args)
    if args.vehicle is not None:
        raise _UsageError("--vehicle goes with --curves or --design")
    axle = bgjax.SwingAxle(r1=0.25, r2=0.20, r4=0.40)
    dw = bgjax.DoubleWishbone(r1=0.25, r2=0.20, r4=0.40, r5=0.30, r7=0.10, r8=0.30414, rho4=-1.7359)
    # Both mechanisms in one compiled program: eagerly, each small operation would be a
    # program of its own (compiled, and looked up in the cache, one by one).
    (st, a_sa, err_sa), (st_dw, a_dw, err_dw) = _kinematic_checks(axle, dw)
    err_sa, err_dw = float(err_sa), float(err_dw)
    print(
        "Swing axle (r1 = 0.25, r2 = 0.20, r4 = 0.40 m), L = (0.25, 0.45), E = (0, 0), G_z = 0.02 m"
    )
    print(
        f"  pose: beta5 = {float(st.beta5):.5f}, beta6 = {float(st.beta6):.5f}, "
        f"beta1 = {float(st.beta1):.5f}, G_y = {float(st.G_y):.5f}"
    )
    print("  A_m (eq. 4.37), by loop elimination:")
    print(_format_matrix(a_sa, axle.output_names, axle.input_names))
    print(f"  max |A_m - jacfwd(position kinematics)| = {err_sa:.2e}\n")
    print(
        "Double wishbone (r5 = 0.30, r7 = 0.10, r8 = 0.304 m, rho4 = -1.736 rad), "
        "J = (0.05, 0.30), R_z = 0.02 m"
    )
    print(
        f"  pose: beta5 = {float(st_dw.beta5):.5f}, beta7 = {float(st_dw.beta7):.5f}, "
        f"beta8 = {float(st_dw.beta8):.5f}, R_y = {float(st_dw.R_y):.5f}"
    )
    print("  A_m (eq. 4.44), by loop elimination:")
    print(_format_matrix(a_dw, dw.output_names, dw.input_names))
    print(f"  max |A_m - jacfwd(position kinematics)| = {err_dw:.2e}")
    ok = err_sa < 1e-10 and err_dw < 1e-10
    print("\nA_m equals the Jacobian of the position kinematics:", "yes" if ok else "NO")
    return 0 if ok else 1


@bgjax.stored_jit
def _kinematic_checks(axle, dw):
    """Per mechanism `(pose, A_m, max |A_m − jacfwd(position kinematics)|)` at the default
    poses of `bgjax kinematics`."""
    import jax
    import jax.numpy as jnp

    L, E, G_z = jnp.array([0.25, 0.45]), jnp.array([0.0, 0.0]), jnp.asarray(0.02)
    st = axle.solve_position(L, E, G_z)
    a_sa = axle.kinematic_matrix(st)
    x = jnp.concatenate([L, E, G_z[None]])
    jac = jax.jacfwd(lambda y: axle.position_outputs(y[0:2], y[2:4], y[4]))(x)
    J, R_z = jnp.array([0.05, 0.30]), jnp.asarray(0.02)
    st_dw = dw.solve_position(J, L, E, R_z)
    a_dw = dw.kinematic_matrix(st_dw)
    x = jnp.concatenate([J, L, E, R_z[None]])
    jac_dw = jax.jacfwd(lambda y: dw.position_outputs(y[0:2], y[2:4], y[4:6], y[6]))(x)
    return ((st, a_sa, jnp.max(jnp.abs(a_sa - jac))),
            (st_dw, a_dw, jnp.max(jnp.abs(a_dw - jac_dw))))  # fmt: skip


# `bgjax kinematics --curves / --design`: corner modules of a full car
_MECHANISMS = {"swing-axle": "SwingAxleSuspension", "double-wishbone": "DoubleWishboneSuspension"}
_AXLE_PARTNER = {"FL": "FR", "FR": "FL", "RL": "RR", "RR": "RL"}


def _parse_travel(text: str):
    """`from:to[:points]` in metres from the design position, e.g. `-0.08:0.08:17`."""
    parts = text.split(":")
    try:
        values = [float(v) for v in parts]
    except ValueError:
        values = []
    if len(values) not in (2, 3) or not values[0] < values[1]:
        raise _UsageError(f"--travel must be FROM:TO[:POINTS] in metres, FROM < TO, got {text!r}")
    points = int(values[2]) if len(values) == 3 else 17
    if len(values) == 3 and (points != values[2] or points < 2):
        raise _UsageError(f"--travel: POINTS must be an integer >= 2, got {parts[2]!r}")
    return np.linspace(values[0], values[1], points)


def _corner_modules(vehicle, label: str) -> dict:
    """Corner name → geometry module (swing axle, double wishbone) of a full car."""
    import bgjax

    if not isinstance(vehicle, bgjax.FullCar):
        raise _UsageError(
            f"{label} holds a {type(vehicle).__name__}, which has no corner modules; "
            "kinematic curves are of a full car's swing-axle or double-wishbone corners "
            "(bgjax vehicle --suspensions double-wishbone writes one)"
        )
    kinds = (bgjax.SwingAxleSuspension, bgjax.DoubleWishboneSuspension)
    return {c: s for c, s in zip(bgjax.CORNERS, vehicle.suspensions or ()) if isinstance(s, kinds)}


def _points(module) -> dict:
    import bgjax

    names = ("L", "E") if isinstance(module, bgjax.SwingAxleSuspension) else ("J", "L", "E")
    return {n: np.asarray(getattr(module, n)) for n in names}


def _wheel_height(module) -> float:
    import bgjax

    return float(module.G_z if isinstance(module, bgjax.SwingAxleSuspension) else module.R_z)


def _curves_command(args) -> int:
    from pathlib import Path

    import jax

    import bgjax

    out = Path(args.out or "kinematic_curves.png")
    if out.exists() and not args.force:
        raise _UsageError(f"{out} exists; pass --force to replace it")
    travel = _parse_travel(args.travel)
    if args.vehicle is None:
        modules = {
            name: bgjax.example_full_car(name).suspensions[0] for name in _MECHANISMS
        }  # the example car's corners
    else:
        vehicle = bgjax.load_vehicle(args.vehicle)
        corners = _corner_modules(vehicle, f"--vehicle {args.vehicle}")
        if not corners:
            raise _UsageError(
                f"--vehicle {args.vehicle}: no corner has a geometry module (swing axle or "
                "double wishbone); its corners are direct suspensions, without kinematic curves"
            )
        # Corners that hold the same module share one curve (a mirrored axle).
        groups = {}
        for corner, module in corners.items():
            key = repr([np.asarray(x).tolist() for x in jax.tree_util.tree_leaves(module)])
            groups.setdefault(key, ([], module))[0].append(corner)
        modules = {",".join(names): module for names, module in groups.values()}
    datasets = {}
    for label, module in modules.items():
        base = _wheel_height(module)
        ds = bgjax.kinematic_curves(module.geometry, travel=base + travel, **_points(module),
                                    wheel_radius=args.wheel_radius, design_travel=base)  # fmt: skip
        datasets[f"{label} ({type(module.geometry).__name__})"] = ds
        print(f"{label}: {type(module.geometry).__name__}, wheel travel from the design position")
        print("  travel [mm]  camber [deg]  camber gain [deg/10mm]  roll centre [mm]  motion ratio")
        for i in sorted({0, travel.size // 2, travel.size - 1}):
            print(
                f"  {1e3 * travel[i]:+11.1f}  {np.degrees(float(ds['camber'][i])):12.3f}  "
                f"{np.degrees(float(ds['camber_gain'][i])) * 0.01:22.3f}  "
                f"{1e3 * float(ds['roll_centre_height'][i]):16.1f}  "
                f"{float(ds['motion_ratio'][i]):12.4f}"
            )
    bgjax.plot_kinematic_curves(datasets, out, overwrite=args.force,
                                title="kinematic curves over the wheel travel")  # fmt: skip
    print(f"curves plotted to {out}")
    return 0


_DESIGN_KEYS = ("mechanism", "corner", "travel", "wheel_radius", "spring_rate", "free", "targets")


def _read_design(path: str) -> dict:
    import json

    try:
        with open(path, encoding="utf-8") as f:
            spec = json.load(f)
    except json.JSONDecodeError as error:
        raise _UsageError(f"{path}: not valid JSON ({error})") from None
    if not isinstance(spec, dict):
        raise _UsageError(f"{path}: expected a JSON object with {', '.join(_DESIGN_KEYS)}")
    unknown = sorted(set(spec) - set(_DESIGN_KEYS))
    if unknown:
        raise _UsageError(
            f"{path}: unknown key(s) {', '.join(map(repr, unknown))}; the keys are "
            f"{', '.join(_DESIGN_KEYS)}"
        )
    for key in ("free", "targets"):
        if key not in spec:
            raise _UsageError(f"{path}: {key!r} is missing")
    return spec


def _design_targets(spec: dict, path: str) -> dict:
    import bgjax

    if not isinstance(spec["targets"], dict):
        raise _UsageError(f"{path}: 'targets' must be an object of curve name to target")
    out = {}
    for name, t in spec["targets"].items():
        if isinstance(t, dict):
            extra = sorted(set(t) - {"value", "tolerance", "weight"})
            if extra or "value" not in t:
                raise _UsageError(
                    f"{path}: target {name!r} takes value, tolerance and weight"
                    + (f", not {', '.join(map(repr, extra))}" if extra else "; value is missing")
                )
            out[name] = bgjax.CurveTarget(t["value"], t.get("tolerance"), t.get("weight", 1.0))
        elif isinstance(t, int | float | list) and not isinstance(t, bool):
            out[name] = t
        else:
            raise _UsageError(f"{path}: target {name!r} must be a number, a list or an object")
    return out


def _design_travel(spec: dict, path: str):
    travel = spec.get("travel", {"from": -0.08, "to": 0.08, "points": 17})
    if isinstance(travel, dict):
        if set(travel) - {"from", "to", "points"} or not {"from", "to"} <= set(travel):
            raise _UsageError(f'{path}: \'travel\' is {{"from", "to", "points"}} or a list')
        return _parse_travel(f"{travel['from']}:{travel['to']}:{travel.get('points', 17)}")
    if isinstance(travel, list):
        return np.asarray(travel, dtype=float)
    raise _UsageError(f'{path}: \'travel\' is {{"from", "to", "points"}} or a list [m]')


def _geometry_command(args) -> int:
    import dataclasses
    from pathlib import Path

    import bgjax

    path = args.design
    out = Path(args.out or "bgjax-geometry")
    if out.exists() and not args.force:
        raise _UsageError(f"output folder {out} exists; pass --force to replace it")
    spec = _read_design(path)
    if args.vehicle is None:
        mechanism = spec.get("mechanism", "double-wishbone")
        if mechanism not in _MECHANISMS:
            raise _UsageError(
                f"{path}: 'mechanism' must be {' or '.join(map(repr, _MECHANISMS))}, "
                f"got {mechanism!r}"
            )
        vehicle = bgjax.example_full_car(mechanism)
        label = f"the example {mechanism} car"
    else:
        vehicle = bgjax.load_vehicle(args.vehicle)
        label = f"--vehicle {args.vehicle}"
    corner = spec.get("corner", "FL")
    if corner not in bgjax.CORNERS:
        raise _UsageError(f"{path}: 'corner' must be one of {', '.join(bgjax.CORNERS)}, got "
                          f"{corner!r}")  # fmt: skip
    corners = _corner_modules(vehicle, label)
    if corner not in corners:
        raise _UsageError(f"{label}: corner {corner} has no geometry module to design")
    free = spec["free"]
    if not isinstance(free, list):
        raise _UsageError(f'{path}: \'free\' must be a list of names, e.g. ["J", "r5"]')
    result = bgjax.design_geometry(
        corners[corner],
        targets=_design_targets(spec, path),
        free=free,
        travel=_design_travel(spec, path),
        wheel_radius=float(spec.get("wheel_radius", 0.3)),
        spring_rate=None if spec.get("spring_rate") is None else float(spec["spring_rate"]),
    )
    print(result.format_table())
    # The designed module at the corner and its axle partner (the full car mirrors it).
    suspensions = list(vehicle.suspensions)
    for c in (corner, _AXLE_PARTNER[corner]):
        if c in corners:
            suspensions[bgjax.CORNERS.index(c)] = result.suspension
    designed = dataclasses.replace(vehicle, suspensions=suspensions)
    extra = {"targets_file": str(path), "corner": corner}
    if args.vehicle is not None:
        extra["vehicle"] = str(args.vehicle)
    bgjax.write_geometry_report(out, result, vehicle=designed, force=args.force, extra=extra)
    print(f"report written to {out}/ (vehicle.json: the car with the designed {corner} axle)")
    return 0 if result.met else 1


_MODELS = {
    "quarter-car": ("example_quarter_car", "quarter_car"),
    "half-car": ("example_half_car", "roll_half_car"),
    "full-car": ("example_full_car", "full_car"),
}
_DEFAULT_FREE = {"quarter-car": "k_s,b_s", "half-car": "k_1,k_2,b_1,b_2", "full-car": "k_s,b_s"}
_SAMPLE_START = 1.3  # the sample fit starts 30 % off the truth (alternately above and below)
# `bgjax vehicle --model`: the fit's models, and the half car with its nonlinear kinematics
_TEMPLATES = {
    **{name: factory for name, (factory, _) in _MODELS.items()},
    "nonlinear-half-car": "example_nonlinear_half_car",
}


def _model_name(vehicle) -> str:
    """The `--model` whose ride data a vehicle fits (the nonlinear half car's are the half
    car's)."""
    import bgjax

    for cls, name in (
        (bgjax.QuarterCar, "quarter-car"),
        (bgjax.HalfCar, "half-car"),
        (bgjax.NonlinearHalfCar, "half-car"),
        (bgjax.FullCar, "full-car"),
    ):
        if isinstance(vehicle, cls):
            return name
    raise _UsageError(f"a {type(vehicle).__name__} is not a vehicle the command line fits")


def _start_vehicle(args, default_model: str):
    """`(vehicle, model name)`: the `--vehicle` file's, or the example car of `--model`; a
    `--model` that contradicts the file is an error."""
    import bgjax

    if args.vehicle is None:
        name = args.model or default_model
        return getattr(bgjax, _MODELS[name][0])(), name
    vehicle = bgjax.load_vehicle(args.vehicle)
    name = _model_name(vehicle)
    if args.model is not None and args.model != name:
        raise _UsageError(
            f"--model {args.model} does not match --vehicle {args.vehicle}, which "
            f"holds a {type(vehicle).__name__} (--model {name}); leave --model out"
        )
    return vehicle, name


def _parse_free(text: str) -> dict:
    """`"k_1,b_1,alpha=0.1:1.5"` -> `{"k_1": None, "b_1": None, "alpha": (0.1, 1.5)}`."""
    out = {}
    for item in (p.strip() for p in text.split(",")):
        if not item:
            continue
        name, _, bounds = item.partition("=")
        if bounds:
            try:
                lo, hi = (float(b) for b in bounds.split(":"))
            except ValueError:
                raise _UsageError(
                    f"--free: bounds of {name.strip()!r} must read lo:hi, got {bounds!r}"
                ) from None
            out[name.strip()] = (lo, hi)
        else:
            out[name.strip()] = None
    return out


def _check_free(model, model_name: str, paths, option: str) -> None:
    """Each path names a numeric parameter of the model; else an error listing those it has
    (checked here, before any progress bar, so that the error is the only line printed)."""
    import bgjax

    known = bgjax.parameter_paths(model)
    for path in paths:
        if path in known:
            continue
        names = [p for p in known if "." not in p and "[" not in p]
        parts = list(dict.fromkeys(p.split(".")[0].split("[")[0] for p in known if p not in names))
        into = f", or a path into {', '.join(parts)}" if parts else ""
        raise _UsageError(
            f"{option}: {path!r} is not a parameter of the {model_name} model "
            f"({type(model).__name__}); its parameters are {', '.join(names)}{into}"
        )


def _check_layout(data, model_name: str) -> None:
    """The ride data have the wheel layout of `--model`; else an error naming the file, the
    layout it holds and the `--model` that fits it (`bgjax.fit` would only see foreign
    channels, or for a half car's channels in a full car's fit, road inputs of the wrong
    shape)."""
    from pathlib import Path

    import bgjax

    layout = _MODELS[model_name][1]
    held = bgjax.ride_data_layout(data)
    if held != layout:
        fits = next(name for name, (_, spec) in _MODELS.items() if spec == held)
        what = "folder" if Path(data).is_dir() else "file"
        raise _UsageError(
            f"{data}: the {what} holds {held!r} ride data, which --model {model_name} does "
            f"not fit (it needs {layout!r}); pass --model {fits}"
        )


def _read_starts(path: str, free_paths) -> dict:
    """The `--start` file: a JSON object from free parameter path to a number (or a list)."""
    import json
    from pathlib import Path

    try:
        starts = json.loads(Path(path).read_text(encoding="utf-8"))
    except json.JSONDecodeError as error:
        raise _UsageError(
            f"{path}: not valid JSON: {error.msg} (line {error.lineno}, column {error.colno})"
        ) from None
    if not isinstance(starts, dict):
        raise _UsageError(
            f'{path}: the start values must be a JSON object {{"parameter": value, ...}}'
        )
    for name in starts:
        if name not in free_paths:
            raise _UsageError(
                f"--start {path}: {name!r} is not a free parameter (--free "
                f"{','.join(free_paths)}); the values of the other parameters belong in a "
                "vehicle file (--vehicle; `bgjax vehicle` writes one to start from)"
            )
    return starts


def fit_command(args: argparse.Namespace) -> int:
    """Fit suspension parameters to ride data (the package's sample dataset by default)."""
    _enable_x64()
    import json
    import warnings
    from pathlib import Path

    from tqdm.auto import tqdm

    import bgjax

    # Everything the command line names is checked before the fit starts, and nothing is
    # written before the report, which goes into place whole: a failed run leaves no folder.
    out = Path(args.out)
    if out.exists() and not args.force:
        raise _UsageError(f"output folder {out} exists; pass --force to replace it")
    truth = None
    if args.data is None:
        data_dir = Path(bgjax.__file__).resolve().parent / "data"
        record = json.loads((data_dir / "sample_ride_truth.json").read_text())
        data, sample_model = data_dir / "sample_ride", record["model"]
        truth = record["truth"]
        model, model_name = _start_vehicle(args, sample_model)
        if model_name != sample_model:
            raise _UsageError(
                f"the sample dataset is {sample_model} ride data, which a "
                f"{type(model).__name__} (--model {model_name}) does not fit; "
                "give ride data to fit"
            )
        free = args.free or ",".join(record["free"])
        print(
            f"No data given: fitting the sample dataset ({data.name}), a {model_name} with "
            f"known parameters."
        )
    else:
        data = Path(args.data)
        model, model_name = _start_vehicle(args, "full-car")
        free = args.free or _DEFAULT_FREE[model_name]
    try:
        runs = bgjax.load_ride_data(data)
    except ImportError as error:  # an MDF4 file without the optional extra: says which
        raise _UsageError(str(error)) from error
    _check_layout(data, model_name)
    layout = _MODELS[model_name][1]
    free_spec = _parse_free(free)
    free_paths = list(free_spec)
    _check_free(model, model_name, free_paths, "--free")
    if args.start:
        starts = _read_starts(args.start, free_paths)
    elif truth is not None and args.vehicle is None:
        starts = {
            p: truth[p] * (_SAMPLE_START if i % 2 == 0 else 1 / _SAMPLE_START)
            for i, p in enumerate(free_paths)
            if p in truth
        }
        for p, bounds in free_spec.items():  # keep the start inside its bounds
            if bounds is not None and p in starts:
                starts[p] = min(
                    max(starts[p], bounds[0] + 0.05 * (bounds[1] - bounds[0])),
                    bounds[1] - 0.05 * (bounds[1] - bounds[0]),
                )
    else:
        starts = {}
    try:
        model = bgjax.with_parameters(model, starts)
    except ValueError as error:
        where = f"--start {args.start}" if args.start else "the start values"
        raise _UsageError(f"{where}: {error}") from None
    bgjax.ParameterSpace(model, free_spec)  # bounds, repeats and start values, as the fit does
    road_free = all(not r.has_road for r in runs)
    max_steps = args.max_steps or (400 if road_free else 100)
    bar = tqdm(total=max_steps, desc="fit", unit="it", leave=False)

    def progress(step, loss):
        bar.update(1)
        bar.set_postfix(loss=f"{loss:.4g}")

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", bgjax.IdentifiabilityWarning)
            result = bgjax.fit(
                model,
                runs,
                free=free_spec,
                initial_state=args.initial_state,
                max_steps=max_steps,
                n_starts=args.starts,
                progress=progress,
            )
    finally:
        bar.close()
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    simulated = result.simulate(runs)  # each run from the initial state the fit found
    print(f"{result.reason} after {result.n_steps} iterations; loss {result.loss:.6g}")
    print(bgjax.format_fit_table(result, bgjax.PARAMETER_UNITS, truth))
    extra = {"model": model_name, "data": str(data), "layout": layout}
    if args.vehicle is not None:
        extra["vehicle"] = str(args.vehicle)
    bgjax.write_fit_report(
        out,
        result,
        runs,
        simulated,
        units=bgjax.PARAMETER_UNITS,
        truth=truth,
        force=args.force,
        extra=extra,
    )
    print(f"report written to {out}/ (result.json, table.txt, plots)")
    return 0 if result.converged else 1


def design_command(args: argparse.Namespace) -> int:
    """Optimise suspension parameters for comfort under working-space and tyre-load limits."""
    _enable_x64()
    from pathlib import Path

    import jax
    import numpy as np

    import bgjax

    # as for `fit`: the command line is checked first, and the report is written whole or not
    out = Path(args.out)
    if out.exists() and not args.force:
        raise _UsageError(f"output folder {out} exists; pass --force to replace it")
    vehicle, model_name = _start_vehicle(args, "quarter-car")
    if isinstance(vehicle, bgjax.NonlinearHalfCar):
        raise _UsageError(
            f"--vehicle {args.vehicle}: design works on the linear models "
            "(QuarterCar, HalfCar, FullCar), not on a NonlinearHalfCar"
        )
    classes = _road_classes(args.road_classes, "--road-classes")
    speeds = _parse_speeds(args.speeds)
    free = _parse_free(args.free or _DEFAULT_FREE[model_name])
    _check_free(vehicle, model_name, free, "--free")
    bgjax.ParameterSpace(vehicle, free)
    physical = {}
    if args.max_static_sag > 0:
        physical["static_sag"] = args.max_static_sag
    if args.bounce_frequency.strip().lower() not in ("", "off", "none"):
        physical["body_bounce_frequency"] = _parse_range(args.bounce_frequency)
    spectra = [bgjax.ISO8608Road(c, tracks=bgjax.IndependentTracks()) for c in classes]
    if args.evaluation == "spectral":
        roads = spectra
    else:  # one realisation of each road, simulated
        if not args.road_length > 0:
            raise _UsageError(f"--road-length must be positive [m], got {args.road_length}")
        roads = [
            road.profile(jax.random.key(i), length=args.road_length, spacing=0.05)
            for i, road in enumerate(spectra)
        ]
    # the rear wheels follow the front ones over the vehicle's own wheelbase
    wheelbase = float(vehicle.a + vehicle.b) if isinstance(vehicle, bgjax.FullCar) else None
    kw = dict(
        free=free,
        limits={"working_space_rms": args.max_working_space, "tyre_load_ratio": args.max_tyre_load},
        steps=args.steps,
        road_labels=[f"class {c}" for c in classes],
        wheelbase=wheelbase,
        physical_limits=physical,
    )
    result = bgjax.design(vehicle, roads, speeds, progress=True, **kw)
    print(result.format_table())
    front = None
    if args.pareto_points > 1:
        front = bgjax.pareto_front(
            vehicle,
            roads,
            speeds,
            weights=np.linspace(0.0, 1.0, args.pareto_points),
            progress=True,
            **kw,
        )
        print(front.format_table())
    extra = {"model": model_name, "road_classes": classes, "speeds": speeds,
             "evaluation": args.evaluation}  # fmt: skip
    if args.evaluation == "time":
        extra["road_length"] = args.road_length
    if args.vehicle is not None:
        extra["vehicle"] = str(args.vehicle)
    bgjax.write_design_report(out, result, front, force=args.force, extra=extra)
    print(f"report written to {out}/")
    return 0 if result.satisfied else 1


def _road_classes(text: str, option: str) -> list[str]:
    classes = [c.strip().upper() for c in text.split(",") if c.strip()]
    if not classes or any(len(c) != 1 or c not in "ABCDEFGH" for c in classes):
        raise _UsageError(
            f"{option} must be ISO 8608 classes A to H, comma-separated, got {text!r}"
        )
    return classes


def _parse_speeds(text: str) -> list[float]:
    """`10,20,30` or `FROM:TO:COUNT` (e.g. `10:40:7`) [m/s], each finite and positive."""
    try:
        if ":" in text:
            lo, hi, count = text.split(":")
            if int(count) < 1 or float(count) != int(count):
                raise ValueError
            speeds = np.linspace(float(lo), float(hi), int(count)).tolist()
        else:
            speeds = [float(v) for v in text.split(",")]
    except ValueError:
        raise _UsageError(
            f"--speeds must be comma-separated numbers or FROM:TO:COUNT [m/s], got {text!r}"
        ) from None
    bad = [v for v in speeds if not (np.isfinite(v) and v > 0)]
    if bad:
        raise _UsageError(f"--speeds must be positive [m/s], got {', '.join(map(str, bad))}")
    return speeds


def _parse_range(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise _UsageError(f"--bounce-frequency must read LO:HI [Hz], got {text!r}") from None
    if not (0 < lo < hi < np.inf):
        raise _UsageError(f"--bounce-frequency must satisfy 0 < LO < HI [Hz], got {text!r}")
    return lo, hi


_TRACKS = {"independent": "IndependentTracks", "identical": "IdenticalTracks"}


def ride_command(args: argparse.Namespace) -> int:
    """Spectral ride metrics of a vehicle on an ISO 8608 road at several speeds, with
    transmissibility and Wk-weighted PSD plots."""
    _enable_x64()
    import json
    from pathlib import Path

    import jax
    import jax.numpy as jnp

    import bgjax

    out = Path(args.out)
    if out.exists() and not args.force:
        raise _UsageError(f"output folder {out} exists; pass --force to replace it")
    vehicle, model_name = _start_vehicle(args, "full-car")
    if isinstance(vehicle, bgjax.NonlinearHalfCar):
        raise _UsageError(
            f"--vehicle {args.vehicle}: ride works on the linear models (QuarterCar, HalfCar, "
            "FullCar), not on a NonlinearHalfCar"
        )
    if "," in args.road_class:
        raise _UsageError(f"--road-class takes one ISO 8608 class, got {args.road_class!r}")
    road_class = _road_classes(args.road_class, "--road-class")[0]
    speeds = _parse_speeds(args.speeds)
    road = bgjax.ISO8608Road(road_class, tracks=getattr(bgjax, _TRACKS[args.tracks])())
    # checked once, eagerly (a clear error for an unstable vehicle); then one vmapped call
    bgjax.spectral_ride_metrics(vehicle, speeds[0], road_class=road_class, tracks=road.tracks)
    fine = bgjax.SpectralQuadrature(panels=96, order=4)  # for the PSD plot only
    plotted = bgjax.ISO8608Road(road_class, tracks=road.tracks, quadrature=fine)
    v = jnp.asarray(speeds)
    metrics = jax.jit(jax.vmap(lambda s: road.ride_metrics(vehicle, s)))(v)
    _, spectra = jax.jit(jax.vmap(lambda s: plotted.ride_metrics(vehicle, s, return_psd=True)))(v)
    order = ("comfort_wk", "_acceleration_rms", "working_space_rms", "tyre_load_ratio")
    rank = lambda n: next(i for i, key in enumerate(order) if key in n)  # noqa: E731
    metrics = {k: np.asarray(metrics[k]) for k in sorted(metrics, key=rank)}
    names = list(metrics)
    head = ["speed [m/s]"] + names
    rows = [[f"{s:.4g}"] + [f"{metrics[n][i]:.5g}" for n in names] for i, s in enumerate(speeds)]
    widths = [max(len(str(r[j])) for r in [head] + rows) for j in range(len(head))]
    table = "\n".join("  ".join(str(c).rjust(w) for c, w in zip(r, widths)) for r in [head] + rows)
    title = (
        f"{type(vehicle).__name__} on an ISO 8608 class {road_class} road "
        f"({args.tracks} tracks): spectral ride metrics (exact expectations)"
    )
    print(title)
    print(table)
    model = vehicle.linear_model()
    body = [n for n in ("heave_acceleration", "roll_acceleration", "pitch_acceleration")
            if n in model.output_names] or ["sprung_acceleration"]  # fmt: skip
    frequencies = np.geomspace(0.1, 50.0, 600)
    response = np.asarray(
        bgjax.frequency_response(
            vehicle, frequencies, inputs=model.road_inputs, outputs=tuple(body)
        )
    )
    with _fresh_folder(out) as tmp:
        _plot_transmissibility(tmp / "transmissibility.png", frequencies, response, body,
                               model.road_inputs, type(vehicle).__name__)  # fmt: skip
        _plot_wk_psd(tmp / "wk_psd.png", spectra, speeds, road_class)
        record = {
            "model": model_name,
            "road_class": road_class,
            "tracks": args.tracks,
            "speeds": speeds,
            "metrics": {k: x.tolist() for k, x in metrics.items()},
        }
        if args.vehicle is not None:
            record["vehicle"] = str(args.vehicle)
        (tmp / "ride.json").write_text(json.dumps(record, indent=2) + "\n")
        (tmp / "table.txt").write_text(title + "\n" + table + "\n")
    print(f"report written to {out}/ (ride.json, table.txt, transmissibility.png, wk_psd.png)")
    return 0


@contextlib.contextmanager
def _fresh_folder(out):
    """A new folder beside `out` to write into, which replaces `out` when the block ends
    without an error (and is removed when it raises)."""
    import shutil
    import tempfile
    from pathlib import Path

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}-", dir=out.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if out.exists():
        shutil.rmtree(out)
    os.replace(tmp, out)


def _plot_transmissibility(path, frequencies, response, body, inputs, vehicle_name):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(body), 1, figsize=(7, 2.6 * len(body) + 0.6), sharex=True,
                             squeeze=False)  # fmt: skip
    for row, name in enumerate(body):
        ax = axes[row, 0]
        for col, wheel in enumerate(inputs):
            ax.loglog(frequencies, np.abs(response[:, row, col]), lw=1.0, label=wheel)
        unit = "(rad/s²)/m" if name.startswith(("roll", "pitch")) else "(m/s²)/m"
        ax.set_ylabel(f"|{name.replace('_acceleration', '')}| [{unit}]")
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=7, ncol=2)
    axes[0, 0].set_title(f"{vehicle_name}: body acceleration per road height under each wheel",
                         fontsize=10)  # fmt: skip
    axes[-1, 0].set_xlabel("frequency [Hz]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_wk_psd(path, spectra, speeds, road_class):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f, psd = np.asarray(spectra.frequencies), np.asarray(spectra.psd[..., 0])
    fig, ax = plt.subplots(figsize=(7, 4))
    for i, speed in enumerate(speeds):
        ax.loglog(f[i], psd[i], lw=1.0, label=f"{speed:.3g} m/s")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("Wk-weighted body acceleration PSD [(m/s²)²/Hz]")
    ax.set_title(f"ISO 8608 class {road_class}: Wk-weighted vertical acceleration", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def vehicle_command(args: argparse.Namespace) -> int:
    """Write a vehicle file to start from: the example car of `--model`, every parameter with
    its value, unit and meaning."""
    _enable_x64()
    from pathlib import Path

    import bgjax

    if args.suspensions != "direct" and args.model != "full-car":
        raise _UsageError(
            f"--suspensions {args.suspensions} is for --model full-car; the "
            f"{args.model}'s geometry is part of its parameters"
        )
    factory = getattr(bgjax, _TEMPLATES[args.model])
    vehicle = factory(args.suspensions) if args.model == "full-car" else factory()
    description = (
        f"bgjax vehicle file: the example {args.model} (bgjax vehicle --model "
        f"{args.model}); edit the values, in SI units, to describe your own car"
    )
    if args.out is None:
        sys.stdout.write(bgjax.vehicle_to_json(vehicle, description=description))
        return 0
    out = Path(args.out)
    if out.exists() and not args.force:
        raise _UsageError(f"{out} exists; pass --force to replace it")
    bgjax.save_vehicle(out, vehicle, overwrite=args.force, description=description)
    print(f"vehicle file written to {out}")
    return 0


# The errors that a user's input causes, reported in one line with exit status 2. ValueError
# is how the library rejects an argument or a file (RideDataError and json's errors are
# ValueErrors), OSError is the file system's answer about a path the user named. Anything else
# (a TypeError, a KeyError, a solver's RuntimeError ...) is a bug in bgjax and keeps its
# traceback.
_USER_ERRORS = (_UsageError, ValueError, OSError)


def _one_line(error: BaseException) -> str:
    """The error's message on one line: an OSError as `path: reason`, without its errno;
    lines of a multi-line message joined (with '; ' where a line ends without a stop)."""
    if isinstance(error, OSError) and error.strerror and error.filename is not None:
        text = f"{error.filename}: {error.strerror[:1].lower()}{error.strerror[1:]}"
    else:
        text = str(error) or type(error).__name__
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    out = lines[0] if lines else type(error).__name__
    for line in lines[1:]:
        out += (" " if out[-1] in ".:;," else "; ") + line
    return out


class _Parser(argparse.ArgumentParser):
    """argparse, with its usage errors in the same one-line form as every other error."""

    def error(self, message):
        self.exit(2, f"error: {message} (see {self.prog} --help)\n")


def run() -> typing.NoReturn:
    """The `bgjax` program (the console script and `python -m bgjax`): the process-wide
    settings of [`configure_process`][], then [`main`][], then a prompt exit (`_exit`)."""
    configure_process()
    _exit(main())


def _exit(code: int) -> typing.NoReturn:
    """End the process once its work is done: flush the standard streams, run the `atexit`
    handlers (JAX's among them), then leave without the interpreter's finalisation.

    That finalisation frees every object one by one and runs the XLA client's destructors:
    about 0.5 s after a fit, a tenth of a second run, for memory the operating system takes
    back at once (as compilers leave their memory unfreed at exit). Every file the command
    writes is closed before `main` returns."""
    import atexit

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: what it held is lost either way
            code = code or 1
    atexit._run_exitfuncs()
    os._exit(code)


def configure_process(cache_dir: str | None = None) -> str | None:
    """Process-wide settings for the command line, which a library must not make on import.

    - JAX's persistent compilation cache, so that a second run with the same shapes loads
      its compiled programs instead of compiling them again: in `cache_dir`, else
      `$BGJAX_CACHE_DIR`, else `$XDG_CACHE_HOME/bgjax/jax` (`~/.cache/bgjax/jax`);
      `BGJAX_CACHE_DIR=off` disables it.
    - equinox's run-time checks without host callbacks (as `EQX_ON_ERROR=nan`, unless that
      variable is set): JAX cannot store a program that calls back into Python, and every
      compiled model holds such checks. The command line checks its inputs before it compiles
      anything (ride data, vehicle files, parameters and start values, through the models'
      own constructors), an optimiser's invalid trial points are failed evaluations either
      way, and simulations report failure in their `success` flag. `EQX_ON_ERROR=raise`
      restores raising checks (and leaves the programs that hold them uncached).

    **Returns:** the cache folder, or `None` when the cache is off.
    """
    if "EQX_ON_ERROR" not in os.environ:
        # equinox reads the variable into this module global when it is imported (here,
        # already: with the package); its error functions look it up at each call. Where a
        # later equinox keeps it elsewhere, the checks stay as they are (and uncached).
        try:
            import equinox._errors as errors
        except ImportError:
            errors = None
        if errors is not None and hasattr(errors, "EQX_ON_ERROR"):
            errors.EQX_ON_ERROR = "nan"
    cache = cache_dir if cache_dir is not None else os.environ.get("BGJAX_CACHE_DIR")
    if cache is None:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"),
                                                                ".cache")  # fmt: skip
        cache = os.path.join(base, "bgjax", "jax")
    if cache.strip().lower() in ("", "off", "0", "none", "false"):
        return None
    import jax

    jax.config.update("jax_compilation_cache_dir", cache)
    # Cache every program: the command line compiles many small ones.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    # ... and the traced programs themselves: a second run neither traces nor lowers them.
    import bgjax

    bgjax.enable_program_store(cache)
    return cache


def main(argv: list[str] | None = None) -> int:
    parser = _Parser(
        prog="bgjax", description="Differentiable vehicle ride dynamics (bond-graph method)."
    )
    debug_help = "on an error, show the traceback instead of a one-line message"
    parser.add_argument("--debug", action="store_true", help=debug_help)
    # also after the subcommand; SUPPRESS keeps a subcommand from resetting `bgjax --debug`
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=debug_help)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser(
        "kinematics",
        parents=[common],
        help="kinematic matrices of both suspensions, checked; kinematic curves; geometry design",
    )
    p.add_argument(
        "--curves",
        action="store_true",
        help="plot the kinematic curves of the --vehicle file's corner modules (default: the "
        "example swing axle and double wishbone)",
    )
    p.add_argument(
        "--design",
        default=None,
        metavar="TARGETS.json",
        help="design a corner's geometry to the targets in this JSON file and write its report",
    )
    p.add_argument(
        "--vehicle", default=None, help="vehicle file (JSON or TOML) whose corners to use"
    )
    p.add_argument(
        "--travel",
        default="-0.08:0.08:17",
        help="--curves: wheel travel FROM:TO[:POINTS] from the design position [m]",
    )
    p.add_argument(
        "--wheel-radius", type=float, default=0.3, help="--curves: wheel radius [m] (default 0.3)"
    )
    p.add_argument(
        "--out",
        default=None,
        help="--curves: the PNG file (default kinematic_curves.png); --design: the report "
        "folder (default bgjax-geometry)",
    )
    p.add_argument("--force", action="store_true", help="replace an existing output")
    p.set_defaults(func=kinematics)
    p = sub.add_parser("fit", parents=[common], help="fit suspension parameters to ride data")
    p.add_argument(
        "data",
        nargs="?",
        default=None,
        help="ride-data file or folder (default: the package's sample dataset)",
    )
    p.add_argument(
        "--model",
        choices=sorted(_MODELS),
        default=None,
        help="the model whose ride data DATA holds (default: the --vehicle file's "
        "model, else full-car)",
    )
    p.add_argument(
        "--vehicle",
        default=None,
        help="vehicle file (JSON or TOML) to start from, instead of the example car "
        "of --model (`bgjax vehicle` writes one)",
    )
    p.add_argument(
        "--free",
        default=None,
        help="comma-separated parameters to fit, optionally with bounds: k_1,b_1,alpha=0.1:1.5",
    )
    p.add_argument(
        "--start",
        default=None,
        help='JSON file of start values of free parameters {"k_s": 25000, ...}',
    )
    p.add_argument(
        "--initial-state",
        choices=("estimate", "equilibrium"),
        default="estimate",
        help="what each run starts from: 'estimate' (default): an unknown state, "
        "estimated per run; 'equilibrium': static equilibrium on the road "
        "(for runs that begin at rest)",
    )
    p.add_argument("--out", default="bgjax-fit", help="output folder (default: bgjax-fit)")
    p.add_argument("--force", action="store_true", help="replace an existing output folder")
    p.add_argument(
        "--max-steps",
        type=int,
        default=None,
        help="iteration limit (default: 100)",
    )
    p.add_argument("--starts", type=int, default=1, help="number of random starts")
    p.set_defaults(func=fit_command)
    p = sub.add_parser(
        "design", parents=[common], help="optimise suspension parameters for ride comfort"
    )
    p.add_argument(
        "--model",
        choices=sorted(_MODELS),
        default=None,
        help="default: the --vehicle file's model, else quarter-car",
    )
    p.add_argument(
        "--vehicle",
        default=None,
        help="vehicle file (JSON or TOML) to start from, instead of the example car of --model",
    )
    p.add_argument("--free", default=None, help="comma-separated parameters (with lo:hi)")
    p.add_argument(
        "--road-classes",
        default="B,C",
        help="ISO 8608 classes, e.g. B,C (default; class D at 20-30 m/s exceeds a tyre-load "
        "ratio of 0.3 for any passive setting of the example cars)",
    )
    p.add_argument(
        "--evaluation",
        choices=("spectral", "time"),
        default="spectral",
        help="spectral (default): the roads' exact expected metrics from their ISO 8608 "
        "spectrum; time: simulate one --road-length realisation of each road",
    )
    p.add_argument(
        "--road-length", type=float, default=100.0, help="--evaluation time: metres per road"
    )
    p.add_argument("--speeds", default="10,20,30", help="m/s, comma-separated or FROM:TO:COUNT")
    p.add_argument(
        "--max-working-space",
        type=float,
        default=0.015,
        help="RMS suspension working space limit [m] on every road and speed (default 0.015: "
        "3 sigma within 45 mm)",
    )
    p.add_argument(
        "--max-tyre-load",
        type=float,
        default=1.0 / 3.0,
        help="dynamic tyre load RMS / static load limit on every road and speed (default 1/3: "
        "the wheel lifts off at 3 sigma)",
    )
    p.add_argument(
        "--max-static-sag",
        type=float,
        default=0.2,
        help="physical limit: static suspension deflection under gravity [m] (default 0.2; 0: off)",
    )
    p.add_argument(
        "--bounce-frequency",
        default="1.0:2.0",
        help="physical limit: body bounce frequency range LO:HI [Hz] (default 1.0:2.0; off)",
    )
    p.add_argument("--steps", type=int, default=200)
    p.add_argument(
        "--pareto-points",
        type=int,
        default=0,
        help="also compute a comfort / road-holding Pareto front of N points",
    )
    p.add_argument("--out", default="bgjax-design")
    p.add_argument("--force", action="store_true")
    p.set_defaults(func=design_command)
    p = sub.add_parser(
        "ride",
        parents=[common],
        help="spectral ride metrics on an ISO 8608 road over speeds, with transmissibility plots",
    )
    p.add_argument(
        "--model",
        choices=sorted(_MODELS),
        default=None,
        help="default: the --vehicle file's model, else full-car",
    )
    p.add_argument("--vehicle", default=None, help="vehicle file (JSON or TOML)")
    p.add_argument("--road-class", default="C", help="ISO 8608 class A to H (default C)")
    p.add_argument(
        "--speeds",
        default="10:40:7",
        help="m/s: FROM:TO:COUNT or comma-separated (default 10:40:7)",
    )
    p.add_argument(
        "--tracks",
        choices=sorted(_TRACKS),
        default="independent",
        help="left and right wheel tracks: independent (default) or identical",
    )
    p.add_argument("--out", default="bgjax-ride", help="output folder (default: bgjax-ride)")
    p.add_argument("--force", action="store_true", help="replace an existing output folder")
    p.set_defaults(func=ride_command)
    p = sub.add_parser(
        "vehicle",
        parents=[common],
        help="write a vehicle file to start from (every parameter, unit and meaning)",
    )
    p.add_argument(
        "--model",
        choices=sorted(_TEMPLATES),
        default="full-car",
        help="the model whose example car the template holds (default: full-car)",
    )
    p.add_argument(
        "--suspensions",
        choices=("direct", "swing-axle", "double-wishbone"),
        default="direct",
        help="the full car's corner modules (default: direct)",
    )
    p.add_argument("--out", default=None, help="file to write (.json; default: standard output)")
    p.add_argument("--force", action="store_true", help="replace an existing file")
    p.set_defaults(func=vehicle_command)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except _USER_ERRORS as error:
        if args.debug:
            raise
        print(f"error: {_one_line(error)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(run())
