"""Collision detection with the force sensors (001 sec 4.6.3), pure numpy and scipy.

- **Fingers**: a change of a finger force's magnitude above 2.5 N that is not an expected contact
  is a collision (`FingerJumpMonitor`: the change since the motion's reference, the reference
  re-taken whenever a behaviour says a contact is expected).
- **Force plate**: the plate's wrench depends on the arm's configuration and motion, so it is
  compared with a data-driven model: a nearest-neighbour table of collision-free wrenches over
  arm configurations, recorded by a calibration run (`ForcePlateTable`, written by
  ``elle manip calibrate``). A force deviation above 4 N or a torque deviation above 2 Nm is a
  collision (`ForcePlateMonitor`). Optionally (``tare``, not in the papers) the deviation of the
  arm at rest before the motion (`ArmSession.tare_at_rest`) is subtracted, so a held object's
  weight is not a collision.

`CollisionMonitor` combines both; every sample goes through `update` and returns None or a
`Collision` with the check, the value and the threshold.
"""

from __future__ import annotations

import gzip
import json
import math
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

TABLE_JOINTS = 4
"""The table is keyed on the first four joints: the wrist roll (the fingers' yaw) is ignored, as
001 sec 4.6.3 ignores the gripper's orientation."""


@dataclass(frozen=True)
class Collision:
    kind: str  # finger_force_jump | forceplate_force | forceplate_torque
    value: float
    threshold: float
    reason: str


FINGER_SIGNALS = ("magnitude", "net_when_holding")


class FingerJumpMonitor:
    """001 sec 4.6.3: |f| changing by more than ``jump_n`` since the reference = a collision.

    ``signal="magnitude"`` is 001's: each finger's force magnitude. ``"net_when_holding"`` (not in
    the papers): when the reference shows both fingers squeezing (each >= ``holding_n``, 001 sec
    4.4.1's 1.5 N: something is held), the change of the *net* finger force (the vector sum of the
    two sensors; their frames are parallel, both the hand's) is compared instead. The squeeze on
    the held object is internal to fingers + object and cancels in the sum, a contact with the
    world does not: a soft object's squeeze varying by 3-5 N as the arm moves (the towel and the
    slipper, session 12's bench) is no collision, a push on the object or a finger still is. With
    an empty gripper both signals are the same test."""

    def __init__(self, jump_n: float, window: int = 3, signal: str = "magnitude", holding_n: float = 1.5):
        if signal not in FINGER_SIGNALS:
            raise ValueError(f"finger signal {signal!r}: one of {FINGER_SIGNALS}")
        self.jump_n = jump_n
        self.window = window
        self.signal = signal
        self.holding_n = holding_n
        self._hist: deque[np.ndarray] = deque(maxlen=window)
        self.reference: np.ndarray | None = None
        self.holding = False  # the reference was taken with both fingers squeezing (net_when_holding)

    def rebase(self) -> None:
        """An expected contact ended (or a motion starts): the next samples are the reference."""
        self.reference = None
        self.holding = False
        self._hist.clear()

    def update(self, left_f: np.ndarray, right_f: np.ndarray, expect_contact: bool = False) -> Collision | None:
        lf, rf = np.asarray(left_f, float)[:3], np.asarray(right_f, float)[:3]
        # one row per sample: [|left|, |right|, net x, net y, net z]
        self._hist.append(np.concatenate([[np.linalg.norm(lf), np.linalg.norm(rf)], lf + rf]))
        m = np.median(np.array(self._hist), axis=0)
        if expect_contact or self.reference is None:
            if len(self._hist) >= self.window or expect_contact:
                self.reference = m
                self.holding = self.signal == "net_when_holding" and bool(np.all(m[:2] >= self.holding_n))
            return None
        if self.holding:
            d_net = float(np.linalg.norm(m[2:] - self.reference[2:]))
            if d_net > self.jump_n:
                return Collision("finger_force_jump", d_net, self.jump_n,
                                 f"the net force on the fingers holding the object changed by {d_net:.2f} N "
                                 f"(> {self.jump_n:.1f} N) in a motion that expected no contact (001 sec 4.6.3's "
                                 f"threshold on the two sensors' sum: the squeeze cancels in it)")
            return None
        d = np.abs(m[:2] - self.reference[:2])
        i = int(np.argmax(d))
        if d[i] > self.jump_n:
            side = ("left", "right")[i]
            return Collision("finger_force_jump", float(d[i]), self.jump_n,
                             f"the {side} finger's force changed by {d[i]:.2f} N (> {self.jump_n:.1f} N) in a motion "
                             f"that expected no contact (001 sec 4.6.3)")
        return None


class ForcePlateTable:
    """Collision-free force-plate wrenches over arm configurations; nearest-neighbour lookup."""

    def __init__(self, q_rad: np.ndarray, wrench: np.ndarray, meta: dict | None = None):
        q = np.asarray(q_rad, float).reshape(-1, np.asarray(q_rad).shape[-1])[:, :TABLE_JOINTS]
        w = np.asarray(wrench, float).reshape(-1, 6)
        if len(q) == 0 or len(q) != len(w):
            raise ValueError(f"a force-plate table needs as many configurations as wrenches ({len(q)} vs {len(w)}), > 0")
        self.q, self.w = q, w
        self.meta = dict(meta or {})
        self._tree = cKDTree(q)

    def __len__(self) -> int:
        return len(self.q)

    def lookup(self, q_rad, k: int = 1) -> tuple[np.ndarray, float]:
        """(the wrench of the nearest recorded configuration, its distance in rad); with ``k`` > 1
        the per-component median of the k nearest (not in the paper), the nearest's distance."""
        q = np.asarray(q_rad, float)[:TABLE_JOINTS]
        if k <= 1:
            d, i = self._tree.query(q)
            return self.w[int(i)], float(d)
        d, i = self._tree.query(q, k=min(int(k), len(self.q)))
        return np.median(self.w[np.atleast_1d(i)], axis=0), float(np.min(d))

    def save(self, path: str | Path) -> None:
        """JSON; gzip-compressed when the name ends in ``.gz`` (the committed table)."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps({"meta": self.meta, "joints": TABLE_JOINTS, "q_rad": np.round(self.q, 5).tolist(),
                           "wrench": np.round(self.w, 4).tolist()})
        if p.name.endswith(".gz"):
            p.write_bytes(gzip.compress(text.encode(), mtime=0))
        else:
            p.write_text(text)

    @classmethod
    def load(cls, path: str | Path) -> "ForcePlateTable":
        p = Path(path)
        d = json.loads(gzip.decompress(p.read_bytes()) if p.name.endswith(".gz") else p.read_text())
        return cls(np.asarray(d["q_rad"], float), np.asarray(d["wrench"], float), d.get("meta"))


class ForcePlateMonitor:
    """001 sec 4.6.3: |F - F_nn| > 4 N or |T - T_nn| > 2 Nm = a collision."""

    def __init__(self, table: ForcePlateTable, force_n: float, torque_nm: float, tare: bool = True, window: int = 3,
                 neighbours: int = 1):
        self.table, self.force_n, self.torque_nm, self.tare = table, force_n, torque_nm, tare
        self.neighbours = neighbours
        self.window = window
        self._hist: deque[np.ndarray] = deque(maxlen=window)
        self.offset: np.ndarray | None = None
        self.peak_force_n = 0.0
        self.peak_torque_nm = 0.0
        self.last_nn_rad = 0.0
        self.last = np.zeros(6)
        self.trace: deque[tuple[float, np.ndarray]] = deque(maxlen=40)  # (stamp_s, raw deviation): a collision's log

    def rebase(self) -> None:
        self.offset = None
        self._hist.clear()
        self.trace.clear()

    def window_spread_n(self) -> float:
        """The largest range (N) of a force component over the smoothing window's deviations: ~0.2 N
        at rest with the sensor's noise, several N while a stop still rings."""
        if not self._hist:
            return math.inf
        return float(np.max(np.ptp(np.array(self._hist)[:, :3], axis=0)))

    def deviation(self, q_rad, wrench) -> np.ndarray:
        ref, self.last_nn_rad = self.table.lookup(q_rad, self.neighbours)
        return np.asarray(wrench, float)[:6] - ref

    def update(self, q_rad, wrench, expect_contact: bool = False, stamp_s: float = 0.0) -> Collision | None:
        dev = self.deviation(q_rad, wrench)
        self._hist.append(dev)
        self.trace.append((float(stamp_s), dev))
        d = np.median(np.array(self._hist), axis=0)
        if self.offset is None:
            if not self.tare:
                self.offset = np.zeros(6)
            elif len(self._hist) >= self.window:
                self.offset = d.copy()
            else:
                return None
        d = d - self.offset
        f, t = float(np.linalg.norm(d[:3])), float(np.linalg.norm(d[3:]))
        self.peak_force_n, self.peak_torque_nm = max(self.peak_force_n, f), max(self.peak_torque_nm, t)
        if expect_contact:
            return None
        self.last = d
        if f > self.force_n:
            return Collision("forceplate_force", f, self.force_n,
                             f"the force plate deviates by {f:.2f} N from the collision-free model (> {self.force_n:.1f} N, "
                             f"001 sec 4.6.3; nearest configuration {self.last_nn_rad:.3f} rad away)")
        if t > self.torque_nm:
            return Collision("forceplate_torque", t, self.torque_nm,
                             f"the force plate's torque deviates by {t:.2f} Nm from the collision-free model "
                             f"(> {self.torque_nm:.1f} Nm, 001 sec 4.6.3; nearest configuration {self.last_nn_rad:.3f} rad away)")
        return None


class CollisionMonitor:
    """Both checks of 001 sec 4.6.3. ``plate`` may be None (no calibration table): then only the
    fingers are watched, and the service says so (degraded)."""

    def __init__(self, fingers: FingerJumpMonitor, plate: ForcePlateMonitor | None):
        self.fingers, self.plate = fingers, plate
        self.expect_contact = False

    def rebase(self) -> None:
        self.fingers.rebase()
        if self.plate is not None:
            self.plate.rebase()

    def on_fingers(self, left_f, right_f) -> Collision | None:
        return self.fingers.update(left_f, right_f, self.expect_contact)

    def on_plate(self, q_rad, wrench, stamp_s: float = 0.0) -> Collision | None:
        if self.plate is None:
            return None
        return self.plate.update(q_rad, wrench, self.expect_contact, stamp_s)


class CalibrationRecorder:
    """(q, wrench) pairs of the calibration: per control tick, the median of the last ``window``
    ticks' plate samples, stored when a joint (of the table's four) moved ``step_rad``; a tick
    longer than ``late_s`` (robot time) restarts the window and is counted, not recorded."""

    def __init__(self, late_s: float, window: int = 5, step_rad: float = 0.005):
        self.late_s, self.window, self.step_rad = late_s, window, step_rad
        self.qs: list[np.ndarray] = []
        self.ws: list[np.ndarray] = []
        self.recent: list[np.ndarray] = []
        self.last_t: float | None = None
        self.late_ticks = 0
        self.ticks = 0

    def restart(self) -> None:
        """A pause between motions (the window must not span it)."""
        self.recent.clear()
        self.last_t = None

    def __call__(self, s) -> None:
        """One control tick's snapshot (``t_s`` robot time, ``q_rad``, ``plate`` wrench)."""
        self.ticks += 1
        late = self.last_t is not None and s.t_s - self.last_t > self.late_s
        self.last_t = s.t_s
        if late:
            self.late_ticks += 1
            self.recent.clear()
            return
        self.recent.append(np.asarray(s.plate, float).copy())
        del self.recent[:-self.window]  # the median of the last 5: the sensor's noise out
        if len(self.recent) < self.window:
            return
        if self.qs and np.max(np.abs(self.qs[-1][:4] - s.q_rad[:4])) < self.step_rad:
            return
        self.qs.append(np.asarray(s.q_rad, float).copy())
        self.ws.append(np.median(np.array(self.recent), axis=0))


def workspace_grid(radius_min_m: float, radius_max_m: float, half_angle_deg: float, n_r: int, n_a: int) -> list[tuple[float, float]]:
    """(radius, bearing_rad) points covering the overhead workspace, for the calibration run."""
    rs, As = _grid_axes(radius_min_m, radius_max_m, half_angle_deg, n_r, n_a)
    return [(float(r), float(a)) for r in rs for a in As]


def _grid_axes(radius_min_m: float, radius_max_m: float, half_angle_deg: float, n_r: int,
               n_a: int) -> tuple[np.ndarray, np.ndarray]:
    """The calibration grid's radii (m) and bearings (rad), evenly spaced over the workspace."""
    return (np.linspace(radius_min_m, radius_max_m, n_r),
            np.linspace(-math.radians(half_angle_deg), math.radians(half_angle_deg), n_a))


def workspace_midpoints(radius_min_m: float, radius_max_m: float, half_angle_deg: float, n_r: int,
                        n_a: int) -> list[tuple[float, float]]:
    """The points between `workspace_grid`'s (not in the papers: a denser calibration where the
    grid's lines leave gaps): its radii x the bearings half way between its bearings, the radii
    half way x its bearings, and both half way -- (n_r (n_a - 1) + (n_r - 1) n_a + (n_r - 1)(n_a - 1))
    (radius, bearing_rad) points, 101 for 6 x 7. With the grid's own lines they halve the distance
    from a random vertical line's configurations to the nearest recorded one (0.109 -> 0.058 rad
    p50, 0.176 -> 0.090 p90 over 300 random workspace points, offline from the kinematics)."""
    rs, As = _grid_axes(radius_min_m, radius_max_m, half_angle_deg, n_r, n_a)
    rm, am = (rs[:-1] + rs[1:]) / 2, (As[:-1] + As[1:]) / 2
    pts = [(r, a) for r in rs for a in am] + [(r, a) for r in rm for a in As] + [(r, a) for r in rm for a in am]
    return [(float(r), float(a)) for r, a in pts]


def place_tour(n_points: int, visits: int, seed: int = 0) -> list[int]:
    """The calibration's tour through the grid's top poses (not in the papers' words: their
    "collision-free overhead grasps" are followed by a place elsewhere in the workspace, whose
    approach is a joint move from the top above one point to the top above another): a seeded
    order of grid indices visiting each point ``visits`` times, no point twice in a row, so the
    joint moves between tops cover the space between the recorded vertical lines."""
    if n_points < 2 or visits < 1:
        return []
    rng = np.random.default_rng(seed)
    seq: list[int] = []
    for _ in range(visits):
        order = [int(i) for i in rng.permutation(n_points)]
        if seq and order[0] == seq[-1]:
            order[0], order[-1] = order[-1], order[0]
        seq += order
    return seq
