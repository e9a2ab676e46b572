#!/usr/bin/env python3
"""The jittered recording of a new user, measured (docs/math.md section 18).

Two sensors scan every 0.5 s (scenario 2's models and targets, its first two
sensors, over the same 65 s). `labelfuse export` writes N runs of it with
exact times; each sensor's scan stamps are then moved by N(0, (20 ms)^2)
(seeded, order kept). Each recording is tracked three ways:

- exact:   the exact times, under a scenario of period 0.5 s (the reference);
- stated:  the jittered stamps, the scenario stating each sensor's clock
           (period 0.5 s, jitter_std 0.02 s; fusion.tolerance by default);
- as 1 s:  the times dropped, under scenario 2's period of 1 s, as labelfuse
           read such a recording before its filters were time-driven.

    cargo build --release
    python3 tools/jitter.py [--runs 50] [--keep DIR]

Prints the mean OSPA of GCI-LSM and of sensor 1's local filter over the
runs. Only the standard library is used.
"""

import argparse
import csv
import json
import random
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LABELFUSE = ROOT / "target" / "release" / "labelfuse"
JITTER_STD = 0.02


def scenarios(base: str) -> dict:
    """The three scenarios, from scenario 2's text."""
    # Its first two sensors only.
    base = base[: base.index("[[sensors]]\nid = 3")] + base[base.index("[[targets]]") :]

    def edit(text, old, new):
        if old not in text:
            sys.exit(f"jitter.py: scenario2.toml has no {old!r} any more")
        return text.replace(old, new)

    half = edit(base, 'name = "scenario2"', 'name = "half-second"')
    half = edit(half, "scans = 65 ", "scans = 130")
    half = edit(half, "period = 1.0                # Δ, s", "period = 0.5                # Δ, s")
    # P_S per 0.5 s, so that survival per second is scenario 2's.
    half = edit(half, "survival_probability = 0.99 #", f"survival_probability = {0.99 ** 0.5!r} #")
    half = re.sub(
        r"born = (\d+)\ndies = (\d+)",
        lambda m: f"born = {2 * int(m.group(1))}\ndies = {2 * int(m.group(2))}",
        half,
    )
    stated = edit(half, 'name = "half-second"', 'name = "half-second-jittered"')
    for position in ("[-1000.0, 0.0]", "[1000.0, 0.0]"):
        stated = edit(
            stated,
            f"position = {position}\n",
            f"position = {position}\nperiod = 0.5\njitter_std = {JITTER_STD}\n",
        )
    as_1s = edit(half, 'name = "half-second"', 'name = "as-if-1-s"')
    as_1s = edit(as_1s, "period = 0.5                # Δ, s", "period = 1.0                # Δ, s")
    as_1s = edit(as_1s, f"survival_probability = {0.99 ** 0.5!r} #", "survival_probability = 0.99 #")
    return {"exact": half, "stated": stated, "as 1 s": as_1s}


def jitter(rows: list, run: int) -> list:
    """Each sensor scan's stamp moved by N(0, σ²), the same for its rows."""
    rng = random.Random(1000 + run)
    stamps = {}
    out = []
    for r in rows:
        if r["kind"] != "truth":
            key = (r["sensor"], r["scan"])
            if key not in stamps:
                stamps[key] = float(r["time"]) + rng.gauss(0.0, JITTER_STD)
            r = dict(r, time=repr(stamps[key]))
        out.append(r)
    return out


def write(path: Path, rows: list, fields: list):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)


def run(*args) -> None:
    p = subprocess.run([str(LABELFUSE), *map(str, args)], capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"labelfuse {' '.join(map(str, args))}:\n{p.stderr}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--keep", type=Path, help="keep the scenarios, recordings and outputs here")
    args = ap.parse_args()
    if not LABELFUSE.exists():
        sys.exit(f"{LABELFUSE} is missing: cargo build --release first")
    work = args.keep or Path(tempfile.mkdtemp(prefix="labelfuse-jitter-"))
    work.mkdir(parents=True, exist_ok=True)
    files = {}
    for name, text in scenarios((ROOT / "config" / "scenarios" / "scenario2.toml").read_text()).items():
        files[name] = work / (name.replace(" ", "") + ".toml")
        files[name].write_text(text)
    scores = {name: {} for name in files}
    for r in range(args.runs):
        exact = work / f"exact{r}.csv"
        run("export", "--config", files["exact"], "--run", r, "--out", exact)
        with open(exact, newline="") as f:
            rows = list(csv.DictReader(f))
        fields = list(rows[0].keys())
        recordings = {"exact": exact, "stated": work / f"jittered{r}.csv", "as 1 s": work / f"untimed{r}.csv"}
        write(recordings["stated"], jitter(rows, r), fields)
        write(recordings["as 1 s"], rows, [c for c in fields if c != "time"])
        for name, scenario in files.items():
            out = work / f"out-{name.replace(' ', '')}-{r}"
            run("track", "--config", scenario, "--measurements", recordings[name],
                "--methods", "gci-lsm,local", "--out", out)
            summary = json.loads((out / "summary.json").read_text())
            for method, s in summary["methods"].items():
                scores[name].setdefault(method, []).append(s["mean_ospa"])
        print(f"\rrun {r + 1}/{args.runs}", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    reference = {m: sum(v) / len(v) for m, v in scores["exact"].items()}
    print(f"{'':8} {'GCI-LSM (m)':>12} {'local (m)':>10}   ({args.runs} runs)")
    for name, by_method in scores.items():
        mean = {m: sum(v) / len(v) for m, v in by_method.items()}
        change = (mean["gci-lsm"] / reference["gci-lsm"] - 1.0) * 100.0
        print(f"{name:8} {mean['gci-lsm']:12.3f} {mean['local']:10.3f}   {change:+.1f} %")
    if args.keep:
        print(f"files in {work}")


if __name__ == "__main__":
    main()
