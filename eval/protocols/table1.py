"""001 Table 1 (sec 5.1): a cordless phone and a pill on each of 12 surfaces, the robot ~1.5 m
away with varied orientation, the object 5-15 cm behind the front edge. Success is the grasp;
the paper also reports surface detection and approach (24/24) and the mean absolute error of the
surface height estimate (7.1 mm).

Stages: ``click`` (the interface's 3D click within 5 cm of the true spot at its timestamp),
``surface`` (the elevated surface found: Medium Navigation reached its edge, and with the stages
driver the grasp scan's height within 2.5 cm of the truth), ``approach`` (Fine Navigation put the
object inside the Fig. 8 workspace, by truth), ``grasp`` (held by truth: both fingers on it, 3 cm
above where it lay).
"""

from __future__ import annotations

from eval.harness.core import fraction, paper
from eval.protocols import checks
from eval.protocols.base import Protocol, judge_sequence, mean_abs

GROUP_OF = {"cordless_phone": "phone", "pill": "pill"}


class Table1(Protocol):
    name = "table1"
    title = "001 Table 1: the phone and the pill on 12 surfaces"
    stages = ("click", "surface", "approach", "grasp")
    groups = ("phone", "pill")

    def group_of(self, sc) -> str:
        kind = next((o.kind for o in sc.objects if (o.name or o.kind) == sc.target), sc.objects[0].kind if sc.objects else "")
        return GROUP_OF.get(kind, kind)

    def judge(self, ctx, outcomes) -> None:
        judge_sequence(ctx, outcomes, [("surface", checks.surface), ("approach", checks.approach), ("grasp", checks.grasp)])

    def paper_table(self) -> dict:
        t = paper()["el_e_2009"]["table1_surfaces"]
        k, n = fraction(t["surface_detection_and_approach"])
        half = f"{k // 2}/{n // 2}" if k == n else "-"   # 24/24 overall: every trial of each object
        return {"phone": {"success": t["phone_success"], "stages": {"surface": half, "approach": half, "grasp": t["phone_success"]}},
                "pill": {"success": t["pill_success"], "stages": {"surface": half, "approach": half, "grasp": t["pill_success"]}},
                "height_mae_mm": t["mean_abs_height_error_mm"], "surface_detection_and_approach": t["surface_detection_and_approach"]}

    def extra_json(self, results) -> dict:
        errs = [r.stage("surface").values.get("height_error_m") for r in results if any(x.name == "surface" for x in r.stages)]
        mae = mean_abs(errs)
        per_surface: dict[str, list[float]] = {}
        for r in results:
            e = r.stage("surface").values.get("height_error_m")
            if e is not None:
                per_surface.setdefault(r.spec.case.split(" on ")[-1], []).append(e * 1000)
        judged = [r for r in results if all(any(x.name == n for x in r.stages) for n in ("surface", "approach"))]
        sa = [r for r in judged if r.stage("surface").ok and r.stage("approach").ok]
        reached = [r for r in judged if r.stage("surface").ok is not None and
                   (r.stage("approach").ok is not None or r.stage("surface").ok is False)]
        return {"height_mae_mm": None if mae is None else mae * 1000, "height_error_mm_per_surface": per_surface,
                "surface_detection_and_approach": f"{len(sa)}/{len(reached)}"}


PROTOCOL = Table1()
