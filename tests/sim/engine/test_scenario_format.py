"""The scenario format is a public interface (issue 13): every file in services/sim/scenarios/ as
it was when the format was extended keeps loading and gives the same world.

The reference (``data/scenario_digests.json``) was recorded from the code *before* the format
was extended (commit ca635b5): per file and seed, a digest of every world geom of the compiled
model (not the robot's, which other issues change): body, type, size, world pose at the home
keyframe, rgba, the laser's material class, contact bits and friction, body masses. Re-record
only for a deliberate change of the world (say why in the commit):

    python -m tests.sim.engine.test_scenario_format --record
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from services.sim.model import build_world
from services.sim.scenario import all_scenarios, load

DATA = Path(__file__).parent / "data" / "scenario_digests.json"
EXTRA_SEED = 12345


def world_digest(path: Path, seed: int | None) -> str:
    """A digest of the world's placed bodies and geoms (everything but EL-E)."""
    sc = load(path)
    if seed is not None:
        sc = sc.model_copy(update={"seed": seed})
    bw = build_world(sc)
    m = bw.model
    d = mujoco.MjData(m)
    d.qpos[:] = bw.home_qpos
    mujoco.mj_forward(m, d)
    robot = set(int(i) for i in bw.robot_body_ids)
    rows = []
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if b in robot or m.body(b).name == "laser_spot":
            continue
        rows.append([m.body(b).name, int(m.geom_type[g]), *np.round(m.geom_size[g], 6).tolist(),
                     *np.round(d.geom_xpos[g], 6).tolist(), *np.round(d.geom_xmat[g], 6).tolist(),
                     *np.round(m.geom_rgba[g], 4).tolist(), int(bw.geom_material[g]), int(m.geom_contype[g]),
                     int(m.geom_conaffinity[g]), int(m.geom_group[g]), *np.round(m.geom_friction[g], 6).tolist(),
                     round(float(m.body_mass[b]), 7)])
    rows.sort(key=repr)
    return hashlib.sha256(json.dumps(rows).encode()).hexdigest()


def _cases() -> list[tuple[str, int | None]]:
    return [(p.name, s) for p in all_scenarios() for s in (None, EXTRA_SEED)]


def _recorded() -> dict:
    return json.loads(DATA.read_text())


@pytest.mark.parametrize("key", sorted(json.loads(DATA.read_text())))
def test_todays_scenarios_give_the_same_world(key):
    ref = _recorded()
    name, s = key.split("@")
    seed = None if s == "file" else int(s)
    assert world_digest(all_scenarios()[0].parent / name, seed) == ref[key], (
        f"{key}: the world differs from the one this file gave when the format became public")


def test_every_recorded_file_still_exists():
    names = {p.name for p in all_scenarios()}
    missing = {k.split("@")[0] for k in _recorded()} - names
    assert not missing, f"scenario files of the public format were removed: {sorted(missing)}"


if __name__ == "__main__" and "--record" in sys.argv:
    DATA.parent.mkdir(exist_ok=True)
    out = {f"{n}@{'file' if s is None else s}": world_digest(all_scenarios()[0].parent / n, s) for n, s in _cases()}
    DATA.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    print(f"{len(out)} digests -> {DATA}")
