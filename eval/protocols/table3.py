"""001 Table 3 (sec 5.2-5.4): the 25 object categories ranked by ALS patients, on the floor (30
trials) and on a table (18 trials). Stages as the paper counts them: ``approach`` (the object in
the Fig. 8 workspace after Fine Navigation), ``segmentation`` (the grasp found the right object;
with the stages driver: the centroid of the segmented object closest to the click within the target's footprint + 1 cm),
``grasp`` (held, by truth). The click is refereed too (not a paper column)."""

from __future__ import annotations

from eval.harness.core import classify_outcome, fraction, paper
from eval.protocols import checks
from eval.protocols.base import Protocol, judge_sequence, step_any


def _segmented(ctx, outcomes):
    """Via the executive: segmentation is judged by the grasp step having been sent (a grasp
    feature was found on the target's segment), and the wrong object by truth after it."""
    s = step_any(outcomes, "grasp")
    if s is not None:
        return True, "a grasp feature was found (the grasp step ran)", "", {}
    g = step_any(outcomes, "grasp scan")
    if g is not None and g.get("outcome") == "done":
        o = outcomes[-1] if outcomes else {}
        f = classify_outcome(o) if o.get("outcome") != "succeeded" else "perception: segmentation"
        return False, f"after the grasp scan: {o.get('reason', '')}", f if f.startswith("perception") else "perception: segmentation", {}
    return None, "the grasp scan did not run", "", {}


class Table3(Protocol):
    name = "table3"
    title = "001 Table 3: 25 objects on the floor and on a table"
    stages = ("click", "approach", "segmentation", "grasp")
    groups = ("floor", "table")

    def group_of(self, sc) -> str:
        o = next((o for o in sc.objects if (o.name or o.kind) == sc.target), None)
        if o is None or not o.on:
            return "floor"
        return "floor" if sc.surface(o.on).spec().kind == "floor" else "table"

    def judge(self, ctx, outcomes) -> None:
        judge_sequence(ctx, outcomes, [("approach", checks.approach), ("segmentation", _segmented), ("grasp", checks.grasp)])

    def paper_table(self) -> dict:
        t = paper()["el_e_2009"]["table3_objects"]
        out = {}
        for g in self.groups:
            row = t[g]
            k, _ = fraction(row["grasp"])
            _, n = fraction(row["approach"])
            out[g] = {"success": f"{k}/{n}", "stages": {"approach": row["approach"], "segmentation": row["segmentation"],
                                                            "grasp": row["grasp"]}}
        out["categories_grasped_at_least_once"] = t["categories_grasped_at_least_once"]
        return out

    def extra_json(self, results) -> dict:
        cats = {r.spec.target for r in results}
        got = {r.spec.target for r in results if r.success}
        return {"categories_grasped_at_least_once": f"{len(got)}/{len(cats)}"}


PROTOCOL = Table3()
