"""scripts/results_table.py renders the results page's rows from real evaluation output."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDER = ROOT / "docs" / "results" / "learned_reference"


def test_one_row_per_controller_with_the_evaluations_figures():
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "results_table.py"),
                           f"learned={FOLDER}"], capture_output=True, text=True, check=True)
    lines = done.stdout.strip().splitlines()
    metrics = json.loads((FOLDER / "metrics.json").read_text())
    assert len(lines) == 4  # header, rule, policy, baseline
    cells = [c.strip() for c in lines[2].strip("|").split("|")]
    assert len(cells) == lines[0].count("|") - 1
    a = metrics["policy"]["aggregate"]
    assert cells[4] == str(a["clips"]) and cells[6] == f"{a['fall_time_s']:.2f}"
    assert cells[7] == f"{a['key_mpjpe_m'] * 100:.1f}"
    assert lines[3].split("|")[2].strip() == metrics["controllers"]["baseline"]


def test_an_argument_without_a_name_is_refused():
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "results_table.py"),
                           str(FOLDER)], capture_output=True, text=True)
    assert done.returncode == 2 and "results_table.py" in done.stderr
