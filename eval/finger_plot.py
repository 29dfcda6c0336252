"""Finger forces over time, as a figure (the lead's demo ends with the phone in the gripper and
shows this): a recorded list of samples in, a PNG out. matplotlib is the ``tools`` extra.

    from eval.finger_plot import record_fingers, plot_finger_forces
    samples = []                                 # filled by a subscription to hw/fingers/wrench:
    sub = record_fingers(bus, samples)           #   (t_s, left (fx, fy, fz), right (fx, fy, fz))
    ...                                          # the grasp runs
    plot_finger_forces(samples, "runs/finger_forces.png", events=[(t, "close"), (t2, "lift")])

    python -m eval.finger_plot trace.json out.png      # a JSON list of [t, [lx, ly, lz], [rx, ry, rz]]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

DETECT_N = 1.5      # 001 sec 4.4.1: both fingers below this = nothing held
STOP_N = 8.0        # 001 sec 4.4.1: closing stops when a finger feels more than this


def record_fingers(bus, samples: list):
    """Subscribe to ``hw/fingers/wrench`` and append (t_s, left_f, right_f) to ``samples``."""
    from schemas.hw import FingerWrenches
    from services.common.bus import Fifo

    def on(msg: FingerWrenches) -> None:
        samples.append((float(msg.header.stamp_s), tuple(msg.left.force_n), tuple(msg.right.force_n)))

    return bus.subscribe(bus.keys.fingers_wrench, FingerWrenches, Fifo(100_000), on)


def plot_finger_forces(samples: Sequence, out_path, *, events: Iterable[tuple[float, str]] = (),
                       title: str = "finger forces") -> Path:
    """Plot |f| of each finger and the vertical (along-finger) component against time, with the
    001 sec 4.4.1 thresholds; ``events`` (t, label) are drawn as vertical lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not samples:
        raise ValueError("no finger samples to plot")
    t = np.array([s[0] for s in samples], float)
    left = np.array([s[1] for s in samples], float)
    right = np.array([s[2] for s in samples], float)
    t = t - t[0]
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    a.plot(t, np.linalg.norm(left, axis=1), label="left |f|")
    a.plot(t, np.linalg.norm(right, axis=1), label="right |f|")
    a.axhline(DETECT_N, color="k", ls=":", lw=1, label="1.5 N: held (001 sec 4.4.1)")
    a.axhline(STOP_N, color="r", ls=":", lw=1, label="8 N: stop closing")
    a.set_ylabel("force (N)")
    a.legend(loc="upper left", fontsize=8)
    a.set_title(title)
    b.plot(t, left[:, 0], label="left, along the fingers")
    b.plot(t, right[:, 0], label="right, along the fingers")
    b.axhline(1.0 + left[0, 0], color="k", ls=":", lw=1, label="+1 N: surface contact")
    b.set_ylabel("vertical (N)")
    b.set_xlabel("robot time (s)")
    b.legend(loc="upper left", fontsize=8)
    t0 = float(samples[0][0])
    for te, label in events:
        for ax in (a, b):
            ax.axvline(te - t0, color="grey", lw=0.8)
        a.text(te - t0, a.get_ylim()[1] * 0.95, label, fontsize=7, rotation=90, va="top")
    fig.tight_layout()
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


if __name__ == "__main__":
    data = json.loads(Path(sys.argv[1]).read_text())
    print(plot_finger_forces([(s[0], s[1], s[2]) for s in data], sys.argv[2]))
