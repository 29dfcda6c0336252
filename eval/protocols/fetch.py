"""003 sec V: grasp and deliver with the Clickable World interface, 5 from the floor and 5 from a
table, to a seated person: ``grasp`` (held, by truth), ``delivery`` (released near the person)."""

from __future__ import annotations

from eval.harness.core import Aim, paper
from eval.protocols import checks
from eval.protocols.base import Protocol, judge_sequence


class Fetch(Protocol):
    name = "fetch"
    title = "003: grasp and deliver (floor, table)"
    stages = ("click", "grasp", "delivery")
    groups = ("floor", "table")

    def group_of(self, sc) -> str:
        o = next((o for o in sc.objects if (o.name or o.kind) == sc.target), None)
        return "floor" if o is None or not o.on or sc.surface(o.on).spec().kind == "floor" else "table"

    def aims(self, sc):
        return [Aim("object", sc.target), Aim("face")]

    def judge(self, ctx, outcomes) -> None:
        judge_sequence(ctx, outcomes, [("grasp", checks.grasp), ("delivery", checks.delivered)])

    def paper_table(self) -> dict:
        t = paper()["clickable_world"]
        return {"floor": {"success": t["grasp_and_deliver_floor"], "stages": {"delivery": t["grasp_and_deliver_floor"]}},
                "table": {"success": t["grasp_and_deliver_table"], "stages": {"delivery": t["grasp_and_deliver_table"]}}}


PROTOCOL = Fetch()
