"""A Python driver feeding a running network through MeasurementFeed gives
the consensus `labelfuse replay` gives from the same recording."""

import json
import os
import subprocess
import time

import numpy as np
import pytest

import labelfuse as lf
from conftest import binary, network_file, scans_of


def network(tmp_path, name):
    return network_file(tmp_path / f"{name}.toml", f"py{name}", deadline_ms=2000, sensors='source = "service"\n')


def launch(net, out):
    return subprocess.Popen([str(binary()), "launch", "--config", str(net), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "RUST_LOG": "warn"})


def finished(p):
    try:
        stdout, stderr = p.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        p.kill()
        raise
    assert p.returncode == 0, stdout + stderr


def consensus(out):
    lines = [json.loads(l) for l in (out / "center.jsonl").read_text().splitlines()]
    return [(l["scan"], l["time"], l["tracks"], l["contributors"]) for l in lines]


def test_a_python_driver_gives_replays_consensus(tmp_path, recording):
    net = network(tmp_path, "feed")
    fed = launch(net, tmp_path / "fed")
    try:
        with lf.MeasurementFeed(net) as feed:
            assert feed.sensors == [1, 2, 3] and feed.scans == 65
            assert feed.wait_for_sensors(timeout=60)
            scans = {k: scans_of(recording, k) for k in feed.sensors}
            for k in range(65):
                for sensor in feed.sensors:
                    t, z = scans[sensor][k]
                    feed.publish(sensor, k, t, z)
                time.sleep(0.01)  # as replay --speed 100 paces 1 s scans
        finished(fed)
    finally:
        fed.kill()
    from_python = consensus(tmp_path / "fed")

    net2 = network(tmp_path, "replay")
    replayed = launch(net2, tmp_path / "replayed")
    try:
        p = subprocess.run([str(binary()), "replay", "--config", str(net2), "--recording", str(recording),
                            "--speed", "100"], capture_output=True, text=True)
        assert p.returncode == 0, p.stdout + p.stderr
        finished(replayed)
    finally:
        replayed.kill()
    from_replay = consensus(tmp_path / "replayed")
    assert len(from_python) == 65
    assert from_python == from_replay
    assert sum(len(tracks) for _, _, tracks, _ in from_python) > 200


def test_a_feed_refuses_what_a_sensor_node_would(tmp_path):
    net = network(tmp_path, "refuse")
    with pytest.raises(ValueError, match="not fed by this feed"):
        lf.MeasurementFeed(net).publish(7, 0, 0.0, np.zeros((0, 2)))
    feed = lf.MeasurementFeed(net, sensors=[1])
    with pytest.raises(ValueError, match=r"z\[0, 0\] is NaN"):
        feed.publish(1, 0, 0.0, np.array([[np.nan, 0.0]]))
    with pytest.raises(RuntimeError, match="no sensor node subscribed"):
        feed.wait_for_sensors(timeout=0.2)
    feed.finish(timeout=0.1)
    with pytest.raises(RuntimeError, match="finished"):
        feed.publish(1, 0, 0.0, np.zeros((0, 2)))
    scenario_only = tmp_path / "plain.toml"
    scenario_only.write_text(net.read_text().replace('source = "service"\n', ""))
    with pytest.raises(ValueError, match="no sensor node takes its measurements from its service"):
        lf.MeasurementFeed(scenario_only)
