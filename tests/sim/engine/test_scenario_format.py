"""The scenario format is a public interface (issue 13): every file in services/sim/scenarios/ as
it was when the format was extended keeps loading and gives the same world.

The reference (``data/scenario_digests.json``) was recorded from the code *before* the format
was extended (commit ca635b5): per file and seed, a digest of every world geom of the compiled
model (not the robot's, which other issues change): body, type, size, world pose at the home
keyframe, rgba, the laser's material class (nor the sim-only pop-up box pool, parked below the floor), contact bits and friction, body masses;
and every flex (the dollar bill since 2026-12-25: floor_objects re-recorded then): its vertices at
home, radius, rgba, contact bits and friction. Re-record
only for a deliberate change of the world (say why in the commit):

    python -m tests.sim.engine.test_scenario_format --record
"""

from __future__ import annotations

import hashlib
import math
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
        if b in robot or m.body(b).name == "laser_spot" or m.body(b).name.startswith("popup"):
            continue  # EL-E, the pointer's spot, the sim-only pop-up box pool (SIM_SPAWN): not the scenario's world
        rows.append([m.body(b).name, int(m.geom_type[g]), *np.round(m.geom_size[g], 6).tolist(),
                     *np.round(d.geom_xpos[g], 6).tolist(), *np.round(d.geom_xmat[g], 6).tolist(),
                     *np.round(m.geom_rgba[g], 4).tolist(), int(bw.geom_material[g]), int(m.geom_contype[g]),
                     int(m.geom_conaffinity[g]), int(m.geom_group[g]), *np.round(m.geom_friction[g], 6).tolist(),
                     round(float(m.body_mass[b]), 7)])
    if m.nflex:  # a flexible sheet (the dollar bill, since 2026-12-25): its vertices at home, contact bits, friction
        mujoco.mj_flex(m, d)
        for f in range(m.nflex):
            adr, num = int(m.flex_vertadr[f]), int(m.flex_vertnum[f])
            rows.append([mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_FLEX, f), "flex", num, round(float(m.flex_radius[f]), 6),
                         *np.round(d.flexvert_xpos[adr:adr + num], 6).ravel().tolist(), *np.round(m.flex_rgba[f], 4).tolist(),
                         int(m.flex_contype[f]), int(m.flex_conaffinity[f]), *np.round(m.flex_friction[f], 6).tolist()])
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


# --- the extensions: what a lab varies -------------------------------------------------------------

LAB = Path(__file__).parent / "data" / "lab_variations.toml"


def _geoms_of(m, body: str) -> list[int]:
    b = m.body(body).id
    return [g for g in range(m.ngeom) if m.geom_bodyid[g] == b]


def test_a_lab_scene_gives_its_heights_sizes_and_materials():
    from services.sim.materials import Material
    from services.sim.objects import OBJECTS

    sc = load(LAB)
    bw = build_world(sc)
    m = bw.model
    d = mujoco.MjData(m)
    d.qpos[:] = bw.home_qpos
    mujoco.mj_forward(m, d)
    top = m.geom("glass_table_top").id
    assert d.geom_xpos[top][2] + m.geom_size[top][2] == pytest.approx(0.52, abs=1e-6)
    assert tuple(2 * m.geom_size[top][:2]) == pytest.approx((0.5, 0.9))
    assert bw.geom_material[top] == Material.TRANSPARENT
    assert bw.geom_material[m.geom("counter_top").id] == Material.SPECULAR
    assert d.geom_xpos[m.geom("counter_top").id][2] + 0.015 == pytest.approx(0.95, abs=1e-6)
    assert {int(bw.geom_material[g]) for g in _geoms_of(m, "phone")} == {Material.SPECULAR}
    assert OBJECTS["cellphone"].material == Material.DARK          # the catalog is untouched
    # half-size cup: an eighth of the mass
    cup_mass = sum(m.body_mass[b] for b in [m.body("cup").id])
    assert cup_mass == pytest.approx(OBJECTS["cup"].mass_kg / 8, rel=1e-3)
    assert bw.geom_material[m.geom("floor_region0").id] == Material.CARPET
    by = {o.name: o for o in bw.objects}
    assert by["slipper"].pos_m[2] == pytest.approx(0.005 + 0.0005)     # on the rug, not in it
    assert sc.target == "phone"


def test_a_bottle_on_its_side_rests_on_the_table_and_stays():
    from services.sim.world import SimWorld

    w = SimWorld(LAB)
    p0, _ = w.object_pose_world("bottle")
    assert p0[2] == pytest.approx(0.52 + 0.0325 + 0.0005, abs=1e-4)   # its radius above the top
    w.step_for(1.0)
    p1, q1 = w.object_pose_world("bottle")
    assert w.warnings() == {}
    assert np.linalg.norm(p1 - p0) < 0.01
    axis = np.zeros(9)
    mujoco.mju_quat2Mat(axis, q1)
    assert abs(axis.reshape(3, 3)[2, 2]) < 0.05                         # its axis is horizontal
    w.close()


def test_the_users_aim_bias_moves_the_spot():
    from services.sim.world import SimWorld

    w = SimWorld(LAB)
    phone = np.array(w.object_pose_world("phone")[0])
    w.set_laser_pointer(True, phone)
    w.step(5)
    hit = w.laser_spot_world()
    assert hit is not None
    # 2 deg up from the hand: the spot lands beyond the phone on the table, not on it
    hand = w.user_hand_world()
    aim = phone - hand
    ray = hit - hand
    elev = lambda v: math.degrees(math.atan2(v[2], math.hypot(v[0], v[1])))   # noqa: E731
    assert elev(ray) - elev(aim) == pytest.approx(2.0, abs=0.05)
    w.close()


@pytest.mark.parametrize("bad,why", [
    ({"target": "nothing"}, "target"),
    ({"surfaces": [{"name": "t", "kind": "rectangular_table", "x_m": 1, "y_m": 0, "material": "velvet"}]}, "material"),
    ({"surfaces": [{"name": "t", "kind": "sofa", "x_m": 1, "y_m": 0}]}, "surface kind"),
    ({"floor": "lava"}, "material"),
])
def test_bad_extensions_are_refused_with_the_reason(bad, why):
    from pydantic import ValidationError

    from services.sim.scenario import Scenario

    with pytest.raises(ValidationError, match=why):
        Scenario.model_validate({"name": "x", **bad})
