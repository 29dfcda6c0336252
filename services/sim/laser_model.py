"""The sourced Hokuyo UTM-30LX model as pure numpy: parameters, sources, and the functions that
turn the echoes of a beam's footprint into the range the sensor reports.

No MuJoCo here (``services/sim/laser.py`` casts the rays and calls ``combine_footprint``), so the
model's statistics are unit-tested without a simulator and ``elle sim laser-profile`` prints
them anywhere. docs/laser_model.md describes the model, every parameter and its source.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from services.sim.materials import Material

# Sources: every number of the sourced profile cites one of these keys ([DS] ...) next to it;
# docs/laser_model.md and ``elle sim laser-profile`` print them.
SOURCES: dict[str, str] = {
    "DS": "Hokuyo UTM-30LX specification sheet: range 0.1-30 m (white Kent sheet), accuracy +-30 mm at 0.1-10 m "
          "and +-50 mm at 10-30 m, repeatability sigma < 10 mm (< 10 m), 1 mm resolution, 0.25 deg steps, pulsed "
          "laser diode (time of flight)",
    "K09": "Kneip, Tache, Caprari, Siegwart 2009, 'Characterization of the compact Hokuyo URG-04LX 2D laser range "
           "scanner', ICRA: accuracy strongly depends on colour, brightness and material; faulty returns on "
           "low-reflectivity surfaces and at high incidence on shiny ones; repeatability 'competitive with the LMS 200'",
    "O09": "Okubo, Ye, Borenstein 2009, 'Characterization of the Hokuyo URG-04LX laser rangefinder for mobile robot "
           "obstacle negotiation', SPIE 7332: target-surface and incidence dependence; mixed pixels as the Sick LMS 200",
    "YB02": "Ye, Borenstein 2002, 'Characterization of a 2-D laser scanner for mobile robot obstacle negotiation', "
            "ICRA: mixed pixels (ranges between a foreground edge and the background)",
    "P12": "Pomerleau, Breitenmoser, Liu, Colas, Siegwart 2012, 'Noise characterization of depth sensors for surface "
           "inspections' (URG-04LX, UTM-30LX, LMS-151): metallic surfaces distort readings by reflection, with incidence",
    "W18": "'Range information characterization of the Hokuyo UST-20LX LIDAR sensor', Photonics 5(2):12, 2018: "
           "mixed pixels are the major error source of the Hokuyo; beam divergence matters",
    "LMS": "Sick LMS200 datasheet: statistical error 1 sigma 5 mm (mm mode, <= 8 m) -- the sensor [K09] compares "
           "the Hokuyo's repeatability with",
    "SICK": "Sick LMS1xx operating instructions: spot diameter = 15 mrad x distance + 8 mm at the optics cover "
            "(a 0.25 deg-class scanner whose beam is wider than the point spacing)",
    "FR": "Fresnel equations, n = 1.5 (glass, PET, ceramic glaze): 4 % reflected at normal incidence, rising to "
          "total reflection at grazing incidence",
    "PHY": "Radiometry of an extended Lambertian target (echo power ~ rho cos(theta) / r^2); time-of-flight timing: "
           "jitter ~ 1/sqrt(SNR) when shot-noise limited; leading-edge walk (a weaker echo crosses the threshold "
           "later and reads longer)",
    "A": "An assumption of this project where no source gives the number; docs/laser_model.md says what it rests on",
}


class WorstCaseLaser(BaseModel):
    """The datasheet bound on every surface (the model before issue 9), kept as a profile."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    sigma_near_m: float = 0.010         # 1 sigma; +-30 mm (3 sigma, clipped) within 10 m [DS]
    sigma_far_m: float = 0.0167         # +-50 mm beyond 10 m [DS]
    near_limit_m: float = 10.0
    clip_sigmas: float = 3.0            # accuracy bound of the datasheet = 3 sigma
    quantum_m: float = 0.001            # 1 mm resolution [DS]
    # per material class (index = Material): noise multiplier, dropout at normal incidence,
    # extra dropout reached at grazing incidence, reflectivity (intensity) [A]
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


class SourcedLaser(BaseModel):
    """The physical UTM-30LX model; the source of every number is in its comment ([..] above)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    quantum_m: float = Field(0.001, description="1 mm range resolution [DS]")
    # --- noise: sigma^2 = floor^2 + signal_term^2 * (P_ref / P), P = received power (rho cos / r^2)
    sigma_floor_m: float = Field(0.005, description="timing floor at high SNR: the repeatability [K09] finds "
                                 "'competitive with the LMS 200', whose datasheet gives 5 mm 1 sigma [LMS]")
    sigma_at_ref_m: float = Field(0.010, description="total 1 sigma on the datasheet's reference target (white, "
                                  "normal incidence) at ref_range_m: the repeatability bound sigma < 10 mm up to 10 m, "
                                  "taken as reached at the far end of that interval [DS]")
    ref_range_m: float = Field(10.0, description="far end of the datasheet's repeatability interval [DS]")
    ref_reflectance: float = Field(0.9, description="white Kent sheet, the datasheet's test target: ~0.9 "
                                   "diffuse reflectance in the near infrared [DS][A]")
    # --- range walk (bias): weaker echoes read longer [PHY]; per halving of the echo power
    walk_m_per_halving: float = Field(0.0023, description="bias per halving of the echo power below the reference "
                                      "target's at the same range. Bounded by the datasheet: the +-30 mm accuracy "
                                      "holds on white from 0.1 to 10 m, a 10^4 (13.3 halvings) span of echo power, so an "
                                      "uncompensated walk is <= 60 mm / 13.3 = 4.5 mm per halving; half of that bound is "
                                      "taken [DS][PHY][A]")
    walk_max_m: float = Field(0.030, description="the walk saturates at the datasheet's accuracy bound [DS]")
    # --- detection
    detect_range_ref_m: float = Field(30.0, description="white Kent sheet is detected to 30 m [DS]")
    detect_prob_at_ref: float = Field(0.95, description="detection probability at that range [A]; "
                                      "P(detect) = 1 - exp(-P / P_min)")
    # --- footprint
    divergence_rad: float = Field(0.0044, description="full-angle beam divergence: taken equal to the 0.25 deg step "
                                  "(footprints of neighbouring beams touch, as Sick documents for its 0.25 deg "
                                  "scanners [SICK]); no UTM-30LX figure found [A]")
    exit_diameter_m: float = Field(0.008, description="beam diameter at the window, as the comparable Sick LMS1xx [SICK][A]")
    footprint_centre_weight: float = Field(0.40, description="power share of the centre sub-ray; the 4 others share "
                                           "the rest (a Gaussian beam sampled at its centre and 1/e^2 radius ~ 0.4/0.15) [PHY]")
    pulse_blend_m: float = Field(0.60, description="echoes closer than this blend into one range: half the pulse "
                                 "length c*tau/2 of a ~4 ns laser-diode pulse [PHY][A]; farther apart, the stronger wins")
    # --- materials (index = Material: DIFFUSE, DARK, SPECULAR, TRANSPARENT, CARPET, TILE)
    reflectance: tuple[float, ...] = Field(
        (0.80, 0.05, 0.0, 0.02, 0.40, 0.60),
        description="diffuse (Lambertian) reflectance at the laser's near-IR wavelength: light paint/paper/plastic "
        "0.8 (white Kent sheet ~0.9 [DS]); black plastic/paint 0.05; polished metal 0 (a mirror: no diffuse "
        "return, 001 sec 5.4); clear glass/PET 0.02 (scatter from surface defects, prints); carpet 0.4; glazed tile "
        "body 0.6 under its gloss [A: typical NIR albedos; [K09][O09] measure the dependence, not these classes]")
    lobe_reflectance: tuple[float, ...] = Field(
        (0.0, 0.0, 5.0, 0.2, 0.0, 0.2),
        description="equivalent reflectance of a mirror echo inside the specular lobe: polished metal returns the "
        "beam straight back (>> a Lambertian 1); glass and glaze reflect 4 % of it [FR] (0.04 x 5) [A]")
    specular_lobe_deg: float = Field(15.0, description="incidence within which a mirror-like surface returns its "
                                     "specular echo: metal seen 'at an angle' leaves a hole (001 sec 5.4, [P12]) [A]")
    fresnel_index: float = Field(1.5, description="refractive index of glass, PET and glaze [FR]")
    glossy: tuple[bool, ...] = Field((False, False, False, True, False, True),
                                     description="diffuse under a Fresnel surface: transparent, tile [FR]")


class LaserConfig(BaseModel):
    """Which model of the UTM-30LX the sim runs, and the parameters of each (docs/laser_model.md)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    profile: Literal["sourced", "worst_case"] = "sourced"
    sourced: SourcedLaser = SourcedLaser()
    worst_case: WorstCaseLaser = WorstCaseLaser()


# ----------------------------------------------------------------------------- pure model (numpy)
def fresnel_reflectance(cos_inc: np.ndarray, n: float = 1.5) -> np.ndarray:
    """Unpolarised Fresnel reflectance from air onto a medium of index ``n`` [FR]."""
    ci = np.clip(np.asarray(cos_inc, float), 1e-6, 1.0)
    st = np.sqrt(np.clip(1.0 - ci ** 2, 0.0, 1.0)) / n
    ct = np.sqrt(np.clip(1.0 - st ** 2, 0.0, 1.0))
    rs = ((ci - n * ct) / (ci + n * ct)) ** 2
    rp = ((ct - n * ci) / (ct + n * ci)) ** 2
    return 0.5 * (rs + rp)


def echo_reflectance(p: SourcedLaser, mat: np.ndarray, cos_inc: np.ndarray) -> np.ndarray:
    """Equivalent reflectance of one echo (diffuse part x cos + specular lobe), dimensionless.

    ``received power ~ echo_reflectance / r^2`` [PHY]."""
    mat = np.asarray(mat, np.int64)
    c = np.clip(np.asarray(cos_inc, float), 0.0, 1.0)
    rho = np.asarray(p.reflectance)[mat]
    glossy = np.asarray(p.glossy)[mat]
    f = fresnel_reflectance(c, p.fresnel_index)
    diffuse = rho * c * np.where(glossy, (1.0 - f) ** 2, 1.0)
    lobe = np.where(c >= math.cos(math.radians(p.specular_lobe_deg)), np.asarray(p.lobe_reflectance)[mat], 0.0)
    return diffuse + lobe


def reference_power(p: SourcedLaser, r_m: np.ndarray | float) -> np.ndarray:
    """Echo power of the datasheet's target (white, normal incidence) at range ``r_m``."""
    return p.ref_reflectance / np.maximum(np.asarray(r_m, float), 0.05) ** 2


def min_power(p: SourcedLaser) -> float:
    """P_min of ``P(detect) = 1 - exp(-P/P_min)``: white at 30 m detected with detect_prob_at_ref [DS]."""
    return float(reference_power(p, p.detect_range_ref_m)) / -math.log(1.0 - p.detect_prob_at_ref)


def range_sigma(p: SourcedLaser, power: np.ndarray) -> np.ndarray:
    """1-sigma range noise (m) of an echo of ``power``: timing floor + shot-noise term [PHY][DS]."""
    sig_ref = math.sqrt(max(p.sigma_at_ref_m ** 2 - p.sigma_floor_m ** 2, 0.0))
    p_ref = float(reference_power(p, p.ref_range_m))
    return np.sqrt(p.sigma_floor_m ** 2 + sig_ref ** 2 * p_ref / np.maximum(np.asarray(power, float), 1e-12))


def range_bias(p: SourcedLaser, power: np.ndarray, r_m: np.ndarray) -> np.ndarray:
    """Walk bias (m, + = reads long) of an echo of ``power`` at ``r_m`` [PHY][DS]."""
    halvings = np.log2(np.maximum(reference_power(p, r_m) / np.maximum(np.asarray(power, float), 1e-12), 1e-12))
    return np.clip(p.walk_m_per_halving * halvings, 0.0, p.walk_max_m)


def detect_prob(p: SourcedLaser, power: np.ndarray) -> np.ndarray:
    return 1.0 - np.exp(-np.asarray(power, float) / min_power(p))


def footprint_weights(p: SourcedLaser, k: int = 5) -> np.ndarray:
    w = np.full(k, (1.0 - p.footprint_centre_weight) / (k - 1))
    w[0] = p.footprint_centre_weight
    return w


def combine_footprint(p: SourcedLaser, r_m: np.ndarray, refl: np.ndarray, mat: np.ndarray,
                      rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sub-ray echoes of each beam -> the range the sensor reports (pure numpy).

    ``r_m``, ``refl`` (echo reflectance, 0 = no echo), ``mat``: (n_beams, k) of the k footprint
    sub-rays (column 0 the centre). Returns (ranges_m float64 with NaN, echo power, material of the
    dominant echo). Echoes within ``pulse_blend_m`` blend into their power-weighted mean (mixed
    pixels); otherwise the footprint splits at its largest range gap and the stronger side wins.
    Then: detection (from power), walk bias and noise (from power), 1 mm quantisation.
    """
    n, k = r_m.shape
    w = footprint_weights(p, k)
    r = np.where(np.isfinite(r_m) & (refl > 0), r_m, np.inf)
    pw = np.where(np.isfinite(r), w * refl / np.maximum(r, 0.05) ** 2, 0.0)
    order = np.argsort(r, axis=1)
    rs = np.take_along_axis(r, order, 1)
    ps = np.take_along_axis(pw, order, 1)
    ms = np.take_along_axis(np.asarray(mat, np.int64), order, 1)
    valid = ps > 0
    nvalid = valid.sum(1)
    # split at the largest gap between consecutive valid echoes, when it exceeds the pulse length
    with np.errstate(invalid="ignore"):
        gaps = np.where(valid[:, 1:] & valid[:, :-1], rs[:, 1:] - rs[:, :-1], -1.0)
    gi = np.argmax(gaps, axis=1) if k > 1 else np.zeros(n, int)
    split = (gaps[np.arange(n), gi] > p.pulse_blend_m) if k > 1 else np.zeros(n, bool)
    idx = np.arange(k)[None, :]
    near = idx <= gi[:, None]
    p_near = np.where(near, ps, 0.0).sum(1)
    p_far = np.where(~near, ps, 0.0).sum(1)
    take_near = p_near >= p_far
    member = np.where(split[:, None], np.where(take_near[:, None], near, ~near), True) & valid
    pm = np.where(member, ps, 0.0)
    power = pm.sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rng_m = np.where(power > 0, (pm * np.where(member, rs, 0.0)).sum(1) / np.maximum(power, 1e-30), np.nan)
    dom = ms[np.arange(n), np.argmax(pm, axis=1)]
    ok = (nvalid > 0) & (power > 0) & (rng.random(n) < detect_prob(p, power))
    rr = np.where(ok, rng_m, 1.0)
    pp = np.where(ok, power, 1.0)
    noisy = rr + range_bias(p, pp, rr) + rng.standard_normal(n) * range_sigma(p, pp)
    noisy = np.round(noisy / p.quantum_m) * p.quantum_m
    return np.where(ok, noisy, np.nan), np.where(ok, power, 0.0), dom


# ----------------------------------------------------------------------------- the profile table
MATERIAL_NOTES = {
    Material.DIFFUSE: "light paint, paper, plastic",
    Material.DARK: "black plastic / paint",
    Material.SPECULAR: "polished metal",
    Material.TRANSPARENT: "clear glass / PET (front face only)",
    Material.CARPET: "carpet",
    Material.TILE: "glazed tile",
}


def profile_table(p: SourcedLaser = SourcedLaser(), ranges_m=(0.5, 1.0, 1.5, 2.0, 3.0, 5.0, 10.0),
                  incidences_deg=(0.0, 45.0, 70.0, 85.0)) -> list[dict]:
    """sigma, bias and detection probability of a single full-footprint echo, per material,
    range and incidence (what ``elle sim laser-profile`` prints)."""
    rows = []
    for m in Material:
        for inc in incidences_deg:
            c = math.cos(math.radians(inc))
            e = float(echo_reflectance(p, np.array([int(m)]), np.array([c]))[0])
            for r in ranges_m:
                pw = e / r ** 2
                if pw <= 0:
                    rows.append({"material": m.name.lower(), "incidence_deg": inc, "range_m": r, "echo_reflectance": 0.0,
                                 "sigma_m": None, "bias_m": None, "p_detect": 0.0})
                    continue
                rows.append({"material": m.name.lower(), "incidence_deg": inc, "range_m": r, "echo_reflectance": e,
                             "sigma_m": float(range_sigma(p, np.array([pw]))[0]),
                             "bias_m": float(range_bias(p, np.array([pw]), np.array([r]))[0]),
                             "p_detect": float(detect_prob(p, np.array([pw]))[0])})
    return rows


