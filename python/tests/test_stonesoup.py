"""The Stone Soup trackers give `labelfuse track`'s tracks; the truth stays
out of the detections; Stone Soup's own metrics take the output."""

import datetime

import numpy as np
import pytest

pytest.importorskip("stonesoup")

import labelfuse as lf  # noqa: E402
import labelfuse.stonesoup as ls  # noqa: E402
from conftest import SCENARIO2, estimate_lines  # noqa: E402

EPOCH = datetime.datetime(2026, 12, 18, 10, 0, 0)


@pytest.fixture(scope="module")
def rec(recording):
    return ls.read_recording(recording, lf.Scenario.from_toml(SCENARIO2), epoch=EPOCH)


def by_scan(tracker):
    """(scan, {id: (mean, covar)}) per scan, in Stone Soup's order."""
    out = []
    for k, (time, tracks) in enumerate(tracker):
        assert time == EPOCH + datetime.timedelta(seconds=k)
        out.append({t.id: (np.asarray(t.state_vector, float).ravel(), np.asarray(t.covar)) for t in tracks})
        assert all(t.timestamp == time for t in tracks)
    return out


def assert_tracks_equal_lines(scans, lines):
    assert len(scans) == len(lines) == 65
    for got, line in zip(scans, lines):
        want = {f"{t['label'][0]}:{t['label'][1]}": t for t in line["tracks"]}
        assert set(got) == set(want), line["scan"]
        for name, t in want.items():
            mean, covar = got[name]
            x = np.array(t["x"])[ls.ORDER]  # (px, py, vx, vy) -> (x, vx, y, vy)
            assert mean.tolist() == x.tolist()
            assert covar.tolist() == np.array(t["cov"])[np.ix_(ls.ORDER, ls.ORDER)].tolist()


def test_tracker_equals_track(tracked, rec):
    lines = [l for l in estimate_lines(tracked / "estimates.jsonl") if l["method"] == "local"]
    tracker = ls.Tracker(detector=rec.detector(1), scenario=SCENARIO2, sensor=1, epoch=EPOCH)
    assert_tracks_equal_lines(by_scan(tracker), lines)


def test_fusion_tracker_equals_track(tracked, rec):
    lines = [l for l in estimate_lines(tracked / "estimates.jsonl") if l["method"] == "gci-lsm"]
    tracker = ls.FusionTracker(detectors={k: rec.detector(k) for k in (1, 2, 3)}, scenario=SCENARIO2, epoch=EPOCH)
    assert_tracks_equal_lines(by_scan(tracker), lines)


def test_the_detections_carry_no_truth(recording, rec):
    rows = recording.read_text().splitlines()[1:]
    reports = [r for r in rows if ",truth," not in r]
    assert sum(len(d) for s in rec.detections.values() for _, d in s) == len(reports)
    assert len(rec.truths) == 5 and {t.id for t in rec.truths} == {"1", "2", "3", "4", "5"}
    truth_points = {(round(float(s.state_vector[0]), 6), round(float(s.state_vector[2]), 6))
                    for t in rec.truths for s in t}
    for scans in rec.detections.values():
        assert len(scans) == 65  # every scan, empty or not
        for time, dets in scans:
            for d in dets:
                assert set(d.metadata) == {"sensor", "scan", "row"}
                assert (round(float(d.state_vector[0]), 6), round(float(d.state_vector[1]), 6)) not in truth_points
                assert d.timestamp == time and d.measurement_model.ndim_state == 4


def plain(scans):
    return [{k: (m.tolist(), c.tolist()) for k, (m, c) in s.items()} for s in scans]


def rebuilt(scans, keep_row, reverse):
    """The same detections as new objects, each scan's set filled in
    another order, with or without their row."""
    out = []
    for t, dets in scans:
        order = sorted(dets, key=lambda d: d.metadata["row"], reverse=reverse)
        out.append((t, {type(d)(d.state_vector, timestamp=d.timestamp, measurement_model=d.measurement_model,
                                metadata=dict(d.metadata) if keep_row else {}) for d in order}))
    return ls.ScanDetector(out)


def test_set_order_does_not_change_the_result(rec):
    run = lambda detector: plain(by_scan(ls.Tracker(detector=detector, scenario=SCENARIO2, sensor=2, epoch=EPOCH)))
    reference = run(rec.detector(2))
    assert run(rebuilt(rec.detections[2], True, True)) == reference
    # without rows the coordinates decide the order: one answer whatever the set's order
    assert run(rebuilt(rec.detections[2], False, True)) == run(rebuilt(rec.detections[2], False, False))


def test_stone_soups_ospa_metric_takes_the_output(rec):
    from stonesoup.measures import Euclidean
    from stonesoup.metricgenerator.manager import MultiManager
    from stonesoup.metricgenerator.ospametric import OSPAMetric

    tracker = ls.FusionTracker(detectors=[rec.detector(k) for k in (1, 2, 3)], scenario=SCENARIO2, epoch=EPOCH)
    tracks = set()
    for _, current in tracker:
        tracks |= current
    metric = OSPAMetric(c=100, p=1, measure=Euclidean((0, 2)), generator_name="ospa",
                        tracks_key="tracks", truths_key="truths")
    manager = MultiManager([metric])
    manager.add_data({"tracks": tracks, "truths": rec.truths})
    values = [float(v.value) for v in manager.generate_metrics()["ospa"]["OSPA distances"].value]
    assert len(values) == 65
    # GCI-LSM holds the five targets to a few metres between births
    assert np.median(values) < 3.0


def test_detections_of_the_wrong_kind_are_refused(rec):
    radar = lf.Scenario.from_toml(SCENARIO2.parent / "radars.toml")
    tracker = ls.Tracker(detector=rec.detector(1), scenario=radar, sensor=1, epoch=EPOCH)
    with pytest.raises(ValueError, match="range-bearing sensor was given"):
        next(iter(tracker))


@pytest.mark.parametrize(
    "text, message",
    [
        ("scan,sensor,kind,id,x,y\n0,1,measurement,,1.0,\n", "line 2: a measurement row gives x and y"),
        ("scan,sensor,kind,id,x,y\n0,1,measurement,,1.0,abc\n", "line 2: column y: 'abc' is not a number"),
        ("scan,sensor,kind,id,x,y\n0,,measurement,,1.0,2.0\n", "line 2: column sensor: '' is not an integer"),
        ("scan,sensor,kind,id,x,y\n0,1,seen,,1.0,2.0\n", "line 2: kind 'seen' is not"),
        ("sensor,kind,x,y\n1,measurement,1.0,2.0\n", "no 'scan' column"),
    ],
)
def test_a_bad_recording_row_is_named(tmp_path, text, message):
    bad = tmp_path / "bad.csv"
    bad.write_text(text)
    with pytest.raises(ValueError, match=message):
        ls.read_recording(bad)
