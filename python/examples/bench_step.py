"""What Python adds to a filter step: `LmbFilter.step` from Python against
the same steps run in Rust (`_rust_step_seconds`), in one process, on run
0 of scenario 2 (sensor 1, 65 scans). The target: at most 5 µs plus 5 % of
the Rust step.

    python python/examples/bench_step.py [--recording run0.csv] [--repeats 200]
"""

import argparse
import pathlib
import tempfile
import time

import labelfuse as lf
from labelfuse import _native

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "config" / "scenarios" / "scenario2.toml"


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
        lf.export(SCENARIO, recording)
    scenario = lf.Scenario.from_toml(SCENARIO)
    scans = lf.read_scans(recording, scenario, 1)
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
