"""A recording (`launch --record`) read by the `mcap` package, with no
labelfuse code: every channel has its JSON Schema, every message is there
in order, and every payload is the bytes its sender's CRC was taken of;
the consensus it holds is the one the fusion node wrote."""

import base64
import json
import os
import struct
import subprocess
import zlib

import pytest

from conftest import binary, network_file

mcap_reader = pytest.importorskip("mcap.reader")

SCANS = 15
HEADER = 152


def network(tmp_path):
    return network_file(tmp_path / "net.toml", "pyrec", deadline_ms=5000, head=f"scans = {SCANS}")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("mcap")
    net, out, rec = network(tmp), tmp / "out", tmp / "run.mcap"
    p = subprocess.run([str(binary()), "launch", "--config", str(net), "--out", str(out), "--quiet",
                        "--record", str(rec)], capture_output=True, text=True, timeout=300,
                       env={**os.environ, "RUST_LOG": "warn"})
    assert p.returncode == 0, p.stdout + p.stderr
    with open(rec, "rb") as f:
        reader = mcap_reader.make_reader(f)
        summary = reader.get_summary()
        messages = [(channel, schema, m) for schema, channel, m in reader.iter_messages(log_time_order=False)]
    lines = [json.loads(l) for l in (out / "center.jsonl").read_text().splitlines()]
    return summary, messages, lines


def test_every_channel_has_its_json_schema(recorded):
    summary, _, _ = recorded
    topics = {c.topic: c for c in summary.channels.values()}
    for topic in ["/labelfuse/pyrec/sensor/1/posterior", "/labelfuse/pyrec/sensor/3/stats",
                  "/labelfuse/pyrec/fusion/center/consensus", "/labelfuse/pyrec/fusion/center/consensus/scene"]:
        assert topic in topics, sorted(topics)
        channel = topics[topic]
        assert channel.message_encoding == "json"
        schema = summary.schemas[channel.schema_id]
        assert schema.encoding == "jsonschema"
        assert json.loads(schema.data)["title"] == schema.name


def test_every_message_is_there_in_order_with_the_bytes_that_were_sent(recorded):
    _, messages, _ = recorded
    last = {}
    log_times = []
    per_topic = {}
    for channel, schema, m in messages:
        log_times.append(m.log_time)
        if not schema.name.startswith("labelfuse."):
            continue
        body = json.loads(m.data)
        wire = base64.b64decode(body["wire"])
        header, payload = wire[:HEADER], wire[HEADER:]
        h = body["header"]
        # The little-endian header: version, kind, two 32-byte names, scan, checksum, ...
        version, kind = struct.unpack_from("<II", header, 0)
        scan, checksum = struct.unpack_from("<II", header, 72)
        assert (version, kind, scan, checksum) == (h["version"], h["kind"], h["scan"], h["checksum"])
        assert len(payload) == h["payload_len"]
        assert zlib.crc32(payload) == checksum, channel.topic
        assert m.publish_time == h["sent_ns"]
        assert body["refused"] is None
        key = (channel.topic, h["nonce"])
        if key in last:
            assert h["sequence"] == last[key] + 1, f"{channel.topic}: a gap after {last[key]}"
        last[key] = h["sequence"]
        per_topic.setdefault(channel.topic, []).append(h["scan"])
    assert log_times == sorted(log_times), "written in the order read"
    for topic in ["/labelfuse/pyrec/sensor/2/posterior", "/labelfuse/pyrec/fusion/center/consensus"]:
        assert per_topic[topic] == list(range(SCANS)), topic


def test_the_recorded_consensus_is_the_one_the_fusion_node_wrote(recorded):
    _, messages, lines = recorded
    consensus = [json.loads(m.data) for c, s, m in messages if c.topic.endswith("/fusion/center/consensus")]
    assert len(consensus) == len(lines) == SCANS
    for body, line in zip(consensus, lines):
        assert body["header"]["scan"] == line["scan"]
        assert body["contributors"] == line["contributors"]
        recorded_tracks = {tuple(t["label"]): t for t in body["tracks"]}
        for t in line["tracks"]:
            r = recorded_tracks[tuple(t["label"])]
            assert r["existence"] == pytest.approx(t["r"], abs=1e-12)
            # The file reports each track at its heaviest component.
            heaviest = max(r["components"], key=lambda c: c["weight"])
            assert heaviest["mean"] == pytest.approx(t["x"], abs=1e-9)


def test_the_scene_draws_each_reported_track(recorded):
    _, messages, lines = recorded
    scenes = [json.loads(m.data) for c, s, m in messages if s.name == "foxglove.SceneUpdate"]
    assert len(scenes) == SCANS
    for scene, line in zip(scenes, lines):
        ids = {e["id"] for e in scene["entities"]}
        assert "sensors" in ids
        assert {f"track/{t['label'][0]}:{t['label'][1]}" for t in line["tracks"]} <= ids
        assert all(e["frame_id"] == "map" for e in scene["entities"])
