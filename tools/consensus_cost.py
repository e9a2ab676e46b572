#!/usr/bin/env python3
"""What a consensus round costs as processes, against the star's fusion node.

Runs the bundled ring of eight (config/networks/ring8.toml: each sensor node
fuses with its two neighbours for L rounds per scan) and the same eight
sensors as a star (one fusion node fusing all eight, no [consensus]) with
`labelfuse launch`, and reads each node process's CPU time from
/proc/<pid>/schedstat while it runs (ns; the last reading before it exits).

- a round:  (the ring's sensor nodes − the star's sensor nodes) / (S scans L)
            per node, so the rounds' whole cost as processes: taking the
            neighbours' densities, fusing, publishing, the consensus file;
- the star: its fusion node per scan.

The issue's bound is a round at most (degree / (S − 1)) × the star's scan,
plus 20 %: 2/7 × 1.2 = 0.343 on the ring of eight.

    cargo build --release
    python3 tools/consensus_cost.py [--repeats 3]

Linux only (schedstat); only the standard library is used.
"""

import argparse
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LABELFUSE = ROOT / "target" / "release" / "labelfuse"


def networks(d: Path):
    """The ring and its star, each in a domain of its own."""
    ring = (ROOT / "config/networks/ring8.toml").read_text()
    ring = ring.replace('"../scenarios/ring8.toml"', '"%s"' % (ROOT / "config/scenarios/ring8.toml"))
    star = re.sub(r"\[consensus\].*?\n\n", "", ring, flags=re.S)
    star += '\n[[fusion]]\nid = "center"\nsensors = [1, 2, 3, 4, 5, 6, 7, 8]\n'
    files = {}
    for name, text in [("ring", ring), ("star", star)]:
        text = text.replace('domain = "labelfuse_ring8_"', 'domain = "lfcost_%s_"' % name)
        files[name] = d / ("%s.toml" % name)
        files[name].write_text(text)
    return files


def cpu_seconds(cfg: Path, out: Path):
    """Each node program's summed CPU time (s) over one launch of `cfg`."""
    p = subprocess.Popen(
        [str(LABELFUSE), "launch", "--quiet", "--config", str(cfg), "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    last = {}
    while p.poll() is None:
        for pid in Path("/proc").iterdir():
            if not pid.name.isdigit():
                continue
            try:
                argv = (pid / "cmdline").read_bytes().split(b"\0")
                if str(cfg).encode() not in argv:
                    continue
                program = Path(argv[0].decode()).name
                if program in ("sensor-node", "fusion-node"):
                    ns = int((pid / "schedstat").read_text().split()[0])
                    last[pid.name] = (program, ns / 1e9)
            except OSError:
                pass
        time.sleep(0.02)
    if p.returncode != 0:
        sys.exit("launch --config %s failed (%d)" % (cfg, p.returncode))
    total = {}
    for program, s in last.values():
        total[program] = total.get(program, 0.0) + s
    return total


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    if not LABELFUSE.is_file():
        sys.exit("%s is not built: cargo build --release" % LABELFUSE)
    scans, rounds, nodes, degree = 40, 3, 8, 2
    with tempfile.TemporaryDirectory() as d:
        files = networks(Path(d))
        ratios = []
        for r in range(args.repeats):
            ring = cpu_seconds(files["ring"], Path(d) / "ring-out")
            star = cpu_seconds(files["star"], Path(d) / "star-out")
            per_round = (ring["sensor-node"] - star["sensor-node"]) / (nodes * scans * rounds)
            per_scan = star["fusion-node"] / scans
            ratios.append(per_round / per_scan)
            print(
                "run %d: a node's round %.0f µs, the star's fusion node %.0f µs a scan: %.3f × (bound %.3f)"
                % (r + 1, per_round * 1e6, per_scan * 1e6, ratios[-1], degree / (nodes - 1) * 1.2)
            )
        print("mean ratio %.3f" % (sum(ratios) / len(ratios)))


if __name__ == "__main__":
    main()
