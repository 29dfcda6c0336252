"""The collision monitor (001 sec 4.6.3): a finger force jump > 2.5 N that is not expected stops
the arm; the force plate against the nearest collision-free configuration's wrench, > 4 N or
> 2 Nm; expected contacts pass; the table round-trips through its file."""

from __future__ import annotations

import numpy as np
import pytest

from services.manipulation.config import MonitorConfig

from services.manipulation.monitor import (
    FINGER_SIGNALS, CalibrationRecorder, CollisionMonitor, FingerJumpMonitor, ForcePlateMonitor, ForcePlateTable,
    workspace_grid,
)

RNG = np.random.default_rng(3)


def _f(x):
    return np.array([x, 0.0, 0.0])


def test_finger_jump_above_2_5_n_is_a_collision_and_below_is_not():
    m = FingerJumpMonitor(2.5, window=3)
    for _ in range(5):
        assert m.update(_f(0.3), _f(0.3)) is None
    for _ in range(5):
        assert m.update(_f(2.6), _f(0.3)) is None        # +2.3 N: below the threshold
    hit = None
    for _ in range(3):
        hit = hit or m.update(_f(2.9), _f(0.3))          # +2.6 N
    assert hit is not None and hit.kind == "finger_force_jump" and hit.value > 2.5 and "left" in hit.reason


def test_an_expected_contact_is_not_a_collision_and_rebases():
    m = FingerJumpMonitor(2.5, window=3)
    for _ in range(4):
        m.update(_f(0.3), _f(0.3))
    for _ in range(5):
        assert m.update(_f(10.0), _f(10.0), expect_contact=True) is None    # closing on an object
    for _ in range(5):
        assert m.update(_f(10.2), _f(9.9)) is None                          # holding steadily
    hit = None
    for _ in range(3):
        hit = hit or m.update(_f(10.0), _f(14.0))                           # something hit the held object
    assert hit is not None and "right" in hit.reason


def test_one_noisy_sample_is_not_a_collision():
    m = FingerJumpMonitor(2.5, window=3)
    for _ in range(4):
        m.update(_f(0.3), _f(0.3))
    assert m.update(_f(5.0), _f(0.3)) is None        # the median of 3 ignores one spike
    assert m.update(_f(0.3), _f(0.3)) is None


def _table():
    # a synthetic calibration: torque about y grows with the shoulder angle (the arm's moment)
    q = np.array([[a, s, -2.0, 0.5, 0.0] for a in np.linspace(-0.8, 0.8, 9) for s in np.linspace(0.6, 1.5, 10)])
    w = np.zeros((len(q), 6))
    w[:, 2] = 32.0
    w[:, 4] = -3.0 * np.cos(q[:, 1])
    return ForcePlateTable(q, w, {"what": "test"})


def test_the_plate_follows_the_table_across_configurations():
    t = _table()
    m = ForcePlateMonitor(t, 4.0, 2.0, tare=False, window=1)
    for a, s in [(-0.8, 0.6), (0.1, 1.0), (0.8, 1.5)]:
        q = np.array([a, s, -2.0, 0.5, 1.0])          # the wrist roll is not in the key
        w = np.array([0.0, 0.0, 32.0, 0.0, -3.0 * np.cos(s), 0.0]) + RNG.normal(0, 0.05, 6)
        assert m.update(q, w) is None
    q = np.array([0.1, 1.0, -2.0, 0.5, 0.0])
    w = np.array([4.5, 0.0, 32.0, 0.0, -3.0 * np.cos(1.0), 0.0])
    hit = m.update(q, w)
    assert hit is not None and hit.kind == "forceplate_force" and hit.value == pytest.approx(4.5, abs=0.1)
    w = np.array([0.0, 0.0, 32.0, 0.0, -3.0 * np.cos(1.0) - 2.2, 0.0])
    hit = ForcePlateMonitor(t, 4.0, 2.0, tare=False, window=1).update(q, w)
    assert hit is not None and hit.kind == "forceplate_torque"


def test_tare_takes_a_held_objects_weight_at_the_motions_start():
    t = _table()
    q = np.array([0.0, 1.0, -2.0, 0.5, 0.0])
    held = np.array([0.0, 0.0, 32.0 + 5.0, 0.0, -3.0 * np.cos(1.0) - 1.5, 0.0])  # +5 N, +1.5 Nm: a 0.5 kg object
    assert ForcePlateMonitor(t, 4.0, 2.0, tare=False, window=1).update(q, held) is not None
    m = ForcePlateMonitor(t, 4.0, 2.0, tare=True, window=1)
    assert m.update(q, held) is None and m.update(q, held) is None
    assert m.update(q, held + np.array([0, 0, 4.5, 0, 0, 0])) is not None


def test_the_combined_monitor_without_a_table_watches_the_fingers():
    m = CollisionMonitor(FingerJumpMonitor(2.5, 1), None)
    assert m.on_plate(np.zeros(5), np.full(6, 99.0)) is None
    m.on_fingers(_f(0.3), _f(0.3))
    assert m.on_fingers(_f(3.0), _f(0.3)) is not None


def test_the_table_round_trips(tmp_path):
    import gzip
    import json

    t = _table()
    for name in ("table.json", "table.json.gz"):   # the committed table is gzip-compressed
        p = tmp_path / name
        t.save(p)
        u = ForcePlateTable.load(p)
        assert len(u) == len(t) and u.meta == {"what": "test"}
        q = np.array([0.3, 1.2, -2.0, 0.5, 0.0])
        np.testing.assert_allclose(u.lookup(q)[0], t.lookup(q)[0], atol=1e-4)
    assert json.loads(gzip.decompress((tmp_path / "table.json.gz").read_bytes())) == json.loads((tmp_path / "table.json").read_text())
    with pytest.raises(ValueError):
        ForcePlateTable(np.zeros((0, 5)), np.zeros((0, 6)))


def test_the_calibration_grid_covers_the_workspace():
    g = workspace_grid(0.10, 0.35, 45.0, 6, 7)
    assert len(g) == 42
    rs, As = zip(*g)
    assert min(rs) == 0.10 and max(rs) == 0.35 and min(As) == pytest.approx(-np.pi / 4) and max(As) == pytest.approx(np.pi / 4)


class _Tick:
    def __init__(self, t_s, q, plate):
        self.t_s, self.q_rad, self.plate = t_s, np.asarray(q, float), np.asarray(plate, float)


def _calm(fz=32.0):
    return np.array([0.0, 0.0, fz, 0.0, -3.0, 0.0])


def test_the_calibration_records_the_median_of_a_full_window_once_a_joint_moved():
    rec = CalibrationRecorder(late_s=0.05, window=5, step_rad=0.005)
    for k in range(4):                                  # the window not yet full: nothing stored
        rec(_Tick(0.02 * k, [0.001 * k, 1, -2, 0.5, 0], _calm()))
    assert rec.qs == []
    spike = _calm() + [6.0, 0, 0, 0, 0, 0]
    rec(_Tick(0.08, [0.004, 1, -2, 0.5, 0], spike))     # one spike in five: the median drops it
    assert len(rec.qs) == 1 and rec.ws[0][0] == pytest.approx(0.0)
    rec(_Tick(0.10, [0.006, 1, -2, 0.5, 0], _calm()))   # moved 0.002 rad: not a new configuration
    rec(_Tick(0.12, [0.010, 1, -2, 0.5, 0], _calm()))   # 0.006 rad: stored
    assert len(rec.qs) == 2


def test_the_calibration_drops_the_wrenches_around_a_late_control_tick():
    """A tick longer than late_s (the controller was late: the set-point's speed steps, or it runs
    out and the servos stop and start) jolts the plate, and that is not the motion's wrench.
    Without the rule, the jolt went into the table."""
    rec = CalibrationRecorder(late_s=0.05, window=3, step_rad=0.005)
    t, a = 0.0, 0.0
    for _ in range(5):
        t, a = t + 0.02, a + 0.01
        rec(_Tick(t, [a, 1, -2, 0.5, 0], _calm()))
    n = len(rec.qs)
    jolt = _calm() + [3.0, 0, 2.5, 0, 0, 0]
    t, a = t + 0.30, a + 0.10                           # a 0.3 s tick (robot time): the set-point ran out
    rec(_Tick(t, [a, 1, -2, 0.5, 0], jolt))
    t, a = t + 0.02, a + 0.01                            # ... and rings one more tick
    rec(_Tick(t, [a, 1, -2, 0.5, 0], jolt))
    assert len(rec.qs) == n and rec.late_ticks == 1
    for _ in range(3):
        t, a = t + 0.02, a + 0.01
        rec(_Tick(t, [a, 1, -2, 0.5, 0], _calm()))
    assert len(rec.qs) > n and all(abs(w[0]) < 1e-9 for w in rec.ws)
    rec.restart()                                        # a pause between motions is not a late tick
    rec(_Tick(t + 5.0, [a + 0.02, 1, -2, 0.5, 0], _calm()))
    assert rec.late_ticks == 1


def test_the_median_of_k_neighbours_outvotes_a_calibration_sample_taken_in_a_transient():
    """A calibration sample recorded while the arm started or stopped (2-3 N on the sim's plate)
    is the nearest entry where an action later starts from rest: with the paper's single nearest
    neighbour the steady motion past it deviates by > 4 N; the median of the 7 nearest does not."""
    t = _table()
    q = np.array([0.1, 1.0, -2.0, 0.5, 0.0])
    q_rec = np.array([[0.1, 1.0, -2.0, 0.5]])
    w_rec = np.array([[-2.5, 0.0, 34.5, 0.0, -3.0 * np.cos(1.0), 0.0]])   # the transient sample, right there
    noisy = ForcePlateTable(np.vstack([t.q, q_rec]), np.vstack([t.w, w_rec]))
    w = np.array([1.2, 0.0, 32.0 - 2.0, 0.0, -3.0 * np.cos(1.0), 0.0])    # the live motion's own 2.3 N
    assert ForcePlateMonitor(noisy, 4.0, 2.0, tare=False, window=1).update(q, w) is not None
    assert ForcePlateMonitor(noisy, 4.0, 2.0, tare=False, window=1, neighbours=7).update(q, w) is None
    # the service's default (session 19: 15, not the paper's 1) outvotes it too
    k = MonitorConfig().neighbours
    assert k > 1 and ForcePlateMonitor(noisy, 4.0, 2.0, tare=False, window=1, neighbours=k).update(q, w) is None
    hit = ForcePlateMonitor(noisy, 4.0, 2.0, tare=False, window=1, neighbours=7).update(q, w + [4.5, 0, 0, 0, 0, 0])
    assert hit is not None and hit.kind == "forceplate_force"        # a real push still stops the arm
    ref, d = noisy.lookup(q, 7)
    assert d == pytest.approx(0.0) and ref[0] == pytest.approx(0.0)


def _y(x):
    return np.array([0.0, x, 0.0])


def test_net_when_holding_ignores_a_squeeze_change_and_still_sees_a_push():
    """A held soft object: the squeeze (+y on the left sensor, -y on the right: the frames are the
    hand's) varies by 4 N as the arm moves — 001's magnitude test calls it a collision, the net
    force's does not; a push on the held object (3 N along x on one finger) is one for both."""
    squeeze = [(_y(10.0), _y(-10.0))] * 4 + [(_y(14.0), _y(-14.0))] * 4
    for signal, expect_hit in (("magnitude", True), ("net_when_holding", False)):
        m = FingerJumpMonitor(2.5, window=3, signal=signal, holding_n=1.5)
        hits = [m.update(lf, rf) for lf, rf in squeeze]
        assert any(hits) == expect_hit, signal
        if signal == "net_when_holding":
            assert m.holding
    # a 3 N push on the held object: across the squeeze (x) only the net force sees it (the left
    # finger's magnitude changes by 0.44 N), along it (y, on the right finger) both do
    for push, seen_by in ((( _f(3.0), 0), ("net_when_holding",)), ((_y(-3.0), 1), FINGER_SIGNALS)):
        for signal in FINGER_SIGNALS:
            m = FingerJumpMonitor(2.5, window=3, signal=signal, holding_n=1.5)
            for _ in range(4):
                assert m.update(_y(10.0), _y(-10.0)) is None
            hit = None
            f, side = push
            for _ in range(3):
                lf, rf = _y(10.0) + (f if side == 0 else 0), _y(-10.0) + (f if side == 1 else 0)
                hit = hit or m.update(lf, rf)
            assert (hit is not None) == (signal in seen_by), (signal, push)


def test_net_when_holding_is_001s_test_with_an_empty_gripper():
    m = FingerJumpMonitor(2.5, window=3, signal="net_when_holding", holding_n=1.5)
    for _ in range(4):
        assert m.update(_f(0.3), _f(0.3)) is None
    assert not m.holding
    hit = None
    for _ in range(3):
        hit = hit or m.update(_f(0.3), _f(-2.9))  # the right finger's force changes by 2.6 N (net by 3.2)
    assert hit is not None and "right" in hit.reason
    with pytest.raises(ValueError):
        FingerJumpMonitor(2.5, signal="sum")


def test_the_place_tour_visits_every_point_the_asked_times_never_twice_in_a_row_and_is_seeded():
    from services.manipulation.monitor import place_tour

    for n, visits, seed in ((42, 3, 0), (5, 4, 1), (2, 3, 7)):
        tour = place_tour(n, visits, seed)
        assert sorted(tour) == sorted(list(range(n)) * visits)
        assert all(a != b for a, b in zip(tour, tour[1:]))
        assert tour == place_tour(n, visits, seed)
    assert place_tour(42, 3, 0) != place_tour(42, 3, 1)
    assert place_tour(1, 3) == [] and place_tour(42, 0) == []


def test_the_midpoints_lie_between_the_grid_points_and_halve_the_gap_to_a_random_vertical_line():
    """`workspace_midpoints`: none on the grid, all inside it, and (offline, from the kinematics)
    the grid's vertical lines plus theirs leave random vertical lines much closer to a recorded
    configuration than the grid's alone (the force plate's nearest neighbour, 001 sec 4.6.3)."""
    import math

    from scipy.spatial import cKDTree

    from services.common.robot import RobotDescription
    from services.manipulation.kinematics import OutsideWorkspace, solve_overhead
    from services.manipulation.monitor import TABLE_JOINTS, workspace_midpoints

    grid, mid = workspace_grid(0.10, 0.35, 45.0, 6, 7), workspace_midpoints(0.10, 0.35, 45.0, 6, 7)
    assert len(mid) == 6 * 6 + 5 * 7 + 5 * 6
    assert len(set(mid)) == len(mid)
    for r, a in mid:
        assert 0.10 < r < 0.35 or r in (0.10, 0.35)
        assert -math.pi / 4 < a < math.pi / 4 or abs(a) == pytest.approx(math.pi / 4)
        assert min(math.hypot(r - gr, a - ga) for gr, ga in grid) > 0.02
    from services.manipulation.config import ManipulationConfig

    cfg = ManipulationConfig()
    rd, carriage = RobotDescription.default(), 0.499
    surface = carriage - cfg.workspace.laser_above_surface_m
    bottom, top = surface - cfg.grasp.descend_below_surface_m, surface + cfg.grasp.start_above_surface_m
    ab = rd.arm_base_in_base(carriage)[:3, 3]

    def line(r, a, yaw, n):
        xy = (ab[0] + r * math.cos(a), ab[1] + r * math.sin(a))
        out = []
        for z in np.linspace(bottom, top, n):
            try:
                out.append(solve_overhead(xy, z, yaw, carriage, rd).q_rad[:TABLE_JOINTS])
            except OutsideWorkspace:
                pass
        return out

    rec_grid = [q for r, a in grid for q in line(r, a, (a + math.pi / 2) % math.pi, 12)]
    rec_mid = [q for r, a in mid for q in line(r, a, (a + math.pi / 2) % math.pi, 12)]
    rng = np.random.default_rng(0)
    probe = [q for _ in range(60) for q in line(rng.uniform(0.10, 0.35), math.radians(rng.uniform(-45, 45)),
                                               rng.uniform(0, math.pi), 4)]
    assert len(probe) > 150
    d_grid = cKDTree(rec_grid).query(probe)[0]
    d_both = cKDTree(rec_grid + rec_mid).query(probe)[0]
    assert np.percentile(d_both, 90) < 0.7 * np.percentile(d_grid, 90)
    assert np.median(d_both) < 0.7 * np.median(d_grid)
