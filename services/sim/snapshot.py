"""PNG snapshots of a world from a chase camera and every robot camera, for people to look at.

Behind ``elle sim snapshot`` (issue 3): ``write_snapshots(world, out_dir)`` renders the chase
camera (behind and left of the robot) and omni, stereo_left, stereo_right and hand, noise-free.

    MUJOCO_GL=egl python -m services.sim.snapshot phone_on_table /tmp/snap [--settle 0.5]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2

from services.sim.world import SimWorld

CAMERAS = ("chase", "omni", "stereo_left", "stereo_right", "hand")


def write_png(path: Path, rgb) -> Path:
    """Encode an RGB frame as PNG at ``path`` (its folder made); OSError if it cannot be written."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")
    return path


def write_snapshots(world: SimWorld, out_dir: str | Path, cameras: tuple[str, ...] = CAMERAS) -> list[Path]:
    """Write ``<scenario>_<camera>.png`` for each camera; returns the paths written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in cameras:
        frame = world.render(name, noise=False)
        p = out / f"{world.scenario.name}_{name}.png"
        if not cv2.imwrite(str(p), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR)):
            raise OSError(f"could not write {p}")
        paths.append(p)
    return paths


def main(argv: list[str] | None = None) -> list[Path]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario")
    ap.add_argument("out_dir")
    ap.add_argument("--settle", type=float, default=0.5, help="seconds to simulate first (objects settle)")
    ap.add_argument("--pointer", type=float, nargs=3, metavar=("X", "Y", "Z"), help="aim the user's laser pointer here")
    a = ap.parse_args(argv)
    w = SimWorld(a.scenario)
    if a.pointer:
        w.set_laser_pointer(True, a.pointer)
    w.step_for(a.settle)
    paths = write_snapshots(w, a.out_dir)
    w.close()
    for p in paths:
        print(p)
    return paths


if __name__ == "__main__":
    main()
