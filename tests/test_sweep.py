"""Sweeps: each member equals a direct simulation, failures stay per member, tables and named
axes, and sharding over several (virtual) CPU devices gives the same numbers."""

import os
import subprocess
import sys
import textwrap
import unittest.mock
from pathlib import Path

import jax
import numpy as np
import pytest
from helpers import QUARTER_CAR as QC

import bgjax


def build(p):
    return bgjax.QuarterCar(**dict(QC, k_s=p["k_s"], b_s=p["b_s"]))


def roads():
    return [
        bgjax.iso8608_profile(jax.random.key(s), length=40.0, spacing=0.1, road_class="C")
        for s in range(2)
    ]


PARAMS = {"k_s": np.array([18000.0, 24000.0]), "b_s": np.array([1200.0, 1800.0])}
SPEEDS = np.array([10.0, 20.0])


@pytest.fixture(scope="module")
def result():
    return bgjax.sweep(build, PARAMS, roads(), SPEEDS, layout="quarter_car", chunk_size=3)


def test_every_member_equals_a_direct_simulation(result):
    assert result.shape == (2, 2, 2) and result.success.all()
    for i, j, k in [(0, 0, 0), (1, 1, 0), (0, 1, 1), (1, 0, 1)]:
        car = build({n: v[i] for n, v in PARAMS.items()})
        inputs = bgjax.wheel_inputs(roads()[j], SPEEDS[k], layout="quarter_car")
        direct = bgjax.ride_metrics(car, bgjax.simulate(car, inputs))
        for name, value in direct.items():
            np.testing.assert_allclose(result.metrics[name][i, j, k], value, rtol=1e-10)
    # Stiffer, more damped suspension on the same road: different comfort, same shapes.
    assert result.metrics["comfort_wk"][0, 0, 0] != result.metrics["comfort_wk"][1, 0, 0]


def test_table_and_named_axes(result, tmp_path):
    ds = result.to_xarray()
    assert dict(ds.sizes) == {"parameter_set": 2, "road": 2, "speed": 2}
    np.testing.assert_array_equal(ds["comfort_wk"].values, result.metrics["comfort_wk"])
    path = tmp_path / "sweep.csv"
    result.to_csv(path)
    lines = path.read_text().splitlines()
    assert len(lines) == 1 + 8 and "comfort_wk" in lines[0] and "k_s" in lines[0]
    with pytest.raises(FileExistsError):
        result.to_csv(path)
    result.to_csv(path, overwrite=True)
    assert path.read_text().splitlines() == lines
    path.write_text("an earlier table\n")
    before = path.read_bytes()
    # An interrupted write (the disk fails half-way) leaves the old file and no temporary.
    with unittest.mock.patch("os.fsync", side_effect=OSError("disk full")):
        with pytest.raises(OSError, match="disk full"):
            result.to_csv(path, overwrite=True)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep.csv"]


def test_failed_members_are_nan_and_flagged():
    stiff = {"k_s": np.array([2e4, 2e4]), "b_s": np.array([1500.0, 1500.0])}

    def build_tyre(p):
        return bgjax.QuarterCar(**dict(QC, k_s=p["k_s"], b_s=p["b_s"], k_t=p["k_t"]))

    params = dict(stiff, k_t=np.array([1.8e5, 1.8e12]))  # the second needs tiny steps
    res = bgjax.sweep(
        build_tyre,
        params,
        roads()[:1],
        [10.0],
        layout="quarter_car",
        simulate_options=dict(method="diffrax", max_steps=10000),
    )
    np.testing.assert_array_equal(res.success[:, 0, 0], [True, False])
    assert np.isfinite(res.metrics["comfort_wk"][0, 0, 0])
    assert np.isnan(res.metrics["comfort_wk"][1, 0, 0])


def test_an_invalid_parameter_set_fails_alone(result):
    """A negative stiffness among valid sets: its members are NaN and flagged, every other
    member is what the sweep of the valid sets alone gives."""
    params = {"k_s": np.array([18000.0, -5000.0, 24000.0]),
              "b_s": np.array([1200.0, 1500.0, 1800.0])}  # fmt: skip
    res = bgjax.sweep(build, params, roads(), SPEEDS, layout="quarter_car", chunk_size=3)
    assert not res.success[1].any() and res.success[[0, 2]].all()
    assert np.all(np.isnan(res.metrics["comfort_wk"][1]))
    for name, values in result.metrics.items():
        np.testing.assert_allclose(res.metrics[name][[0, 2]], values, rtol=1e-12)
    with pytest.raises(ValueError, match="k_s must be positive"):
        bgjax.sweep(
            build,
            {"k_s": np.array([-1.0]), "b_s": np.array([1.0])},
            roads(),
            SPEEDS,
            layout="quarter_car",
        )


def test_bad_sweep_input():
    with pytest.raises(ValueError, match="same leading"):
        bgjax.sweep(
            build, {"k_s": np.ones(2), "b_s": np.ones(3)}, roads(), SPEEDS, layout="quarter_car"
        )
    short = bgjax.iso8608_profile(jax.random.key(0), length=20.0, spacing=0.1, road_class="C")
    with pytest.raises(ValueError, match="equal grids"):
        bgjax.sweep(build, PARAMS, [roads()[0], short], SPEEDS, layout="quarter_car")


def test_sharded_sweep_matches_one_device(result, tmp_path):
    script = textwrap.dedent(
        """
        import jax, numpy as np, sys
        jax.config.update("jax_enable_x64", True)
        sys.path.insert(0, sys.argv[1])
        import test_sweep as t
        import bgjax
        assert len(jax.devices()) == 4
        res = bgjax.sweep(t.build, t.PARAMS, t.roads(), t.SPEEDS, layout="quarter_car",
                          chunk_size=8, progress=True)
        np.save(sys.argv[2], res.metrics["comfort_wk"])
        """
    )
    out = tmp_path / "sharded.npy"
    flags = os.environ.get("XLA_FLAGS", "")
    env = dict(os.environ, XLA_FLAGS=f"{flags} --xla_force_host_platform_device_count=4")
    subprocess.run(
        [sys.executable, "-c", script, str(Path(__file__).parent), str(out)],
        env=env, check=True, capture_output=True, timeout=300,
    )  # fmt: skip
    np.testing.assert_allclose(np.load(out), result.metrics["comfort_wk"], rtol=1e-12)
