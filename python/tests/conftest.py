"""Shared fixtures: the repository, the `labelfuse` binary the Rust build
made (the Python results are checked against it), a recording of run 0 of
scenario 2 and what `labelfuse track` makes of it."""

import json
import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENARIO2 = ROOT / "config" / "scenarios" / "scenario2.toml"


def binary() -> pathlib.Path:
    path = pathlib.Path(os.environ.get("LABELFUSE_BIN", ROOT / "target" / "release" / "labelfuse"))
    if not path.exists():
        message = f"{path} is missing: cargo build --release first (or set LABELFUSE_BIN)"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    return path


def run(*args: str, **kwargs) -> subprocess.CompletedProcess:
    """`labelfuse <args>`, which must succeed."""
    p = subprocess.run([str(binary()), *args], capture_output=True, text=True, **kwargs)
    assert p.returncode == 0, p.stdout + p.stderr
    return p


def network_file(path: pathlib.Path, name: str, *, deadline_ms: int, sensors: str = "", head: str = "") -> pathlib.Path:
    """A network file of scenario 2 at `path`: three sensors (each with the
    lines `sensors`), one fusion node `center`, as fast as it goes, no
    restarts, in a domain of its own; `head` lines go at the top."""
    entries = "".join(f"[[sensors]]\nid = {i}\n{sensors}" for i in (1, 2, 3))
    path.write_text(f"""name = "{name}"
scenario = "{SCENARIO2}"
scan_period_ms = 0
deadline_ms = {deadline_ms}
domain = "lf{name}{os.getpid()}"
restart = "never"
{head}

{entries}
[[fusion]]
id = "center"
sensors = [1, 2, 3]
""")
    return path


def estimate_lines(path: pathlib.Path):
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


@pytest.fixture(scope="session")
def recording(tmp_path_factory) -> pathlib.Path:
    """Run 0 of scenario 2 as `labelfuse export` writes it."""
    path = tmp_path_factory.mktemp("rec") / "run0.csv"
    run("export", "--config", str(SCENARIO2), "--out", str(path))
    return path


@pytest.fixture(scope="session")
def tracked(tmp_path_factory, recording) -> pathlib.Path:
    """`labelfuse track` of the recording with every method; its output folder."""
    out = tmp_path_factory.mktemp("track")
    run(
        "track", "--config", str(SCENARIO2), "--measurements", str(recording),
        "--methods", "local,local-phd,gci-lsm,gci-lmb,gci-gmb,gci-phd", "--out", str(out),
    )
    return out


def scans_of(recording: pathlib.Path, sensor: int):
    """One sensor's scans of a recording of scenario 2: [(time, z (n, 2))]."""
    import labelfuse

    return labelfuse.read_scans(recording, SCENARIO2, sensor)
