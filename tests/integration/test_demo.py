"""`elle demo` end to end, as `make demo` runs it: the Clickable World fetch (003 experiment 3) on
the whole stack under the supervisor — the simulated user points at the phone, the robot grasps
it (Grasp_On_Table), the user points at themself, the robot hands it over (Deliver_To_Person) —
refereed by the demo from the sim's truth; it must exit 0 and write its pictures and timeline."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from tests.harness import REPO


def test_fetch_demo_grasps_the_phone_and_hands_it_over(tmp_path):
    out = tmp_path / "demo"
    res = subprocess.run([sys.executable, "-m", "services.cli", "demo", "--out", str(out)], cwd=REPO, capture_output=True,
                         text=True, timeout=600, env=dict(os.environ, PYTHONPATH=str(REPO)), stdin=subprocess.DEVNULL)
    assert res.returncode == 0, res.stdout[-5000:] + res.stderr[-2000:]
    for line in ("ok   the robot chose Grasp_On_Table and succeeded",
                 "ok   truth: the phone was lifted off the table",
                 "ok   the robot chose Deliver_To_Person and succeeded",
                 "ok   truth: the phone was held out in the person's hand zone",
                 "demo passed"):
        assert line in res.stdout, line
    for name in ("1_click_fetch_seated_user_chase.png", "2_grasped_fetch_seated_user_chase.png",
                 "3_delivered_fetch_seated_user_chase.png", "finger_forces.png"):
        assert (out / name).stat().st_size > 1000, name
    timeline = json.loads((out / "timeline.json").read_text())
    assert [t["behaviour"] for t in timeline] == ["Grasp_On_Table", "Deliver_To_Person"]
    assert "grasp" in [s["name"] for s in timeline[0]["steps"]]
