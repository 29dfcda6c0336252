"""Services never read the simulator's ground truth: only the sim publishes ``<ns>/sim/truth/**``,
and only the evaluation harness and tests may subscribe to it.

The check is on the source: no module under services/ may mention the truth keys
(``sim_truth``) or the `Truth` message, except the sim itself, the CLI (``elle echo`` prints any
key; the demo referees from truth) and the benchmarks (``bench*.py``), which are evaluation
harness code.
"""

from __future__ import annotations

import re
from pathlib import Path

SERVICES = Path(__file__).resolve().parents[2] / "services"
ALLOWED = {"sim", "cli"}  # the sim publishes truth; the CLI's `echo` prints whatever key it is given
PATTERN = re.compile(r"sim_truth|\bTruth\b|/truth/|schemas\.sim import[^\n]*Truth")


def test_no_service_reads_truth():
    offenders = []
    for path in SERVICES.rglob("*.py"):
        top = path.relative_to(SERVICES).parts[0]
        if top in ALLOWED or path.name.startswith("bench"):
            continue
        text = path.read_text()
        for i, line in enumerate(text.splitlines(), 1):
            if PATTERN.search(line):
                offenders.append(f"{path.relative_to(SERVICES.parent)}:{i}: {line.strip()}")
    assert not offenders, "services must not read sim ground truth:\n" + "\n".join(offenders)


def test_the_check_catches_a_subscriber(tmp_path):
    line = "bus.subscribe(self.keys.sim_truth(), Truth, Latest())"
    assert PATTERN.search(line)
