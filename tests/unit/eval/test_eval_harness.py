"""The evaluation harness's pure parts (issue 13): the generator keeps the protocols' rules, the
failure classes keep software faults apart, the tables count as the papers do, the papers'
numbers are read from paper_results.yaml."""

from __future__ import annotations

import json
import math

import numpy as np
import tomllib

import pytest

from eval.harness import generate
from eval.harness.core import (
    Aim, Stage, TrialResult, TrialSpec, classify_outcome, compose_for_eval, finish, is_software, paper, parse_paper, REPO,
)
from eval.protocols import NAMES, get
from services.sim.scenario import Scenario, resolve_objects


def _sc(d) -> Scenario:
    return Scenario.model_validate(tomllib.loads(generate.to_toml(d)))


@pytest.mark.parametrize("seed", [0, 11])
def test_table1_generator_keeps_the_papers_rules(seed):
    ds = generate.table1(seed)
    assert len(ds) == 24
    assert [d["target"] for d in ds] == ["cordless_phone"] * 12 + ["pill"] * 12
    yaws = []
    for d in ds:
        sc = _sc(d)
        surf = sc.surfaces[0]
        spec = surf.spec()
        (obj,) = resolve_objects(sc)
        c, s = math.cos(math.radians(surf.yaw_deg)), math.sin(math.radians(surf.yaw_deg))
        # the object in the surface's frame: 5-15 cm behind the front edge (001 sec 5.1)
        lx = c * (obj.pos_m[0] - surf.x_m) + s * (obj.pos_m[1] - surf.y_m)
        behind = lx + spec.front_offset_m
        assert 0.05 - 1e-6 <= behind <= 0.15 + 1e-6
        # the robot ~1.5 m from the front edge's middle, facing the object within 45 deg
        edge = (surf.x_m - c * spec.front_offset_m, surf.y_m - s * spec.front_offset_m)
        assert 1.4 - 1e-6 <= math.dist((sc.robot.x_m, sc.robot.y_m), edge) <= 1.6 + 1e-6
        to_obj = math.atan2(obj.pos_m[1] - sc.robot.y_m, obj.pos_m[0] - sc.robot.x_m)
        off = (math.radians(sc.robot.yaw_deg) - to_obj + math.pi) % (2 * math.pi) - math.pi
        assert abs(off) <= math.radians(45) + 1e-6
        yaws.append(off)
        assert sc.target == d["target"]
    assert max(yaws) - min(yaws) > math.radians(30), "the start orientation must vary"


def test_generators_are_deterministic_and_seeds_differ():
    for name in generate.GENERATORS:
        a, b, c = generate.GENERATORS[name](5), generate.GENERATORS[name](5), generate.GENERATORS[name](6)
        assert generate.to_toml(a[0]) == generate.to_toml(b[0])
        assert generate.to_toml(a[0]) != generate.to_toml(c[0])
        for d in a:
            _sc(d)   # every file is a valid scenario


def test_every_protocol_builds_its_trials(tmp_path):
    for name in NAMES:
        p = get(name)
        paths = generate.write(name, 2, tmp_path / name)
        specs = [p.spec(i, f) for i, f in enumerate(paths)]
        assert {s.group for s in specs} == set(p.groups), name
        assert all(s.stages[0] == "click" and s.aims for s in specs)
    assert len(list((tmp_path / "clickable").glob("*.toml"))) == 60
    assert len(list((tmp_path / "table3").glob("*.toml"))) == 48


def _result(group, stages, failure="", protocol="table3"):
    spec = TrialSpec(protocol=protocol, index=0, seed=0, scenario="x", case="c", group=group, stages=[s for s, _ in stages],
                     aims=[Aim("object", "o")])
    r = TrialResult(spec=spec, stages=[Stage(s, ok, failure="perception: segmentation" if ok is False else "") for s, ok in stages])
    r.failure = failure
    return finish(r)


def test_stage_denominators_are_the_trials_that_reached_them_and_software_is_apart():
    p = get("table3")
    rs = [_result("floor", [("click", True), ("approach", True), ("segmentation", True), ("grasp", True)]),
          _result("floor", [("click", True), ("approach", True), ("segmentation", False), ("grasp", None)]),
          _result("floor", [("click", True), ("approach", None), ("segmentation", None), ("grasp", None)],
                  failure="software: navigation/fine not available")]
    s = p.summary(rs)["floor"]
    assert s["stages"] == {"click": "3/3", "approach": "2/2", "segmentation": "1/2", "grasp": "1/1"}
    assert (s["trials"], s["successes"], s["software_faults"], s["run"]) == (2, 1, 1, 3)
    assert rs[1].failure == "perception: segmentation" and rs[1].paper_like
    assert not rs[2].paper_like


@pytest.mark.parametrize("outcome,cls", [
    ({"outcome": "failed", "reason": "I could not grasp: manipulation/grasp is not available",
      "steps": [{"name": "grasp", "outcome": "failed", "detail": "I could not grasp: manipulation/grasp is not available"}]},
     "software: manipulation/grasp not available"),
    ({"outcome": "failed", "reason": "I could not follow", "steps": [{"name": "x", "outcome": "error", "detail": "KeyError"}]},
     "software: exception"),
    ({"outcome": "refused", "reason": "I cannot act now: no gripper state from manipulation yet", "steps": []},
     "software: robot state unknown (no gripper state from manipulation)"),
    ({"outcome": "failed", "reason": "I could not drive: the navigation service is not running", "steps": []},
     "software: navigation not running"),
    ({"outcome": "failed", "reason": "I could not find an object near the point you selected that I can grasp (something "
      "is in the way above the grasp (overhead check))", "steps": [{"name": "grasp scan", "outcome": "done"}]},
     "perception: overhead check"),
    ({"outcome": "failed", "reason": "I could not grasp the object: it was not possible (the eye-in-hand grasp (002 sec "
      "4.4) is not built yet; use method overhead_2009)", "steps": [{"name": "grasp", "outcome": "failed", "detail":
      "I could not grasp the object: it was not possible (the eye-in-hand grasp (002 sec 4.4) is not built yet)"}]},
     "software: manipulation: grasp not built"),
    ({"outcome": "failed", "reason": "I could not grasp the object (lost the lease: no lease for zenither: the hardware "
      "driver sim did not answer (Timeout))", "steps": [{"name": "grasp", "outcome": "failed", "detail": "lost the lease"}]},
     "software: lease lost"),
    ({"outcome": "failed", "reason": "I could not drive toward the point: something is in the way (the base was lost "
      "mid-drive: cannot renew base: lease f67 is not the current one)",
      "steps": [{"name": "drive toward the point", "outcome": "failed", "detail": "I could not drive toward the point: something "
                 "is in the way (the base was lost mid-drive: cannot renew base: lease f67 is not the current one)"}]},
     "software: lease lost"),
    ({"outcome": "failed", "reason": "the manipulation service stopped responding (no heartbeat for 5.0 s)",
      "steps": [{"name": "grasp", "outcome": "cancelled", "detail": ""}]}, "software: service restart"),
    ({"outcome": "failed", "reason": "I could not tell whether you pointed at a table or a wall (no valid pair of adjacent "
      "segments)", "steps": [{"name": "zenither sweep", "outcome": "done"}]}, "perception: surface"),
    ({"outcome": "failed", "reason": "blocked by an obstacle",
      "steps": [{"name": "Coarse Navigation", "outcome": "failed", "detail": "blocked by an obstacle"}]}, "navigation: blocked"),
    ({"outcome": "failed", "reason": "I could not hand the object over: the arm felt an unexpected collision and stopped (the "
      "force plate deviates by 4.05 N from the collision-free model (> 4.0 N, 001 sec 4.6.3))",
      "steps": [{"name": "hand over", "outcome": "failed", "detail": "the arm felt an unexpected collision and stopped"}]},
     "manipulation: collision stop"),
    ({"outcome": "failed", "reason": "I dropped the object while folding my arm",
      "steps": [{"name": "keep the point in view", "outcome": "done", "detail": ""}]}, "grasp: slip"),
    ({"outcome": "failed", "reason": "I could not hand the object over: it was not possible (the gripper holds nothing)",
      "steps": [{"name": "hand over", "outcome": "failed", "detail": "the gripper holds nothing"}]}, "grasp: slip"),
    ({"outcome": "failed", "reason": "I could not touch the point (the fingertips did not stay on the wall while holding "
      "(their force never settled between 0.75 and 5.0 N within 1.0 s))",
      "steps": [{"name": "touch", "outcome": "failed", "detail": "the fingertips did not stay on the wall"}]},
     "manipulation: touch"),
])
def test_failure_classes_from_the_timeline(outcome, cls):
    assert classify_outcome(outcome) == cls
    assert is_software(cls) == cls.startswith("software")


def test_the_papers_numbers_come_from_paper_results_yaml():
    p = paper()
    assert p["el_e_2009"]["table1_surfaces"]["phone_success"] == "12/12"
    assert p["el_e_2009"]["table1_surfaces"]["mean_abs_height_error_mm"] == pytest.approx(7.1)
    assert p["el_e_2009"]["table3_objects"]["floor"] == {"approach": "29/30", "segmentation": "25/29", "grasp": "21/25"}
    assert p["clickable_world"]["touching"] == "12/15"
    assert parse_paper("a:\n  b: {x: \"1/2\", y: 3}\n  c: 0.5  # note\n") == {"a": {"b": {"x": "1/2", "y": 3}, "c": 0.5}}
    t1 = get("table1").paper_table()
    assert t1["pill"]["success"] == "7/12" and t1["height_mae_mm"] == pytest.approx(7.1)
    assert get("table3").paper_table()["table"]["success"] == "11/18"


def test_the_eval_stack_runs_the_sim_at_max_speed_on_the_trials_scenario():
    text = compose_for_eval(REPO / "compose" / "sim.toml", "/tmp/s.toml", {"pipeline": "2008"})
    cfg = tomllib.loads(text)
    sim = cfg["services"]["sim"]["config"]
    assert sim["speed"] == "max" and sim["scenario"] == "/tmp/s.toml" and sim["rates"]["truth_hz"] == 60.0
    assert cfg["services"]["executive"]["config"] == {"pipeline": "2008"}
    assert set(cfg["services"]) >= {"sim", "interface", "perception", "navigation", "manipulation", "executive"}
    # the sim refuses sim/reset to a file outside its scenario folders: the trials' folder is one
    # (without it every trial after the first failed its reset)
    assert sim["scenario_dirs"] == ["/tmp"]
    cfg = tomllib.loads(compose_for_eval(REPO / "compose" / "sim.toml", "/tmp/run/scenarios/a.toml", None,
                                         scenario_dirs=("/tmp/run/scenarios",)))
    assert cfg["services"]["sim"]["config"]["scenario_dirs"] == ["/tmp/run/scenarios"]


def test_the_stages_driver_runs_without_the_executive():
    cfg = tomllib.loads(compose_for_eval(REPO / "compose" / "sim.toml", "s.toml", None, 1.0, without=("executive",)))
    assert "executive" not in cfg["services"] and cfg["services"]["sim"]["config"]["speed"] == 1.0
    assert set(cfg["services"]) == {"sim", "interface", "perception", "navigation", "manipulation"}


def _surface_ctx(true_h, nav_results):
    from types import SimpleNamespace

    spec = TrialSpec(protocol="table1", index=0, seed=0, scenario="s.toml", case="phone on x", group="phone",
                     stages=["click", "surface"], aims=[], target="phone", surface="t", surface_height_m=true_h)
    return SimpleNamespace(spec=spec, nav_results=nav_results)


def test_the_surface_height_via_the_executive_is_refereed_from_navigations_results():
    """Via the executive the height is not in the outcome's timeline: the referee takes Fine's grasp-scan
    height (else Medium's edge scan) from navigation's published results, and a surface 2.5 cm or more
    off the true top is not the user's surface."""
    from eval.protocols import checks

    outcomes = [{"behaviour": "Grasp_On_Table", "outcome": "succeeded",
                 "steps": [{"name": "Medium Navigation", "outcome": "done"}]}]
    ctx = _surface_ctx(0.70, [("medium", 10.0, {"outcome": "reached", "surface_height_m": 0.7075}),
                              ("fine", 20.0, {"outcome": "reached", "surface_height_m": 0.705, "surface_source": "grasp_scan"})])
    ok, detail, _, values = checks.surface(ctx, outcomes)
    assert ok and values["height_error_m"] == pytest.approx(0.005) and values["edge_height_error_m"] == pytest.approx(0.0075)
    # Fine fell back to Medium's height: the edge scan's is the estimate
    ctx = _surface_ctx(0.70, [("medium", 10.0, {"outcome": "reached", "surface_height_m": 0.7075}),
                              ("fine", 20.0, {"outcome": "reached", "surface_height_m": 0.7075, "surface_source": "medium"})])
    assert checks.surface(ctx, outcomes)[3]["height_error_m"] == pytest.approx(0.0075)
    # the wrong surface (e.g. the floor under a table): failed, perception's class
    ctx = _surface_ctx(0.70, [("medium", 10.0, {"outcome": "reached", "surface_height_m": 0.40})])
    ok, _, failure, _ = checks.surface(ctx, outcomes)
    assert ok is False and failure == "perception: surface"


def test_the_readme_keeps_one_table_per_scene_set_the_newest_run_of_each(tmp_path):
    import json
    import os

    from eval.harness.report import latest_runs, run_key

    def run(name, seed, mtime, scenarios=None):
        d = tmp_path / name
        d.mkdir()
        meta = {"protocol": "table1", "via": "executive", "seed": seed}
        if scenarios:
            meta["scenarios"] = scenarios
        (d / "results.json").write_text(json.dumps({"meta": meta}))
        os.utime(d / "results.json", (mtime, mtime))
        return d

    # folder names are not times: the write time orders them
    a, b = run("zz-old", 0, 1000), run("aa-new", 0, 2000)
    c = run("unseen", 4242, 1500)
    d = run("lab", 0, 1200, scenarios="the scenarios in my_home/")
    got = latest_runs([a, b, c, d])
    r = "results.json"
    assert got == {("table1", "executive", "generated (seed 0)"): b / r, ("table1", "executive", "generated (seed 4242)"): c / r,
                   ("table1", "executive", "the scenarios in my_home/"): d / r}
    # a stored copy (docs/data/eval/*.json) stands for its run; without the trials, the table counts its groups
    stored = tmp_path / "table1-seed7.summary.json"
    stored.write_text(json.dumps({"meta": {"protocol": "table1", "via": "executive", "seed": 7, "speed": "2", "commit": "abc",
                                           "when": "then"},
                                  "summary": {g: {"run": 12, "trials": 12, "successes": 6, "software_faults": 0, "stages": {}}
                                              for g in ("phone", "pill")} | {"failures": {}, "time_per_trial_s": 60.0}}))
    assert latest_runs([stored]) == {("table1", "executive", "generated (seed 7)"): stored}
    from eval.harness.report import _run_table

    table = "\n".join(_run_table(get("table1"), stored))
    assert "24 trial(s) (a stored summary: table1-seed7.summary.json)" in table and "| phone |" in table
    assert run_key({"protocol": "fetch", "via": "stages", "seed": 3}) == ("fetch", "stages", "generated (seed 3)")


def test_reclassify_reads_a_stored_timeline_with_todays_rules_and_keeps_truths_verdicts():
    from eval.harness.core import reclassify

    lost = "I could not approach the edge of the surface: something is in the way (the base was lost mid-drive: cannot renew base)"
    r = _result("phone", [("click", True), ("surface", False), ("approach", None), ("grasp", None)])
    r.stages[1].detail = f"Medium Navigation: failed {lost}"
    r.failure = ""
    r.outcome = {"outcome": "failed", "reason": lost, "steps": [{"name": "Medium Navigation", "outcome": "failed", "detail": lost}]}
    r = finish(r)
    r.failure = "perception: surface"           # what the older rules said
    back = TrialResult.from_json(r.to_json())
    assert reclassify(back) and back.failure == "software: lease lost" and back.stage("surface").ok is None
    assert not back.paper_like
    # a grasp judged from truth (robot said done, nothing held) stays, whatever ended the outcome later
    g = _result("phone", [("click", True), ("surface", True), ("approach", True), ("grasp", False)])
    g.stages[3].detail = "truth: lifted 0.0 cm, fingers []; the grasp step done"
    g.failure = "grasp: false verdict"
    g.outcome = {"outcome": "failed", "reason": "the manipulation service stopped responding (no heartbeat for 5.0 s)",
                 "steps": [{"name": "grasp", "outcome": "done"}, {"name": "back away and turn", "outcome": "cancelled"}]}
    assert not reclassify(g) and g.failure == "grasp: false verdict"
    # the step itself failed for a software reason (a method not built): not the grasp's miss
    nb = "I could not grasp the object: it was not possible (the eye-in-hand grasp (002 sec 4.4) is not built yet)"
    m = _result("all", [("click", True), ("approach", True), ("grasp", False)])
    m.stages[2].detail, m.failure = "truth: lifted 0.0 cm, fingers []", "grasp: miss"
    m.outcome = {"outcome": "failed", "reason": nb, "steps": [{"name": "grasp", "outcome": "failed", "detail": nb}]}
    assert reclassify(m) and m.failure == "software: manipulation: grasp not built"
    # no second click seen: the second click fails, not the surface stage
    nc = "I did not see a second click within 60 s; please point again"
    c = _result("phone", [("click", True), ("surface", False), ("approach", None), ("grasp", None)])
    c.stages[1].detail, c.failure = f"Medium Navigation not in the timeline; failed: {nc}", "perception: click"
    c.outcome = {"outcome": "failed", "reason": nc, "steps": [{"name": "wait for a second click", "outcome": "failed", "detail": nc}]}
    assert reclassify(c) and c.stage("surface").ok is None and c.stage("second_click").ok is False
    assert c.failure == "perception: click" and c.paper_like


def test_judge_sequence_charges_a_missing_second_click_to_the_second_click():
    from types import SimpleNamespace

    from eval.protocols import checks
    from eval.protocols.base import judge_sequence

    nc = "I did not see a second click within 60 s; please point again"
    stages = {n: Stage(n) for n in ("click", "surface", "approach", "grasp")}
    stages["click"].ok = True
    ctx = SimpleNamespace(stages=stages, spec=SimpleNamespace(surface_height_m=0.7), nav_results=[])
    ctx.stage = lambda name, ok, detail="", failure="", **v: setattr(stages[name], "ok", ok)
    outcomes = [{"outcome": "failed", "reason": nc, "behaviour": "",
                 "steps": [{"name": "wait for a second click", "outcome": "failed", "detail": nc}]}]
    judge_sequence(ctx, outcomes, [("surface", checks.surface), ("approach", checks.approach)])
    assert stages["surface"].ok is None and stages["second_click"].ok is False
    assert stages["second_click"].failure == "perception: click"


def test_a_grasp_trial_the_executive_took_for_a_floor_point_is_a_segmentation_failure():
    from types import SimpleNamespace

    from eval.protocols import checks

    ctx = SimpleNamespace(spec=SimpleNamespace(target="pill"))
    outcomes = [{"behaviour": "Follow_Laserpoint", "outcome": "succeeded", "steps": [{"name": "drive to the point", "outcome": "done"}]}]
    ok, _, failure, _ = checks.grasp(ctx, outcomes)
    assert ok is False and failure == "perception: segmentation"
    from eval.harness.core import reclassify

    r = _result("pill", [("click", True), ("surface", True), ("approach", True), ("grasp", None)],
                failure="software: unclassified (Follow_Laserpoint done)", protocol="table1")
    r.spec.target = "pill"
    r.outcome = outcomes[0]
    assert reclassify(r) and r.failure == "perception: segmentation" and r.paper_like and r.stage("grasp").ok is False
    # Table 3 (approach, segmentation, grasp): the sequence charges it to the segmentation, live and re-read
    from eval.protocols.base import judge_sequence

    stages = {n: Stage(n) for n in ("click", "approach", "segmentation", "grasp")}
    stages["click"].ok = True

    def stage(name, ok, detail="", failure="", **v):
        stages[name].ok, stages[name].failure = ok, failure
    ctx = SimpleNamespace(stages=stages, spec=SimpleNamespace(target="pill"), stage=stage)
    judge_sequence(ctx, outcomes, [("approach", checks.approach), ("segmentation", checks.grasp), ("grasp", checks.grasp)])
    assert stages["approach"].ok is None and stages["segmentation"].ok is False
    assert stages["segmentation"].failure == "perception: segmentation" and stages["grasp"].ok is None
    r3 = _result("pill", [("click", True), ("approach", None), ("segmentation", None), ("grasp", None)],
                 failure="software: unclassified (Follow_Laserpoint done)", protocol="table3")
    r3.spec.target, r3.outcome = "pill", outcomes[0]
    assert reclassify(r3) and r3.failure == "perception: segmentation" and r3.stage("segmentation").ok is False


def test_a_rerun_of_the_software_faults_replaces_them_in_the_parent_report(tmp_path):
    import json

    from eval.harness.report import write_report
    from eval.harness.run import merge_rerun, rerun_specs

    p = get("table1")
    ok = _result("phone", [("click", True), ("surface", True), ("approach", True), ("grasp", True)], protocol="table1")
    sw = _result("phone", [("click", True), ("surface", None), ("approach", None), ("grasp", None)],
                 failure="software: lease lost", protocol="table1")
    sw.spec.index = 1
    write_report(p, [ok, sw], tmp_path, via="executive", seed=0, wall_s=10.0, plots=False, commit="abc")
    assert [s.index for s in rerun_specs(tmp_path)] == [1]
    again = _result("phone", [("click", True), ("surface", True), ("approach", True), ("grasp", True)], protocol="table1")
    again.spec.index = 1
    merge_rerun(p, tmp_path, [again], tmp_path / "rerun-x", "def", plots=False)
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["summary"]["phone"]["successes"] == 2 and data["summary"]["phone"]["software_faults"] == 0
    assert data["meta"]["commit"] == "abc" and "re-run after software faults at def" in data["meta"]["reruns"][0]
    assert "re-run after software faults" in (tmp_path / "report.md").read_text()


def test_reclassify_renames_a_paper_like_class_the_outcome_gave():
    from eval.harness.core import reclassify

    oc = "I could not find an object near the point you selected that I can grasp (something is in the way above the grasp (overhead check))"
    r = _result("place", [("click", True), ("grasp", False), ("place", None)], protocol="clickable")
    r.stages[1].detail = f"grasp not in the timeline; failed: {oc}"
    r.failure = r.stages[1].failure = "perception: segmentation"
    r.outcome = {"outcome": "failed", "reason": oc, "steps": [{"name": "grasp scan", "outcome": "done"}]}
    assert reclassify(r) and r.failure == "perception: overhead check" and r.stage("grasp").ok is False
    assert not reclassify(r)      # idempotent


def test_a_next_click_never_taken_carries_the_trials_failure():
    """The deliver trial's face click was never taken (drivers._click gives it its own click2 stage):
    the delivery stage is not charged with it, and the trial fails on the click."""
    from types import SimpleNamespace

    from eval.protocols import checks
    from eval.protocols.base import judge_sequence

    stages = {n: Stage(n) for n in ("click", "deliver")}
    stages["click"].ok = True
    stages["click2"] = Stage("click2", ok=False, detail="no click within 90 s of the laser on", failure="perception: click")
    ctx = SimpleNamespace(stages=stages, spec=SimpleNamespace(target="phone"))
    ctx.stage = lambda name, ok, detail="", failure="", **v: setattr(stages[name], "ok", ok)
    outcomes = [{"behaviour": "Grasp_On_Table", "outcome": "succeeded", "steps": []}]
    judge_sequence(ctx, outcomes, [("deliver", checks.delivered)])
    assert stages["deliver"].ok is None
    spec = TrialSpec(protocol="clickable", index=0, seed=0, scenario="x", case="c", group="deliver", stages=["click", "deliver"],
                     aims=[])
    r = finish(TrialResult(spec=spec, stages=list(stages.values())))
    assert r.failure == "perception: click" and r.paper_like


def test_parallel_stacks_share_the_trials_each_stack_starting_on_its_first_trials_scenario(tmp_path):
    """`elle eval ... --parallel 2`: two stacks take trials from one queue; each trial runs once, on
    a stack started on (or reset to) its own scenario; a stack that reports itself unhealthy is
    restarted before its next trial; every stack is stopped at the end."""
    import argparse
    import asyncio
    import io

    from eval.harness.run import run_trials

    specs = [TrialSpec(protocol="table1", index=i, seed=i, scenario=f"s{i}.toml", case=f"c{i}", group="phone",
                       stages=["click"], aims=[]) for i in range(7)]

    class FakeStack:
        def __init__(self, ident, scenario):
            self.ident, self.scenario, self.fresh = ident, scenario, False
            self.events: list[tuple] = []
            self.unhealthy_once = ident == 1
            stacks.append(self)

        async def start(self):
            self.events.append(("start", self.scenario))
            self.fresh = True

        async def health(self):
            if self.unhealthy_once and len(self.events) > 2:
                self.unhealthy_once = False
                return "restarted: perception"
            return ""

        async def restart(self):
            self.events.append(("restart",))
            self.fresh = True

        async def stop(self):
            self.events.append(("stop",))

    async def trial(stack, spec, snap):
        stack.events.append(("trial", spec.index, spec.scenario, stack.fresh))
        stack.fresh = False
        await asyncio.sleep(0.01 * (1 + spec.index % 3))
        return TrialResult(spec=spec, stages=[Stage("click", ok=True)], success=True)

    stacks: list[FakeStack] = []
    args = argparse.Namespace(parallel=2, speed="2", fresh_stack=False, no_snapshots=True, timeout=None)
    out = asyncio.run(run_trials(get("table1"), specs, "executive", tmp_path, args, io.StringIO(),
                                 make_stack=FakeStack, trial=trial))
    assert sorted(r.spec.index for r in out) == list(range(7))              # each trial once
    assert len(stacks) == 2 and all(s.events[-1] == ("stop",) for s in stacks)
    ran = [e for s in stacks for e in s.events if e[0] == "trial"]
    assert all(sum(1 for e in s.events if e[0] == "trial") >= 2 for s in stacks), [s.events for s in stacks]
    for s in stacks:   # started on the scenario of the first trial it ran
        first = next(e for e in s.events if e[0] == "trial")
        assert s.events[0] == ("start", first[2]) and first[3] is True
    assert ("restart",) in stacks[1].events and ("restart",) not in stacks[0].events
    assert len(ran) == 7
    # one stack: the old behaviour, in order
    stacks.clear()
    args.parallel = 1
    out = asyncio.run(run_trials(get("table1"), specs, "executive", tmp_path, args, io.StringIO(),
                                 make_stack=FakeStack, trial=trial))
    assert [r.spec.index for r in out] == list(range(7)) and len(stacks) == 1


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, -141.9, 200.0])
def test_the_users_face_aim_is_the_human_button_on_the_floor_within_t_f_of_the_face(yaw_deg):
    """A trial's Aim("face") (deliver to the person) is where `elle demo` points: the floor at the
    user's feet, inside the cylinder of radius t_f around their face (003 sec IV), not the face
    itself (the sim's pointer ray passes through the user's own body: a spot aimed at the face
    landed behind them; 6 of 10 fetch trials and the clickable deliveries never got the click)."""
    from eval.harness.core import human_button_world
    from services.interface.config import InterfaceConfig
    from services.sim.scenario import Person

    p = Person(x_m=3.0, y_m=-3.2, yaw_deg=yaw_deg)
    b = human_button_world(p)
    face_xy = np.array([p.x_m, p.y_m]) + 0.05 * np.array([math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))])
    t_f = InterfaceConfig().face.radius_t_f_m
    assert b[2] == 0.0 and np.hypot(*(b[:2] - face_xy)) < t_f
    ahead = (b[:2] - np.array([p.x_m, p.y_m])) @ np.array([math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))])
    assert ahead > 0.3   # in front of the chair, where the robot can come


def test_a_grasp_is_judged_when_its_behaviour_ended_not_after_the_delivery_let_go():
    """003's fetch: Grasp_On_Floor, then Deliver_To_Person releases the object. The grasp stage
    asks truth whether the object was lifted at the grasp step's end and still in both fingers at
    the grasp behaviour's end (its outcome's stamp: after the back-away and the carry, which may
    lower it below where it lay), not at the trial's end."""
    from types import SimpleNamespace

    from eval.protocols import checks

    asked = []

    class Ctx(SimpleNamespace):
        lowered = False   # the carry left the object below where it lay

        def held(self, start_z, at_s=None, min_lift_m=0.03):
            asked.append((at_s, min_lift_m))
            if at_s == 100.0:
                return True, "lifted"
            if at_s == 120.0:
                return (not self.lowered or min_lift_m < -1.0), "held"
            return False, "released"

    ctx = Ctx(spec=SimpleNamespace(target="phone"), start_z={"phone": 0.0})
    grasp_out = {"behaviour": "Grasp_On_Floor", "outcome": "succeeded", "header": {"stamp_s": 120.0},
                 "steps": [{"name": "grasp", "outcome": "done", "ended_s": 100.0}]}
    deliver_out = {"behaviour": "Deliver_To_Person", "outcome": "succeeded", "header": {"stamp_s": 260.0},
                   "steps": [{"name": "hand over", "outcome": "done"}]}
    ok, detail, failure, _ = checks.grasp(ctx, [grasp_out, deliver_out])
    assert [a for a, _ in asked] == [100.0, 120.0] and ok is True, (asked, detail, failure)
    # lowered by the carry (below where it lay, in both fingers): still a grasp
    ctx.lowered = True
    asked.clear()
    ok, detail, failure, _ = checks.grasp(ctx, [grasp_out, deliver_out])
    assert ok is True, (asked, detail, failure)
    # dropped after the grasp step (in the back-away): not held
    ctx2 = Ctx(spec=SimpleNamespace(target="phone"), start_z={"phone": 0.0})
    ctx2.held = lambda start_z, at_s=None, min_lift_m=0.03: ((at_s == 100.0), "x")
    ok, detail, failure, _ = checks.grasp(ctx2, [grasp_out, deliver_out])
    assert ok is False and failure == "grasp: false verdict", (detail, failure)


def test_the_grasp_stage_says_how_far_from_the_objects_centre_the_gripper_went_down():
    """Manipulation's published grasp result (``grasped_m``, base) during the grasp step, against
    the target's true centre where it lay, through the robot's true pose at the result's time."""
    from types import SimpleNamespace

    from eval.protocols import checks

    robot = SimpleNamespace(x_m=1.0, y_m=2.0, theta_rad=math.pi / 2)   # base x = world +y
    tr = SimpleNamespace(robot=robot, objects=[SimpleNamespace(name="cup", pose=SimpleNamespace(position_m=(0.97, 2.5, 0.75)))])
    ctx = SimpleNamespace(spec=SimpleNamespace(target="cup"), start_z={"cup": 0.75}, start_xy={"cup": (0.97, 2.5)},
                          truth=SimpleNamespace(at=lambda t: tr, latest=tr), held=lambda *a, **k: (False, "lifted 0.0 cm"),
                          object_truth=lambda name, t=None: tr.objects[0],
                          grasp_results=[("grasp", 5.0, {"grasped_m": (0.5, 0.0, 0.75)}),       # an earlier grasp
                                         ("grasp", 101.0, {"grasped_m": (0.5, 0.0, 0.75)})])    # world (1.0, 2.5)
    out = {"behaviour": "Grasp_On_Table", "outcome": "failed", "header": {"stamp_s": 110.0},
           "steps": [{"name": "grasp", "outcome": "failed", "started_s": 70.0, "ended_s": 101.0,
                      "detail": "failed: both fingers read less than 1.5 N (0.30, 0.28 N): nothing in the grasp"}]}
    ok, detail, failure, values = checks.grasp(ctx, [out])
    assert ok is False and failure == "grasp: miss"
    assert values["grasp_point_error_m"] == pytest.approx(0.03) and "went down 3.0 cm from the object's centre" in detail
    ctx.grasp_results = ctx.grasp_results[:1]     # none during the step: nothing said
    assert "went down" not in checks.grasp(ctx, [out])[1]


def test_a_user_who_cannot_see_the_target_is_placed_again_and_the_others_are_unchanged():
    """The generator redraws the user's place (same rules, its own stream) when the ``sees`` check
    says their laser cannot reach the first target; a scene the check passes is the first draw."""
    asked: dict[str, int] = {}

    def sees(d):   # a stand-in for eval.harness.sight.user_sees: trial 2's first two places are blocked
        asked[d["name"]] = asked.get(d["name"], 0) + 1
        return not (d["name"].startswith("fetch_02") and asked[d["name"]] <= 2)

    plain, checked = generate.fetch(0), generate.fetch(0, sees)
    for i, (a, b) in enumerate(zip(plain, checked)):
        if i == 2:
            assert asked[a["name"]] == 3 and b["person"] != a["person"] and "drawn 3 times" in b["_comment"]
            rx, ry = b["robot"]["x_m"], b["robot"]["y_m"]
            assert 2.0 - 1e-6 <= math.hypot(b["person"]["x_m"] - rx, b["person"]["y_m"] - ry) <= 3.0 + 1e-6
        else:
            assert generate.to_toml(a) == generate.to_toml(b)
    # a standing user (no seated person) is drawn beside and behind the robot again
    blocked_once: set[str] = set()

    def sees_t1(d):
        if d["name"].startswith("table1_03") and d["name"] not in blocked_once:
            blocked_once.add(d["name"])
            return False
        return True

    a, b = generate.table1(4)[3], generate.table1(4, sees_t1)[3]
    assert a["user_hand_m"] != b["user_hand_m"]
    r = np.array([b["robot"]["x_m"], b["robot"]["y_m"]])
    assert 0.5 <= np.linalg.norm(np.subtract(b["user_hand_m"][:2], r)) <= math.hypot(0.9, 0.6) + 1e-6
    assert 1.1 <= b["user_hand_m"][2] <= 1.5


def test_a_place_trial_clicks_a_table_where_the_robot_faces_after_its_grasp():
    """003 sec V: the subject clicks a short or a tall table in front of the robot. Our place trial
    grasps from a table first and Grasp_On_Table ends turned back toward the start: the place table
    stands beyond the start, away from the first table, and the second click aims at its top."""
    from eval.protocols import checks
    from eval.protocols.clickable import PROTOCOL

    heights = []
    for d in generate.clickable(0)[15:30]:
        sc = _sc(d)
        place = sc.surface("place_table")
        first = sc.surfaces[0]
        start = np.array([sc.robot.x_m, sc.robot.y_m])
        away = start - np.array([first.x_m, first.y_m])
        to_place = np.array([place.x_m, place.y_m]) - start
        cos = away @ to_place / np.linalg.norm(away) / np.linalg.norm(to_place)
        assert cos > math.cos(math.radians(25)), d["name"]        # beyond the start, on the side away from the object
        assert 1.6 <= np.linalg.norm(to_place) - place.spec().front_offset_m <= 2.2 + 0.1
        heights.append(place.spec().height_m)
        aims = PROTOCOL.aims(sc)
        assert aims[0].kind == "object" and aims[1].kind == "point"
        p = np.asarray(aims[1].point_m)
        assert abs(p[2] - place.spec().top_z_m) < 1e-9 and checks._over_top(place, p[0], p[1])
        assert not checks._over_top(first, p[0], p[1])
        # the other points the user may click when the robot hides this one: on the same top, distinct
        alts = [np.asarray(a) for a in aims[1].alternatives_m]
        assert len(alts) >= 2 and len({tuple(a) for a in alts} | {tuple(p)}) == len(alts) + 1
        for a in alts:
            assert abs(a[2] - place.spec().top_z_m) < 1e-9 and checks._over_top(place, a[0], a[1]), d["name"]
    assert min(heights) < 0.6 < max(heights)                       # short and tall tables both


def test_a_sigterm_stops_the_run_and_reports_the_trials_done(tmp_path, monkeypatch):
    """`kill PID` of a run (a background run ignores Ctrl-C): the report of the trials done so far,
    saying it was interrupted, as Ctrl-C gives."""
    import argparse
    import asyncio
    import os
    import signal

    from eval.harness import run

    names = list(get("table1").stages)
    specs = [TrialSpec(protocol="table1", index=i, seed=i, scenario=f"s{i}.toml", case=f"c{i}", group="phone",
                       stages=names, aims=[]) for i in range(3)]

    async def fake_run_trials(protocol, specs_, via, run_dir, args, log, results):
        results.append(TrialResult(spec=specs_[0], stages=[Stage(n, ok=True) for n in names], success=True))
        os.kill(os.getpid(), signal.SIGTERM)
        await asyncio.sleep(30)                          # the signal ends the run long before
        results.append(TrialResult(spec=specs_[1], stages=[Stage(n, ok=True) for n in names], success=True))

    monkeypatch.setattr(run, "trial_specs", lambda protocol, args, run_dir: specs)
    monkeypatch.setattr(run, "run_trials", fake_run_trials)
    before = signal.getsignal(signal.SIGTERM)
    args = argparse.Namespace(protocol="table1", rest=[], rerun_faults=None, out=str(tmp_path / "run"), via=None,
                              json=False, speed="2", seed=0, no_plots=True, parallel=1, scenario_file=None,
                              scenario_dir=None)
    assert run.main(args) == 0
    report = (tmp_path / "run" / "report.md").read_text()
    assert "interrupted after 1 of the 3 selected trials" in report
    data = json.loads((tmp_path / "run" / "results.json").read_text())
    assert [t["spec"]["index"] for t in data["trials"]] == [0]
    assert signal.getsignal(signal.SIGTERM) == before    # the caller's handler is back


def test_a_missing_second_click_of_the_place_table_is_charged_to_that_click_not_the_grasps():
    from eval.protocols.base import mark_second_click_failed

    stages = {n: Stage(n) for n in ("click", "grasp", "place", "second_click", "click2", "second_click2")}
    stages["second_click"].ok, stages["second_click"].detail = True, "0.9 cm from the true spot"
    stages["second_click2"].ok, stages["second_click2"].detail = False, "no click within 90 s of the laser on"
    mark_second_click_failed(stages, "failed: I did not see a second click within 60 s")
    assert stages["second_click"].ok is True
    assert stages["second_click2"].ok is False and stages["second_click2"].failure == "perception: click"
    assert "no click within 90 s" in stages["second_click2"].detail and "60 s" in stages["second_click2"].detail


@pytest.mark.parametrize("spot,words", [(None, "hit nothing"), ((1.0, 0.0, 0.72), "1.0 cm"),
                                        ((0.6, 0.0, 0.95), "in the user's line of sight")])
def test_a_click_that_never_came_says_where_the_laser_landed(spot, words):
    from eval.harness.core import spot_note

    assert words in spot_note(spot, (1.0, 0.01, 0.72))


def test_a_placed_object_is_judged_by_its_lowest_point_not_its_origin():
    """A remote put down on its end rests on the table with its frame (the bottom centre) 9.5 cm up;
    a flat one at the top; a cup on its side with its origin 4 cm up; an object hovering fails."""
    from scipy.spatial.transform import Rotation

    from eval.protocols.checks import lowest_point_z, tilt_deg
    from schemas.common import Pose3D
    from services.sim.objects import OBJECTS

    def pose(xyz, euler_deg=(0.0, 0.0, 0.0)):
        x, y, z, w = Rotation.from_euler("xyz", euler_deg, degrees=True).as_quat()
        return Pose3D(position_m=xyz, quat_wxyz=(w, x, y, z))

    remote, cup = OBJECTS["tv_remote"], OBJECTS["cup"]
    top = 0.40
    assert abs(lowest_point_z(remote, pose((1, 2, top), (0, 0, 37))) - top) < 1e-6
    on_end = pose((1, 2, top + 0.095), (0, 90, 0))            # its +x end down: the origin half its length up
    assert abs(lowest_point_z(remote, on_end) - top) < 0.002 and abs(tilt_deg(on_end) - 90) < 1e-6
    on_side = pose((1, 2, top + 0.04), (90, 0, 0))             # the cup's radius is 4 cm
    assert abs(lowest_point_z(cup, on_side) - top) < 0.002
    assert lowest_point_z(remote, pose((1, 2, top + 0.05))) - top > 0.03


def test_placed_needs_the_object_at_rest_on_the_place_table_and_released():
    from types import SimpleNamespace

    from scipy.spatial.transform import Rotation

    from eval.protocols import checks
    from eval.protocols.clickable import surface_point
    from schemas.common import Header, Pose2D, Pose3D
    from schemas.sim import ContactTruth, ObjectTruth, Truth

    sc = _sc(generate.clickable(0)[18])
    place = sc.surface("place_table")
    px, py, top = surface_point(place, 0.2, 0.0)

    def truth(t, z, euler=(0, 0, 0), held=False, dx=0.0):
        x, y, zq, w = Rotation.from_euler("xyz", euler, degrees=True).as_quat()
        o = ObjectTruth(name=sc.target, pose=Pose3D(position_m=(px + dx, py, z), quat_wxyz=(w, x, y, zq)))
        c = [ContactTruth(finger="left", geom="pad", body=sc.target, normal_force_n=3.0)] if held else []
        return Truth(header=Header(stamp_s=t, frame="world"), robot=Pose2D(), objects=[o], gripper_contacts=c)

    def judge(samples):
        log = SimpleNamespace(latest=samples[-1], at=lambda t: max((s for s in samples if s.header.stamp_s <= t),
                                                                    key=lambda s: s.header.stamp_s, default=samples[0]))
        ctx = SimpleNamespace(truth=log, scenario=sc, spec=SimpleNamespace(target=sc.target),
                              object_truth=lambda n, tr: next(o for o in tr.objects if o.name == n))
        return checks.placed(ctx, [{"behaviour": "Deliver_To_Table", "outcome": "succeeded"}])

    flat = [truth(10.0, top), truth(10.6, top)]
    assert judge(flat)[0] is True
    assert judge([truth(10.0, top, held=False), truth(10.6, top, held=True)])[0] is False          # still held
    assert judge([truth(10.0, top + 0.10), truth(10.6, top + 0.06)])[0] is False                   # falling
    ok, detail, _, _ = judge([truth(10.0, top), truth(10.6, top, dx=0.03)])                        # sliding on the top
    assert ok is False and "still moving" in detail and "on the selected table" in detail
    assert judge([truth(10.0, top + 0.2), truth(10.6, top + 0.2)])[0] is False                     # on something else
    ok, detail, failure, values = judge([truth(10.0, top - 0.30), truth(10.6, top - 0.30)])
    assert ok is False and "not on the selected table" in detail and failure == "manipulation: place"


def test_a_click_outside_the_protocols_stages_fails_a_trial_only_through_a_stage_it_leaves_unreached():
    """A place trial's second click on the table landed 13 cm from the true spot and the object was
    placed on that table: a placed object (the click's error is listed). A second click never seen
    leaves the place unreached: that click's failure."""
    from eval.harness.core import reclassify

    def place_trial(place_ok, second_ok):
        spec = TrialSpec(protocol="clickable", index=17, seed=17, scenario="x", case="c", group="place",
                         stages=["click", "grasp", "place"], aims=[Aim("object", "o")])
        st = [Stage("click", True), Stage("grasp", True), Stage("place", place_ok),
              Stage("click2", True), Stage("second_click2", second_ok, failure="" if second_ok else "perception: click")]
        return TrialResult(spec=spec, stages=st)

    ok = finish(place_trial(True, False))
    assert ok.success and ok.failure == ""
    lost = finish(place_trial(None, False))
    assert not lost.success and lost.failure == "perception: click"
    old = place_trial(True, False)
    old.success, old.failure = False, "perception: click"     # as the older rule stored it
    assert reclassify(old) and old.success and old.failure == ""
    assert not reclassify(finish(place_trial(True, True)))


def test_rereading_a_missing_place_click_charges_the_place_tables_second_click_not_the_grasps():
    from eval.harness.core import reclassify

    nc = "I did not see a second click within 60 s; please point again"
    spec = TrialSpec(protocol="clickable", index=23, seed=23, scenario="x", case="c", group="place",
                     stages=["click", "grasp", "place"], aims=[Aim("object", "o")])
    r = TrialResult(spec=spec, stages=[Stage("click", True), Stage("grasp", True),
                                       Stage("place", False, detail=f"failed: {nc}", failure="perception: click"),
                                       Stage("second_click", True, detail="0.4 cm from the true spot"), Stage("click2", True),
                                       Stage("second_click2", False, detail="no click within 60 s of the laser on",
                                             failure="perception: click")])
    r.failure, r.outcome = "perception: click", {"outcome": "failed", "reason": nc, "behaviour": "",
                                                  "steps": [{"name": "wait for a second click", "outcome": "failed"}]}
    assert reclassify(r)
    st = {s.name: s for s in r.stages}
    assert st["second_click"].ok is True and st["second_click2"].ok is False and st["place"].ok is None
    assert r.failure == "perception: click" and not r.success


def test_a_runs_trial_indices_read_as_ranges():
    from eval.harness.report import index_ranges

    assert index_ranges([0, 1, 2, 5, 7, 8]) == "0-2, 5, 7-8"
    assert index_ranges(list(range(48))) == "0-47" and index_ranges([15]) == "15" and index_ranges([]) == ""


def test_reclassify_names_an_unclassified_fault_whose_words_todays_rules_know():
    """A clickable place trial (seed 0, trial 27): the cup fell while the arm folded after the
    two-step's drive; the executive's "I dropped the object while folding my arm" was a software
    fault (unclassified) to the older rules, and is the grasp's slip."""
    from eval.harness.core import reclassify

    words = "I dropped the object while folding my arm"
    r = _result("place", [("click", True), ("grasp", True), ("place", None)], protocol="clickable")
    r.stages[2].detail = f"no placing behaviour ran; failed: {words}"
    r.stages[2].failure = r.failure = f"software: unclassified ({words})"
    r.success = False
    r.outcome = {"outcome": "failed", "reason": words, "steps": [{"name": "keep the point in view", "outcome": "done"}]}
    back = TrialResult.from_json(r.to_json())
    assert reclassify(back) and back.failure == "grasp: slip" and back.stage("place").ok is False
    assert back.paper_like and not reclassify(back)
