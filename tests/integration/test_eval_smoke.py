"""CI smoke of the evaluation harness (issue 13): one generated 001 Table 1 trial, as `elle eval`
runs it, on today's whole stack: the simulated user's laser click refereed against the true spot
at the click's timestamp, and the surface found by Medium Navigation at the table's true height
(the stages driver; `--stop-after surface` keeps it short). The full tables are benchmarks."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from tests.harness import REPO


def test_one_table1_trial_clicks_and_finds_the_surface(tmp_path):
    out = tmp_path / "run"
    res = subprocess.run([sys.executable, "-m", "services.cli", "eval", "table1", "--seed", "3", "--trial", "1", "--via", "stages",
                          "--stop-after", "surface", "--json", "--no-plots", "--out", str(out)], cwd=REPO, capture_output=True,
                         text=True, timeout=600, env=dict(os.environ, PYTHONPATH=str(REPO)), stdin=subprocess.DEVNULL)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    summary = json.loads(res.stdout.strip().splitlines()[-1])
    data = json.loads((out / "results.json").read_text())
    (trial,) = data["trials"]
    stages = {s["name"]: s for s in trial["stages"]}
    assert trial["spec"]["case"] == "cordless_phone on rect_table_1" and trial["spec"]["seed"] == 3001
    assert stages["click"]["ok"], stages["click"]
    assert stages["click"]["values"]["error_m"] < 0.05            # against the true spot at the click's time
    assert stages["surface"]["ok"], (stages["surface"], trial["failure_detail"])
    assert abs(stages["surface"]["values"]["edge_height_error_m"]) < 0.025
    assert trial["success"] and trial["paper_like"]
    assert summary["phone"]["stages"]["click"] == "1/1" and summary["phone"]["stages"]["surface"] == "1/1"
    assert summary["phone"]["trials"] == 1 and summary["pill"]["trials"] == 0
    report = (out / "report.md").read_text()
    assert "001 Table 1" in report and "| phone | 1/1 / - | 1/1 / 12/12 |" in report
