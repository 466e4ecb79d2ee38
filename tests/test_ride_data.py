"""Ride-data files: round trips, resampling, profile roads, units and every validation error.

References are computed here with numpy alone (`numpy.loadtxt`, `numpy.interp`, `numpy.diff`);
each error test also checks that the loader left every input file byte-identical.
"""

import hashlib
import json
import math
import sys
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import bgjax
from bgjax._identify._data import RideRun
from bgjax._identify._formats import _LAYOUTS, RIDE_DATA_UNITS, RideDataError, ride_data_columns
from bgjax._identify._loading import load_ride_data
from bgjax._identify._saving import save_ride_data

N = 120  # above the default minimum of 100 samples
DT = 0.01
FULL_WHEELS = ("front_left", "front_right", "rear_left", "rear_right")


# ---------------------------------------------------------------------------------------------
# helpers


def _hashes(folder: Path) -> dict[str, str]:
    return {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.iterdir())
        if p.is_file()
    }


def _write_table(folder: Path, stem: str, header, rows, meta=None, suffix=".csv") -> Path:
    """A CSV written by hand (not by save_ride_data), with its sidecar."""
    path = folder / f"{stem}{suffix}"
    lines = [",".join(header)] + [",".join(str(c) for c in row) for row in rows]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    if meta is not None:
        (folder / f"{stem}.json").write_text(json.dumps(meta), encoding="utf-8")
    return path


def _quarter_table(n=N, seed=0):
    rng = np.random.default_rng(seed)
    ts = DT * np.arange(n)
    return np.column_stack(
        [ts, 0.01 * rng.normal(size=n), rng.normal(size=n), 1e3 * rng.normal(size=n)]
    )


QUARTER_HEADER = ["time", "road", "sprung_acceleration", "tyre_load"]
QUARTER_META = {
    "layout": "quarter_car",
    "road_input": "wheels",
    "units": {"time": "s", "road": "m", "sprung_acceleration": "m/s^2", "tyre_load": "N"},
}


def _quarter_file(folder: Path, stem="run", table=None, meta=None, header=None) -> Path:
    table = _quarter_table() if table is None else table
    rows = [[repr(float(x)) for x in row] for row in table]
    return _write_table(
        folder, stem, header or QUARTER_HEADER, rows, QUARTER_META if meta is None else meta
    )


def _expect_error(folder: Path, path, match_parts, **kwargs) -> RideDataError:
    """Load, expect a RideDataError whose message holds every part; files must not change."""
    before = _hashes(folder)
    with pytest.raises(RideDataError) as info:
        load_ride_data(path, **kwargs)
    message = str(info.value)
    for part in match_parts:
        assert part in message, (part, message)
    assert _hashes(folder) == before
    return info.value


def _full_run(n=N, seed=1, name="sample"):
    rng = np.random.default_rng(seed)
    ts = 0.5 + DT * np.arange(n)
    elevation = 0.01 * rng.normal(size=(n, 4))
    slope = np.diff(elevation, axis=0) / np.diff(ts)[:, None]
    road = bgjax.WheelInputs(
        ts=jnp.asarray(ts),
        elevation=jnp.asarray(elevation),
        elevation_rate=jnp.asarray(np.concatenate([slope, slope[-1:]])),
        jump_ts=jnp.asarray([0.7, 0.9]),
        wheel_names=FULL_WHEELS,
    )
    channels = (
        "heave_acceleration",
        "pitch_acceleration",
        "suspension_deflection_RL",
        "tyre_load_FR",
    )
    measured = rng.normal(size=(n, 4)) * np.array([1.0, 0.1, 0.01, 1e3]) + np.pi / 7
    return RideRun(
        road=road,
        measured=jnp.asarray(measured),
        channels=channels,
        units=("m/s^2", "rad/s^2", "m", "N"),
        name=name,
    )


# ---------------------------------------------------------------------------------------------
# layouts agree with the models


def test_layout_channels_are_the_models_outputs():
    quarter = bgjax.QuarterCar(m_s=300, m_u=40, k_s=2e4, b_s=1500, k_t=2e5, b_t=0)
    half = bgjax.HalfCar(
        m=600,
        J=250,
        m_1=40,
        m_2=40,
        k_1=3e4,
        k_2=3e4,
        b_1=2e3,
        b_2=2e3,
        k_p1=2e5,
        k_p2=2e5,
        b_p1=0,
        b_p2=0,
        alpha=1.2,
        l=0.4,
        l_m=0.3,
        l_s=0.5,
        l_i=0.2,
    )
    full = bgjax.FullCar(
        m_s=1200,
        I_xx=420,
        I_yy=1800,
        m_u=40,
        k_s=3e4,
        b_s=2200,
        k_t=2e5,
        b_t=60,
        a=1.1,
        b=1.5,
        t_f=1.5,
        t_r=1.48,
    )
    for layout, model in (("quarter_car", quarter), ("roll_half_car", half), ("full_car", full)):
        linear = eqx.filter_eval_shape(lambda m: m.linear_model(), model)
        spec = _LAYOUTS[layout]
        assert tuple(spec.channels) == linear.output_names
        assert spec.road_columns == linear.road_inputs
        columns = ride_data_columns(layout)
        assert columns["time"] == "s" and all(columns[c] == "m" for c in spec.road_columns)
    # the roll/pitch channels are angular, the rest linear
    units = ride_data_columns("full_car")
    assert units["roll_acceleration"] == units["pitch_acceleration"] == "rad/s^2"
    assert units["heave_acceleration"] == "m/s^2" and units["tyre_load_RR"] == "N"
    assert units["suspension_deflection_FL"] == "m"
    with pytest.raises(ValueError, match="pitch_half_car"):
        ride_data_columns("pitch_half_car")


# ---------------------------------------------------------------------------------------------
# round trips


def test_csv_round_trip_is_exact(tmp_path):
    run = _full_run()
    sensors = {"tyre_load_FR": {"type": "wheel force transducer"}}
    written = save_ride_data(tmp_path / "sample.csv", run, sensors=sensors, description="test")
    assert written == [tmp_path / "sample.csv", tmp_path / "sample.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sample.csv", "sample.json"]

    # independent reading of what was written: numpy's own CSV parser and json
    table = np.loadtxt(tmp_path / "sample.csv", delimiter=",", skiprows=1)
    header = (tmp_path / "sample.csv").read_text().splitlines()[0].split(",")
    assert header == ["time", "road_FL", "road_FR", "road_RL", "road_RR", *run.channels]
    np.testing.assert_array_equal(table[:, 0], np.asarray(run.ts))
    np.testing.assert_array_equal(table[:, 1:5], np.asarray(run.road.elevation))
    np.testing.assert_array_equal(table[:, 5:], np.asarray(run.measured))
    meta = json.loads((tmp_path / "sample.json").read_text())
    assert meta["layout"] == "full_car" and meta["road_input"] == "wheels"
    assert meta["sensors"]["tyre_load_FR"]["type"] == "wheel force transducer"

    before = _hashes(tmp_path)
    [loaded] = load_ride_data(tmp_path / "sample.csv")
    assert _hashes(tmp_path) == before
    assert loaded.name == "sample"
    assert loaded.channels == run.channels and loaded.units == run.units
    assert loaded.road.wheel_names == FULL_WHEELS
    for got, want in (
        (loaded.ts, run.ts),
        (loaded.measured, run.measured),
        (loaded.road.elevation, run.road.elevation),
        (loaded.road.elevation_rate, run.road.elevation_rate),
        (loaded.road.jump_ts, run.road.jump_ts),
    ):
        assert got.dtype == jnp.float64
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want))


def test_npz_round_trip_and_sidecar_npz(tmp_path):
    run = _full_run(seed=3, name="npz run")
    assert save_ride_data(tmp_path / "a.npz", run) == [tmp_path / "a.npz"]
    with np.load(tmp_path / "a.npz", allow_pickle=False) as archive:  # independent reading
        np.testing.assert_array_equal(archive["road_RR"], np.asarray(run.road.elevation[:, 3]))
        assert json.loads(str(archive["metadata"]))["name"] == "npz run"
    [loaded] = load_ride_data(tmp_path / "a.npz")
    np.testing.assert_array_equal(np.asarray(loaded.measured), np.asarray(run.measured))
    np.testing.assert_array_equal(
        np.asarray(loaded.road.elevation_rate), np.asarray(run.road.elevation_rate)
    )
    assert loaded.name == "npz run" and loaded.channels == run.channels

    # an NPZ of plain arrays with a JSON sidecar beside it
    table = _quarter_table()
    np.savez(tmp_path / "b.npz", **{c: table[:, j] for j, c in enumerate(QUARTER_HEADER)})
    (tmp_path / "b.json").write_text(json.dumps(QUARTER_META))
    [quarter] = load_ride_data(tmp_path / "b.npz")
    np.testing.assert_array_equal(np.asarray(quarter.measured), table[:, 2:])
    assert quarter.road.wheel_names == ("wheel",) and quarter.name == "b"

    # metadata inside and a sidecar too: ambiguous
    (tmp_path / "a.json").write_text(json.dumps(QUARTER_META))
    _expect_error(tmp_path, tmp_path / "a.npz", ["a.npz", "a.json", "keep one"])


def test_several_runs_from_a_directory_and_a_list(tmp_path):
    _quarter_file(tmp_path, "b_second", table=_quarter_table(seed=5))
    _quarter_file(tmp_path, "a_first", table=_quarter_table(seed=4))
    save_ride_data(tmp_path / "c_third.npz", _full_run())
    (tmp_path / "notes.txt").write_text("not ride data")
    runs = load_ride_data(tmp_path)
    assert [r.name for r in runs] == ["a_first", "b_second", "sample"]
    np.testing.assert_array_equal(np.asarray(runs[1].measured), _quarter_table(seed=5)[:, 2:])
    listed = load_ride_data([tmp_path / "b_second.csv", str(tmp_path / "a_first.csv")])
    assert [r.name for r in listed] == ["b_second", "a_first"]

    # two data files with one stem would share one sidecar
    save_ride_data(tmp_path / "a_first.npz", _full_run())
    _expect_error(tmp_path, tmp_path, ["a_first.npz", "a_first.csv", "sidecar"])
    empty = tmp_path / "empty"
    empty.mkdir()
    _expect_error(tmp_path, empty, ["empty", "no ride-data file"])


@settings(max_examples=40, deadline=None)
@given(
    values=st.lists(
        st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=3, max_size=3),
        min_size=1, max_size=30,
    ),
    bom=st.booleans(), crlf=st.booleans(), preamble=st.booleans(), padded=st.booleans(),
    quoted=st.booleans(), final_break=st.booleans(),
)  # fmt: skip
def test_csv_table_reads_every_written_number_exactly(
    tmp_path_factory, values, bom, crlf, preamble, padded, quoted, final_break
):
    """Random numbers written as text the way loggers and spreadsheets do (byte-order mark,
    CRLF, a comment preamble, padded or quoted cells, with or without a last line break) read
    back bit-exactly, the same by the fast parse (quoted cells excepted, which it leaves to the
    other) and the row-by-row reader, with the row numbers of the file's lines."""
    from bgjax._identify._readers import _read_csv, _read_csv_fast, _read_csv_rows

    path = tmp_path_factory.mktemp("csv") / "log.csv"
    cell = (lambda v: f'"{v!r}"') if quoted else (lambda v: f"  {v!r} ") if padded else repr
    lines = (["# logger v2, 1 kHz", ""] if preamble else []) + ["time,a,b"]
    lines += [",".join(cell(v) for v in row) for row in values]
    eol = "\r\n" if crlf else "\n"
    text = eol.join(lines) + (eol if final_break else "")
    path.write_bytes(("\ufeff" if bom else "").encode() + text.encode())
    expected = np.asarray(values, dtype=float)
    fast = _read_csv_fast(path)
    assert (fast is None) == quoted  # quoted cells go to the row-by-row reader
    for table in [t for t in (fast, _read_csv_rows(path), _read_csv(path)) if t is not None]:
        assert table.columns == ["time", "a", "b"]
        np.testing.assert_array_equal(table.data, expected)
        assert table.data.dtype == np.float64
        first = 4 if preamble else 2
        np.testing.assert_array_equal(table.rows, np.arange(first, first + len(values)))


@pytest.mark.parametrize(
    "body",
    [
        "time,a\n0,1\n\n0.01,2\n",  # a blank line among the data
        "time,a\n0,1\n# pause\n0.01,2\n",  # a comment among the data
        "time,a\n0,nan\n0.01,2\n",  # a written nan
        "time,a\n0,1\n0.01,\n",  # a missing cell
        "time,a\n0,1\n0.01\n",  # a short row
        "time,a\n0,1\n0.01,2,3\n",  # a long row
        "time,a,b\n0,1,2\n0.01,2\n",  # a short row
        "time,a\n0,1\n0.01,\"2\n\"\n",  # a quoted line break
        '# a,"b\n"c\ntime,a\n0,1\n0.01,2\n',  # one in the preamble
        "time,a\n0,1\n0.01,x\n",  # not a number
    ],
)  # fmt: skip
def test_csv_fast_parse_defers_to_the_row_reader_where_it_cannot_vouch(tmp_path, body):
    """Files the fast parse could misread (row numbers moved, NaN of a missing cell) go to the
    row-by-row reader, which reads them or names the row and column that is wrong."""
    from bgjax._identify._readers import _read_csv, _read_csv_fast, _read_csv_rows

    path = tmp_path / "log.csv"
    path.write_text(body)
    assert _read_csv_fast(path) is None
    try:
        reference = _read_csv_rows(path)
    except RideDataError as error:
        with pytest.raises(RideDataError) as caught:
            _read_csv(path)
        assert str(caught.value) == str(error) and "row 3" in str(error)
    else:
        table = _read_csv(path)
        np.testing.assert_array_equal(table.data, reference.data)
        np.testing.assert_array_equal(table.rows, reference.rows)


def test_a_small_file_is_read_row_by_row_and_a_large_one_by_the_fast_parse(tmp_path, monkeypatch):
    from bgjax._identify import _readers

    path = tmp_path / "log.csv"
    path.write_text("time,a\n" + "".join(f"{0.01 * i!r},{i / 7!r}\n" for i in range(200)))
    calls = []
    fast = _readers._read_csv_fast
    monkeypatch.setattr(_readers, "_read_csv_fast", lambda p: calls.append(p) or fast(p))
    small = _readers._read_csv(path)
    assert calls == []
    monkeypatch.setattr(_readers, "_FAST_PARSE_BYTES", path.stat().st_size)
    large = _readers._read_csv(path)
    assert calls == [path]
    np.testing.assert_array_equal(small.data, large.data)
    np.testing.assert_array_equal(small.rows, large.rows)


# ---------------------------------------------------------------------------------------------
# resampling, profiles, units


def test_resampling_matches_numpy_interp(tmp_path):
    rng = np.random.default_rng(7)
    ts = np.cumsum(rng.uniform(0.008, 0.012, size=N))  # jittered logger clock
    values = rng.normal(size=(N, 3))
    table = np.column_stack([ts, values])
    path = _quarter_file(tmp_path, table=table)
    error = _expect_error(
        tmp_path, path, ["run.csv", "'time'", "not uniform", "resample"], min_samples=2
    )
    assert error.column == "time" and error.row >= 3

    [run] = load_ride_data(path, resample=0.005)
    grid = ts[0] + 0.005 * np.arange(int((ts[-1] - ts[0]) / 0.005) + 1)
    np.testing.assert_allclose(np.asarray(run.ts), grid, rtol=0, atol=1e-15)
    assert grid[-1] <= ts[-1]
    np.testing.assert_allclose(
        np.asarray(run.road.elevation[:, 0]), np.interp(grid, ts, values[:, 0]), rtol=0, atol=1e-15
    )
    for j in (1, 2):
        np.testing.assert_allclose(
            np.asarray(run.measured[:, j - 1]),
            np.interp(grid, ts, values[:, j]),
            rtol=0,
            atol=1e-15,
        )
    slope = np.diff(np.interp(grid, ts, values[:, 0])) / 0.005
    np.testing.assert_allclose(np.asarray(run.road.elevation_rate[:-1, 0]), slope, rtol=1e-9)
    assert float(run.road.elevation_rate[-1, 0]) == float(run.road.elevation_rate[-2, 0])

    with pytest.raises(ValueError, match="resample"):
        load_ride_data(path, resample=-0.01)
    _expect_error(tmp_path, path, ["too few samples after resampling"], resample=0.5)


def test_profile_plus_speed_gives_delayed_rear_wheels(tmp_path):
    rng = np.random.default_rng(11)
    ts = 2.0 + DT * np.arange(N)
    left, right = 0.01 * rng.normal(size=N), 0.01 * rng.normal(size=N)
    speed, wheelbase = 12.5, 2.5  # the rear wheels follow 0.2 s = 20 samples later
    meta = {
        "layout": "full_car",
        "road_input": "profile",
        "speed": speed,
        "wheelbase": wheelbase,
        "units": {
            "time": "s",
            "profile_left": "mm",
            "profile_right": "mm",
            "heave_acceleration": "g",
        },
    }
    rows = _table_rows(np.column_stack([ts, 1e3 * left, 1e3 * right, rng.normal(size=N)]))
    path = _write_table(
        tmp_path,
        "profile",
        ["time", "profile_left", "profile_right", "heave_acceleration"],
        rows,
        meta,
    )
    [run] = load_ride_data(path)
    np.testing.assert_array_equal(np.asarray(run.ts), ts)
    delay = wheelbase / speed
    # reference: each wheel sees its track at the front axle's time minus its delay, held
    # at the first elevation before the road starts
    for j, (track, lag) in enumerate(((left, 0), (right, 0), (left, delay), (right, delay))):
        want = np.interp(ts - lag, ts, 1e3 * track * 1e-3)
        np.testing.assert_allclose(np.asarray(run.road.elevation[:, j]), want, atol=1e-14)
    rate = np.diff(np.asarray(run.road.elevation), axis=0) / DT
    np.testing.assert_allclose(np.asarray(run.road.elevation_rate[:-1]), rate, atol=1e-9)
    assert run.road.wheel_names == FULL_WHEELS and run.units == ("m/s^2",)
    np.testing.assert_allclose(
        np.asarray(run.measured[:, 0]), np.array([float(r[3]) for r in rows]) * 9.80665, rtol=1e-15
    )

    # a profile road needs a speed, and a full car its wheelbase
    for key, missing in (("speed", "'speed'"), ("wheelbase", "'wheelbase'")):
        broken = {k: v for k, v in meta.items() if k != key}
        (tmp_path / "profile.json").write_text(json.dumps(broken))
        _expect_error(tmp_path, path, ["profile.json", missing])


# ---------------------------------------------------------------------------------------------
# ride data without a road (road_input "none")

ROAD_FREE_HEADER = [
    "time",
    "heave_acceleration",
    "unsprung_acceleration_FL",
    "suspension_deflection_FL",
    "unsprung_acceleration_RR",
]
ROAD_FREE_META = {
    "layout": "full_car",
    "road_input": "none",
    "speed": 15.0,
    "wheelbase": 2.7,
    "units": {
        "time": "s",
        "heave_acceleration": "m/s^2",
        "unsprung_acceleration_FL": "g",
        "suspension_deflection_FL": "mm",
        "unsprung_acceleration_RR": "m/s²",
    },
}


def _road_free_file(folder: Path, stem="free", meta=None, header=None, table=None) -> Path:
    if table is None:
        rng = np.random.default_rng(21)
        table = np.column_stack([1.5 + DT * np.arange(N), rng.normal(size=(N, 4))])
    return _write_table(
        folder,
        stem,
        header or ROAD_FREE_HEADER,
        _table_rows(table),
        ROAD_FREE_META if meta is None else meta,
    )


def test_road_free_csv_loads_with_speed_wheelbase_and_wheel_accelerations(tmp_path):
    rng = np.random.default_rng(21)
    raw = rng.normal(size=(N, 4))
    ts = 1.5 + DT * np.arange(N)
    path = _road_free_file(tmp_path, table=np.column_stack([ts, raw]))
    before = _hashes(tmp_path)
    [run] = load_ride_data(path)
    assert _hashes(tmp_path) == before
    assert run.road is None and not run.has_road
    np.testing.assert_array_equal(np.asarray(run.ts), ts)
    assert run.ts.dtype == jnp.float64 and run.ts is run.time
    assert run.speed == 15.0 and run.wheelbase == 2.7 and run.name == "free"
    assert run.channels == tuple(ROAD_FREE_HEADER[1:])
    assert run.units == ("m/s^2", "m/s^2", "m", "m/s^2")
    np.testing.assert_allclose(
        np.asarray(run.measured), raw * np.array([1.0, 9.80665, 1e-3, 1.0]), rtol=1e-15
    )
    assert bgjax.ride_data_layout(path) == "full_car"
    # the new channels are ride-data columns of every layout, in m/s^2
    assert ride_data_columns("full_car")["unsprung_acceleration_RL"] == "m/s^2"
    assert ride_data_columns("roll_half_car")["unsprung_acceleration_2"] == "m/s^2"
    assert ride_data_columns("quarter_car")["unsprung_acceleration"] == "m/s^2"

    # the wheelbase is optional; resampling works as with a road
    meta = {k: v for k, v in ROAD_FREE_META.items() if k != "wheelbase"}
    jittered = np.cumsum(rng.uniform(0.008, 0.012, size=N))
    path = _road_free_file(tmp_path, "jitter", meta=meta, table=np.column_stack([jittered, raw]))
    _expect_error(tmp_path, path, ["jitter.csv", "'time'", "not uniform"])
    [run] = load_ride_data(path, resample=0.01)
    grid = jittered[0] + 0.01 * np.arange(int((jittered[-1] - jittered[0]) / 0.01 + 1e-9) + 1)
    np.testing.assert_allclose(np.asarray(run.ts), grid, rtol=0, atol=1e-15)
    np.testing.assert_allclose(
        np.asarray(run.measured[:, 0]), np.interp(grid, jittered, raw[:, 0]), atol=1e-15
    )
    assert run.wheelbase is None and run.speed == 15.0 and run.road is None

    # a quarter car without a road: its wheel acceleration beside the body's
    meta = {
        "layout": "quarter_car",
        "road_input": "none",
        "speed": 8,
        "units": {"time": "s", "sprung_acceleration": "m/s^2", "unsprung_acceleration": "g"},
    }
    table = np.column_stack([DT * np.arange(N), raw[:, :2]])
    header = ["time", "sprung_acceleration", "unsprung_acceleration"]
    [quarter] = load_ride_data(_write_table(tmp_path, "qc", header, _table_rows(table), meta))
    assert quarter.channels == ("sprung_acceleration", "unsprung_acceleration")
    assert quarter.speed == 8.0 and not quarter.has_road


def test_road_free_sidecar_rejects_road_columns_and_needs_speed(tmp_path):
    for column in ("road_FL", "profile_left", "road"):
        header = [*ROAD_FREE_HEADER, column]
        meta = json.loads(json.dumps(ROAD_FREE_META))
        meta["units"][column] = "m"
        table = np.column_stack([DT * np.arange(N), np.zeros((N, len(header) - 1))])
        path = _road_free_file(tmp_path, "road", meta=meta, header=header, table=table)
        error = _expect_error(tmp_path, path, ["road.csv", repr(column), '"none"'])
        assert error.column == column and error.row == 1
    for change, part in (
        ({"speed": None}, "needs 'speed'"),
        ({"speed": 0}, "'speed' must be a positive number"),
        ({"speed": -3.0}, "'speed' must be a positive number"),
        ({"speed": "fast"}, "'speed' must be a positive number"),
        ({"wheelbase": 0.0}, "'wheelbase' must be a positive number"),
        ({"jump_times": [1.6]}, "'jump_times'"),
    ):
        meta = {k: v for k, v in {**ROAD_FREE_META, **change}.items() if v is not None}
        error = _expect_error(tmp_path, _road_free_file(tmp_path, "speed", meta=meta), [part])
        assert error.path.endswith("speed.json")
    meta = dict(ROAD_FREE_META, road_input="nothing")
    _expect_error(
        tmp_path,
        _road_free_file(tmp_path, "kind", meta=meta),
        ["kind.json", "'road_input' must be 'wheels', 'profile' or 'none'", "'nothing'"],
    )


def test_road_free_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(5)
    ts = 0.25 + DT * np.arange(N)
    channels = ("heave_acceleration", "roll_acceleration", "unsprung_acceleration_FR")
    run = RideRun(
        None,
        jnp.asarray(rng.normal(size=(N, 3)) + np.pi / 7),
        channels,
        ("m/s^2", "rad/s^2", "m/s^2"),
        name="free run",
        time=jnp.asarray(ts),
        speed=13.9,
        wheelbase=2.65,
    )
    written = save_ride_data(tmp_path / "free.csv", run)
    assert written == [tmp_path / "free.csv", tmp_path / "free.json"]
    header = (tmp_path / "free.csv").read_text().splitlines()[0].split(",")
    assert header == ["time", *channels]
    meta = json.loads((tmp_path / "free.json").read_text())
    assert meta["road_input"] == "none" and meta["layout"] == "full_car"
    assert meta["speed"] == 13.9 and meta["wheelbase"] == 2.65 and "jump_times" not in meta
    save_ride_data(tmp_path / "free_npz.npz", run)
    for file in ("free.csv", "free_npz.npz"):
        [loaded] = load_ride_data(tmp_path / file)
        assert loaded.road is None and loaded.name == "free run"
        assert loaded.channels == run.channels and loaded.units == run.units
        assert (loaded.speed, loaded.wheelbase) == (13.9, 2.65)
        np.testing.assert_array_equal(np.asarray(loaded.ts), ts)
        np.testing.assert_array_equal(np.asarray(loaded.measured), np.asarray(run.measured))
    # a road run's speed and wheelbase round-trip too
    base = _full_run()
    road_run = RideRun(base.road, base.measured, base.channels, base.units, name=base.name,
                       speed=20.0, wheelbase=2.8)  # fmt: skip
    save_ride_data(tmp_path / "road.csv", road_run)
    [loaded] = load_ride_data(tmp_path / "road.csv")
    assert (loaded.speed, loaded.wheelbase) == (20.0, 2.8) and loaded.has_road

    # without wheel channels the layout is ambiguous between the half and the full car
    body_only = RideRun(None, run.measured[:, :2], channels[:2], run.units[:2],
                        time=run.time, speed=10.0)  # fmt: skip
    with pytest.raises(ValueError, match="roll_half_car, full_car"):
        save_ride_data(tmp_path / "body.csv", body_only)
    assert not (tmp_path / "body.csv").exists()


def test_ride_run_without_a_road_checks_time_and_speed():
    measured = jnp.zeros((N, 1))
    ts = jnp.asarray(DT * np.arange(N))
    args = (None, measured, ("sprung_acceleration",), ("m/s^2",))
    run = RideRun(*args, name="r", time=ts, speed=5)
    assert run.ts is ts and run.speed == 5 and run.wheelbase is None and not run.has_road
    for kwargs, part in (
        ({"speed": 5.0}, "needs `time`"),
        ({"time": ts[:-1], "speed": 5.0}, "`time` must be 1-D"),
        ({"time": ts[:, None], "speed": 5.0}, "`time` must be 1-D"),
        ({"time": ts}, "needs `speed`"),
        ({"time": ts, "speed": 0.0}, "needs `speed`"),
        ({"time": ts, "speed": math.inf}, "needs `speed`"),
        ({"time": ts, "speed": True}, "needs `speed`"),
        ({"time": ts, "speed": 5.0, "wheelbase": -1.0}, "`wheelbase`"),
    ):
        with pytest.raises(ValueError, match="run 'r'") as info:
            RideRun(*args, name="r", **kwargs)
        assert part in str(info.value), (part, str(info.value))
    road = _full_run().road
    with pytest.raises(ValueError, match="`time` is for a run without a road"):
        RideRun(road, jnp.zeros((N, 1)), ("heave_acceleration",), ("m/s^2",), time=road.ts)
    # the positional form with a road is unchanged
    with_road = RideRun(road, jnp.zeros((N, 1)), ("heave_acceleration",), ("m/s^2",), "x")
    assert with_road.has_road and with_road.ts is road.ts and with_road.speed is None


def test_unit_conversions_follow_the_documented_table(tmp_path):
    rng = np.random.default_rng(2)
    raw = rng.normal(size=(N, 5))
    ts_ms = 10.0 * np.arange(N)  # 10 ms steps
    header = [
        "time",
        "road_1",
        "road_2",
        "roll_acceleration",
        "tyre_load_2",
        "suspension_deflection_1",
    ]
    meta = {
        "layout": "roll_half_car",
        "road_input": "wheels",
        "units": {
            "time": "ms",
            "road_1": "cm",
            "road_2": "m",
            "roll_acceleration": "deg/s²",
            "tyre_load_2": "kN",
            "suspension_deflection_1": "mm",
        },
    }
    rows = [[repr(float(x)) for x in row] for row in np.column_stack([ts_ms, raw])]
    [run] = load_ride_data(_write_table(tmp_path, "units", header, rows, meta))
    np.testing.assert_allclose(np.asarray(run.ts), ts_ms * 1e-3, rtol=1e-15)
    np.testing.assert_allclose(np.asarray(run.road.elevation[:, 0]), raw[:, 0] / 100, rtol=1e-15)
    np.testing.assert_array_equal(np.asarray(run.road.elevation[:, 1]), raw[:, 1])
    np.testing.assert_allclose(
        np.asarray(run.measured), raw[:, 2:] * np.array([math.pi / 180, 1e3, 1e-3]), rtol=1e-15
    )
    assert run.units == ("rad/s^2", "N", "m")
    assert run.road.wheel_names == ("right", "left")
    assert RIDE_DATA_UNITS["acceleration"]["g"] == 9.80665


# ---------------------------------------------------------------------------------------------
# validation errors: file, column and row named; inputs untouched


def _table_rows(table):
    return [[repr(float(x)) for x in row] for row in table]


def test_cell_errors_name_file_column_and_row(tmp_path):
    table = _table_rows(_quarter_table())
    cases = [
        (7, 2, "abc", "'abc' is not a number"),
        (10, 3, "nan", "not a finite number"),
        (20, 1, "-inf", "not a finite number"),
        (30, 2, "", "'' is not a number"),
    ]
    for i, (data_row, column, text, what) in enumerate(cases):
        rows = [list(r) for r in table]
        rows[data_row][column] = text
        path = _write_table(tmp_path, f"cell{i}", QUARTER_HEADER, rows, QUARTER_META)
        line = data_row + 2  # header is line 1
        error = _expect_error(
            tmp_path,
            path,
            [f"cell{i}.csv", f"row {line}", f"column {QUARTER_HEADER[column]!r}", what],
        )
        assert (error.row, error.column) == (line, QUARTER_HEADER[column])


def test_time_must_increase_strictly(tmp_path):
    table = _quarter_table()
    table[50, 0] = table[49, 0]
    path = _quarter_file(tmp_path, "repeat", table=table)
    error = _expect_error(tmp_path, path, ["repeat.csv", "row 52", "'time'", "increase strictly"])
    assert error.row == 52
    # comment and blank lines do not shift the reported line numbers
    text = path.read_text().splitlines()
    path.write_text("\n".join(["# logger export", ""] + text) + "\n")
    _expect_error(tmp_path, path, ["row 54", "'time'"])


def test_ragged_rows_and_unequal_lengths(tmp_path):
    rows = _table_rows(_quarter_table())
    rows[40] = rows[40][:3]
    path = _write_table(tmp_path, "ragged", QUARTER_HEADER, rows, QUARTER_META)
    _expect_error(tmp_path, path, ["ragged.csv", "row 42", "3 cells", "4 columns"])
    rows[40] = rows[41] + ["1.0"]
    path = _write_table(tmp_path, "ragged", QUARTER_HEADER, rows, QUARTER_META)
    _expect_error(tmp_path, path, ["row 42", "5 cells"])

    table = _quarter_table()
    arrays = {c: table[:, j] for j, c in enumerate(QUARTER_HEADER)}
    arrays["tyre_load"] = arrays["tyre_load"][:-3]
    np.savez(tmp_path / "short.npz", **arrays)
    (tmp_path / "short.json").write_text(json.dumps(QUARTER_META))
    error = _expect_error(
        tmp_path,
        tmp_path / "short.npz",
        ["short.npz", "'tyre_load'", f"{N - 3} samples", f"has {N}"],
    )
    assert error.row == N - 3 and error.column == "tyre_load"
    arrays = {c: table[:, j] for j, c in enumerate(QUARTER_HEADER)}
    arrays["road"] = np.where(np.arange(N) == 33, np.inf, arrays["road"])
    np.savez(tmp_path / "short.npz", **arrays)
    _expect_error(tmp_path, tmp_path / "short.npz", ["sample 33", "'road'", "not a finite"])


def test_unknown_channels_and_road_columns_that_do_not_fit_the_layout(tmp_path):
    header = ["time", "road", "sprung_accel", "tyre_load"]
    path = _quarter_file(tmp_path, "typo", header=header)
    error = _expect_error(
        tmp_path,
        path,
        [
            "typo.csv",
            "row 1",
            "'sprung_accel'",
            "unknown channel",
            "sprung_acceleration, suspension_deflection, tyre_load",
        ],
    )
    assert error.row == 1
    header = ["time", "road_1", "sprung_acceleration", "tyre_load"]
    _expect_error(
        tmp_path,
        _quarter_file(tmp_path, "wrong_road", header=header),
        ["wrong_road.csv", "'road_1'", "roll_half_car", "quarter_car"],
    )
    meta = dict(QUARTER_META, layout="full_car")
    _expect_error(
        tmp_path,
        _quarter_file(tmp_path, "layout", meta=meta),
        ["layout.csv", "'road'", "road_FL, road_FR, road_RL, road_RR"],
    )
    meta = {
        "layout": "full_car",
        "road_input": "wheels",
        "units": {
            c: u
            for c, u in ride_data_columns("full_car").items()
            if c in ("time", "road_FL", "road_FR", "road_RL", "heave_acceleration")
        },
    }
    table = np.column_stack([DT * np.arange(N), np.zeros((N, 4))])
    path = _write_table(
        tmp_path,
        "three",
        ["time", "road_FL", "road_FR", "road_RL", "heave_acceleration"],
        _table_rows(table),
        meta,
    )
    _expect_error(tmp_path, path, ["three.csv", "missing road column", "'road_RR'"])
    _expect_error(
        tmp_path,
        _quarter_file(
            tmp_path, "order", header=["road", "time", "sprung_acceleration", "tyre_load"]
        ),
        ["order.csv", "row 1", "first column must be 'time'"],
    )
    meta = {"layout": "quarter_car", "road_input": "wheels", "units": {"time": "s", "road": "m"}}
    table = np.column_stack([DT * np.arange(N), np.zeros(N)])
    path = _write_table(tmp_path, "none", ["time", "road"], _table_rows(table), meta)
    _expect_error(tmp_path, path, ["none.csv", "no measured channel"])
    path = _write_table(
        tmp_path,
        "twice",
        ["time", "road", "tyre_load", "tyre_load"],
        _table_rows(_quarter_table()),
        QUARTER_META,
    )
    _expect_error(tmp_path, path, ["twice.csv", "row 1", "'tyre_load'", "twice"])


def test_units_must_fit_the_channel(tmp_path):
    for stem, unit, part in (
        ("bad_unit", "m/s", "'m/s' is not a unit of acceleration"),
        ("alias", "m/sec^2", "accepted: 'm/s^2'"),
        ("kind", "N", "not a unit of acceleration"),
    ):
        meta = json.loads(json.dumps(QUARTER_META))
        meta["units"]["sprung_acceleration"] = unit
        path = _quarter_file(tmp_path, stem, meta=meta)
        error = _expect_error(tmp_path, path, [f"{stem}.json", "'sprung_acceleration'", part])
        assert error.column == "sprung_acceleration" and error.path.endswith(f"{stem}.json")
    meta = json.loads(json.dumps(QUARTER_META))
    del meta["units"]["tyre_load"]
    _expect_error(
        tmp_path,
        _quarter_file(tmp_path, "no_unit", meta=meta),
        ["no_unit.json", "'tyre_load'", "missing unit", "in N"],
    )
    meta = json.loads(json.dumps(QUARTER_META))
    meta["units"]["heave_acceleration"] = "m/s^2"
    _expect_error(
        tmp_path,
        _quarter_file(tmp_path, "extra_unit", meta=meta),
        ["extra_unit.json", "'heave_acceleration'", "does not have"],
    )
    # every documented alias of an SI unit is accepted, unchanged in value
    for alias in ("m/s²", "m s-2", "m/s2"):
        meta = json.loads(json.dumps(QUARTER_META))
        meta["units"]["sprung_acceleration"] = alias
        [run] = load_ride_data(_quarter_file(tmp_path, "ok", meta=meta))
        np.testing.assert_array_equal(np.asarray(run.measured[:, 0]), _quarter_table()[:, 2])
        assert run.units == ("m/s^2", "N")


def test_sidecar_problems(tmp_path):
    path = _quarter_file(tmp_path, "lonely")
    (tmp_path / "lonely.json").unlink()
    _expect_error(tmp_path, path, ["lonely.csv", "no sidecar", "lonely.json"])
    for key in ("layout", "road_input", "units"):
        meta = {k: v for k, v in QUARTER_META.items() if k != key}
        _expect_error(
            tmp_path,
            _quarter_file(tmp_path, "keys", meta=meta),
            ["keys.json", "missing required key", repr(key)],
        )
    _expect_error(
        tmp_path,
        _quarter_file(tmp_path, "keys", meta=dict(QUARTER_META, speeed=3)),
        ["keys.json", "unknown key", "'speeed'"],
    )
    _expect_error(
        tmp_path,
        _quarter_file(tmp_path, "keys", meta=dict(QUARTER_META, layout="bicycle")),
        ["keys.json", "'bicycle'", "full_car"],
    )
    _expect_error(
        tmp_path,
        _quarter_file(tmp_path, "keys", meta=dict(QUARTER_META, speed=-2)),
        ["keys.json", "'speed' must be a positive number"],
    )
    _expect_error(
        tmp_path,
        _quarter_file(
            tmp_path, "keys", meta=dict(QUARTER_META, sensors={"heave_acceleration": {}})
        ),
        ["keys.json", "'heave_acceleration'", "'sensors'"],
    )
    (tmp_path / "keys.json").write_text("{not json")
    _expect_error(tmp_path, path.with_name("keys.csv"), ["keys.json", "not valid JSON"])


def test_too_few_samples_and_arguments(tmp_path):
    path = _quarter_file(tmp_path, "short", table=_quarter_table(n=99))
    error = _expect_error(tmp_path, path, ["short.csv", "too few samples: 99", "100"])
    assert error.row is None
    [run] = load_ride_data(path, min_samples=99)
    assert run.ts.shape == (99,)
    for bad in (1, 2.5, True):
        with pytest.raises(ValueError, match="min_samples"):
            load_ride_data(path, min_samples=bad)
    with pytest.raises(RideDataError, match="unknown file type"):
        load_ride_data(tmp_path / "short.json")
    with pytest.raises(RideDataError, match="no such file"):
        load_ride_data(tmp_path / "absent.csv")
    (tmp_path / "empty.csv").write_text("# only a comment\n")
    (tmp_path / "empty.json").write_text(json.dumps(QUARTER_META))
    _expect_error(tmp_path, tmp_path / "empty.csv", ["empty.csv", "no header"])


def test_a_dropped_sample_is_reported_at_the_row_after_the_gap(tmp_path):
    # Sample 998 dropped: CSV line 1000 (the header is line 1) holds the sample after the gap.
    # Compared with the mean step, which the gap shifts, every step would be off (row 3).
    table = np.delete(_quarter_table(n=1200), 998, axis=0)
    table[:, 0] = np.delete(DT * np.arange(1200), 998)
    path = _quarter_file(tmp_path, "gap", table=table)
    error = _expect_error(
        tmp_path,
        path,
        ["gap.csv", "row 1000", "'time'", "not uniform", "is 0.02 s", "median step 0.01 s"],
    )
    assert (error.row, error.column) == (1000, "time") and "np." not in str(error)
    arrays = {c: table[:, j] for j, c in enumerate(QUARTER_HEADER)}
    np.savez(tmp_path / "gap_npz.npz", **arrays)
    (tmp_path / "gap_npz.json").write_text(json.dumps(QUARTER_META))
    error = _expect_error(tmp_path, tmp_path / "gap_npz.npz", ["sample 998", "this sample"])
    assert error.row == 998
    # a step off by a few millionths prints with the digits that tell it from the median
    table = _quarter_table()
    table[60:, 0] += 3e-6 * DT
    path = _quarter_file(tmp_path, "slight", table=table)
    _expect_error(tmp_path, path, ["row 62", "is 0.01000003 s", "median step 0.01 s"])


def test_messages_show_plain_numbers_and_missing_paths(tmp_path):
    table = _quarter_table()
    table[50, 0] = table[49, 0]
    error = _expect_error(
        tmp_path, _quarter_file(tmp_path, "repeat", table=table), ["0.49 s follows 0.49 s"]
    )
    assert "np." not in str(error)
    path = _quarter_file(tmp_path, "run")
    error = _expect_error(tmp_path, path, ["at 0.5 s"], resample=np.float64(0.5))
    assert "np." not in str(error)
    with pytest.raises(ValueError, match=r"got -0\.5\.") as info:
        load_ride_data(path, resample=np.float64(-0.5))
    assert "np." not in str(info.value)
    # a path that does not exist says so, whatever its suffix (not "unknown file type")
    for name in ("absent", "absent.csv", "absent.txt"):
        _expect_error(tmp_path, tmp_path / name, [name, "no such file or directory"])
    _expect_error(tmp_path, [path, tmp_path / "absent.npz"], ["absent.npz", "no such file"])


# ---------------------------------------------------------------------------------------------
# writing: atomic, never overwriting without leave


def test_save_refuses_to_overwrite_and_leaves_no_temporary_files(tmp_path):
    run = _full_run()
    save_ride_data(tmp_path / "r.csv", run)
    before = _hashes(tmp_path)
    with pytest.raises(FileExistsError, match="overwrite=True"):
        save_ride_data(tmp_path / "r.csv", _full_run(seed=9))
    assert _hashes(tmp_path) == before
    # an existing sidecar alone also blocks the write, and nothing new appears
    (tmp_path / "r.csv").rename(tmp_path / "kept.csv")
    with pytest.raises(FileExistsError, match="r.json"):
        save_ride_data(tmp_path / "r.csv", run)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kept.csv", "r.json"]

    save_ride_data(tmp_path / "r.csv", _full_run(seed=9), overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kept.csv", "r.csv", "r.json"]
    [loaded] = load_ride_data(tmp_path / "r.csv")
    np.testing.assert_array_equal(
        np.asarray(loaded.measured), np.asarray(_full_run(seed=9).measured)
    )

    # a run the loader would reject is refused before anything is written
    bad = RideRun(
        road=run.road,
        measured=run.measured,
        channels=("heave_acceleration", "pitch_acceleration", "yaw_rate", "tyre_load_FR"),
        units=run.units,
        name="bad",
    )
    with pytest.raises(RideDataError, match="yaw_rate"):
        save_ride_data(tmp_path / "bad.csv", bad)
    wrong_unit = RideRun(
        road=run.road,
        measured=run.measured,
        channels=run.channels,
        units=("m/s^2", "m/s^2", "m", "N"),
        name="unit",
    )
    with pytest.raises(RideDataError, match="pitch_acceleration"):
        save_ride_data(tmp_path / "unit.csv", wrong_unit)
    with pytest.raises(ValueError, match=r"\.csv or \.npz"):
        save_ride_data(tmp_path / "r.txt", run)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kept.csv", "r.csv", "r.json"]


# ---------------------------------------------------------------------------------------------
# MDF4


def test_mdf_without_asammdf_names_the_extra(tmp_path, monkeypatch):
    path = tmp_path / "log.mf4"
    path.write_bytes(b"MDF     4.10    ")
    (tmp_path / "log.json").write_text(json.dumps(dict(QUARTER_META, channel_map={"a": "road"})))
    monkeypatch.setitem(sys.modules, "asammdf", None)  # as if not installed
    before = _hashes(tmp_path)
    with pytest.raises(ImportError, match=r"bgjax\[mdf\]") as info:
        load_ride_data(path)
    assert "log.mf4" in str(info.value) and "asammdf" in str(info.value)
    assert _hashes(tmp_path) == before
    # a channel map belongs to MDF4 files only
    _quarter_file(tmp_path, "plain", meta=dict(QUARTER_META, channel_map={"a": "road"}))
    _expect_error(tmp_path, tmp_path / "plain.csv", ["plain.json", "channel_map"])


def test_mdf_with_channel_map(tmp_path):
    asammdf = pytest.importorskip("asammdf")
    table = _quarter_table()
    signals = [
        asammdf.Signal(table[:, 1] * 1e3, table[:, 0], name="WheelZ", unit="mm"),
        asammdf.Signal(table[:, 2] / 9.80665, table[:, 0], name="AccZ_body", unit="g"),
    ]
    mdf = asammdf.MDF(version="4.10")
    mdf.append(signals)
    mdf.save(tmp_path / "log.mf4")
    mdf.close()
    meta = {
        "layout": "quarter_car",
        "road_input": "wheels",
        "channel_map": {"WheelZ": "road", "AccZ_body": "sprung_acceleration"},
        "units": {"road": "mm"},
    }  # the acceleration takes the logger's own unit, g
    (tmp_path / "log.json").write_text(json.dumps(meta))
    before = _hashes(tmp_path)
    [run] = load_ride_data(tmp_path / "log.mf4")
    assert _hashes(tmp_path) == before
    np.testing.assert_allclose(np.asarray(run.road.elevation[:, 0]), table[:, 1], rtol=1e-12)
    np.testing.assert_allclose(np.asarray(run.measured[:, 0]), table[:, 2], rtol=1e-12)
    meta["channel_map"]["Missing"] = "tyre_load"
    (tmp_path / "log.json").write_text(json.dumps(meta))
    _expect_error(tmp_path, tmp_path / "log.mf4", ["log.mf4", "'Missing'", "'tyre_load'"])
