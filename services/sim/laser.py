"""Hokuyo UTM-30LX model: one 270 deg line by ``mujoco.mj_multiRay`` plus the sensor's failures.

001 sec 3.2 / 5.4: the scanner has 0.25 deg steps (1081 beams over 270 deg); its datasheet gives
+-30 mm accuracy for 0.1-10 m (+-50 mm to 30 m) and 1 mm resolution. 001 sec 5.4 lists what
makes segmentation fail and the simulation must reproduce: reflective objects leave holes (no
return beyond a small angle of incidence), transparent objects return from behind or at wrong
ranges, dark objects are noisy with dropouts, and floors differ (carpet vs tile at grazing angles).
Beams straddling a depth edge sometimes return a range in between (mixed pixels).

Rays see geom groups {0, 2} (collision + scene decoration), never the laser-pointer spot (3).
Vectorised: one multi-ray call per line, plus one per transparent body the line passes through.

    MUJOCO_GL=egl python -m services.sim.laser      # times a line in the phone_on_table world
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from pydantic import BaseModel, ConfigDict

from services.common.robot import LaserSpec
from services.sim.materials import Material

_N_MAT = len(Material)
_TRANSPARENT, _SPECULAR = int(Material.TRANSPARENT), int(Material.SPECULAR)   # plain ints: enum lookups cost


class LaserConfig(BaseModel):
    """Noise model of the UTM-30LX and of the material classes (001 sec 5.4)."""

    model_config = ConfigDict(frozen=True)
    sigma_near_m: float = 0.010         # 1 sigma; +-30 mm (3 sigma, clipped) within 10 m (datasheet)
    sigma_far_m: float = 0.0167         # +-50 mm beyond 10 m
    near_limit_m: float = 10.0
    clip_sigmas: float = 3.0            # accuracy bound of the datasheet = 3 sigma
    quantum_m: float = 0.001            # 1 mm resolution
    # per material class (index = Material): noise multiplier, dropout at normal incidence,
    # extra dropout reached at grazing incidence, reflectivity (intensity)
    noise_gain: tuple[float, ...] = (1.0, 2.0, 1.0, 1.0, 1.5, 1.0)
    base_dropout: tuple[float, ...] = (0.002, 0.10, 0.0, 0.05, 0.01, 0.0)
    grazing_dropout: tuple[float, ...] = (0.5, 0.9, 1.0, 0.5, 0.3, 0.85)
    reflectivity: tuple[float, ...] = (0.8, 0.08, 1.0, 0.1, 0.5, 0.7)
    grazing_start_deg: float = 70.0     # incidence from which dropouts rise to grazing_dropout at 90 deg
    specular_max_incidence_deg: float = 15.0   # metal: no return beyond this angle of incidence
    transparent_through_prob: float = 0.75     # ray passes through and returns from behind
    transparent_range_sigma_m: float = 0.04    # otherwise returns at a wrong range
    # Mixed pixels: a beam straddling a depth jump (> mixed_jump_m between neighbours) returns a
    # range in between with this probability, the "veiling" points real scanners leave at edges.
    mixed_pixel_prob: float = 0.15
    mixed_jump_m: float = 0.10


@dataclass
class LaserLine:
    """One scan line, angles in the laser frame (``RobotDescription.laser_in_base``)."""

    ranges_m: np.ndarray          # float32 (n_beams,), NaN = no return
    intensities: np.ndarray       # float32 (n_beams,)
    angle_min_rad: float
    angle_increment_rad: float
    tilt_rad: float               # encoder reading (0.3 deg quantised) at the line's time
    carriage_height_m: float
    stamp_s: float


class LaserModel:
    """Ray-cast + noise for one laser mounted on ``laser_body`` (excluded from its own rays)."""

    def __init__(self, model: mujoco.MjModel, geom_material: np.ndarray, spec: LaserSpec,
                 cfg: LaserConfig = LaserConfig(), laser_body: str = "laser", site: str = "laser_frame"):
        self.m, self.spec, self.cfg = model, spec, cfg
        self.geom_material = np.asarray(geom_material, np.int64)
        half = math.radians(spec.fov_deg) / 2.0
        self.angle_min = -half
        self.angle_inc = math.radians(spec.resolution_deg)
        a = self.angle_min + self.angle_inc * np.arange(spec.n_beams)
        self.dirs_local = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
        self.body_id = model.body(laser_body).id
        self.site_id = model.site(site).id
        self.groups = np.array([1, 0, 1, 0, 0, 0], np.uint8)
        n = spec.n_beams
        self._geomid = np.zeros(n, np.int32)
        self._dist = np.zeros(n, np.float64)
        self._normal = np.zeros(3 * n, np.float64)
        c = cfg
        self._gain = np.asarray(c.noise_gain)
        self._p0 = np.asarray(c.base_dropout)
        self._pg = np.asarray(c.grazing_dropout)
        self._refl = np.asarray(c.reflectivity)
        assert len(self._gain) == _N_MAT

    def cast(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Noise-free ray cast: (dist m (-1 miss), geom ids, normals (n,3), origin, dirs (n,3))."""
        pos = data.site_xpos[self.site_id].copy()
        rot = data.site_xmat[self.site_id].reshape(3, 3)
        dirs = self.dirs_local @ rot.T
        n = self.spec.n_beams
        mujoco.mj_multiRay(self.m, data, pos, dirs.reshape(-1), self.groups, 1, self.body_id,
                           self._geomid, self._dist, self._normal, n, self.spec.range_max_m)
        return self._dist.copy(), self._geomid.copy(), self._normal.reshape(n, 3).copy(), pos, dirs

    def scan(self, data: mujoco.MjData, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """(ranges_m float32 with NaN for no return, intensities float32) of one line."""
        c = self.cfg
        dist, gid, normal, pos, dirs = self.cast(data)
        hit = (gid >= 0) & (dist >= 0)
        mat = np.where(hit, self.geom_material[np.maximum(gid, 0)], 0)
        cos_inc = np.abs(np.einsum("ij,ij->i", dirs, normal))
        cos_inc = np.clip(cos_inc, 0.0, 1.0)
        inc_deg = np.degrees(np.arccos(cos_inc))
        r = dist.copy()
        valid = hit.copy()

        # Transparent: most rays go through (return from behind), the rest at a wrong range.
        transp = valid & (mat == _TRANSPARENT)
        if np.any(transp):
            through = transp & (rng.random(r.shape) < c.transparent_through_prob)
            wrong = transp & ~through
            r[wrong] += rng.normal(0.0, c.transparent_range_sigma_m, int(wrong.sum()))
            bodies = self.m.geom_bodyid[gid[through]]
            for b in np.unique(bodies):
                idx = np.flatnonzero(through)[bodies == b]
                k = idx.size
                g2, d2, n2 = np.zeros(k, np.int32), np.zeros(k), np.zeros(3 * k)
                mujoco.mj_multiRay(self.m, data, pos, dirs[idx].reshape(-1), self.groups, 1, int(b),
                                   g2, d2, n2, k, self.spec.range_max_m)
                r[idx] = d2
                ok = g2 >= 0
                valid[idx[~ok]] = False
                m2 = self.geom_material[np.maximum(g2, 0)]
                mat[idx] = np.where(ok, m2, mat[idx])
                cos_inc[idx] = np.where(ok, np.clip(np.abs(np.einsum("ij,ij->i", dirs[idx], n2.reshape(k, 3))), 0, 1), cos_inc[idx])
            inc_deg = np.degrees(np.arccos(cos_inc))

        # Specular: the beam is mirrored away unless it hits close to the normal.
        spec_hole = valid & (mat == _SPECULAR) & (inc_deg > c.specular_max_incidence_deg)
        valid &= ~spec_hole

        # Dropouts: material base rate rising towards grazing incidence.
        graze = np.clip((inc_deg - c.grazing_start_deg) / (90.0 - c.grazing_start_deg), 0.0, 1.0)
        p_drop = self._p0[mat] + graze * self._pg[mat]
        valid &= rng.random(r.shape) >= p_drop

        # Mixed pixels at depth discontinuities (between two valid neighbours).
        if c.mixed_pixel_prob > 0:
            both = valid[:-1] & valid[1:]
            jump = np.zeros(r.shape, bool)
            d_next = np.abs(np.diff(r))
            jump[:-1] |= both & (d_next > c.mixed_jump_m)
            mix = jump & (rng.random(r.shape) < c.mixed_pixel_prob)
            idx = np.flatnonzero(mix)
            if idx.size:
                t = rng.random(idx.size)
                r[idx] = r[idx] + t * (r[idx + 1] - r[idx])

        # Range noise (clipped at the datasheet's accuracy) and 1 mm quantisation.
        sigma = np.where(r <= c.near_limit_m, c.sigma_near_m, c.sigma_far_m) * self._gain[mat]
        noise = np.clip(rng.standard_normal(r.shape), -c.clip_sigmas, c.clip_sigmas) * sigma
        r = np.round((r + noise) / c.quantum_m) * c.quantum_m
        valid &= (r >= self.spec.range_min_m) & (r <= self.spec.range_max_m)
        ranges = np.where(valid, r, np.nan).astype(np.float32)
        inten = np.where(valid, 3000.0 * self._refl[mat] * np.maximum(cos_inc, 0.05) / np.maximum(r, 0.3) ** 0.5, 0.0)
        return ranges, inten.astype(np.float32)


if __name__ == "__main__":
    import time

    from services.sim.world import SimWorld

    w = SimWorld("phone_on_table")
    t = time.perf_counter()
    for _ in range(200):
        line = w.laser_line()
    dt = (time.perf_counter() - t) / 200
    print(f"{dt * 1e6:.0f} us per line; {np.isfinite(line.ranges_m).sum()} returns of {line.ranges_m.size}")
