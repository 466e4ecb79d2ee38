"""`bgjax kinematics --curves` and `--design`: the curves of a vehicle's corners, a geometry
design's report, and user errors as one line with exit status 2."""

import json

import numpy as np

import bgjax
from bgjax.cli import main


def test_curves_of_a_vehicles_corners(tmp_path, capsys):
    car = tmp_path / "car.json"
    bgjax.save_vehicle(car, bgjax.example_full_car("double-wishbone"))
    png = tmp_path / "curves.png"
    assert main(["kinematics", "--curves", "--vehicle", str(car), "--out", str(png)]) == 0
    out = capsys.readouterr().out
    assert "FL,FR,RL,RR: DoubleWishbone" in out and "roll centre [mm]" in out  # one module
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert main(["kinematics", "--curves", "--out", str(png)]) == 2  # never replaced
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "--force" in err and err.count("\n") == 1


def test_design_writes_the_report_and_the_designed_car(tmp_path, capsys):
    targets = tmp_path / "targets.json"
    spec = {
        "mechanism": "swing-axle",
        "travel": {"from": -0.05, "to": 0.05, "points": 5},
        "free": ["r4"],
        "targets": {"camber_gain": {"value": -2.0, "tolerance": 0.01}},
    }
    targets.write_text(json.dumps(spec))
    out = tmp_path / "report"
    assert main(["kinematics", "--design", str(targets), "--out", str(out)]) == 0
    assert "camber_gain" in capsys.readouterr().out
    record = json.loads((out / "result.json").read_text())
    assert record["met"] and abs(record["targets"]["camber_gain"]["after"] + 2.0) < 0.01
    car = bgjax.load_vehicle(out / "vehicle.json")
    r4 = [float(s.geometry.r4) for s in car.suspensions]
    assert r4[0] == r4[1] == record["parameters"][0]["designed"] and r4[2] == r4[3] == 0.4
    # A swing arm gains -1/(r4 cos β5) of camber per metre of bump at its design position.
    s = car.suspensions[0]
    cos5 = np.sqrt(1 - ((float(s.G_z) - float(s.E[1])) / r4[0]) ** 2)
    assert abs(-1 / (r4[0] * cos5) + 2.0) < 0.01
    assert (out / "curves.png").stat().st_size > 0 and (out / "table.txt").stat().st_size > 0
    # Bad files: one line on stderr, exit status 2, nothing written.
    for bad, message in [
        ({**spec, "targets": {"camber_speed": 1.0}}, "unknown target 'camber_speed'"),
        ({**spec, "free": ["J"]}, "has no J"),
        ({**spec, "gain": 1}, "unknown key(s) 'gain'"),
    ]:
        targets.write_text(json.dumps(bad))
        assert main(["kinematics", "--design", str(targets), "--out", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and message in err and err.count("\n") == 1, err
        assert not (tmp_path / "x").exists()
