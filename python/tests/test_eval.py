"""`simulate` and `track` from Python equal the commands, and the readers
read what the commands write."""

import json

import pytest

import labelfuse as lf
from conftest import SCENARIO2, run

pd = pytest.importorskip("pandas")


def without_wall(summary):
    """The summary but its wall time (and the revision the binary was built at)."""
    return {k: v for k, v in summary.items() if k not in ("wall_s", "revision")}


def test_simulate_summary_equals_the_command(tmp_path):
    run("simulate", "--config", str(SCENARIO2), "--runs", "4", "--out", str(tmp_path))
    cli = json.loads((tmp_path / "summary.json").read_text())
    ev = lf.simulate(SCENARIO2, runs=4)
    assert without_wall(ev.summary) == without_wall(cli)
    assert ev.summary["wall_s"] > 0
    # the per-scan tables are the summary's, and the files' (which have 6 decimals)
    ospa = pd.read_csv(tmp_path / "ospa.csv")
    card = pd.read_csv(tmp_path / "cardinality.csv")
    pd.testing.assert_frame_equal(ev.ospa, ospa, check_dtype=False, rtol=0, atol=5e-7)
    pd.testing.assert_frame_equal(ev.cardinality, card, check_dtype=False, rtol=0, atol=5e-7)
    assert ev.ospa["gci-lsm"].tolist() == ev.summary["methods"]["gci-lsm"]["ospa"]
    tracks = pd.read_csv(tmp_path / "tracks.csv", dtype={"sensor": "Int64", "label": "string"})
    pd.testing.assert_frame_equal(ev.tracks, tracks, check_dtype=False, rtol=1e-15)
    assert ev.tracks.x.tolist() == [float(r.split(",")[8]) for r in (tmp_path / "tracks.csv").read_text().split()[1:]]
    pd.testing.assert_frame_equal(ev.estimates, lf.read_estimates(tmp_path / "estimates.jsonl"))
    assert set(ev.mean_ospa()) == {"local", "gci-lsm", "gci-lmb", "gci-gmb", "gci-phd"}


def test_simulate_takes_a_scenario_methods_seed_and_lag(tmp_path):
    s = lf.Scenario.from_toml(SCENARIO2, scans=20)
    a = lf.simulate(s, methods=["local", "gci-lsm"], runs=2, seed=5, lag=1, out=tmp_path)
    assert list(a.summary["methods"]) == ["local", "gci-lsm"]
    assert a.summary["seed"] == 5 and a.summary["scans"] == 20 and a.summary["lag"] == 1
    assert set(a.summary["lagged"]) == {"local", "gci-lsm"}
    assert (tmp_path / "report.html").exists()
    b = lf.simulate(s, methods="local,gci-lsm", runs=2, seed=5, lag=1)
    assert without_wall(a.summary) == without_wall(b.summary)


def test_track_equals_the_command(tracked, recording):
    ev = lf.track(recording, SCENARIO2, methods="local,local-phd,gci-lsm,gci-lmb,gci-gmb,gci-phd")
    cli = json.loads((tracked / "summary.json").read_text())
    strip = lambda s: {k: v for k, v in without_wall(s).items() if k != "data"}
    assert strip(ev.summary) == strip(cli)
    pd.testing.assert_frame_equal(ev.estimates, lf.read_estimates(tracked / "estimates.jsonl"))


def test_read_consensus_reads_a_consensus_file(tmp_path):
    line = {"method": "gci-lsm", "scan": 3, "time": 3.0, "contributors": ["sensor-1"],
            "tracks": [{"label": [1, 0], "r": 0.9, "x": [1.0, 2.0, 3.0, 4.0],
                        "cov": [[1.0 if i == j else 0.0 for j in range(4)] for i in range(4)],
                        "sources": [[{"sensor": 1}, [1, 0]]]}]}
    path = tmp_path / "center.jsonl"
    path.write_text(json.dumps(line) + "\n" + json.dumps({**line, "scan": 4, "tracks": []}) + "\n")
    table = lf.read_consensus(path)
    assert list(table["label"]) == ["1:0"] and list(table["x"]) == [1.0] and list(table["pyy"]) == [1.0]
    path.write_text("{not json\n")
    with pytest.raises(ValueError, match="line 1"):
        lf.read_consensus(path)
    with pytest.raises(FileNotFoundError):
        lf.read_consensus(tmp_path / "missing.jsonl")


def test_export_writes_what_the_command_writes(tmp_path, recording):
    lf.export(SCENARIO2, tmp_path / "run0.csv")
    assert (tmp_path / "run0.csv").read_text() == recording.read_text()
    lf.export(lf.Scenario.from_toml(SCENARIO2), tmp_path / "run3.csv", run=3, seed=9)
    run("export", "--config", str(SCENARIO2), "--run", "3", "--seed", "9", "--out", str(tmp_path / "cli3.csv"))
    assert (tmp_path / "run3.csv").read_text() == (tmp_path / "cli3.csv").read_text()


def test_ospa_equals_tracks_scores_bit_for_bit(recording):
    """`ospa` on a method's estimates and the truth rows of each scan is the
    per-scan OSPA `track` scored."""
    import csv

    import numpy as np

    ev = lf.track(recording, SCENARIO2, methods="local,gci-lsm")
    truth = {}
    with open(recording, newline="") as f:
        for r in csv.DictReader(f):
            if r["kind"] == "truth":
                truth.setdefault(int(r["scan"]), []).append((float(r["x"]), float(r["y"])))
    for method in ("local", "gci-lsm"):
        e = ev.estimates[ev.estimates.method == method]
        got = [
            lf.ospa(e[e.scan == k][["x", "y"]].to_numpy(), np.array(truth.get(k, []), dtype=float).reshape(-1, 2))
            for k in range(65)
        ]
        assert got == ev.summary["methods"][method]["ospa"]


def test_read_scans_reads_the_recordings_reports(recording):
    import numpy as np

    scans = lf.read_scans(recording, SCENARIO2, 2)
    rows = [r.split(",") for r in recording.read_text().split()[1:]]
    mine = [r for r in rows if r[1] == "2"]
    assert len(scans) == 65 and sum(len(z) for _, z in scans) == len(mine)
    first = [(float(r[4]), float(r[5])) for r in mine if r[0] == "0"]
    assert scans[0][0] == 0.0 and scans[0][1].tolist() == [list(p) for p in first]
    assert all(z.shape[1] == 2 and z.dtype == np.float64 for _, z in scans)
    with pytest.raises(ValueError, match="no report of sensor 9"):
        lf.read_scans(recording, SCENARIO2, 9)
