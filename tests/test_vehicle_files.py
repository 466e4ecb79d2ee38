"""Vehicle files: every vehicle round-trips bit for bit, every fault is an error naming the file
and the key, the template holds every parameter, and `fit` / `design` start from the file."""

import dataclasses
import json
import os
import re

import equinox as eqx
import jax
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import bgjax
from bgjax._models._files import _SPECS
from bgjax.cli import main

# ---------------------------------------------------------------------------------------------
# vehicles


def _mixed_full_car():
    """Every corner module a full car takes, geometry with an explicit Newton guess included."""
    dw = bgjax.DoubleWishbone(r1=0.25, r2=0.2, r4=0.4, r5=0.3, r7=0.1, r8=0.30414, rho4=-1.7359)
    front = bgjax.DoubleWishboneSuspension(
        dw, J=(0.40, 0.20), L=(0.62, 0.40), E=(0.35, -0.1), R_z=-0.1
    )
    front_right = dataclasses.replace(
        front, guess=front.geometry.default_guess(front.J, front.E, front.R_z)
    )
    rear = bgjax.SwingAxleSuspension(
        bgjax.SwingAxle(r1=0.25, r2=0.2, r4=0.4), L=(0.55, 0.35), E=(0.35, -0.1), G_z=-0.08
    )
    return dataclasses.replace(
        bgjax.example_full_car(), suspensions=(front, front_right, rear, rear)
    )


def _arm_full_car():
    arm = bgjax.SwingArmSuspension(alpha=1.25, l=0.42, l_m=0.31, l_s=0.52, l_i=0.21)
    return dataclasses.replace(
        bgjax.example_full_car(),
        suspensions=(arm, arm, bgjax.DirectSuspension(0.7), bgjax.DirectSuspension(0.7)),
    )


VEHICLES = {
    "quarter": bgjax.example_quarter_car,
    "half": bgjax.example_half_car,
    "full": bgjax.example_full_car,
    "full-swing-axle": lambda: bgjax.example_full_car("swing-axle"),
    "full-double-wishbone": lambda: bgjax.example_full_car("double-wishbone"),
    "full-mixed": _mixed_full_car,
    "full-swing-arm-direct": _arm_full_car,
    "nonlinear-half": bgjax.example_nonlinear_half_car,
    "nonlinear-half-moon": lambda: dataclasses.replace(bgjax.example_nonlinear_half_car(), g=1.625),
}


def assert_identical(a, b):
    """Same module types and static fields (the tree structure), every array leaf bit-equal
    with the same dtype and shape."""
    leaves_a, tree_a = jax.tree_util.tree_flatten(a)
    leaves_b, tree_b = jax.tree_util.tree_flatten(b)
    assert tree_a == tree_b
    for x, y in zip(leaves_a, leaves_b):
        x, y = np.asarray(x), np.asarray(y)
        assert x.dtype == y.dtype and x.shape == y.shape
        assert x.tobytes() == y.tobytes(), (x, y)


@pytest.mark.parametrize("name", VEHICLES)
def test_every_vehicle_round_trips_exactly(tmp_path, name):
    vehicle = VEHICLES[name]()
    path = bgjax.save_vehicle(tmp_path / "car.json", vehicle)
    assert_identical(bgjax.load_vehicle(path), vehicle)
    assert path.read_text(encoding="utf-8") == bgjax.vehicle_to_json(vehicle)
    assert os.listdir(tmp_path) == ["car.json"]  # no temporary left behind


def _bare(record):
    """The file with every entry `{"value", "unit", "meaning"}` replaced by its bare value."""
    if isinstance(record, dict):
        if "value" in record:
            return record["value"]
        return {k: _bare(v) for k, v in record.items()}
    return record


def _toml(record, table=()) -> str:
    """A vehicle record as TOML, bare values; `null` left out (TOML has none)."""
    lines, tables = [], []
    for key, value in record.items():
        if isinstance(value, dict):
            tables.append((key, value))
        elif value is not None:
            lines.append(f"{key} = {json.dumps(value)}")
    text = (f"[{'.'.join(table)}]\n" if table and lines else "") + "\n".join(lines) + "\n"
    for key, value in tables:
        text += "\n" + _toml(value, (*table, key))
    return text


@pytest.mark.parametrize("name", ["full-mixed", "nonlinear-half-moon", "half"])
def test_bare_values_and_toml_give_the_same_vehicle(tmp_path, name):
    vehicle = VEHICLES[name]()
    record = json.loads(bgjax.vehicle_to_json(vehicle))
    bare = tmp_path / "bare.json"
    bare.write_text(json.dumps(_bare(record)), encoding="utf-8")
    assert_identical(bgjax.load_vehicle(bare), vehicle)
    toml = tmp_path / "car.toml"
    toml.write_text(_toml(_bare(record)), encoding="utf-8")
    assert_identical(bgjax.load_vehicle(toml), vehicle)


def test_a_scalar_sets_every_corner_and_defaults_may_be_left_out(tmp_path):
    record = _bare(json.loads(bgjax.vehicle_to_json(bgjax.example_full_car())))
    record["parameters"]["k_t"] = 190000
    del record["parameters"]["suspensions"]
    path = tmp_path / "car.json"
    path.write_text(json.dumps(record), encoding="utf-8")
    car = bgjax.load_vehicle(path)
    np.testing.assert_array_equal(car.k_t, [190000.0] * 4)
    assert car.suspensions == (bgjax.DirectSuspension(),) * 4


# Subnormals left out: XLA's CPU comparisons flush them to zero, so the models refuse them as
# "not positive" (as they should: no car has a 1e-320 kg wheel).
_POSITIVE = st.floats(
    min_value=0.0, exclude_min=True, allow_infinity=False, allow_nan=False, allow_subnormal=False
)
_NON_NEGATIVE = st.floats(
    min_value=0.0, allow_infinity=False, allow_nan=False, allow_subnormal=False
)


def _draws(cls):
    """Any value the model accepts, for every numeric argument of `cls`."""
    out = {}
    for name, field in _SPECS[cls].items():
        if field.shape in ("module", "corner modules"):
            continue
        draw = _POSITIVE if field.check == "positive" else _NON_NEGATIVE
        out[name] = st.lists(draw, min_size=4, max_size=4) if field.shape == "corners" else draw
    return st.fixed_dictionaries(out)


@settings(max_examples=40, deadline=None)
@given(
    quarter=_draws(bgjax.QuarterCar),
    full=_draws(bgjax.FullCar),
    alpha=st.floats(min_value=0.01, max_value=3.13),
)
def test_random_values_round_trip_exactly(tmp_path_factory, quarter, full, alpha):
    """Any float the models accept, tiny or huge, reads back bit for bit."""
    folder = tmp_path_factory.mktemp("random")
    half = {name: 1.0 for name in _SPECS[bgjax.HalfCar]}
    half.update(alpha=alpha, m=quarter["m_s"], k_1=quarter["k_s"], b_2=quarter["b_t"])
    for vehicle in (bgjax.QuarterCar(**quarter), bgjax.FullCar(**full), bgjax.HalfCar(**half)):
        path = bgjax.save_vehicle(folder / "car.json", vehicle, overwrite=True)
        assert_identical(bgjax.load_vehicle(path), vehicle)


# ---------------------------------------------------------------------------------------------
# the format describes every field of every module, with the checks the modules make


def test_the_format_covers_every_constructor_argument():
    for cls, spec in _SPECS.items():
        assert list(spec) == [f.name for f in dataclasses.fields(cls) if f.init], cls
        for name, field in spec.items():
            assert field.meaning and (field.unit or field.shape in ("module", "corner modules"))
            default = next(f for f in dataclasses.fields(cls) if f.name == name).default
            assert field.optional == (default is not dataclasses.MISSING), (cls, name)


def _refused(vehicle, path, value) -> bool:
    """Whether the model refuses the value: its constructors, or the corners' assembly."""
    try:
        changed = bgjax.with_parameters(vehicle, {path: value})
        for s in getattr(changed, "suspensions", ()):
            s.rate_row()
    except (ValueError, eqx.EquinoxRuntimeError):
        return True
    return False


@pytest.mark.parametrize(
    "name", ["quarter", "half", "full-mixed", "full-swing-arm-direct", "nonlinear-half"]
)
def test_the_files_checks_are_the_models_checks(name):
    """A value the file format refuses as not positive (not non-negative), the model refuses
    too; and zero, where the format allows it, the model accepts."""
    vehicle = VEHICLES[name]()
    checked = 0
    for path in bgjax.parameter_paths(vehicle):
        module = vehicle
        *parents, leaf = path.replace("[", ".").replace("]", "").split(".")
        for part in parents:
            module = module[int(part)] if part.isdigit() else getattr(module, part)
        field = _SPECS[type(module)][leaf]
        if field.check == "finite":
            continue
        shape = np.shape(getattr(module, leaf))
        bad = np.zeros(shape) if field.check == "positive" else -np.ones(shape)
        assert _refused(vehicle, path, bad), path
        if field.check == "non-negative":
            assert not _refused(vehicle, path, np.zeros(shape)), path
        checked += 1
    assert checked >= 5


# ---------------------------------------------------------------------------------------------
# validation: each fault is a VehicleFileError naming the file and the key


def _record(name="full-mixed"):
    return json.loads(bgjax.vehicle_to_json(VEHICLES[name]()))


def _params(record):
    return record["parameters"]


def _set(*keys, value, name="full-mixed"):
    def change(record):
        node = _params(record)
        for key in keys[:-1]:
            node = node[key]
        if value is _DELETE:
            del node[keys[-1]]
        else:
            node[keys[-1]] = value
        return record

    change.__name__ = f"{'.'.join(keys)}={value!r}"
    return name, change


class _Delete:
    """Marks a key to remove; its repr keeps the test ids the same in every process (pytest-
    xdist's workers must collect identical ids)."""

    def __repr__(self):
        return "<deleted>"


_DELETE = _Delete()


CASES = [
    # (vehicle, change, key, words of the message)
    (*_set("m_s", value=-3), "m_s", "must be positive, got -3"),
    (*_set("m_s", "value", value=0.0), "m_s", "must be positive, got 0.0"),
    (*_set("m_u", value=[40, 40, -1, 36]), "m_u", "must be positive at RL, got [40, 40, -1, 36]"),
    (*_set("b_s", value=-1.5), "b_s", "must be non-negative, got -1.5"),
    (*_set("I_xx", value=float("nan")), "I_xx", "must be finite, got nan"),
    (*_set("I_xx", value=10**400), "I_xx", "must be finite, got an integer of 401 digits"),
    (*_set("m_s", value="heavy"), "m_s", "must be a number, got 'heavy'"),
    (*_set("m_s", value=True), "m_s", "must be a number, got true"),
    (*_set("m_s", value=[1200.0]), "m_s", "must be a number, got [1200.0]"),
    (*_set("k_s", value=[3e4, 3e4, 2.6e4]), "k_s", "a list of 4 numbers, one per corner"),
    (*_set("k_s", value=[3e4, 3e4, "x", 2.6e4]), "k_s", "must be numbers only"),
    (*_set("k_x", value=1.0), "k_x", "not a parameter of FullCar; its parameters are m_s, I_xx"),
    (*_set("m_s", value=_DELETE), "m_s", "missing; FullCar needs m_s (sprung mass [kg])"),
    (
        *_set("m_s", "unit", value="g"),
        "m_s",
        "unit 'g' is not the parameter's: values are in SI units, here 'kg'",
    ),
    (*_set("m_s", "units", value="kg"), "m_s", "unknown entry key 'units'"),
    (*_set("m_s", "value", value=_DELETE), "m_s", "the entry has no 'value'"),
    (*_set("m_s", "meaning", value=3), "m_s", "'meaning' must be text"),
    (
        *_set("suspensions", value={"FL": {}, "FR": {}}),
        "suspensions",
        "must map each corner 'FL', 'FR', 'RL', 'RR' to its suspension module, got keys 'FL', 'FR'",
    ),
    (*_set("suspensions", "FL", "type", value=_DELETE), "suspensions.FL", "missing 'type'"),
    (
        *_set("suspensions", "FL", "type", value="McPherson"),
        "suspensions.FL.type",
        "unknown module 'McPherson' here; one of DirectSuspension, SwingAxleSuspension",
    ),
    (
        *_set("suspensions", "RL", "geometry", "type", value="DoubleWishbone"),
        "suspensions.RL.geometry.type",
        "unknown module 'DoubleWishbone' here; one of SwingAxle",
    ),
    (
        *_set("suspensions", "RL", "geometry", value=0.4),
        "suspensions.RL.geometry",
        'must be an object {"type": ..., ...}',
    ),
    (
        *_set("suspensions", "RL", "L", value=[0.55, 0.35, 0.0]),
        "suspensions.RL.L",
        "must be a list of 2 numbers (y, z), got [0.55, 0.35, 0.0]",
    ),
    (
        *_set("suspensions", "FR", "guess", value=[0.1, 0.2]),
        "suspensions.FR.guess",
        "must be a list of 3 numbers (beta5, beta7, beta8)",
    ),
    (
        *_set("suspensions", "RR", "geometry", "r4", value=0),
        "suspensions.RR.geometry.r4",
        "must be positive, got 0",
    ),
    (
        *_set("suspensions", "RR", "geometry", "r9", value=0.1),
        "suspensions.RR.geometry.r9",
        "not a parameter of SwingAxle; its parameters are r1, r2, r4",
    ),
    (
        *_set("suspensions", "RR", "G_z", value=-0.6),
        "suspensions.RR",
        "cannot be assembled at its static pose: swing axle cannot be assembled: the wheel point "
        "is out of the arm's reach",
    ),
    (
        *_set("suspensions", "FL", "geometry", "r5", value=0.05),
        "suspensions.FL",
        "cannot be assembled at its static pose: double wishbone cannot be assembled at this "
        "wheel height",
    ),
    (*_set("alpha", value=0.0, name="half"), None, "alpha makes the spring-damper axis horizontal"),
    (
        *_set("L", value=[0.46, -0.04], name="nonlinear-half"),
        None,
        "cannot be assembled at its static pose: swing axle: the damper mount D coincides with "
        "the chassis point L",
    ),
    (
        *_set("geometry", "type", value="DoubleWishbone", name="nonlinear-half"),
        "geometry.type",
        "unknown module 'DoubleWishbone' here; one of SwingAxle",
    ),
]


@pytest.mark.parametrize(
    "name, change, key, words", CASES, ids=[f"{c[0]}:{c[1].__name__}" for c in CASES]
)
def test_a_fault_names_the_file_and_the_key(tmp_path, name, change, key, words):
    path = tmp_path / "car.json"
    path.write_text(json.dumps(change(_record(name))), encoding="utf-8")
    with pytest.raises(bgjax.VehicleFileError) as info:
        bgjax.load_vehicle(path)
    error = info.value
    assert isinstance(error, ValueError)
    assert error.path == str(path) and error.key == key
    where = str(path) if key is None else f"{path}, key {key!r}"
    assert str(error).startswith(f"{where}: ") and words in str(error), str(error)
    assert "Traceback" not in str(error) and "np." not in str(error)


def _load_error(path) -> bgjax.VehicleFileError:
    with pytest.raises(bgjax.VehicleFileError) as info:
        bgjax.load_vehicle(path)
    return info.value


def test_faults_of_the_file_as_a_whole(tmp_path):
    def write(name, text):
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        return path

    good = bgjax.vehicle_to_json(bgjax.example_quarter_car())
    cases = [
        (tmp_path / "absent.json", None, "no such file or directory"),
        (write("car.yaml", good), None, "unknown file type; vehicle files are .json or .toml"),
        (write("car.json", good[:-5]), None, "not valid JSON: "),
        (write("car.toml", "model = \n"), None, "not valid TOML: "),
        (write("list.json", "[1, 2]"), None, 'one object {"model": ..., "parameters": {...}}'),
        (
            write("top.json", good.replace('"model"', '"vehicle": 1, "model"')),
            "vehicle",
            "unknown key; the keys of a vehicle file are 'format_version', 'model'",
        ),
        (
            write("version.json", good.replace('"format_version": 1', '"format_version": 2')),
            "format_version",
            "format version 2 is not supported (this is 1)",
        ),
        (
            write("model.json", good.replace('"QuarterCar"', '"Bicycle"')),
            "model",
            "unknown model 'Bicycle'; one of 'QuarterCar', 'HalfCar', 'FullCar', "
            "'NonlinearHalfCar'",
        ),
        (write("nomodel.json", json.dumps({"parameters": {}})), "model", "missing"),
        (
            write("params.json", json.dumps({"model": "QuarterCar", "parameters": [1]})),
            "parameters",
            'must be an object {"name": value, ...}',
        ),
        (
            write("twice.json", good.replace('"m_u"', '"m_s"')),
            "m_s",
            "the key appears twice in one object",
        ),
    ]
    (tmp_path / "folder.json").mkdir()
    cases.append((tmp_path / "folder.json", None, "not a file"))
    (tmp_path / "latin.json").write_bytes(good.replace("sprung", "sprüng").encode("latin-1"))
    cases.append((tmp_path / "latin.json", None, "not UTF-8 text"))
    for path, key, words in cases:
        error = _load_error(path)
        assert error.key == key and words in str(error), (path, str(error))
        assert str(error).startswith(str(path)), str(error)


def test_saving_refuses_to_overwrite_and_what_cannot_load(tmp_path):
    path = tmp_path / "car.json"
    bgjax.save_vehicle(path, bgjax.example_quarter_car())
    before = path.read_bytes()
    with pytest.raises(FileExistsError, match="pass overwrite=True"):
        bgjax.save_vehicle(path, bgjax.example_half_car())
    assert path.read_bytes() == before
    bgjax.save_vehicle(path, bgjax.example_half_car(), overwrite=True)
    assert type(bgjax.load_vehicle(path)) is bgjax.HalfCar
    with pytest.raises(FileNotFoundError, match="absent: no such folder to write car.json"):
        bgjax.save_vehicle(tmp_path / "absent" / "car.json", bgjax.example_quarter_car())
    with pytest.raises(ValueError, match="writes JSON; name the file .json"):
        bgjax.save_vehicle(tmp_path / "car.toml", bgjax.example_quarter_car())
    with pytest.raises(ValueError, match="a LinearRideModel is not a vehicle"):
        bgjax.save_vehicle(tmp_path / "model.json", bgjax.example_quarter_car().linear_model())
    # a geometry that cannot be built is refused before anything is written
    car = VEHICLES["full-swing-axle"]()
    car = eqx.tree_at(lambda c: c.suspensions[2].G_z, car, jax.numpy.asarray(-0.6))
    with pytest.raises(
        ValueError,
        match=r"cannot write .*bad.json, key 'suspensions.RL': "
        "cannot be assembled at its static pose",
    ):
        bgjax.save_vehicle(tmp_path / "bad.json", car)
    assert sorted(os.listdir(tmp_path)) == ["car.json"]


# ---------------------------------------------------------------------------------------------
# the template: `bgjax vehicle`


TEMPLATES = [
    ("quarter-car", "direct", "quarter"),
    ("half-car", "direct", "half"),
    ("full-car", "direct", "full"),
    ("full-car", "swing-axle", "full-swing-axle"),
    ("full-car", "double-wishbone", "full-double-wishbone"),
    ("nonlinear-half-car", "direct", "nonlinear-half"),
]


def _entries(cls, node, prefix=""):
    """Every entry of a module in the template, checked against the module's fields."""
    spec = _SPECS[cls]
    assert [k for k in node if k != "type"] == list(spec)
    out = {}
    for name, field in spec.items():
        value = node[name]
        if field.shape == "corner modules":
            assert list(value) == ["FL", "FR", "RL", "RR"]
            for corner, module in value.items():
                t = next(t for t in field.types if t.__name__ == module["type"])
                out.update(_entries(t, module, f"{prefix}{name}.{corner}."))
        elif field.shape == "module":
            t = next(t for t in field.types if t.__name__ == value["type"])
            out.update(_entries(t, value, f"{prefix}{name}."))
        else:
            assert set(value) == {"value", "unit", "meaning"}, (name, value)
            assert value["unit"] == field.unit and value["meaning"] == field.meaning
            out[(cls, prefix + name)] = value
    return out


@pytest.mark.parametrize("model, suspensions, name", TEMPLATES)
def test_the_template_holds_every_parameter_with_unit_and_meaning(capsys, model, suspensions, name):
    assert main(["vehicle", "--model", model, "--suspensions", suspensions]) == 0
    text = capsys.readouterr().out
    record = json.loads(text)
    vehicle = VEHICLES[name]()
    assert record["model"] == type(vehicle).__name__ and record["format_version"] == 1
    entries = _entries(type(vehicle), record["parameters"])
    # every numeric parameter of the vehicle has its entry (and `guess`, which may be null)
    paths = {
        re.sub(r"suspensions\[(\d)\]", lambda m: f"suspensions.{bgjax.CORNERS[int(m[1])]}", p)
        for p in bgjax.parameter_paths(vehicle)
    }
    assert paths <= {key for _, key in entries}
    for (cls, key), entry in entries.items():
        leaf = key.split(".")[-1]
        assert entry["meaning"].strip() and "\n" not in entry["meaning"]
        # the units of the fit reports, but a double wishbone's pivot J is a point [m]
        if leaf in bgjax.PARAMETER_UNITS and not (leaf == "J" and "suspensions" in key):
            assert entry["unit"] == bgjax.PARAMETER_UNITS[leaf], key


@pytest.mark.parametrize("model, suspensions, name", TEMPLATES)
def test_the_template_reads_back_as_the_example(tmp_path, model, suspensions, name):
    out = tmp_path / "car.json"
    assert main(["vehicle", "--model", model, "--suspensions", suspensions, "--out", str(out)]) == 0
    assert_identical(bgjax.load_vehicle(out), VEHICLES[name]())


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err, err
    return lines[0]


def test_vehicle_command_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "car.json"
    assert main(["vehicle", "--model", "quarter-car", "--out", str(out)]) == 0
    capsys.readouterr()
    before = out.read_bytes()
    assert main(["vehicle", "--out", str(out)]) == 2
    assert f"{out} exists; pass --force to replace it" in _one_line_error(capsys)
    assert out.read_bytes() == before
    assert main(["vehicle", "--out", str(out), "--force"]) == 0
    assert type(bgjax.load_vehicle(out)) is bgjax.FullCar
    assert main(["vehicle", "--model", "half-car", "--suspensions", "swing-axle"]) == 2
    assert "--suspensions swing-axle is for --model full-car" in _one_line_error(capsys)
    assert sorted(os.listdir(tmp_path)) == ["car.json"]


# ---------------------------------------------------------------------------------------------
# `fit --vehicle` and `design --vehicle` start from the file (the fit itself is not run)


class Reached(Exception):
    """Raised by the stand-ins for `bgjax.fit` and `bgjax.design`: the command got there."""


@pytest.fixture
def captured(monkeypatch):
    seen = {}

    def fake(name):
        def run(vehicle, *args, **kwargs):
            seen[name] = (vehicle, kwargs)
            raise Reached

        return run

    monkeypatch.setattr(bgjax, "fit", fake("fit"))
    monkeypatch.setattr(bgjax, "design", fake("design"))
    return seen


def _quarter_data(folder):
    rng = np.random.default_rng(0)
    ts = 0.01 * np.arange(300)
    table = np.column_stack([ts, 0.01 * rng.normal(size=ts.size), rng.normal(size=ts.size)])
    path = folder / "run.csv"
    path.write_text(
        "time,road,sprung_acceleration\n"
        + "\n".join(",".join(repr(float(x)) for x in row) for row in table)
        + "\n",
        encoding="utf-8",
    )
    meta = {
        "layout": "quarter_car",
        "road_input": "wheels",
        "units": {"time": "s", "road": "m", "sprung_acceleration": "m/s^2"},
    }
    (folder / "run.json").write_text(json.dumps(meta), encoding="utf-8")
    return path


def _own_car(folder, vehicle, name="car.json", **values):
    record = _bare(json.loads(bgjax.vehicle_to_json(vehicle)))
    record["parameters"].update(values)
    path = folder / name
    path.write_text(json.dumps(record), encoding="utf-8")
    return path


def test_fit_starts_from_the_vehicle_file(tmp_path, captured, capsys):
    data = _quarter_data(tmp_path)
    car = _own_car(tmp_path, bgjax.example_quarter_car(), m_s=351.25, k_t=1.9e5, k_s=21000.0)
    out = str(tmp_path / "report")
    with pytest.raises(Reached):  # no --model: the file says which
        main(["fit", str(data), "--vehicle", str(car), "--free", "k_s,b_s", "--out", out])
    model, kwargs = captured["fit"]
    assert_identical(model, bgjax.load_vehicle(car))
    assert list(kwargs["free"]) == ["k_s", "b_s"]
    # --start sets start values of free parameters on top of the file
    start = tmp_path / "start.json"
    start.write_text(json.dumps({"k_s": 18000.0}), encoding="utf-8")
    with pytest.raises(Reached):
        main(
            [
                "fit",
                str(data),
                "--vehicle",
                str(car),
                "--model",
                "quarter-car",
                "--free",
                "k_s,b_s",
                "--start",
                str(start),
                "--out",
                out,
            ]
        )
    model, _ = captured["fit"]
    assert float(model.k_s) == 18000.0 and float(model.m_s) == 351.25
    assert float(model.k_t) == 1.9e5
    assert not (tmp_path / "report").exists()


def test_fit_vehicle_errors_are_one_line(tmp_path, captured, capsys):
    data = _quarter_data(tmp_path)
    car = _own_car(tmp_path, bgjax.example_quarter_car())
    out = str(tmp_path / "report")
    start = tmp_path / "start.json"
    start.write_text(json.dumps({"m_s": 300.0}), encoding="utf-8")
    cases = [
        (
            ["fit", str(data), "--vehicle", str(car), "--start", str(start)],
            "'m_s' is not a free parameter (--free k_s,b_s); the values of the other parameters "
            "belong in a vehicle file (--vehicle",
        ),
        (
            ["fit", str(data), "--vehicle", str(car), "--model", "full-car"],
            f"--model full-car does not match --vehicle {car}, which holds a QuarterCar "
            "(--model quarter-car)",
        ),
        (
            ["fit", "--vehicle", str(car)],
            "the sample dataset is half-car ride data, which a QuarterCar (--model quarter-car) "
            "does not fit",
        ),
        (
            ["fit", str(data), "--vehicle", str(tmp_path / "absent.json")],
            "absent.json: no such file or directory",
        ),
        (
            [
                "design",
                "--vehicle",
                str(_own_car(tmp_path, bgjax.example_nonlinear_half_car(), "nonlinear.json")),
            ],
            "design works on the linear models",
        ),
    ]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"model": "QuarterCar", "parameters": {"m_s": -3}}))
    cases.append(
        (["fit", str(data), "--vehicle", str(bad)], f"{bad}, key 'm_s': must be positive, got -3")
    )
    for argv, words in cases:
        assert main([*argv, "--out", out]) == 2
        line = _one_line_error(capsys)
        assert words in line, line
    assert not captured and not (tmp_path / "report").exists()


def test_design_starts_from_the_vehicle_file(tmp_path, captured):
    car = _own_car(tmp_path, bgjax.example_full_car("swing-axle"), m_s=1350.0, a=1.2, b=1.45)
    with pytest.raises(Reached):  # no --model: the file says which
        main(
            [
                "design",
                "--vehicle",
                str(car),
                "--road-length",
                "10",
                "--road-classes",
                "C",
                "--speeds",
                "10",
                "--out",
                str(tmp_path / "design"),
            ]
        )
    vehicle, kwargs = captured["design"]
    assert_identical(vehicle, bgjax.load_vehicle(car))
    assert list(kwargs["free"]) == ["k_s", "b_s"]
    assert kwargs["wheelbase"] == 1.2 + 1.45  # the car's own, not the example's
    assert not (tmp_path / "design").exists()
