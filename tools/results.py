#!/usr/bin/env python3
"""Writes the result tables of docs/results.md from real runs.

Each table sits in docs/results.md between `<!-- results.py: NAME -->` and
`<!-- results.py: end -->`; this program runs `labelfuse simulate` (and
`labelfuse generate`) for every row, reads the runs' summary.json, and puts
the tables there, leaving the prose around them as it is. The runs are
seeded, so the same build writes the same tables on any machine.

    cargo build --release
    python3 tools/results.py            # the paper's experiments and the radars (a few minutes)
    python3 tools/results.py --sweep    # and the sensor sweep (a few minutes more)
    python3 tools/results.py --check    # exit 1 if docs/results.md differs from the runs

Only the standard library is used.
"""

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "results.md"

# (label, scenario file, methods or None for the default list)
EXPERIMENTS = [
    ("scenario 1, ABP (Exp. 1)", "scenario1-abp", None),
    ("scenario 1, PBP (Exp. 2)", "scenario1-pbp", None),
    ("scenario 2, ABP", "scenario2", None),
    ("scenario 2, PBP", "scenario2-pbp", None),
    ("Vo benchmark", "vo-benchmark", "local"),
    ("radars", "radars", "local,local:2,local:3,local:4,gci-lsm,gci-lmb,gci-gmb,gci-phd"),
]
# The rows of the accuracy table: the four paper scenarios, the local
# filter and the fusion methods (GCI-PHD has no lag). GCI-PHD's local
# GM-PHD filters always use adaptive birth, so under prior birth (PBP) its
# row would repeat the ABP one: it is shown for ABP only.
ACCURACY_METHODS = ["local", "gci-lsm", "gci-lmb", "gci-gmb", "gci-phd"]


def shown(label, method):
    return method != "gci-phd" or "ABP" in label
# The rows of the OSPA split table.
SPLIT_ROWS = [("scenario 2, ABP", ["local", "gci-lsm"]), ("scenario 2, PBP", ["local", "gci-lsm"]),
              ("Vo benchmark", ["local"])]
SWEEP_SENSORS = range(2, 17)


def run(args, quiet=True):
    """Runs a command, failing loudly with its output."""
    p = subprocess.run(args, cwd=ROOT, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{' '.join(map(str, args))} failed:\n{p.stdout}{p.stderr}")
    if not quiet:
        print(p.stdout, end="")
    return p.stdout


def simulate(bin_, config, out, methods=None, lag=1, runs=200):
    """`labelfuse simulate` with lag `lag`; the run's summary.json."""
    args = [bin_, "simulate", "--config", config, "--runs", str(runs), "--lag", str(lag), "--out", out]
    if methods:
        args += ["--methods", methods]
    run(args)
    return json.loads((Path(out) / "summary.json").read_text())


def num(v, digits):
    return "–" if v is None else f"{v:.{digits}f}"


def accuracy_table(summaries):
    """Mean OSPA, |cardinality error| and OSPA(2) per method, at lag 0 and
    lag 1; the lowest OSPA of each experiment and lag in bold."""
    rows = ["| experiment | method | mean OSPA (m) | abs. card. error | OSPA(2) (m) "
            "| OSPA, lag 1 (m) | abs. card. error, lag 1 | OSPA(2), lag 1 (m) |",
            "|---|---|---|---|---|---|---|---|"]
    for label, _, _ in EXPERIMENTS[:4]:
        s = summaries[label]
        methods, lagged = s["methods"], s.get("lagged", {})
        rows_here = [m for m in ACCURACY_METHODS if m in methods and shown(label, m)]
        best = min(methods[m]["mean_ospa"] for m in rows_here)
        best_lag = min((lagged[m]["mean_ospa"] for m in rows_here if m in lagged), default=None)
        for i, m in enumerate(rows_here):
            now, later = methods[m], lagged.get(m)

            def ospa(x, b):
                text = num(x, 2)
                return f"**{text}**" if x is not None and b is not None and f"{x:.2f}" == f"{b:.2f}" else text
            cells = [label if i == 0 else "", m,
                     ospa(now["mean_ospa"], best), num(now["mean_abs_cardinality_error"], 3), num(now["ospa2"], 1),
                     ospa(later["mean_ospa"], best_lag) if later else "–",
                     num(later["mean_abs_cardinality_error"], 3) if later else "–",
                     num(later["ospa2"], 1) if later else "–"]
            rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def split_table(summaries):
    """The mean OSPA split by cause (summary.json's `ospa_split`)."""
    rows = ["| experiment | method | lag | OSPA | localisation | missed | false |", "|---|---|---|---|---|---|---|"]
    for label, methods in SPLIT_ROWS:
        s = summaries[label]
        for i, m in enumerate(methods):
            for lag, table in ((0, s["methods"]), (1, s.get("lagged", {}))):
                if m not in table:
                    continue
                x, sp = table[m], table[m]["ospa_split"]
                first = lag == 0
                cells = [label if i == 0 and first else "", m if first else "", str(lag), num(x["mean_ospa"], 2),
                         num(sp["localisation"], 2), num(sp["missed"], 2), num(sp["false_tracks"], 2)]
                rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def radars_table(summary):
    """Each radar alone and the four fusion methods on the radars scenario
    (range–bearing, fields of view); the lowest OSPA in bold."""
    rows = ["| method | mean OSPA (m) | abs. card. error | OSPA(2) (m) | OSPA, lag 1 (m) |", "|---|---|---|---|---|"]
    methods, lagged = summary["methods"], summary.get("lagged", {})
    best = min(m["mean_ospa"] for m in methods.values())
    for name, m in methods.items():
        text = num(m["mean_ospa"], 2)
        if f"{m['mean_ospa']:.2f}" == f"{best:.2f}":
            text = f"**{text}**"
        shown_name = "local:1" if name == "local" else name
        later = lagged.get(name)
        cells = [shown_name, text, num(m["mean_abs_cardinality_error"], 3), num(m["ospa2"], 1),
                 num(later["mean_ospa"], 2) if later else "–"]
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def sweep_table(bin_, work):
    """GCI-LSM (`drop` and `floor`) and GCI-GMB on a generated case with
    2 … 16 sensors, 200 runs each."""
    rows = {"drop": [], "floor": [], "gmb": []}
    for n in SWEEP_SENSORS:
        file = work / f"sweep{n}.toml"
        run([bin_, "generate", "--targets", "20", "--sensors", str(n), "--scans", "50", "--seed", "3",
             "--out", file])
        floor = simulate(bin_, file, work / f"sweep{n}", "gci-lsm,gci-gmb", lag=0)
        text = file.read_text()
        drop_text, count = re.subn(r"^\[fusion\]\n", "[fusion]\nunmatched = \"drop\"\n", text, flags=re.M)
        if count == 0:
            drop_text = text + "\n[fusion]\nunmatched = \"drop\"\n"
        drop_file = work / f"sweep{n}-drop.toml"
        drop_file.write_text(drop_text)
        drop = simulate(bin_, drop_file, work / f"sweep{n}-drop", "gci-lsm", lag=0)
        rows["drop"].append(drop["methods"]["gci-lsm"]["mean_ospa"])
        rows["floor"].append(floor["methods"]["gci-lsm"]["mean_ospa"])
        rows["gmb"].append(floor["methods"]["gci-gmb"]["mean_ospa"])
        print(f"  sweep: {n} sensors done", file=sys.stderr)
    head = "| sensors S | " + " | ".join(str(n) for n in SWEEP_SENSORS) + " |"
    rule = "|---|" + "---|" * len(SWEEP_SENSORS)
    names = [("drop", "gci-lsm, `drop` (the paper)"), ("floor", "gci-lsm, `floor` (the default)"), ("gmb", "gci-gmb")]
    body = ["| " + name + " | " + " | ".join(f"{v:.3f}" for v in rows[k]) + " |" for k, name in names]
    return "\n".join([head, rule] + body)


def replace(doc, name, table):
    """`doc` with the table between NAME's markers replaced."""
    pattern = re.compile(rf"(<!-- results\.py: {name} -->\n).*?(\n<!-- results\.py: end -->)", re.S)
    if not pattern.search(doc):
        sys.exit(f"{DOC}: no `<!-- results.py: {name} -->` … `<!-- results.py: end -->` section")
    return pattern.sub(lambda m: m.group(1) + table + m.group(2), doc)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bin", default=str(ROOT / "target" / "release" / "labelfuse"),
                    help="the labelfuse binary (default: target/release/labelfuse)")
    ap.add_argument("--out", default=str(ROOT / "out" / "results"), help="where the runs' outputs go")
    ap.add_argument("--sweep", action="store_true", help="also the sensor sweep (a few minutes)")
    ap.add_argument("--check", action="store_true", help="compare with docs/results.md instead of writing it")
    args = ap.parse_args()
    if not Path(args.bin).is_file():
        sys.exit(f"{args.bin}: not built (cargo build --release)")
    work = Path(args.out)
    work.mkdir(parents=True, exist_ok=True)
    summaries = {}
    for label, name, methods in EXPERIMENTS:
        print(f"  {label}", file=sys.stderr)
        summaries[label] = simulate(args.bin, f"config/scenarios/{name}.toml", work / name, methods)
    doc = DOC.read_text()
    new = replace(doc, "accuracy", accuracy_table(summaries))
    new = replace(new, "split", split_table(summaries))
    new = replace(new, "radars", radars_table(summaries["radars"]))
    if args.sweep:
        new = replace(new, "sweep", sweep_table(args.bin, work))
    if args.check:
        if new != doc:
            sys.exit(f"{DOC} differs from these runs: run python3 tools/results.py{' --sweep' if args.sweep else ''}")
        print(f"{DOC}: the tables are those of these runs")
        return
    DOC.write_text(new)
    print(f"{DOC}: tables written")


if __name__ == "__main__":
    main()
