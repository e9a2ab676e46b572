"""The scripts of python/examples run and print their figures."""

import re
import subprocess
import sys

import pytest

from conftest import ROOT


def script(name, *args):
    p = subprocess.run([sys.executable, str(ROOT / "python" / "examples" / name), *args],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    return p.stdout


def test_bench_step_prints_the_overhead(recording):
    out = script("bench_step.py", "--recording", str(recording), "--repeats", "2", "--rounds", "1")
    assert re.search(r"Rust step +[\d.]+ µs", out) and re.search(r"overhead +-?[\d.]+ µs", out), out


def test_stonesoup_compare_scores_both_trackers(recording):
    pytest.importorskip("stonesoup")
    out = script("stonesoup_compare.py", "--recording", str(recording))
    rows = dict(re.findall(r"^(Stone Soup GM-PHD|labelfuse LMB).*?([\d.]+) +[\d.]+ +\d+$", out, re.M))
    assert set(rows) == {"Stone Soup GM-PHD", "labelfuse LMB"}, out
    # labelfuse's LMB scores lower than the GM-PHD under Stone Soup's own metric
    assert float(rows["labelfuse LMB"]) < float(rows["Stone Soup GM-PHD"]), out
