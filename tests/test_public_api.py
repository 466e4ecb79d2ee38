"""What the command line needs is public: the CLI imports no private module, and the names it
uses instead (parameter paths, `with_parameters`, `ride_data_layout`, the fit report) work."""

import ast
import json
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import bgjax
from bgjax._identify import _report

CLI = Path(bgjax.__file__).resolve().parent / "cli.py"


def test_the_cli_uses_public_names_only():
    tree = ast.parse(CLI.read_text(encoding="utf-8"))
    used = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            assert node.level == 0 and not (node.module or "").startswith("bgjax"), (
                f"cli.py line {node.lineno}: from {'.' * node.level}{node.module} import ..."
            )
        elif isinstance(node, ast.Import):
            for alias in node.names:
                assert alias.name == "bgjax" or not alias.name.startswith("bgjax"), alias.name
        elif (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id == "bgjax"
        ):
            used.add(node.attr)
    private = sorted(name for name in used if name.startswith("_") and name != "__file__")
    assert not private, private
    assert used - {"__file__"} <= set(dir(bgjax)), used - set(dir(bgjax))
    assert {
        "parameter_paths",
        "with_parameters",
        "ride_data_layout",
        "ParameterSpace",
        "format_fit_table",
        "write_fit_report",
        "load_vehicle",
    } <= used


def test_the_new_names_are_documented():
    for name in (
        "parameter_paths",
        "with_parameters",
        "ride_data_layout",
        "load_vehicle",
        "save_vehicle",
        "vehicle_to_json",
        "ParameterSpace",
    ):
        doc = getattr(bgjax, name).__doc__
        assert doc and "**Arguments:**" in doc, name
    assert bgjax.format_fit_table is _report.format_table
    assert bgjax.write_fit_report is _report.write_fit_report


# ---------------------------------------------------------------------------------------------
# parameter paths and with_parameters


def test_parameter_paths_name_every_array_by_its_path():
    assert bgjax.parameter_paths(bgjax.example_quarter_car()) == (
        "m_s",
        "m_u",
        "k_s",
        "b_s",
        "k_t",
        "b_t",
    )
    full = bgjax.parameter_paths(bgjax.example_full_car())
    assert full[:12] == (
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
    assert full[12:] == tuple(f"suspensions[{i}].motion_ratio" for i in range(4))
    wishbones = bgjax.parameter_paths(bgjax.example_full_car("double-wishbone"))
    assert "suspensions[3].geometry.rho4" in wishbones and "suspensions[3].R_z" in wishbones
    assert not any("guess" in p for p in wishbones)  # None: nothing to fit
    nonlinear = bgjax.parameter_paths(bgjax.example_nonlinear_half_car())
    assert nonlinear[:5] == ("geometry.r1", "geometry.r2", "geometry.r4", "L", "E")
    # every path is one ParameterSpace accepts
    bgjax.ParameterSpace(bgjax.example_full_car("double-wishbone"), wishbones)


def test_with_parameters_sets_values_as_the_constructor_would():
    car = bgjax.example_quarter_car()
    changed = bgjax.with_parameters(car, {"k_s": 25000, "b_s": 1200.0})
    direct = bgjax.QuarterCar(m_s=320.0, m_u=40.0, k_s=25000.0, b_s=1200.0, k_t=180000.0, b_t=50.0)
    for a, b in zip((changed.k_s, changed.b_s, changed.m_s), (direct.k_s, direct.b_s, direct.m_s)):
        assert a.dtype == b.dtype and a.shape == b.shape and float(a) == float(b)
    assert float(car.k_s) == 20000.0  # the original is unchanged
    assert bgjax.with_parameters(car, {}) is car

    full = bgjax.example_full_car("swing-axle")
    changed = bgjax.with_parameters(full, {"k_t": 1.9e5, "suspensions[2].geometry.r4": 0.42})
    np.testing.assert_array_equal(changed.k_t, [1.9e5] * 4)  # one number: every corner
    assert float(changed.suspensions[2].geometry.r4) == 0.42
    assert float(changed.suspensions[3].geometry.r4) == 0.4


@pytest.mark.parametrize(
    "vehicle, values, words",
    [
        (bgjax.example_quarter_car(), {"m_s": -3.0}, "setting 'm_s': m_s must be positive"),
        (
            bgjax.example_full_car(),
            {"k_x": 1.0},
            "'k_x' is not a parameter of the FullCar; its parameters are m_s, I_xx",
        ),
        (bgjax.example_full_car(), {"suspensions": 1.0}, "'suspensions' is not a parameter"),
        (
            bgjax.example_full_car(),
            {"k_s": [1.0, 2.0]},
            "the value of 'k_s' must be a number or an array of shape (4,), got [1.0, 2.0]",
        ),
        (bgjax.example_quarter_car(), {"k_s": "stiff"}, "the value of 'k_s' must be a number"),
        (
            bgjax.example_full_car("swing-axle"),
            {"suspensions[0].geometry.r1": 0.0},
            "setting 'suspensions[0].geometry.r1': link length r1 must be finite and positive",
        ),
        (
            bgjax.example_nonlinear_half_car(),
            {"L": [0.46, -0.04]},
            "setting 'L': swing axle: the damper mount D coincides with the chassis point L",
        ),
    ],
)
def test_with_parameters_refuses_what_the_model_refuses(vehicle, values, words):
    with pytest.raises(ValueError) as info:
        bgjax.with_parameters(vehicle, values)
    assert words in str(info.value), str(info.value)


# ---------------------------------------------------------------------------------------------
# ride_data_layout


def _sidecar(folder, stem, layout, **extra):
    meta = {"layout": layout, "road_input": "wheels", "units": {"time": "s"}, **extra}
    (folder / f"{stem}.json").write_text(json.dumps(meta), encoding="utf-8")


def test_ride_data_layout_reads_the_metadata(tmp_path):
    # the tables are not read: a file with only a header still has a layout
    (tmp_path / "a.csv").write_text("time\n", encoding="utf-8")
    _sidecar(tmp_path, "a", "quarter_car")
    assert bgjax.ride_data_layout(tmp_path / "a.csv") == "quarter_car"
    meta = json.dumps({"layout": "quarter_car", "road_input": "wheels", "units": {}})
    np.savez(tmp_path / "b.npz", time=np.arange(3.0), metadata=np.asarray(meta))
    assert bgjax.ride_data_layout(tmp_path / "b.npz") == "quarter_car"
    assert bgjax.ride_data_layout(tmp_path) == "quarter_car"
    assert bgjax.ride_data_layout([tmp_path / "b.npz", tmp_path / "a.csv"]) == "quarter_car"

    (tmp_path / "c.csv").write_text("time\n", encoding="utf-8")
    _sidecar(tmp_path, "c", "full_car")
    with pytest.raises(
        bgjax.RideDataError,
        match=r"c.csv: holds 'full_car' ride data, but "
        r"a.csv holds 'quarter_car'",
    ):
        bgjax.ride_data_layout(tmp_path)
    _sidecar(tmp_path, "c", "bicycle")
    with pytest.raises(bgjax.RideDataError, match=r"c.json: unknown 'layout' 'bicycle'"):
        bgjax.ride_data_layout(tmp_path / "c.csv")
    (tmp_path / "c.json").unlink()
    with pytest.raises(bgjax.RideDataError, match=r"c.csv: no sidecar"):
        bgjax.ride_data_layout(tmp_path / "c.csv")
    _sidecar(tmp_path, "b", "full_car")
    with pytest.raises(bgjax.RideDataError, match="has a sidecar b.json as well"):
        bgjax.ride_data_layout(tmp_path / "b.npz")


def test_ride_data_layout_agrees_with_the_loader(tmp_path):
    ts = 0.01 * np.arange(200)
    road = bgjax.WheelInputs(
        ts=jnp.asarray(ts),
        elevation=jnp.zeros((200, 1)),
        elevation_rate=jnp.zeros((200, 1)),
        jump_ts=jnp.zeros(0),
        wheel_names=("wheel",),
    )
    run = bgjax.RideRun(
        road=road, measured=jnp.ones((200, 1)), channels=("tyre_load",), units=("N",)
    )
    bgjax.save_ride_data(tmp_path / "run.csv", run)
    assert bgjax.ride_data_layout(tmp_path / "run.csv") == "quarter_car"
    assert len(bgjax.load_ride_data(tmp_path)) == 1
