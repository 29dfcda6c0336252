"""A soft object stays in a constant squeeze (session 13): MuJoCo's soft constraints creep in
friction, so with the sim's soft-object contacts (``services.sim.objects.SOFT_CONTACT_XML``,
priority over the pads) a squeezed towel or slipper slid out of the gripper while the
arm carried it (the manipulation bench: 0 of 4 towel places within 3 cm, the finger monitor's
stops). The engine's ``noslip_iterations`` (MuJoCo's noslip solver) removes the creep. A replica
of EL-E's gripper: a hand with two position-servoed slide fingers (the finger actuators' 1000 N/m
with a 10 N cap, the pads' contact parameters) squeezes a slipper-sized soft box, lifts it 10 cm
and carries it 30 cm sideways and back; the box must not move in the hand by more than 5 mm (with
``noslip_iterations = 0`` it slid ~10 cm down and out)."""

from __future__ import annotations

import mujoco
import numpy as np

from services.sim.model import FINGER_KP, PAD_CONTACT_XML, TIMESTEP_S
from services.sim.objects import OBJECTS, SOFT_CONTACT_XML
from services.sim.world import SimConfig


def _replica(noslip: int, mass_kg: float, half_m: tuple[float, float, float]) -> str:
    pad, soft = PAD_CONTACT_XML, SOFT_CONTACT_XML
    z = half_m[2]
    return f"""<mujoco><option timestep="{TIMESTEP_S}" integrator="implicitfast" cone="elliptic" impratio="10"
  noslip_iterations="{noslip}"/>
<worldbody><geom type="plane" size="2 2 0.1"/>
<body name="hand" pos="0 0 {z}"><joint name="hx" type="slide" axis="1 0 0" damping="50"/>
  <joint name="hz" type="slide" axis="0 0 1" damping="50"/>
  <geom type="box" size="0.01 0.01 0.01" pos="0 0 0.1" contype="0" conaffinity="0" mass="1"/>
  <body name="fl"><joint name="fl" type="slide" axis="0 1 0" damping="8" armature="0.01" range="0.001 0.07"/>
    <geom type="box" size="0.01 0.003 0.01" pos="0 0.003 0" mass="0.05" {pad}/></body>
  <body name="fr"><joint name="fr" type="slide" axis="0 -1 0" damping="8" armature="0.01" range="0.001 0.07"/>
    <geom type="box" size="0.01 0.003 0.01" pos="0 -0.003 0" mass="0.05" {pad}/></body>
</body>
<body name="box" pos="0 0 {z + 0.0005}"><freejoint/>
  <geom type="box" size="{half_m[0]} {half_m[1]} {half_m[2]}" mass="{mass_kg}" {soft}/></body>
</worldbody>
<actuator><position joint="hx" kp="20000" kv="500"/><position joint="hz" kp="20000" kv="500"/>
  <position joint="fl" kp="{FINGER_KP}" forcerange="-10 10" ctrlrange="-0.03 0.1"/>
  <position joint="fr" kp="{FINGER_KP}" forcerange="-10 10" ctrlrange="-0.03 0.1"/></actuator></mujoco>"""


def _slip_m(noslip: int) -> tuple[np.ndarray, float]:
    spec = OBJECTS["slipper"]
    box = spec.parts[0].size  # MJCF half sizes
    m = mujoco.MjModel.from_xml_string(_replica(noslip, spec.mass_kg, (box[0], box[1], box[2])))
    d = mujoco.MjData(m)
    open_m = box[1] + 0.01
    for j in ("fl", "fr"):
        d.qpos[m.jnt_qposadr[m.joint(j).id]] = open_m
    d.ctrl[2] = d.ctrl[3] = open_m

    def steps(n: int, hx=None, hz=None) -> None:
        for i in range(n):
            if hx is not None:
                d.ctrl[0] = hx(i / n)
            if hz is not None:
                d.ctrl[1] = hz(i / n)
            mujoco.mj_step(m, d)

    steps(250)
    d.ctrl[2] = d.ctrl[3] = 0.0  # close: the squeeze is the 10 N cap
    steps(1000)
    b, h = m.body("box").id, m.body("hand").id
    rel0 = d.xpos[b] - d.xpos[h]

    def mj(s: float) -> float:
        return 10 * s**3 - 15 * s**4 + 6 * s**5

    steps(1000, hz=lambda s: 0.10 * s)                      # lift 10 cm in 2 s
    steps(1000, hx=lambda s: 0.30 * mj(s))                  # carry 30 cm sideways in 2 s
    steps(1000, hx=lambda s: 0.30 * (1 - mj(s)))            # and back
    steps(2000)                                             # hold 4 s
    return d.xpos[b] - d.xpos[h] - rel0, float(-d.actuator_force[2])


def test_a_squeezed_soft_object_does_not_creep_out_of_the_grip_with_the_engines_defaults():
    noslip = SimConfig().noslip_iterations
    assert noslip >= 2, "the noslip solver is off: soft objects creep out of the grip (this module's docstring)"
    slip, squeeze_n = _slip_m(noslip)
    assert squeeze_n > 9.0, f"the fingers do not squeeze it ({squeeze_n:.1f} N)"
    assert np.linalg.norm(slip) < 0.005, f"the soft object moved {np.round(100 * slip, 2)} cm in the hand"


def test_the_noslip_solver_runs_where_the_scope_says(tmp_path):
    """Its cost (+40-50 % of a contact-rich step) is paid where the creep matters: by default
    (``"soft_grip"``) only while a finger touches a soft object — off in a scene with a slipper
    lying untouched; ``"soft_objects"``: in any scene with a towel or a slipper; ``"all"``: always."""
    from services.sim.world import SimWorld

    def scene(kind: str) -> str:
        p = tmp_path / f"{kind}.toml"
        p.write_text(f'name = "noslip_{kind}"\nseed = 1\nfloor = "tile"\n\n[[objects]]\nkind = "{kind}"\n'
                     'xyz_m = [0.8, 0.0, 0.0]\nyaw_deg = 0.0\n')
        return str(p)

    n = SimConfig().noslip_iterations
    assert SimConfig().noslip_scope == "soft_grip"
    for kind, scope, want in (("slipper", "soft_grip", 0), ("slipper", "soft_objects", n), ("cellphone", "soft_objects", 0),
                              ("cellphone", "all", n)):
        w = SimWorld(scene(kind), cfg=SimConfig(noslip_scope=scope))
        try:
            w.step(20)
            assert not w.fingers_touch_soft()
            assert w.m.opt.noslip_iterations == want, (kind, scope)
        finally:
            w.close()
