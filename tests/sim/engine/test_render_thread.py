"""Renders off the physics thread (issue 14 item 5): `RenderThread` renders a frame from the state
copied at the step it was due, in a thread with its own GL contexts, while the world steps on.

The frame must be the world *as it was copied*: the same pixels, pose and stamp as a render on
the world's own thread at that step (the laser spot, a mocap body, included), not the world at
the time the thread gets to it."""

import threading

import numpy as np

from services.sim.render import RenderThread
from services.sim.world import SimWorld


def _green(rgb) -> int:
    """Pixels of the laser spot (test_cameras' rule)."""
    r, g, b = (rgb[..., i].astype(int) for i in range(3))
    return int(((g > 170) & (g - r > 60) & (g - b > 60)).sum())


def test_frames_show_the_copied_step_while_the_world_moves_on():
    w = SimWorld("phone_on_table")
    rt = RenderThread(w.rd, w.cfg.cameras)
    try:
        assert rt.prepare(w.m, w.scenario.seed).result(timeout=120) >= 1
        w.set_laser_pointer(True, (1.0, 0.35, 0.0))   # the green spot: a mocap body on the floor
        w.step(1)
        t_copy = w.time_s
        expected = {c: w.render(c, noise=False) for c in ("omni", "hand")}
        state = w.render_state(["omni", "hand"])
        fut = rt.submit(state, ["omni", "hand"], noise=False, then=lambda fr: (threading.current_thread().name, fr))
        # the world moves on while the thread renders: the base turns, the pointer goes off
        w.set_laser_pointer(False)
        for _ in range(50):
            w.set_base_cmd(0.0, 0.8)
            w.step(10)
        thread_name, frames = fut.result(timeout=120)
        assert thread_name == "sim-render"                          # not the caller's thread
        assert w.time_s > t_copy + 0.5
        for f in frames:
            e = expected[f.name]
            assert f.stamp_s == t_copy, "a frame is stamped with the step it shows"
            np.testing.assert_allclose(f.T_camera_in_base, e.T_camera_in_base, atol=1e-9)
            diff = np.abs(f.rgb.astype(int) - e.rgb.astype(int))
            assert diff.mean() < 0.5 and np.percentile(diff, 99.9) <= 8, f"{f.name}: not the copied step's image"
        omni = next(f for f in frames if f.name == "omni")
        assert _green(expected["omni"].rgb) >= 2 and abs(_green(omni.rgb) - _green(expected["omni"].rgb)) <= 1, "the spot"
        # and the moved world looks different (so the comparison above could fail)
        now = rt.submit(w.render_state(["omni"]), ["omni"], noise=False).result(timeout=60)[0]
        assert np.abs(now.rgb.astype(int) - expected["omni"].rgb.astype(int)).mean() > 2.0
        # a bad camera name is the caller's error, and the thread survives one failed job
        bad = rt.submit(state, ["no_such_camera"], noise=False)
        assert isinstance(bad.exception(timeout=60), (KeyError, ValueError))
        assert rt.submit(state, ["omni"], noise=False).result(timeout=60)[0].stamp_s == t_copy
    finally:
        rt.close()
        w.close()
    assert not rt.alive
