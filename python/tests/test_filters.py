"""The filters from Python give exactly `labelfuse track`'s numbers."""

import numpy as np
import pytest

import labelfuse as lf
from conftest import SCENARIO2, estimate_lines, scans_of


def lines_of(tracked, method, sensor=None):
    lines = [l for l in estimate_lines(tracked / "estimates.jsonl") if l["method"] == method]
    if sensor is not None:
        lines = [l for l in lines if l.get("sensor") == sensor]
    return lines


def assert_same(tracks, line):
    """Tracks equal an estimates.jsonl line bit for bit, in order."""
    assert len(tracks) == len(line["tracks"]), line["scan"]
    for i, t in enumerate(line["tracks"]):
        if t.get("label") is not None:
            assert list(tracks.labels[i]) == t["label"]
        assert tracks.r[i] == (t["r"] if "r" in t else t["weight"])  # a PHD component's weight
        assert list(tracks.mean[i]) == t["x"]
        assert tracks.cov[i].tolist() == t["cov"]


@pytest.mark.parametrize("sensor", [1, 2, 3])
def test_lmb_filter_equals_track_bit_for_bit(tracked, recording, sensor):
    scenario = lf.Scenario.from_toml(SCENARIO2)
    f = lf.LmbFilter(scenario, sensor=sensor)
    lines = lines_of(tracked, "sensor", sensor)
    scans = scans_of(recording, sensor)
    assert len(lines) == len(scans) == 65
    for (t, z), line in zip(scans, lines):
        posterior = f.step(t, z)
        assert posterior.scan == line["scan"] and posterior.time == line["time"] == t
        assert_same(f.estimates(), line)
        assert_same(posterior.estimates(), line)


def test_phd_filter_equals_track_bit_for_bit(tracked, recording):
    f = lf.PhdFilter(lf.Scenario.from_toml(SCENARIO2), sensor=1)
    for (t, z), line in zip(scans_of(recording, 1), lines_of(tracked, "local-phd")):
        f.step(t, z)
        assert_same(f.estimates(), line)


def test_posterior_arrays_are_consistent(recording):
    f = lf.LmbFilter(str(SCENARIO2))
    for t, z in scans_of(recording, 1)[:20]:
        p = f.step(t, z)
    n = len(p)
    assert n > 0
    assert p.labels.shape == (n, 2) and p.labels.dtype == np.int64
    assert p.r.shape == (n,) and ((p.r > 0) & (p.r <= 1)).all()
    assert p.mean.shape == (n, 4) and p.cov.shape == (n, 4, 4)
    for c in p.cov:
        assert np.array_equal(c, c.T)
        assert np.linalg.eigvalsh(c).min() > 0
    assert p.ids == [f"{k}:{i}" for k, i in p.labels]
    assert p.kind == "lmb" and p.sensor == 1 and p.scan == 19
    # predicted to a later time: same labels, r shrinks by P_S, wider covariance
    later = f.posterior_at(p.time + 1.0)
    assert later.ids == p.ids
    np.testing.assert_allclose(later.r, p.r * 0.99, rtol=1e-12)
    assert (later.cov[:, 0, 0] > p.cov[:, 0, 0]).all()


def test_range_bearing_sensor_steps_on_range_and_bearing():
    s = lf.Scenario.from_toml(SCENARIO2.parent / "radars.toml")
    assert s.measurement(1) == "range_bearing"
    f = lf.LmbFilter(s, sensor=1)
    # a target 1 km from radar 1 along its boresight, seen for five scans
    origin = np.array(s.sensor_model(1)["position"])
    for k in range(6):
        p = origin + (1000.0 + 3.0 * k) * np.array([np.cos(np.pi / 4), np.sin(np.pi / 4)])
        d = p - origin
        f.step(float(k), np.array([[np.hypot(*d), np.arctan2(d[1], d[0])]]))
    est = f.estimates()
    assert len(est) == 1
    np.testing.assert_allclose(est.mean[0, :2], p, atol=15.0)
