"""The overhead grasp's state machine (001 sec 4.4.1) against a small plant: a surface, an object
of some width and height, fingers that stop on it with the commanded effort. It descends until
a contact (palm IR, a finger's vertical force > 1 N, the force plate) or the lowest point, closes
(raising and closing again while pressed below 8 N), lifts 10 cm and checks both fingers against
1.5 N; the outcome names the step and the readings."""

from __future__ import annotations

import numpy as np
import pytest

from services.manipulation.config import GraspConfig
from services.manipulation.grasp import OverheadGrasp, Readings

CFG = GraspConfig()
SURFACE = 0.70


class Plant:
    """Fingertips follow the set-point (first order, 50 ms); the object (width w, height h) sits
    on the surface below the gripper; pads are stiff (1000 N/m vertically)."""

    def __init__(self, width=0.05, height=0.02, present=True, slips=False):
        self.z = SURFACE + CFG.start_above_surface_m
        self.ap, self.ap_v = 0.12, 0.0
        self.w, self.h, self.present, self.slips = width, height, present, slips
        self.t = 0.0
        self.held = False

    def readings(self, plate_fz=32.0):
        fz = 0.0
        if self.z < SURFACE:
            fz = 1000.0 * (SURFACE - self.z)           # the fingertips press on the surface
        grip = 0.0
        between = self.present and self.z < SURFACE + self.h
        if between and self.ap <= self.w + 1e-4:
            grip = 10.0                                  # the effort, pressed against the object
        if self.held and not self.slips:
            grip = 10.0
        left = np.array([0.3 + fz, grip, 0.0])
        right = np.array([0.3 + fz, -grip, 0.0])
        ir = self.present and self.z < SURFACE + self.h   # the beam reaches the fingertips
        return Readings(self.t, self.z, self.ap, self.ap_v, left, right, ir, plate_fz)

    def apply(self, sp, dt=0.02):
        self.t += dt
        self.z += (sp.tips_z_m - self.z) * min(1.0, dt / 0.05)
        lo = self.w if (self.present and self.z < SURFACE + self.h and not self.slips) else 0.002
        if self.held and not self.slips:
            lo = self.w
        tgt = max(sp.aperture_m, lo)
        new = self.ap + np.clip(tgt - self.ap, -0.1 * dt, 0.1 * dt)
        self.ap_v, self.ap = (new - self.ap) / dt, new
        if self.present and self.ap <= self.w + 1e-4 and self.z < SURFACE + self.h:
            self.held = True


def run(plant, max_s=30.0):
    m = OverheadGrasp(CFG, SURFACE, 0.12, 50.0)
    while m.outcome is None and plant.t < max_s:
        plant.apply(m.step(plant.readings()))
    return m


def test_an_object_is_grasped_lifted_and_felt():
    p = Plant()
    m = run(p)
    o = m.outcome
    assert o is not None and o.outcome == "succeeded" and o.step == "check", m.events
    steps = [e.step for e in m.events]
    assert steps[:2] == ["descend", "descend"] and "close" in steps and "lift" in steps and "check" in steps
    assert o.lifted_m == pytest.approx(CFG.lift_m, abs=0.006)
    assert min(o.left_n, o.right_n) > CFG.detect_force_n
    # the descent went on past the IR's break (its follow-through) and stopped on the surface
    assert m.contact in ("finger", "palm_ir")


def test_nothing_there_descends_to_the_surface_and_fails_at_the_check():
    p = Plant(present=False)
    m = run(p)
    o = m.outcome
    assert o.outcome == "failed" and o.step == "check" and "1.5 N" in o.reason
    assert m.contact == "finger"                       # the fingertips met the surface (> 1 N vertically)
    ended = next(e for e in m.events if e.step in ("relieve", "close"))   # the step after the descent
    assert ended.step == "relieve" and "1.0 N" in ended.text


def test_a_slipping_object_is_a_failure():
    m = run(Plant(slips=True))
    assert m.outcome.outcome == "failed"


def test_the_descent_stops_at_a_finger_force_above_1_n_not_before():
    p = Plant(present=False)
    m = OverheadGrasp(CFG, SURFACE, 0.12, 50.0)
    stop_force = None
    while m.outcome is None and p.t < 30:
        r = p.readings()
        before = m.phase
        sp = m.step(r)
        if before == "descend" and m.phase in ("relieve", "close"):
            stop_force = r.left_f[0] - 0.3
        p.apply(sp)
    assert stop_force is not None and 1.0 < stop_force < 3.0


def test_without_any_contact_the_descent_ends_at_its_lowest_point():
    p = Plant(present=False)
    m = OverheadGrasp(CFG.model_copy(update={"finger_contact_n": 1e6}), SURFACE, 0.12, 50.0)
    # the plant's surface is infinitely soft here: no reading changes
    while m.phase == "descend" and p.t < 30:
        r = p.readings()
        r.left_f[0] = r.right_f[0] = 0.3
        p.apply(m.step(r))
    assert m.contact == "bottom" and p.z == pytest.approx(SURFACE - CFG.descend_below_surface_m, abs=0.005)


def test_the_force_plate_contact_ends_the_descent():
    p = Plant(present=False)
    m = OverheadGrasp(CFG, SURFACE, 0.12, 50.0)
    m.step(p.readings(plate_fz=32.0))
    p.apply(m.step(p.readings(plate_fz=32.0)))
    m.step(p.readings(plate_fz=32.0 + CFG.forceplate_contact_n + 0.5))
    assert m.phase == "relieve" and m.contact == "forceplate"


def test_close_and_raise_repeats_while_pressed_below_8_n():
    """The fingers press on something (the surface) at a gap without 8 N: raise 1 cm and close
    again, at most max_raises times, then lift."""
    m = OverheadGrasp(CFG, SURFACE, 0.12, 50.0)
    z, t = SURFACE + 0.2, 0.0
    f = np.array([0.3, 0.0, 0.0])
    m.step(Readings(t, z, 0.12, 0.0, f, f, False, 32.0))
    z = SURFACE
    raises = 0
    while m.phase not in ("lift",) and t < 60:
        t += 0.02
        press = np.array([1.5 if m.phase == "descend" else 0.3, 3.0, 0.0])
        sp = m.step(Readings(t, z, 0.03, 0.0, press, press, False, 32.0))
        z = sp.tips_z_m
        if m.events[-1].step == "raise" and m.events[-1].t_s == pytest.approx(t):
            raises += 1
    assert raises == CFG.max_raises
    assert m.phase == "lift"


@pytest.mark.parametrize("rule, phase_after", [("squeeze", "close"), ("magnitude", "lift")])
def test_the_descents_axial_press_does_not_end_the_close(rule, phase_after):
    """Under load the descent overshoots its 1 N contact (a control tick of 0.1-0.46 s of robot
    time): the fingertips still press down 12 N on the phone's top or the floor as the close
    begins. Read across the fingers (``squeeze``, the default), that is not the close's 8 N: the
    fingers go on closing. Read whole (``magnitude``, literal), the close ends before the fingers
    move and the grasp lifts nothing (three demo/test runs on 2026-12-15)."""
    # one finger pressing: no recentre; no relief (the press is what this is about)
    cfg = CFG.model_copy(update={"close_stop_force": rule, "finger_on_top": "close", "relieve_press": False})
    m = OverheadGrasp(cfg, SURFACE, 0.12, 50.0)
    rest = np.array([0.3, 0.0, 0.0])
    m.step(Readings(0.0, SURFACE + 0.2, 0.12, 0.0, rest, rest, False, 32.0))
    press = np.array([0.3 + 12.0, 0.4, 0.0])     # axial (finger x): pressing down; little across
    m.step(Readings(0.02, SURFACE + 0.01, 0.12, 0.0, press, rest, False, 32.0))
    assert m.phase == "close" and m.contact == "finger"
    m.step(Readings(0.04, SURFACE + 0.008, 0.119, -0.05, press, rest, False, 32.0))
    assert m.phase == phase_after, m.events
    if rule == "squeeze":  # a squeeze across the fingers still ends it
        grip = np.array([0.3 + 12.0, 9.0, 0.0])
        m.step(Readings(0.06, SURFACE + 0.008, 0.05, 0.0, grip, rest, False, 32.0))
        assert m.phase == "lift"


class CupPlant:
    """A cup (outer radius 4 cm, 6 mm wall, 9.5 cm tall, hollow: the palm IR's beam down the middle
    meets only its 6 mm bottom) whose centre is ``offset`` from the grasp point along the closing
    axis (+ = toward the left finger). A finger's pad (inner face at +-aperture/2 from the fingertips'
    midpoint, 1 cm wide outward) standing on the rim feels it vertically; the fingers grip the cup
    only when both are outside it below the rim."""

    R, WALL, H, BOTTOM, PAD = 0.04, 0.006, 0.095, 0.006, 0.010

    def __init__(self, offset: float):
        self.c = offset
        self.z = SURFACE + CFG.start_above_surface_m
        self.ap, self.ap_v, self.t, self.shift = 0.12, 0.0, 0.0, 0.0
        self.held = self.around = False

    def _on(self, sgn: float) -> bool:
        """The finger on side ``sgn`` (+1 left) overlaps the rim from above."""
        lo, hi = sorted((self.shift + sgn * self.ap / 2, self.shift + sgn * (self.ap / 2 + self.PAD)))
        rims = [(self.c + self.R - self.WALL, self.c + self.R), (self.c - self.R, self.c - self.R + self.WALL)]
        return any(lo < b and a < hi for a, b in rims)

    def _straddles(self) -> bool:
        return self.shift - self.ap / 2 < self.c - self.R and self.shift + self.ap / 2 > self.c + self.R

    def readings(self):
        top = SURFACE + self.H
        fz = {s: (1000.0 * (top - self.z) if self.z < top and self._on(s) else 0.0) + 1000.0 * max(SURFACE - self.z, 0.0)
              for s in (1.0, -1.0)}
        grip = 10.0 if self.held else 0.0
        ir = abs(self.shift - self.c) < self.R and self.z < SURFACE + self.BOTTOM
        return Readings(self.t, self.z, self.ap, self.ap_v, np.array([0.3 + fz[1.0], grip, 0.0]),
                        np.array([0.3 + fz[-1.0], -grip, 0.0]), ir, 32.0)

    def apply(self, sp, dt=0.02):
        self.t += dt
        self.shift += (sp.shift_m - self.shift) * min(1.0, dt / 0.05)
        top = SURFACE + self.H
        # a finger that came down onto the rim cannot go lower
        z_min = top if (self.z >= top - 0.001 and (self._on(1.0) or self._on(-1.0))) else SURFACE
        self.z = max(z_min - 0.003, self.z + (sp.tips_z_m - self.z) * min(1.0, dt / 0.05))
        if self.ap > 0.11:  # open: are the fingers either side of the cup? (closing, they push it to the middle)
            self.around = self._straddles()
        lo = 2 * self.R if (self.around and self.z < top - 0.01) else 0.002
        tgt = max(sp.aperture_m, lo if not self.held else 2 * self.R)
        new = self.ap + np.clip(tgt - self.ap, -0.1 * dt, 0.1 * dt)
        self.ap_v, self.ap = (new - self.ap) / dt, new
        if self.around and self.ap <= 2 * self.R + 1e-4 and self.z < top - 0.01:
            self.held = True


def _run_cup(offset: float, rule: str):
    p = CupPlant(offset)
    m = OverheadGrasp(CFG.model_copy(update={"finger_on_top": rule}), SURFACE, 0.12, 50.0)
    while m.outcome is None and p.t < 40:
        p.apply(m.step(p.readings()))
    return m, p


@pytest.mark.parametrize("offset", [0.025, -0.025, 0.03])
def test_a_finger_on_a_cups_rim_recentres_toward_it_and_grasps(offset):
    """The grasp point 2.5-3 cm off a cup's centre: one finger lands on the rim with the palm IR dark
    (clickable trial 43, a cup on the kitchen counter). 001's close there pinches the rim's edge and
    lifts nothing; the recentre rises, moves 2 cm toward that finger and descends again, past the rim."""
    m, p = _run_cup(offset, "close")
    assert m.outcome.outcome == "failed" and m.contact == "finger" and not any(e.step == "recentre" for e in m.events)
    m, p = _run_cup(offset, "recentre")
    rec = [e for e in m.events if e.step == "recentre"]
    assert len(rec) == 1 and ("left" if offset > 0 else "right") in rec[0].text, m.events
    assert m.outcome.outcome == "succeeded", m.events
    assert m.outcome.shift_m == pytest.approx(np.sign(offset) * CFG.recentre_shift_m)
    assert p.held


def test_a_centred_cup_needs_no_recentre():
    m, p = _run_cup(0.0, "recentre")
    assert m.outcome.outcome == "succeeded" and not any(e.step == "recentre" for e in m.events)
    assert m.outcome.shift_m == 0.0


def test_both_fingers_on_top_close_as_001_and_recentres_are_capped():
    """Both fingers pressing on a top wider than the gripper: 001's close, no recentre. One finger
    on an edge that the shift does not clear: one recentre (max_recentres), then the close."""
    m = OverheadGrasp(CFG, SURFACE, 0.12, 50.0)
    rest, press = np.array([0.3, 0.0, 0.0]), np.array([2.3, 0.0, 0.0])
    m.step(Readings(0.0, SURFACE + 0.1, 0.12, 0.0, rest, rest, False, 32.0))
    m.step(Readings(0.02, SURFACE + 0.09, 0.12, 0.0, press, press, False, 32.0))
    assert m.phase == "relieve" and m.contact == "finger"

    m = OverheadGrasp(CFG, SURFACE, 0.12, 50.0)
    t, z = 0.0, SURFACE + 0.1
    m.step(Readings(t, z, 0.12, 0.0, rest, rest, False, 32.0))
    while m.phase != "close" and t < 20:
        t += 0.02
        sp = m.step(Readings(t, z, 0.12, 0.0, press if z <= SURFACE + 0.05 else rest, rest, False, 32.0))
        z = max(SURFACE + 0.05, sp.tips_z_m)
    assert [e.step for e in m.events].count("recentre") == CFG.max_recentres == 1
    assert m.phase == "close" and sp.shift_m == pytest.approx(CFG.recentre_shift_m)


@pytest.mark.parametrize("with_ir, phase", [(False, "relieve"), (True, "recentre")])
def test_one_finger_on_a_flat_objects_edge_after_the_palm_ir_recentres_only_when_asked(with_ir, phase):
    """A flat object nearly as wide as the aperture (the 10 cm towel in the 12 cm gripper), 1.5 cm
    off along the closing axis: the palm IR sees it, then the left finger lands on its edge before
    the follow ends the descent. The default (`recentre_with_palm_ir` off) closes there, as 001;
    with it, the recentre toward the left finger."""
    m = OverheadGrasp(CFG.model_copy(update={"recentre_with_palm_ir": with_ir}), SURFACE, 0.12, 50.0)
    rest, press = np.array([0.3, 0.0, 0.0]), np.array([1.8, 0.0, 0.0])
    m.step(Readings(0.0, SURFACE + 0.1, 0.12, 0.0, rest, rest, False, 32.0))
    m.step(Readings(0.02, SURFACE + 0.045, 0.12, 0.0, rest, rest, True, 32.0))   # the palm IR: the towel's top
    assert m.phase == "descend"
    m.step(Readings(0.04, SURFACE + 0.03, 0.12, 0.0, press, rest, True, 32.0))   # the left finger on its edge
    assert m.phase == phase, m.events
    if with_ir:
        assert "left finger alone with the palm IR lit" in m.events[-1].text, m.events[-1].text
    # a finger meeting the surface beside the object (the fingertips at the surface): no recentre
    m = OverheadGrasp(CFG.model_copy(update={"recentre_with_palm_ir": with_ir}), SURFACE, 0.12, 50.0)
    m.step(Readings(0.0, SURFACE + 0.1, 0.12, 0.0, rest, rest, False, 32.0))
    m.step(Readings(0.02, SURFACE + 0.03, 0.12, 0.0, rest, rest, True, 32.0))
    m.step(Readings(0.04, SURFACE + 0.004, 0.12, 0.0, press, rest, True, 32.0))
    assert m.phase == "relieve", m.events


@pytest.mark.parametrize("relieve", [True, False])
def test_the_descents_press_is_relieved_before_the_close(relieve):
    """The descent overshoots its 1 N contact into the surface (this plant lags 50 ms at 5 cm/s).
    With ``relieve_press`` (the default) the fingertips rise slowly until both read below 0.5 N
    and close there, within a few mm of the contact; without it (001 as written) the close starts
    on the press."""
    p = Plant(present=False)
    m = OverheadGrasp(CFG.model_copy(update={"relieve_press": relieve}), SURFACE, 0.12, 50.0)
    at_close = contact_z = None
    while m.outcome is None and p.t < 30:
        r = p.readings()
        before = m.phase
        p.apply(m.step(r))
        if before == "descend" and m.phase != "descend":
            contact_z = r.tips_z_m
        if m.phase == "close" and at_close is None:
            at_close = p.readings()
    steps = [e.step for e in m.events]
    assert ("relieve" in steps) == relieve, steps
    press = at_close.left_f[0] - 0.3
    if relieve:
        assert press < CFG.relieve_below_n and 0.0 <= at_close.tips_z_m - contact_z < CFG.relieve_max_m, (press, m.events)
        assert "relieved" in next(e for e in m.events if e.step == "close").text
    else:
        assert press > CFG.finger_contact_n, press


def test_a_press_that_does_not_ease_closes_after_the_reliefs_rise():
    """A vertical force that stays (the finger on the object, not the surface): the relief rises
    `relieve_max_m`, then closes there and says so."""
    m = OverheadGrasp(CFG, SURFACE, 0.12, 50.0)
    rest, press = np.array([0.3, 0.0, 0.0]), np.array([2.3, 0.0, 0.0])
    m.step(Readings(0.0, SURFACE + 0.1, 0.12, 0.0, rest, rest, False, 32.0))
    m.step(Readings(0.02, SURFACE + 0.03, 0.12, 0.0, press, press, True, 32.0))
    assert m.phase == "relieve"
    t, z = 0.02, SURFACE + 0.03
    while m.phase == "relieve" and t < 5.0:
        t += 0.02
        z = m.step(Readings(t, z, 0.12, 0.0, press, press, True, 32.0)).tips_z_m
    assert m.phase == "close" and "still" in m.events[-1].text, m.events
    assert z - (SURFACE + 0.03) == pytest.approx(CFG.relieve_max_m, abs=0.0005)
