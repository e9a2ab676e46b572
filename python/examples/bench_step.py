"""What Python adds to a filter step: `LmbFilter.step` from Python against
the same steps run in Rust (`_rust_step_seconds`), in one process, on run
0 of scenario 2 (sensor 1, 65 scans). The target: at most 5 µs plus 5 % of
the Rust step.

    python python/examples/bench_step.py [--recording run0.csv] [--repeats 200]
"""

import argparse
import csv
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

import labelfuse as lf
from labelfuse import _native

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "config" / "scenarios" / "scenario2.toml"


def scans_of(recording, sensor):
    by_scan, times = {}, {}
    with open(recording, newline="") as f:
        for row in csv.DictReader(f):
            k = int(row["scan"])
            times[k] = float(row["time"])
            if row["kind"] != "truth" and int(row["sensor"]) == sensor:
                by_scan.setdefault(k, []).append((float(row["x"]), float(row["y"])))
    return [(times[k], np.array(by_scan.get(k, []), dtype=float).reshape(-1, 2)) for k in sorted(times)]


def python_step_seconds(scenario, scans, repeats):
    start = time.perf_counter()
    for _ in range(repeats):
        f = lf.LmbFilter(scenario, sensor=1)
        for t, z in scans:
            f.step(t, z)
    return (time.perf_counter() - start) / (repeats * len(scans))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--recording", type=pathlib.Path)
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--rounds", type=int, default=5, help="alternating rounds; the best of each is kept")
    args = parser.parse_args()
    recording = args.recording
    if recording is None:
        recording = pathlib.Path(tempfile.mkdtemp()) / "run0.csv"
        binary = ROOT / "target" / "release" / "labelfuse"
        if not binary.exists():
            sys.exit(f"{binary} is missing: cargo build --release first, or pass --recording")
        subprocess.run([str(binary), "export", "--config", str(SCENARIO), "--out", str(recording)],
                       check=True, capture_output=True)
    scenario = lf.Scenario.from_toml(SCENARIO)
    scans = scans_of(recording, 1)
    rust, py = [], []
    for _ in range(args.rounds):  # alternate, so that machine load falls on both alike
        rust.append(_native._rust_step_seconds(scenario, 1, scans, args.repeats))
        py.append(python_step_seconds(scenario, scans, args.repeats))
    r, p = min(rust), min(py)
    overhead = p - r
    budget = 5e-6 + 0.05 * r
    print(f"scenario 2, sensor 1, {len(scans)} scans x {args.repeats} repeats, best of {args.rounds} rounds")
    print(f"Rust step      {r * 1e6:8.2f} µs")
    print(f"Python step    {p * 1e6:8.2f} µs")
    print(f"overhead       {overhead * 1e6:8.2f} µs  (target at most {budget * 1e6:.2f} µs = 5 µs + 5 % of the Rust step)")


if __name__ == "__main__":
    main()
