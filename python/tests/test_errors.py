"""Bad input is a Python exception with the library's message, never a
crash or a panic."""

import numpy as np
import pytest

import labelfuse as lf
from conftest import SCENARIO2


@pytest.fixture
def f():
    return lf.LmbFilter(lf.Scenario.from_toml(SCENARIO2))


@pytest.mark.parametrize(
    "z, kind, text",
    [
        (np.array([[1, 2]]), TypeError, "dtype int64"),
        (np.array([[1.0, 2.0]], dtype=np.float32), TypeError, "dtype float32"),
        ([[1.0, 2.0]], TypeError, "found a list"),
        (None, TypeError, "found a NoneType"),
        (np.zeros((3, 3)), ValueError, r"shape \(n, 2\), found \(3, 3\)"),
        (np.zeros(4), ValueError, r"shape \(4,\)"),
        (np.zeros((1, 2, 1)), ValueError, r"shape \(1, 2, 1\)"),
        (np.array([[0.0, np.nan]]), ValueError, r"z\[0, 1\] is NaN"),
        (np.array([[np.inf, 0.0]]), ValueError, r"z\[0, 0\] is inf"),
    ],
)
def test_bad_scans_are_refused(f, z, kind, text):
    with pytest.raises(kind, match=text):
        f.step(0.0, z)
    assert f.scan == 0  # nothing was stepped


def test_times_must_be_finite_and_increase(f):
    with pytest.raises(ValueError, match="finite"):
        f.step(float("nan"), np.empty((0, 2)))
    f.step(1.0, np.empty((0, 2)))
    with pytest.raises(ValueError, match="not after the previous"):
        f.step(1.0, np.empty((0, 2)))
    f.step(2.0, np.zeros((0, 2)))
    assert f.scan == 2


def test_non_contiguous_arrays_are_read_as_they_are(f):
    z = np.arange(12.0).reshape(3, 4)[:, ::2]  # (3, 2), strided
    a = f.step(0.0, z)
    g = lf.LmbFilter(lf.Scenario.from_toml(SCENARIO2))
    b = g.step(0.0, np.ascontiguousarray(z))
    assert np.array_equal(a.mean, b.mean)


def test_scenarios_are_checked():
    with pytest.raises(FileNotFoundError, match="no such file"):
        lf.Scenario.from_toml("no/such/file.toml")
    with pytest.raises(ValueError, match=r"sensor.nois_std: unknown field"):
        lf.Scenario.from_toml(SCENARIO2, sensor={"nois_std": 2.0})
    with pytest.raises(ValueError, match="detection_probability"):
        lf.Scenario.from_toml(SCENARIO2, sensor={"detection_probability": 1.5})
    with pytest.raises(TypeError, match="expected a number"):
        lf.Scenario.from_toml(SCENARIO2, sensor={"noise_std": object()})
    with pytest.raises(ValueError, match="network"):
        lf.Scenario.from_toml(SCENARIO2.parents[1] / "networks" / "scenario2.toml")
    with pytest.raises(ValueError, match="no sensor 9"):
        lf.LmbFilter(lf.Scenario.from_toml(SCENARIO2), sensor=9)
    with pytest.raises(ValueError, match="methods"):
        lf.simulate(SCENARIO2, methods="local,nope", runs=1)
    with pytest.raises(ValueError, match="lag must be at most 100 scans, found 101"):
        lf.simulate(SCENARIO2, runs=1, lag=101)
    with pytest.raises(ValueError, match="runs must be at least 1"):
        lf.simulate(SCENARIO2, runs=0)


def test_keyword_settings_reach_the_models():
    s = lf.Scenario.from_toml(SCENARIO2, sensor={"noise_std": 2.0}, motion={"survival_probability": 0.9},
                              birth={"adaptive": {"max_existence": 0.05}}, scans=30, seed=np.int64(3))
    assert s.scans == 30 and s.seed == 3
    assert s.sensor_model(2)["noise_cov"] == [[4.0, 0.0], [0.0, 4.0]]
    assert s.motion["survival_probability"] == 0.9
    text = SCENARIO2.read_text()
    assert lf.Scenario.from_toml(text).scans == 65


def test_bad_recordings_name_the_line(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("scan,sensor,kind,x,y\n0,1,measurement,1.0,nan\n")
    with pytest.raises(ValueError, match="line 2"):
        lf.track(bad, SCENARIO2)
    with pytest.raises(FileNotFoundError):
        lf.track(tmp_path / "missing.csv", SCENARIO2)
