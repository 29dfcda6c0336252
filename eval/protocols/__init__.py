"""The papers' experiments as protocols (issue 13): ``elle eval <name>``.

| protocol | paper | trials | stages |
|---|---|---|---|
| `table1` | 001 Table 1 | phone and pill on the 12 surfaces (24) | click, surface, approach, grasp |
| `table3` | 001 Table 3 | 25 categories, floor (30) and table (18) | click, approach, segmentation, grasp |
| `retrieval2008` | 002 Table 1 | floor, low and high table (7), deliver to a seated person | click, approach, grasp, delivery |
| `clickable` | 003 Fig. 10/11 | drive, place, deliver, touch (15 each) | per task |
| `fetch` | 003 sec V | grasp and deliver, floor (5) and table (5) | click, grasp, delivery |
"""

from __future__ import annotations

import importlib

NAMES = ("table1", "table3", "retrieval2008", "clickable", "fetch")


def get(name: str):
    if name not in NAMES:
        raise KeyError(f"unknown protocol {name!r} (one of {', '.join(NAMES)})")
    return importlib.import_module(f"eval.protocols.{name}").PROTOCOL
