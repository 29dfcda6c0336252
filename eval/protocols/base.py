"""A protocol: the paper's trials (which scenes, what the user clicks), its stages and what counts
as success in each, its table (ours beside the paper's). Each protocol is a module of this
package with one `Protocol` subclass named ``PROTOCOL``.

Stage counts follow the papers: a stage's denominator is the trials that reached it (001 Table 3:
floor approach 29/30, segmentation 25/29, grasp 21/25). Trials that ended in a software fault are
left out of the paper-like counts and listed apart.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from eval.harness.core import Aim, TrialResult, TrialSpec, fmt_ratio, is_software, paper
from services.sim.scenario import Scenario, load, resolve_objects


class Protocol:
    name = ""
    title = ""
    stages: tuple[str, ...] = ()
    groups: tuple[str, ...] = ()
    default_via = "executive"
    executive_config: dict[str, Any] = {}
    trial_timeout_s = 600.0

    # -- trials --------------------------------------------------------------------------------------
    def group_of(self, sc: Scenario) -> str:
        raise NotImplementedError

    def aims(self, sc: Scenario) -> list[Aim]:
        return [Aim("object", sc.target)]

    def spec(self, index: int, path: Path, seed: int | None = None) -> TrialSpec:
        sc = load(path)
        if seed is not None:
            sc = sc.model_copy(update={"seed": seed})
        target = sc.target or self.default_target(sc)
        sc = sc.model_copy(update={"target": target})
        surf, h = "", None
        if target:
            obj = next(o for o in resolve_objects(sc) if o.name == target)
            surf = obj.surface
            # the true top in the sim: a floor patch (carpet pile, a tile) is 3 mm thick
            h = sc.surface(surf).spec().top_z_m if surf else 0.0
        return TrialSpec(protocol=self.name, index=index, seed=sc.seed, scenario=str(path), case=sc.description or sc.name,
                         group=self.group_of(sc), stages=list(self.stages_for(sc)), aims=self.aims(sc), target=target,
                         surface=surf, surface_height_m=h)

    def stages_for(self, sc: Scenario) -> tuple[str, ...]:
        return self.stages

    def default_target(self, sc: Scenario) -> str:
        """A file without ``target``: the first object (a lab's own scene)."""
        names = sc.object_names()
        return names[0] if names else ""

    # -- refereeing the executive's run (drivers.TrialContext) -----------------------------------------
    def judge(self, ctx, outcomes: list[dict[str, Any]]) -> None:
        raise NotImplementedError

    # -- tables ----------------------------------------------------------------------------------------
    def paper_table(self) -> dict[str, Any]:
        raise NotImplementedError

    def summary(self, results: list[TrialResult]) -> dict[str, Any]:
        """Per group: trials and successes (software faults left out), per-stage "k/n" (n = the
        trials whose stage was judged: reached, and not stopped by a software fault), the failure
        classes."""
        out: dict[str, Any] = {}
        for g in self.groups:
            rs = [r for r in results if r.spec.group == g]
            like = [r for r in rs if r.paper_like]
            stages: dict[str, str] = {}
            for st in self.stages:
                # every judged stage counts, also of a trial a later software fault ended (its approach was real)
                reached = [r for r in rs if any(s.name == st and s.ok is not None for s in r.stages)]
                ok = [r for r in reached if r.stage(st).ok]
                stages[st] = fmt_ratio(len(ok), len(reached))
            fails: dict[str, int] = {}
            for r in rs:
                if not r.success:
                    fails[r.failure] = fails.get(r.failure, 0) + 1
            out[g] = {"trials": len(like), "successes": sum(r.success for r in like), "stages": stages,
                      "software_faults": sum(not r.paper_like for r in rs), "run": len(rs), "failures": fails,
                      "time_per_trial_s": (sum(r.wall_s for r in rs) / len(rs)) if rs else None}
        return out

    def markdown(self, results: list[TrialResult], summary: dict[str, Any]) -> str:
        """The table in the paper's layout, ours beside theirs."""
        p = self.paper_table()
        lines = [f"| {'group':10s} | " + " | ".join(f"{s} (ours / paper)" for s in self.stages) + " | success (ours / paper) | software faults |",
                 "|---|" + "---|" * (len(self.stages) + 2)]
        for g in self.groups:
            s = summary[g]
            pg = p.get(g, {})
            cells = [f"{s['stages'][st]} / {pg.get('stages', {}).get(st, '-')}" for st in self.stages]
            lines.append(f"| {g} | " + " | ".join(cells) + f" | {fmt_ratio(s['successes'], s['trials'])} / {pg.get('success', '-')} | "
                         f"{s['software_faults']} of {s['run']} |")
        return "\n".join(lines)

    def extra_json(self, results: list[TrialResult]) -> dict[str, Any]:
        return {}


def outcome_steps(outcomes: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [s for o in outcomes for s in o.get("steps", [])]


def step_done(outcomes, *names: str) -> dict[str, Any] | None:
    for s in outcome_steps(outcomes):
        if s.get("name") in names and s.get("outcome") == "done":
            return s
    return None


def step_any(outcomes, *names: str) -> dict[str, Any] | None:
    for s in outcome_steps(outcomes):
        if s.get("name") in names:
            return s
    return None


# 003 Fig. 2: a floor click with no object found near it is a point to drive to (the target's trial: a segmentation failure)
DROVE_INSTEAD = "the executive found no object near the click and drove to the point instead (003 Fig. 2)"


def judge_sequence(ctx, outcomes: list[dict[str, Any]], checks) -> None:
    """Judge stages in order: ``checks`` is [(stage, fn(ctx, outcomes) -> (ok | None, detail, failure, values))].
    A check that returns None did not find its stage in the timeline: the stage is failed with the
    outcome's class (or left unreached with a software class: a fault of ours is not the robot's),
    and the later stages are not reached."""
    from eval.harness.core import SOFTWARE_PREFIX, classify_outcome

    if ctx.stages.get("click") is not None and ctx.stages["click"].ok is False:
        return
    for stage, fn in checks:
        if stage not in ctx.stages:
            continue
        ok, detail, failure, values = fn(ctx, outcomes)
        if ok is None:
            if any(n.startswith("click") and n != "click" and st.ok is False for n, st in ctx.stages.items()):
                return   # the user's next click was never taken: that stage carries the trial's failure
            if not outcomes:
                ctx.stage(stage, None, "no behaviour ran", f"{SOFTWARE_PREFIX}no outcome")
                return
            o = outcomes[-1]
            if outcomes[0].get("behaviour") == "Follow_Laserpoint" and getattr(ctx.spec, "target", "") \
                    and stage in ("approach", "segmentation", "grasp", "surface"):
                # 003 Fig. 2: a floor click with no object found near it is a point to drive to: the
                # object was not found (segmentation), the stages before it were not reached
                seg = next((n for n in ("segmentation", "grasp") if n in ctx.stages), stage)
                ctx.stage(seg, False, DROVE_INSTEAD, "perception: segmentation")
                return
            f = failure or classify_outcome(o)
            if o.get("harness_timeout"):
                f = f"{SOFTWARE_PREFIX}timeout"
            if f == "perception: click":   # the robot never saw the second click: the click's failure, not this stage's
                mark_second_click_failed(ctx.stages, f"{o.get('outcome')}: {o.get('reason', '')}")
                return
            ctx.stage(stage, None if is_software(f) else False, f"{detail}; {o.get('outcome')}: {o.get('reason', '')}".strip("; "),
                      f, **values)
            return
        ctx.stage(stage, ok, detail, failure, **values)
        if not ok:
            return


def mark_second_click_failed(stages: dict, detail: str):
    """The robot asked again and saw no second click (002 sec 4.2): a ``second_click`` stage fails
    (the protocol's later stages stay unreached). Returns that stage."""
    from eval.harness.core import Stage

    # the second click of the aim the robot asked about: the newest one the user gave (second_click for
    # the first aim, second_click2 for the place table, ...), else a new one
    seconds = [n for n in stages if n.startswith("second_click")]
    name = next((n for n in seconds if stages[n].ok is False), seconds[-1] if seconds else "second_click")
    st = stages.setdefault(name, Stage(name))
    st.detail = f"{st.detail}; {detail}".strip("; ") if st.detail else detail
    st.ok, st.failure = False, "perception: click"
    return st


def mean_abs(xs: list[float]) -> float | None:
    xs = [abs(x) for x in xs if x is not None and math.isfinite(x)]
    return sum(xs) / len(xs) if xs else None


__all__ = ["Protocol", "paper", "step_done", "step_any", "judge_sequence", "mean_abs"]
