"""The README's Python examples run as printed, from a fresh folder that
has the repository's config/."""

import os
import re
import subprocess
import sys

import pytest

from conftest import ROOT


def examples():
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## From Python"):text.index("## How it is built")]
    return re.findall(r"```python\n(.*?)```", section, re.S)


def test_the_readme_has_both_examples():
    blocks = examples()
    assert len(blocks) == 2
    assert "import labelfuse" in blocks[0] and "labelfuse.stonesoup" in blocks[1]


@pytest.mark.parametrize("index", [0, 1])
def test_a_readme_example_runs_as_printed(tmp_path, index):
    if index == 1:
        pytest.importorskip("stonesoup")
    os.symlink(ROOT / "config", tmp_path / "config")
    script = tmp_path / "example.py"
    script.write_text(examples()[index])
    p = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    if index == 0:
        assert p.stdout.startswith("['1:0'] [1.]"), p.stdout  # the one target, confirmed
    else:
        tracks, ospa = re.match(r"(\d+) tracks, mean OSPA ([\d.]+) m", p.stdout).groups()
        assert int(tracks) == 5 and float(ospa) < 10, p.stdout
