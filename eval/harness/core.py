"""The evaluation harness's pure parts: trials, stage verdicts, failure classes, the papers' numbers.

A *trial* is one run of a protocol (a scenario file, its seed, the target the simulated user
points at, what the user does next). Each trial has *stages* (the paper's columns: approach,
segmentation, grasp, delivery...) judged from the sim's truth; a failed trial gets one *failure
class* (issue 13 item 4). A software fault (a missing behaviour, an exception, a service restart, a
timeout of the harness) is never counted as a paper-like failure: the tables count it apart.

No bus, no MuJoCo here (tests/unit imports it).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[2]
PAPER_FILE_CANDIDATES = (REPO.parent / "shared" / "eval" / "paper_results.yaml", Path("/work/shared/eval/paper_results.yaml"))

# -- failure classes (issue 13 item 4) ------------------------------------------------------------
PERCEPTION = ("perception: click", "perception: surface", "perception: segmentation", "perception: wrong object",
              "perception: overhead check")
NAVIGATION = ("navigation: blocked", "navigation: timeout", "navigation: off target")
GRASP = ("grasp: miss", "grasp: slip", "grasp: false verdict")
MANIPULATION = ("manipulation: place", "manipulation: delivery", "manipulation: touch", "manipulation: collision stop")
SOFTWARE_PREFIX = "software: "


def is_software(failure: str) -> bool:
    return failure.startswith(SOFTWARE_PREFIX)


@dataclass
class Aim:
    """What the simulated user points the laser at: an object instance, a world point, the
    seated person's face, a Post-it (wall index, target index)."""

    kind: str                                   # object | point | face | postit
    name: str = ""
    point_m: tuple[float, float, float] | None = None
    wall: int = 0
    index: int = 0
    # other points of the same target (a table top's), where the user points instead when they
    # see the spot land on something else (the robot in the line of sight after it drove closer)
    alternatives_m: tuple[tuple[float, float, float], ...] = ()


@dataclass
class TrialSpec:
    protocol: str
    index: int                                  # 0-based; `--trial N` replays one
    seed: int                                   # the sim's seed for this trial (all noise)
    scenario: str                               # path of the scenario file
    case: str                                   # e.g. "cordless_phone on rect_table_1"
    group: str                                  # the paper's row: phone / pill, floor / table, drive / place ...
    stages: list[str]
    aims: list[Aim]                             # the first click, then each second click / next click
    target: str = ""                            # the object instance the trial is about ("" for drive/touch)
    surface: str = ""                           # the surface instance the object lies on
    surface_height_m: float | None = None       # truth, from the scenario
    expect_behaviour: str = ""                  # what the executive should choose (003 Fig. 2)
    meta: dict[str, Any] = field(default_factory=dict)


@dataclass
class Stage:
    name: str
    ok: bool | None = None                      # None: not reached (an earlier stage failed or it could not run)
    detail: str = ""
    failure: str = ""                           # the failure class when not ok
    values: dict[str, Any] = field(default_factory=dict)


@dataclass
class TrialResult:
    spec: TrialSpec
    stages: list[Stage]
    success: bool = False
    failure: str = ""                           # the class of the first failed stage (or a software fault)
    failure_detail: str = ""
    wall_s: float = 0.0
    sim_s: float = 0.0
    outcome: dict[str, Any] | None = None       # the executive's BehaviourOutcome, when it ran
    snapshot: list[str] = field(default_factory=list)

    def stage(self, name: str) -> Stage:
        return next(s for s in self.stages if s.name == name)

    @property
    def paper_like(self) -> bool:
        """Counts in the paper-like table: succeeded, or failed for a reason the robot has (not our software)."""
        return self.success or not is_software(self.failure)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["paper_like"] = self.paper_like
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "TrialResult":
        spec = dict(d["spec"])
        spec["aims"] = [Aim(**a) for a in spec.get("aims", [])]
        fields = {k: v for k, v in d.items() if k not in ("spec", "stages", "paper_like")}
        return cls(spec=TrialSpec(**spec), stages=[Stage(**s) for s in d["stages"]], **fields)


# a spot this far from the aimed point (an object's centre, a point) landed on something else: the
# aim's tremor and bias put the true spot 2-7 cm from the aimed point in the runs (the referee's
# "... cm from the aimed point"); a ray the robot blocks ends 30 cm or more before a table point
LINE_OF_SIGHT_MISS_M = 0.10


def spot_on_aim(spot_world_m, aimed_world_m) -> bool:
    """The laser's true spot landed on the aimed point (within the aim's tremor and bias)."""
    return spot_world_m is not None and math.dist(tuple(spot_world_m), tuple(aimed_world_m)) <= LINE_OF_SIGHT_MISS_M


def spot_note(spot_world_m, aimed_world_m) -> str:
    """Where the laser landed against the aim, for a click the robot never took: a spot far from
    the aimed point means something (the robot itself, after a drive) stood in the user's line of
    sight."""
    if spot_world_m is None:
        return " (the laser hit nothing)"
    miss = math.dist(tuple(spot_world_m), tuple(aimed_world_m))
    if spot_on_aim(spot_world_m, aimed_world_m):
        return f" (the laser landed {miss * 100:.1f} cm from the aimed point)"
    return f" (the laser landed {miss * 100:.0f} cm from the aimed point: something was in the user's line of sight)"


def reclassify(result: TrialResult) -> bool:
    """Re-read a finished trial's failure class from its stored timeline with today's rules (the
    classes only: no truth-judged verdict changes). A stage failed *by* the outcome (its detail
    carries the outcome's reason, or its step was cancelled) whose outcome is a software fault
    becomes unreached with that class. True when something changed."""
    if not result.success and result.stages and all(s.ok for s in verdict_stages(result)):
        # an older rule failed it on a click outside the protocol's stages (verdict_stages)
        result.success, result.failure, result.failure_detail = True, "", ""
        return True
    o = result.outcome or {}
    grasp = next((s for s in result.stages if s.name == "segmentation"), None) or \
        next((s for s in result.stages if s.name == "grasp"), None)
    if (not result.success and result.failure.startswith(f"{SOFTWARE_PREFIX}unclassified") and grasp is not None
            and grasp.ok is None and o.get("behaviour") == "Follow_Laserpoint" and result.spec.target):
        # an older rule's gap: no object found near a floor click, the executive drove there (003 Fig. 2)
        from eval.protocols.base import DROVE_INSTEAD

        grasp.ok, grasp.failure = False, "perception: segmentation"
        grasp.detail = DROVE_INSTEAD
        result.failure, result.failure_detail = grasp.failure, grasp.detail
        return True
    unclassified = result.failure.startswith(f"{SOFTWARE_PREFIX}unclassified")
    if not result.success and unclassified and o.get("outcome") in ("failed", "refused"):
        cls = classify_outcome(o)
        bad = next((s for s in result.stages if s.failure == result.failure), None)
        if cls.startswith(f"{SOFTWARE_PREFIX}unclassified") or bad is None:
            return False
        # words today's rules know (e.g. "I dropped the object while folding my arm": a slip)
        bad.ok, bad.failure = (None if is_software(cls) else False), cls
        result.failure = cls
        return True
    if result.success or is_software(result.failure) or o.get("outcome") not in ("failed", "refused"):
        return False
    cls = classify_outcome(o)
    bad = next((s for s in result.stages if s.ok is False), None)
    if cls == "perception: click" and bad is not None and not bad.name.startswith(("click", "second_click")) \
            and "second click" in bad.detail:
        # no second click seen: charge it to the second click, not to the protocol's next stage
        from eval.protocols.base import mark_second_click_failed

        bad.ok, bad.failure = None, ""
        stages = {s.name: s for s in result.stages}
        st = mark_second_click_failed(stages, f"{o.get('outcome')}: {o.get('reason', '')}")
        result.stages = list(stages.values())
        result.failure, result.failure_detail = cls, st.detail
        return True
    bad = next((s for s in result.stages if s.ok is False), None)
    reason = (o.get("reason") or "").strip()
    if not is_software(cls):
        # a paper-like class the older rules named otherwise (e.g. the overhead check): only for a stage the
        # outcome's own words failed (a verdict judged from truth keeps its class)
        if bad is None or not reason or reason not in bad.detail or cls == bad.failure or bad.failure != result.failure:
            return False
        bad.failure = result.failure = cls
        return True
    step = failed_step(o) or {}
    if bad is None or not ((reason and reason in bad.detail) or "cancelled" in bad.detail or step.get("name") == bad.name):
        return False
    bad.ok, bad.failure = None, cls
    result.failure = cls
    result.failure_detail = bad.detail if reason in bad.detail else f"{bad.detail}; {o.get('outcome')}: {reason}".strip("; ")
    return True


def verdict_stages(result: TrialResult) -> list[Stage]:
    """The stages a trial's verdict rests on: the protocol's (its paper's columns). The others (a
    second click, the next click of the trial) are judged and listed, and fail the trial only
    through a protocol stage they leave unreached: a second click 13 cm from the true spot on the
    table the user meant, after which the object was placed on that table, is a placed object."""
    named = [s for s in result.stages if s.name in result.spec.stages]
    return named or result.stages


def finish(result: TrialResult) -> TrialResult:
    """The trial's verdict from its stages: success when every protocol stage succeeded; else the
    first failed (or unreached, with a software reason) stage's class."""
    result.success = all(s.ok for s in verdict_stages(result))
    if not result.success and not result.failure:
        bad = next((s for s in result.stages if s.ok is False), None) or next((s for s in result.stages if s.ok is None), None)
        if bad is not None:
            result.failure = bad.failure or f"{SOFTWARE_PREFIX}stage {bad.name} not run"
            result.failure_detail = bad.detail
    return result


# -- classification from the executive's timeline ---------------------------------------------------
_SERVICE_OF_STEP = {"Coarse Navigation": "navigation", "Medium Navigation": "navigation", "Fine Navigation": "navigation",
                    "grasp scan": "perception", "place scan": "perception", "zenither sweep": "perception",
                    "grasp": "manipulation", "place": "manipulation", "hand over": "manipulation", "touch": "manipulation",
                    "stow the arm": "manipulation", "back away and turn": "navigation", "drive to the point": "navigation",
                    "face the wall": "navigation", "approach the person": "navigation", "dock to the edge": "navigation",
                    "approach (potential field)": "navigation", "drive toward the point": "navigation",
                    "keep the point in view": "manipulation", "fold the arm": "manipulation",
                    "fold the arm first": "manipulation", "keep the floor ahead in view": "manipulation"}


def classify_text(text: str, step: str = "") -> str:
    """A failure class from the words of an executive's reason or a step's detail (its
    BehaviourFailed reasons are written for a person; these are the ones it uses)."""
    t = text.lower()
    m = re.search(r"(\w+)/(\w+) is not available", t)
    if m:
        return f"{SOFTWARE_PREFIX}{m.group(1)}/{m.group(2)} not available"
    if "unknown action" in t:
        return f"{SOFTWARE_PREFIX}{_SERVICE_OF_STEP.get(step, 'a service')}: {step or 'an action'} not available"
    if "not built yet" in t or "not implemented" in t:   # a method the stack does not have (e.g. 002's eye-in-hand grasp)
        return f"{SOFTWARE_PREFIX}{_SERVICE_OF_STEP.get(step, 'a service')}: {step or 'a step'} not built"
    m = re.search(r"the (\w+) service is not running", t)
    if m:
        return f"{SOFTWARE_PREFIX}{m.group(1)} not running"
    if ("robot state" in t and "unknown" in t) or "gripper status" in t or "gripper state" in t:
        return f"{SOFTWARE_PREFIX}robot state unknown (no gripper state from manipulation)"
    if "lost the lease" in t or "no lease for" in t or "cannot renew" in t or "was lost mid-drive" in t:    # an actuator's owner lost it mid-action (a late renewal under load)
        return f"{SOFTWARE_PREFIX}lease lost"
    if "went wrong in my software" in t or "exception" in t or "error:" in t:
        return f"{SOFTWARE_PREFIX}exception"
    if "hung" in t or "heartbeat" in t or "restart" in t or "stopped responding" in t:
        return f"{SOFTWARE_PREFIX}service restart"
    if "timed_out" in t or "timed out" in t or "timeout" in t or "no result within" in t:
        svc = _SERVICE_OF_STEP.get(step, "")
        return "navigation: timeout" if svc == "navigation" else f"{SOFTWARE_PREFIX}timeout"
    if "unexpected collision" in t:   # 001 sec 4.6.3: the arm's collision monitor stopped it (a contact or a false alarm)
        return "manipulation: collision stop"
    if "blocked" in t or "obstacle" in t or "outside the grasp workspace" in t:
        return "navigation: blocked"
    if "table or a wall" in t:    # 003 sec IV-A: the zenither sweep's classifier found no table and no wall at the click
        return "perception: surface"
    if "overhead check" in t or "in the way above the grasp" in t:
        return "perception: overhead check"    # 001 sec 4.4.3: the grasp's sweep not clear (a feature, not the segment)
    if "surface" in t and ("no " in t or "not find" in t or "could not" in t):
        return "perception: surface"
    if "could not touch the point" in t:   # the touch ran and its own contact criterion failed (003 sec IV-A)
        return "manipulation: touch"
    if "dropped the object" in t or "gripper holds nothing" in t:
        # the robot's own gripper state: held after the grasp, gone before the fold or the hand-over ended
        return "grasp: slip"
    if "object" in t and ("no " in t or "not find" in t or "segment" in t):
        return "perception: segmentation"
    if "second click" in t:
        return "perception: click"
    if "grasp" in t:
        return "grasp: miss"
    svc = _SERVICE_OF_STEP.get(step, "")
    if svc == "navigation":
        return "navigation: blocked"
    if svc == "perception":
        return "perception: segmentation"
    return f"{SOFTWARE_PREFIX}unclassified ({text[:80]})"


def failed_step(outcome: dict[str, Any]) -> dict[str, Any] | None:
    """The step of a BehaviourOutcome (as a dict) that ended the behaviour, if any."""
    for s in reversed(outcome.get("steps", [])):
        if s.get("outcome") in ("failed", "error", "cancelled"):
            return s
    return None


def classify_outcome(outcome: dict[str, Any]) -> str:
    """A failed or refused BehaviourOutcome's class: its failed step's detail, else its reason."""
    st = failed_step(outcome)
    if st is not None and st.get("outcome") == "error":
        return f"{SOFTWARE_PREFIX}exception"
    if st is not None:
        c = classify_text(f"{st.get('detail', '')} {outcome.get('reason', '')}", st.get("name", ""))
        return c
    return classify_text(outcome.get("reason", ""))


# -- geometry of the referee (truth) ---------------------------------------------------------------
def world_to_base(robot_xyt: tuple[float, float, float], p_world) -> tuple[float, float, float]:
    x, y, th = robot_xyt
    dx, dy = p_world[0] - x, p_world[1] - y
    c, s = math.cos(th), math.sin(th)
    return (c * dx + s * dy, -s * dx + c * dy, float(p_world[2]))


def base_to_world(robot_xyt: tuple[float, float, float], p_base) -> tuple[float, float, float]:
    """`world_to_base`'s inverse: a point in the robot's ``base`` (at pose ``robot_xyt``) in world."""
    x, y, th = robot_xyt
    c, s = math.cos(th), math.sin(th)
    return (x + c * p_base[0] - s * p_base[1], y + s * p_base[0] + c * p_base[1], float(p_base[2]))


def in_workspace(target_base_xy, manip_x_m: float, r_min_m: float, r_max_m: float, half_angle_deg: float) -> tuple[bool, float, float]:
    """001 Fig. 8: the target 10-35 cm from the manipulator, within +-45 deg of straight ahead."""
    rx, ry = target_base_xy[0] - manip_x_m, target_base_xy[1]
    r, a = math.hypot(rx, ry), math.atan2(ry, rx)
    return (r_min_m <= r <= r_max_m and abs(a) <= math.radians(half_angle_deg)), r, a


# -- the papers' numbers ----------------------------------------------------------------------------
def paper_file() -> Path:
    for p in PAPER_FILE_CANDIDATES:
        if p.exists():
            return p
    raise FileNotFoundError(f"paper_results.yaml not found in {[str(p) for p in PAPER_FILE_CANDIDATES]}")


def _scalar(v: str) -> Any:
    v = v.strip()
    if v.startswith('"') and v.endswith('"'):
        return v[1:-1]
    try:
        return float(v) if "." in v else int(v)
    except ValueError:
        return v


def parse_paper(text: str) -> dict[str, Any]:
    """The subset of YAML paper_results.yaml uses: nested mappings by indentation, scalars,
    one-line ``{k: v, ...}`` mappings; block lists and ``[...]`` lists are kept as raw text."""
    root: dict[str, Any] = {}
    stack: list[tuple[int, dict]] = [(-1, root)]
    for raw in text.splitlines():
        line = re.sub(r"\s+#.*$", "", raw) if not raw.lstrip().startswith("#") else ""
        if not line.strip() or line.lstrip().startswith("- "):
            continue
        indent = len(line) - len(line.lstrip())
        m = re.match(r"\s*([A-Za-z0-9_]+):\s*(.*)$", line)
        if not m:
            continue
        key, val = m.group(1), m.group(2).strip()
        while stack[-1][0] >= indent:
            stack.pop()
        parent = stack[-1][1]
        if not val:
            parent[key] = {}
            stack.append((indent, parent[key]))
        elif val.startswith("{") and val.endswith("}"):
            parent[key] = {k.strip(): _scalar(v) for k, v in (kv.split(":", 1) for kv in re.split(r",\s*(?=\w+:)", val[1:-1]))}
        else:
            parent[key] = _scalar(val)
    return root


_PAPER: dict[str, Any] | None = None


def paper() -> dict[str, Any]:
    global _PAPER
    if _PAPER is None:
        _PAPER = parse_paper(paper_file().read_text())
    return _PAPER


def fraction(s: str) -> tuple[int, int]:
    """'12/12' -> (12, 12)."""
    a, b = str(s).split("/")
    return int(a), int(b)


def fmt_ratio(k: int, n: int) -> str:
    return f"{k}/{n}" if n else "-"


# -- the stack the harness starts ----------------------------------------------------------------------
TRUTH_HZ = 60.0


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v)} to TOML")


def compose_for_eval(base: Path, scenario: str, executive: dict[str, Any] | None = None, speed: float | str = "max",
                     without: tuple[str, ...] = (), scenario_dirs: tuple[str, ...] = ()) -> str:
    """compose/sim.toml with the sim at ``speed`` on ``scenario``, truth at 60 Hz, and
    ``executive`` settings (dotted keys allowed: ``{"pipeline": "2008"}``); ``scenario_dirs`` are
    the folders of the trials' scenario files, which the sim's ``sim/reset`` may then load
    (it refuses any other path)."""
    lines = base.read_text().splitlines()
    try:
        a = lines.index("[services.sim.config]")
    except ValueError:
        raise ValueError(f"{base} has no [services.sim.config] table") from None
    b = next((i for i in range(a + 1, len(lines)) if lines[i].startswith("[")), len(lines))
    body = ["[services.sim.config]", f"scenario = {_toml_value(scenario)}", f"speed = {_toml_value(speed)}",
            f"rates = {{ truth_hz = {TRUTH_HZ} }}"]
    dirs = list(scenario_dirs)
    if scenario.endswith(".toml") and str(Path(scenario).resolve().parent) not in dirs:
        # the trials' generated scenario files sit beside this one: the sim loads (resets to) files
        # only from its allowed folders (sim config scenario_dirs)
        dirs.append(str(Path(scenario).resolve().parent))
    if dirs:
        body.append(f"scenario_dirs = {_toml_value(dirs)}")
    body.append("")
    lines = lines[:a] + body + lines[b:]
    for svc in without:  # e.g. the stages driver sequences the stages itself: no executive
        a = lines.index(f"[services.{svc}]")
        b = next((i for i in range(a + 1, len(lines)) if lines[i].startswith("[") and not lines[i].startswith(f"[services.{svc}.")),
                 len(lines))
        lines = lines[:a] + lines[b:]
    text = "\n".join(lines) + "\n"
    if executive:
        if "[services.executive.config]" in text:
            raise ValueError("the base compose file already configures the executive")
        text = text.rstrip() + "\n[services.executive.config]\n" + "".join(f"{k} = {_toml_value(v)}\n" for k, v in executive.items())
    return text


# -- the simulated user's geometry (the harness and `elle demo` aim the same way) ------------------
def person_frame(person: object) -> tuple[np.ndarray, float]:
    return np.array([person.x_m, person.y_m]), math.radians(person.yaw_deg)


def person_point_world(person: object, local_xyz: tuple[float, float, float]) -> np.ndarray:
    """A point in the seated person's frame (x forward from the chair, z up) in world."""
    c, yaw = person_frame(person)
    lx, ly, lz = local_xyz
    return np.array([c[0] + math.cos(yaw) * lx - math.sin(yaw) * ly, c[1] + math.sin(yaw) * lx + math.cos(yaw) * ly, lz])


SELF_LOCAL_M = (0.55, 0.0, 0.0)
"""Where the user points to call the robot to themself: the floor just in front of their feet,
inside the cylinder of radius t_f around their face (003 sec IV-D: the human button). Not their
own body: the sim casts the pointer's ray past the user's whole body (so that their own hand and
arm never block it), so a spot aimed at their lap lands on the floor behind it — measured 73 cm
off, 1.5 cm from the true spot — and sometimes outside t_f."""


def human_button_world(person: object) -> np.ndarray:
    """Where the user points to have the robot come to them (a trial's ``Aim("face")``)."""
    return person_point_world(person, SELF_LOCAL_M)
