"""002 Table 1 (sec 5): retrieval from the floor, a low table and a high table, delivered to a
seated person (7 trials): ``approach``, ``grasp``, ``delivery``. The executive runs its 2008
pipeline (``pipeline = "2008"``: the potential-field approach, docking, the eye-in-hand grasp)."""

from __future__ import annotations

from eval.harness.core import Aim, fraction, paper
from eval.protocols import checks
from eval.protocols.base import Protocol, judge_sequence, step_done


def _approach(ctx, outcomes):
    s = step_done(outcomes, "dock to the edge", "Fine Navigation", "approach (potential field)")
    if s is None:
        return None, "the approach did not finish", "", {}
    return checks.approach(ctx, outcomes) if step_done(outcomes, "Fine Navigation") else (True, f"{s['name']}: done", "", {})


class Retrieval2008(Protocol):
    name = "retrieval2008"
    title = "002 Table 1: retrieval and delivery (2008)"
    stages = ("click", "approach", "grasp", "delivery")
    groups = ("all",)
    executive_config = {"pipeline": "2008"}

    def group_of(self, sc) -> str:
        return "all"

    def aims(self, sc):
        return [Aim("object", sc.target), Aim("face")]

    def judge(self, ctx, outcomes) -> None:
        judge_sequence(ctx, outcomes, [("approach", _approach), ("grasp", checks.grasp), ("delivery", checks.delivered)])

    def paper_table(self) -> dict:
        t = paper()["el_e_2008"]["retrieval_table1"]
        k, _ = fraction(t["delivery"])
        _, n = fraction(t["approach"])
        return {"all": {"success": f"{k}/{n}", "stages": {"approach": t["approach"], "grasp": t["grasp"], "delivery": t["delivery"]}}}


PROTOCOL = Retrieval2008()
