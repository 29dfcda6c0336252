"""Catalog of the graspable objects, sized and weighted like the real things.

The 25 categories of 001 Table 3 / Fig. 13 (ranked by ALS patients) plus the 2008 experiment's
objects (002 sec 5: light bulb, football, medicine box, vitamin bottle, soy milk bottle), and a
few material variants the papers mention (a transparent cup and bottle, the cell phone's shiny
face). Each object's material class drives the laser failure modes of 001 sec 5.4.

Frames: an object's body origin is at the centre of its bottom face, x along its long side, so
placing it on a surface only needs the surface height. Concave objects (cup, bowl) are composed
of a bottom disk and a ring of wall boxes so their rim can be grasped; the hand towel and the
slipper use soft contacts (a low direct contact stiffness) so the fingers sink in when squeezing.
The dollar bill is a flexible sheet (a MuJoCo 2D flex, `Sheet`) rather than a rigid box: closing
fingers drag it together and it buckles up between them, as a real bill does.

    python -m services.sim.objects      # prints the catalog: size, mass, material
"""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict

from services.sim.materials import Material
from services.sim.mjcf import Registry, fmt, volume


class Part(BaseModel):
    """One primitive geom of an object, in the object frame (MJCF half-size convention)."""

    model_config = ConfigDict(frozen=True)
    type: str
    size: tuple[float, ...]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    euler: tuple[float, float, float] = (0.0, 0.0, 0.0)   # radians, MJCF xyz convention
    material: Material | None = None                        # overrides the object's class


class Sheet(BaseModel):
    """A thin flexible sheet (paper money): a MuJoCo 2D flex grid in the object's x-y plane, its edges
    inextensible (equality constraints) and no bending stiffness, so it drapes and buckles like
    cloth. MuJoCo 4's flex elasticity (a bending stiffness) needs the Euler integrator; the world
    runs ``implicitfast``, so a paper's stiffness is left out.

    The collision sheet is ``2 * radius_m`` thick, thicker than a real bill (0.1 mm): MuJoCo's soft
    contacts let the finger pads sink ~0.3-2 mm into what they press, and two pads closing on a
    0.2 or 0.1 mm sheet lying on the floor slid over it (a standalone test of session 20: lifted in
    0-1 of 4 placements) where at 0.5 mm they lifted it in 2-4 of 4. The laser's rays pass through
    a flex (``mj_ray`` skips flexes): the sheet is invisible to the laser, as a real bill on a
    surface nearly is (001 sec 5.4: flat thin objects cannot be segmented)."""

    model_config = ConfigDict(frozen=True)
    length_m: float                   # along the object's x
    width_m: float                    # along the object's y
    count: tuple[int, int] = (9, 5)   # vertices along x, y
    radius_m: float = 0.0005          # the collision half-thickness


class ObjectSpec(BaseModel):
    model_config = ConfigDict(frozen=True)
    name: str
    mass_kg: float
    material: Material
    rgba: tuple[float, float, float, float]
    parts: tuple[Part, ...]
    soft: bool = False          # squeezable (hand towel, slipper)
    sheet: Sheet | None = None  # a flexible sheet (the dollar bill) in place of the parts' geoms
    graspable: bool = True      # fits the 12 cm gripper from above (the papers' book and plate do not)
    note: str = ""

    @property
    def height_m(self) -> float:
        tops = []
        for p in self.parts:
            if p.type == "box":
                tops.append(p.pos[2] + p.size[2])
            elif p.type in ("cylinder",):
                tops.append(p.pos[2] + p.size[1])
            elif p.type in ("sphere", "ellipsoid"):
                tops.append(p.pos[2] + p.size[-1] if p.type == "ellipsoid" else p.pos[2] + p.size[0])
            elif p.type == "capsule":
                tops.append(p.pos[2] + p.size[0])
        return max(tops)


def _box(lx: float, ly: float, lz: float, **kw) -> Part:
    """A box with full lengths (m), resting on z = 0."""
    return Part(type="box", size=(lx / 2, ly / 2, lz / 2), pos=(0.0, 0.0, lz / 2), **kw)


def _cyl(d: float, h: float, z0: float = 0.0) -> Part:
    return Part(type="cylinder", size=(d / 2, h / 2), pos=(0.0, 0.0, z0 + h / 2))


def _lying_capsule(d: float, length: float) -> Part:
    """A capsule lying along x (pencil, straw, pill), full length incl. the round ends."""
    r = d / 2
    return Part(type="capsule", size=(r, max(length / 2 - r, 1e-4)), pos=(0.0, 0.0, r), euler=(0.0, math.pi / 2, 0.0))


def _vessel(outer_d: float, h: float, wall: float, bottom: float, n_walls: int) -> tuple[Part, ...]:
    """Open-topped vessel: bottom disk + ring of wall boxes (rim graspable, concave inside)."""
    r = outer_d / 2
    parts = [Part(type="cylinder", size=(r, bottom / 2), pos=(0.0, 0.0, bottom / 2))]
    seg = 2 * r * math.tan(math.pi / n_walls) * 1.02   # slight overlap so the ring is closed
    for i in range(n_walls):
        a = 2 * math.pi * i / n_walls
        rc = r - wall / 2
        # walls stand on the bottom disk, so only the disk touches the table (fewer contacts)
        hw = (h - bottom) / 2
        parts.append(Part(type="box", size=(wall / 2, seg / 2, hw), pos=(rc * math.cos(a), rc * math.sin(a), bottom + hw), euler=(0.0, 0.0, a)))
    return tuple(parts)


_D, _K, _S, _T = Material.DIFFUSE, Material.DARK, Material.SPECULAR, Material.TRANSPARENT

_CATALOG: tuple[ObjectSpec, ...] = (
    # --- 001 Table 3, in the paper's rank order ---
    ObjectSpec(name="tv_remote", mass_kg=0.15, material=_K, rgba=(0.08, 0.08, 0.08, 1), parts=(_box(0.19, 0.05, 0.025),)),
    ObjectSpec(name="pill", mass_kg=0.0006, material=_D, rgba=(0.95, 0.95, 0.9, 1), parts=(_lying_capsule(0.005, 0.015),),
               note="~15 x 5 x 5 mm (issue 3)"),
    ObjectSpec(name="pill_bottle", mass_kg=0.06, material=_D, rgba=(0.9, 0.5, 0.1, 1), parts=(_cyl(0.04, 0.075),)),
    ObjectSpec(name="glasses", mass_kg=0.03, material=_T, rgba=(0.7, 0.8, 0.9, 0.4),
               parts=(_box(0.14, 0.045, 0.004), Part(type="box", size=(0.07, 0.004, 0.012), pos=(0.0, 0.02, 0.012), material=_K))),
    ObjectSpec(name="cordless_phone", mass_kg=0.14, material=_D, rgba=(0.75, 0.75, 0.72, 1), parts=(_box(0.15, 0.05, 0.03),),
               note="the phone of 001 Table 1"),
    ObjectSpec(name="toothbrush", mass_kg=0.02, material=_D, rgba=(0.2, 0.5, 0.9, 1), parts=(_box(0.19, 0.015, 0.02),)),
    ObjectSpec(name="plastic_spoon", mass_kg=0.005, material=_D, rgba=(0.95, 0.95, 0.95, 1),
               parts=(_box(0.11, 0.012, 0.004), Part(type="box", size=(0.022, 0.018, 0.004), pos=(0.075, 0.0, 0.004)))),
    ObjectSpec(name="bottle", mass_kg=0.25, material=_D, rgba=(0.2, 0.6, 0.3, 1), parts=(_cyl(0.065, 0.20),)),
    ObjectSpec(name="toothpaste", mass_kg=0.12, material=_D, rgba=(0.9, 0.9, 0.95, 1), parts=(_box(0.19, 0.045, 0.035),)),
    ObjectSpec(name="cup", mass_kg=0.12, material=_D, rgba=(0.8, 0.2, 0.2, 1), parts=_vessel(0.08, 0.095, 0.006, 0.006, 12)),
    ObjectSpec(name="bowl", mass_kg=0.25, material=_D, rgba=(0.95, 0.9, 0.8, 1), parts=_vessel(0.16, 0.06, 0.006, 0.006, 16),
               note="wider than the 12 cm gripper: grasped at the rim (001 Fig. 10)"),
    ObjectSpec(name="soap", mass_kg=0.11, material=_D, rgba=(0.95, 0.85, 0.9, 1), parts=(_box(0.09, 0.06, 0.03),)),
    ObjectSpec(name="cellphone", mass_kg=0.10, material=_K, rgba=(0.12, 0.12, 0.14, 1), parts=(_box(0.105, 0.05, 0.015),),
               note="dull face up; see cellphone_shiny"),
    ObjectSpec(name="hand_towel", mass_kg=0.06, material=_D, rgba=(0.3, 0.6, 0.8, 1), parts=(_box(0.16, 0.10, 0.03),), soft=True),
    ObjectSpec(name="straw", mass_kg=0.001, material=_D, rgba=(0.9, 0.2, 0.6, 1), parts=(_lying_capsule(0.006, 0.20),)),
    ObjectSpec(name="keys", mass_kg=0.05, material=_S, rgba=(0.8, 0.8, 0.75, 1),
               parts=(_box(0.065, 0.025, 0.006), Part(type="cylinder", size=(0.015, 0.003), pos=(-0.04, 0.0, 0.003)))),
    ObjectSpec(name="slipper", mass_kg=0.15, material=_D, rgba=(0.6, 0.4, 0.3, 1), parts=(_box(0.26, 0.09, 0.045),), soft=True),
    ObjectSpec(name="pencil", mass_kg=0.006, material=_D, rgba=(0.95, 0.8, 0.1, 1), parts=(_lying_capsule(0.007, 0.18),)),
    ObjectSpec(name="medicine_box", mass_kg=0.04, material=_D, rgba=(0.95, 0.95, 0.95, 1), parts=(_box(0.11, 0.06, 0.025),)),
    ObjectSpec(name="dollar_bill", mass_kg=0.001, material=_D, rgba=(0.6, 0.75, 0.55, 1), parts=(_box(0.156, 0.066, 0.0001),),
               sheet=Sheet(length_m=0.156, width_m=0.066),
               note="~0.1 mm thick: too thin to segment or to feel in the grasp (001 sec 5.4); a flexible sheet"),
    ObjectSpec(name="plastic_fork", mass_kg=0.005, material=_D, rgba=(0.95, 0.95, 0.95, 1),
               parts=(_box(0.12, 0.012, 0.004), Part(type="box", size=(0.022, 0.013, 0.002), pos=(0.08, 0.0, 0.002)))),
    ObjectSpec(name="book", mass_kg=0.5, material=_D, rgba=(0.2, 0.3, 0.6, 1), parts=(_box(0.24, 0.17, 0.03),), graspable=False),
    ObjectSpec(name="mail", mass_kg=0.02, material=_D, rgba=(0.95, 0.95, 0.92, 1), parts=(_box(0.24, 0.105, 0.002),)),
    ObjectSpec(name="table_knife", mass_kg=0.05, material=_S, rgba=(0.8, 0.8, 0.82, 1), parts=(_box(0.22, 0.02, 0.004),)),
    ObjectSpec(name="plate", mass_kg=0.4, material=_D, rgba=(0.97, 0.97, 0.97, 1), parts=(_cyl(0.26, 0.02),), graspable=False),
    # --- 002 sec 5 (2008 retrieval experiment) ---
    ObjectSpec(name="light_bulb", mass_kg=0.03, material=_D, rgba=(0.97, 0.97, 0.9, 1),
               parts=(_cyl(0.026, 0.03), Part(type="sphere", size=(0.03,), pos=(0.0, 0.0, 0.055)))),
    ObjectSpec(name="football", mass_kg=0.12, material=_D, rgba=(0.5, 0.25, 0.1, 1),
               parts=(Part(type="ellipsoid", size=(0.09, 0.05, 0.05), pos=(0.0, 0.0, 0.05)),), note="small foam football"),
    ObjectSpec(name="vitamin_bottle", mass_kg=0.15, material=_D, rgba=(0.95, 0.95, 0.95, 1), parts=(_cyl(0.06, 0.11),)),
    ObjectSpec(name="soy_milk_bottle", mass_kg=0.3, material=_D, rgba=(0.9, 0.9, 0.8, 1), parts=(_cyl(0.07, 0.19),)),
    # --- material variants named in 001 sec 5.2 ---
    ObjectSpec(name="clear_cup", mass_kg=0.08, material=_T, rgba=(0.8, 0.9, 1.0, 0.3), parts=_vessel(0.08, 0.095, 0.004, 0.004, 12)),
    ObjectSpec(name="clear_bottle", mass_kg=0.25, material=_T, rgba=(0.8, 0.9, 1.0, 0.3), parts=(_cyl(0.065, 0.20),)),
    ObjectSpec(name="cellphone_shiny", mass_kg=0.10, material=_S, rgba=(0.5, 0.5, 0.55, 1), parts=(_box(0.105, 0.05, 0.015),)),
    # --- distractor for the laser-pointer interface (issue 5): a static laser-green object ---
    ObjectSpec(name="green_toy_block", mass_kg=0.05, material=_D, rgba=(0.2, 1.0, 0.2, 1), parts=(_box(0.06, 0.06, 0.06),),
               note="a saturated green block: as green as the laser spot, but it does not appear"),
)

OBJECTS: dict[str, ObjectSpec] = {o.name: o for o in _CATALOG}
TABLE3_CATEGORIES: tuple[str, ...] = tuple(o.name for o in _CATALOG[:25])
EXPERIMENT_2008: tuple[str, ...] = ("light_bulb", "football", "medicine_box", "vitamin_bottle", "soy_milk_bottle")

# Soft contact for squeezable objects: a direct contact stiffness of ~1000 N/m and damping 40 N s/m
# (negative solref) with a constant impedance of 0.5, so a 10 N squeeze sinks each finger ~2 cm
# into a hand towel while its own weight sinks it ~1 mm into the floor. Rigid objects keep
# MuJoCo's defaults.
SOFT_SOLREF = "-1000 -40"
SOFT_SOLIMP = "0.5 0.5 0.001"
# priority 2 beats the finger pads' priority 1, so the soft object's contact softness is used
SOFT_CONTACT_XML = f'solref="{SOFT_SOLREF}" solimp="{SOFT_SOLIMP}" priority="2" friction="1.0 0.02 0.002"'


# A sheet's contacts: a 1 g sheet of 45 vertices (22 mg each) on MuJoCo's default (mass-scaled) soft
# contacts sinks 0.37 of its 0.5 mm radius into the floor under its own weight and the finger pads
# press through it; a near-hard impedance (dmax 0.9999) with priority over the floor keeps it on top
# (0.002 mm into the floor at rest). Its priority equals the pads' (1): on it the pads keep their
# friction (1.2, the larger of the two), so a pressing pad drags it over the floor (0.8).
SHEET_CONTACT_XML = 'condim="3" friction="0.8 0.01 0.001" priority="1" solref="0.004 1" solimp="0.99 0.9999 0.001"'


def sheet_body_xml(instance: str, spec: ObjectSpec, pos, quat) -> str:
    """A static frame body holding the sheet's flex (named ``instance``; its vertices are bodies of
    their own, ``<instance>_<i>``). The laser's material registry gets nothing: rays skip flexes."""
    sh = spec.sheet
    nx, ny = sh.count
    return "\n".join([
        f'<body name="{instance}" pos="{fmt(*pos)}" quat="{fmt(*quat)}">',
        f'  <flexcomp name="{instance}" type="grid" dim="2" count="{nx} {ny} 1" '
        f'spacing="{fmt(sh.length_m / (nx - 1), sh.width_m / (ny - 1), 1.0)}" pos="{fmt(0, 0, sh.radius_m)}" '
        f'radius="{fmt(sh.radius_m)}" mass="{fmt(spec.mass_kg)}" rgba="{fmt(*spec.rgba)}">',
        '    <edge equality="true"/>',
        f'    <contact {SHEET_CONTACT_XML} selfcollide="none"/>',
        '  </flexcomp>',
        '</body>'])


def object_body_xml(reg: Registry, instance: str, spec: ObjectSpec, pos, quat) -> str:
    """A free body for one object instance; geom masses follow the parts' volumes (a sheet: `sheet_body_xml`)."""
    if spec.sheet is not None:
        return sheet_body_xml(instance, spec, pos, quat)
    vol = sum(volume(p.type, p.size) for p in spec.parts)
    density = spec.mass_kg / vol
    lines = [f'<body name="{instance}" pos="{fmt(*pos)}" quat="{fmt(*quat)}">', f'  <freejoint name="{instance}_free"/>']
    soft = f" {SOFT_CONTACT_XML}" if spec.soft else ""
    for i, p in enumerate(spec.parts):
        mat = p.material if p.material is not None else spec.material
        rgba = spec.rgba if p.material is None else ((0.1, 0.1, 0.1, 1) if mat == Material.DARK else spec.rgba)
        attrs = (f'type="{p.type}" size="{fmt(*p.size)}" pos="{fmt(*p.pos)}" euler="{fmt(*p.euler)}" '
                 f'density="{density:.6g}" rgba="{fmt(*rgba)}"{soft}')
        lines.append("  " + reg.geom(f"{instance}_g{i}", mat, attrs, cls="object"))
    lines.append("</body>")
    return "\n".join(lines)


if __name__ == "__main__":
    for o in _CATALOG:
        print(f"{o.name:16s} {o.mass_kg*1000:7.1f} g  h={o.height_m*100:5.1f} cm  {o.material.name.lower():11s} {o.note}")
