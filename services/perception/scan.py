"""3D scan assembly from a tilting (or lifted) laser, and the papers' scan plans (001 sec 3.2).

EL-E builds its point clouds by tilting a Hokuyo UTM-30LX about the horizontal axis while it
streams 20 Hz planar lines (001 sec 3.2), or, on the 2008 robot, by lifting a level URG with
the zenither (002 sec 4.2.1). Each line is turned into points with the laser->base transform
that held when the line was taken (tilt angle and carriage height), so a scan is exact even
while the carriage or servo moves. The range image keeps one row per tilt step (after
averaging) and one column per beam inside the horizontal field of view.

The duration of a scan is not a constant: it follows the hardware. `plan_tilt_scan` derives
the tilt speed from the preset's rows, the lines per row and the laser's line rate, so the
grasp scan takes 24 s and the edge scan 8 s at 20 Hz, as on the robot (001 sec 3.2).

    python -c "from services.perception.scan import plan_tilt_scan; from services.perception.config import GRASP_SCAN, LaserConfig; p = plan_tilt_scan(GRASP_SCAN, LaserConfig()); print(p.duration_s, p.n_lines)"
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.perception.config import LaserConfig, ScanPreset


@dataclass(frozen=True)
class TiltPlan:
    """A tilt trajectory for one scan: constant speed from start to end (001 sec 3.2)."""

    start_tilt_rad: float
    end_tilt_rad: float
    speed_rad_s: float
    duration_s: float
    n_lines: int
    tilt_of_line_rad: np.ndarray  # float64[n_lines], the servo angle at each line
    row_of_line: np.ndarray  # int64[n_lines], the range-image row each line falls in
    rows: int
    average: bool

    def row_of_tilt(self, tilt_rad: float) -> int:
        """The range-image row a line taken at this (encoder) tilt belongs to."""
        span = self.end_tilt_rad - self.start_tilt_rad
        if self.rows == 1 or span <= 0:
            return 0
        return int(np.clip(np.floor((tilt_rad - self.start_tilt_rad) / span * self.rows), 0, self.rows - 1))


@dataclass(frozen=True)
class ZenitherPlan:
    """A carriage sweep with the laser level (002 sec 4.2.1)."""

    start_m: float
    end_m: float
    speed_m_s: float
    duration_s: float
    height_of_line_m: np.ndarray  # float64[n_lines]


@dataclass(frozen=True)
class Scan:
    """An assembled scan: the cloud in `base` and its range image.

    `point_row`/`point_col` give, for every point, its pixel in `range_image`, so features
    computed on the image (003 IV's table/wall patch) and on the cloud refer to the same data.
    """

    points_base: np.ndarray  # float32[M, 3]
    range_image_m: np.ndarray  # float32[rows, cols], NaN = no return
    beam_angles_rad: np.ndarray  # float32[cols]
    row_transforms: np.ndarray  # float64[rows, 4, 4], laser->base for each row
    point_row: np.ndarray  # int32[M]
    point_col: np.ndarray  # int32[M]


def plan_tilt_scan(preset: ScanPreset, laser: LaserConfig,
                   tilt_limits_rad: tuple[float, float] | None = None) -> TiltPlan:
    """Plan the tilt sweep of a preset at the laser's line rate (001 sec 3.2).

    The robot spends `lines_per_row` lines per range-image row, so the duration is
    rows * lines_per_row / line_rate and the mean speed is VFOV / duration; the servo's speed
    limit can only lengthen the scan. Without averaging the servo sweeps continuously and lines
    go to the row of their tilt; with averaging it steps, holding each row's tilt. With
    `tilt_limits_rad` the sweep is shifted to fit inside the servo's range.
    """
    if preset.kind != "tilt":
        raise ValueError(f"preset {preset.name!r} is not a tilt scan")
    vfov = math.radians(preset.vfov_deg)
    centre = math.radians(preset.tilt_center_deg)
    start, end = centre - vfov / 2.0, centre + vfov / 2.0
    if tilt_limits_rad is not None:
        # the servo's range (services.common.robot LaserSpec): shift the sweep inside it
        lo, hi = tilt_limits_rad
        if hi - lo < vfov:
            raise ValueError(f"VFOV {preset.vfov_deg} deg exceeds the tilt range")
        shift = max(0.0, lo - start) - max(0.0, end - hi)
        start, end = start + shift, end + shift
    duration = preset.rows * preset.lines_per_row / laser.line_rate_hz
    speed = vfov / duration if duration > 0 else 0.0
    max_speed = math.radians(laser.servo_max_speed_deg_s)
    if speed > max_speed:
        speed = max_speed
        duration = vfov / speed
    n_lines = max(1, int(round(duration * laser.line_rate_hz)))
    t = np.arange(n_lines, dtype=np.float64) / laser.line_rate_hz
    tilt = start + speed * t
    if preset.rows == 1 or vfov == 0.0:
        rows_idx = np.zeros(n_lines, dtype=np.int64)
    else:
        rows_idx = np.floor((tilt - start) / vfov * preset.rows).astype(np.int64)
        rows_idx = np.clip(rows_idx, 0, preset.rows - 1)
    if preset.average and preset.rows > 1:
        # Step-and-average: the servo holds each row's tilt while its lines are averaged, so
        # an averaged range never mixes two tilts across a depth edge.
        tilt = start + (rows_idx + 0.5) * (vfov / preset.rows)
    return TiltPlan(start, end, speed, duration, n_lines, tilt, rows_idx, preset.rows, preset.average)


def plan_zenither_sweep(start_m: float, end_m: float, speed_m_s: float, line_rate_hz: float) -> ZenitherPlan:
    """Plan a level-laser zenither sweep (002 sec 4.2.1): one line per 1/line_rate s."""
    if speed_m_s <= 0 or line_rate_hz <= 0:
        raise ValueError("speed and line rate must be positive")
    duration = abs(end_m - start_m) / speed_m_s
    n_lines = max(2, int(math.floor(duration * line_rate_hz)) + 1)
    heights = np.linspace(start_m, end_m, n_lines)
    return ZenitherPlan(start_m, end_m, speed_m_s, duration, heights)


def tilt_laser_in_base(
    carriage_height_m: float,
    tilt_rad: float,
    laser_x_m: float = 0.0,
    laser_y_m: float = 0.0,
    laser_z_offset_m: float = 0.0,
) -> np.ndarray:
    """A simple laser->base transform: laser on the carriage, pitched down by `tilt_rad`.

    Stand-in for `services.common.robot.laser_in_base` (the robot description owns the real
    mount). Rotation about base y: a positive tilt points the laser's x axis downwards.
    """
    c, s = math.cos(tilt_rad), math.sin(tilt_rad)
    t = np.eye(4)
    t[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
    t[:3, 3] = [laser_x_m, laser_y_m, carriage_height_m + laser_z_offset_m]
    return t


def beam_angles(n_beams: int, angle_min_rad: float, angle_increment_rad: float) -> np.ndarray:
    """Angle of every beam of a line, in the laser frame (x forward, counter-clockwise)."""
    return (angle_min_rad + angle_increment_rad * np.arange(n_beams)).astype(np.float64)


def assemble_scan(
    ranges_m: np.ndarray,
    angle_min_rad: float,
    angle_increment_rad: float,
    laser_in_base: np.ndarray,
    hfov_rad: float,
    row_of_line: np.ndarray | None = None,
    average: bool = False,
    range_min_m: float = 0.1,
    range_max_m: float = 30.0,
    hfov_center_rad: float = 0.0,
) -> Scan:
    """Turn laser lines into a point cloud in `base` and a range image (001 sec 3.2).

    ranges_m: float[L, N] lines; laser_in_base: float[L, 4, 4], the transform of each line;
    row_of_line: int[L], the image row of each line (default: one row per line). With
    `average`, the valid ranges of the lines of a row are averaged (the grasp scan); without,
    the first line of each row is kept. A row uses the transform of its middle line. Returns
    with NaN for no return; invalid ranges (NaN, inf, outside [range_min, range_max]) make no
    point.
    """
    ranges = np.asarray(ranges_m, dtype=np.float64)
    if ranges.ndim == 1:
        ranges = ranges[None, :]
    if ranges.ndim != 2 or ranges.shape[1] == 0:
        raise ValueError(f"ranges must be [lines, beams], got shape {ranges.shape}")
    tf = np.asarray(laser_in_base, dtype=np.float64)
    if tf.ndim == 2:
        tf = np.broadcast_to(tf, (ranges.shape[0], 4, 4))
    if tf.shape != (ranges.shape[0], 4, 4):
        raise ValueError(f"need one 4x4 transform per line, got {tf.shape}")
    n_lines, n_beams = ranges.shape
    rows_idx = np.arange(n_lines) if row_of_line is None else np.asarray(row_of_line, dtype=np.int64)
    if rows_idx.shape != (n_lines,):
        raise ValueError("row_of_line must have one entry per line")

    angles = beam_angles(n_beams, angle_min_rad, angle_increment_rad)
    in_fov = np.abs(angles - hfov_center_rad) <= hfov_rad / 2.0 + 1e-9  # the HFOV, centred on an azimuth
    angles = angles[in_fov]
    ranges = ranges[:, in_fov]
    valid = np.isfinite(ranges) & (ranges >= range_min_m) & (ranges <= range_max_m)

    unique_rows, first = np.unique(rows_idx, return_index=True)
    n_rows = int(unique_rows.size)
    # Map every line to a dense row 0..n_rows-1 (rows may be skipped at the ends of a plan).
    dense = np.searchsorted(unique_rows, rows_idx)
    if average:
        sums = np.zeros((n_rows, ranges.shape[1]))
        counts = np.zeros((n_rows, ranges.shape[1]))
        np.add.at(sums, dense, np.where(valid, ranges, 0.0))
        np.add.at(counts, dense, valid.astype(np.float64))
        with np.errstate(invalid="ignore", divide="ignore"):
            image = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    else:
        image = np.where(valid[first], ranges[first], np.nan)
    counts_per_row = np.bincount(dense, minlength=n_rows)
    starts = np.concatenate([[0], np.cumsum(counts_per_row)[:-1]])
    order = np.argsort(dense, kind="stable")
    middle = order[starts + counts_per_row // 2] if average else first
    row_tf = tf[middle]

    ok = np.isfinite(image)
    r_idx, c_idx = np.nonzero(ok)
    rng = image[r_idx, c_idx]
    local = np.stack([rng * np.cos(angles[c_idx]), rng * np.sin(angles[c_idx]), np.zeros_like(rng)], axis=1)
    rot = row_tf[r_idx, :3, :3]
    trans = row_tf[r_idx, :3, 3]
    pts = np.einsum("mij,mj->mi", rot, local) + trans
    return Scan(
        points_base=pts.astype(np.float32),
        range_image_m=image.astype(np.float32),
        beam_angles_rad=angles.astype(np.float32),
        row_transforms=row_tf.copy(),
        point_row=r_idx.astype(np.int32),
        point_col=c_idx.astype(np.int32),
    )


class LineAccumulator:
    """Collects the laser lines of a scan as they stream in, then assembles them (001 sec 3.2).

    The scan action of the service feeds every line it receives while the tilt (or the
    carriage) moves, with the encoder tilt and carriage height stamped on the line; `finish`
    transforms each line with its own laser->base transform. `row` is the plan's row of the
    line (TiltPlan.row_of_line); omit it for one row per line.
    """

    def __init__(self) -> None:
        self._ranges: list[np.ndarray] = []
        self._tilt: list[float] = []
        self._height: list[float] = []
        self._row: list[int] = []
        self._angle_min: float | None = None
        self._inc: float | None = None

    def __len__(self) -> int:
        return len(self._ranges)

    def add(self, ranges_m: np.ndarray, angle_min_rad: float, angle_increment_rad: float, tilt_rad: float,
            carriage_height_m: float, row: int | None = None) -> None:
        r = np.asarray(ranges_m, dtype=np.float32).ravel()
        if self._angle_min is None:
            self._angle_min, self._inc = float(angle_min_rad), float(angle_increment_rad)
        elif (abs(angle_min_rad - self._angle_min) > 1e-9 or abs(angle_increment_rad - self._inc) > 1e-12
              or len(r) != len(self._ranges[0])):
            raise ValueError("all lines of a scan must share the beam geometry")
        self._ranges.append(r)
        self._tilt.append(float(tilt_rad))
        self._height.append(float(carriage_height_m))
        self._row.append(len(self._row) if row is None else int(row))

    def rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(row ids, mean tilt (rad), mean carriage height (m)) of the rows collected so far."""
        row = np.asarray(self._row)
        ids = np.unique(row)
        tilt, height = np.asarray(self._tilt), np.asarray(self._height)
        return ids, np.array([tilt[row == r].mean() for r in ids]), np.array([height[row == r].mean() for r in ids])

    def finish(self, laser_in_base_fn, hfov_rad: float, average: bool = False,
               range_min_m: float = 0.1, range_max_m: float = 30.0, hfov_center_rad: float = 0.0) -> Scan:
        """Assemble; laser_in_base_fn(carriage_height_m, tilt_rad) -> 4x4 (services.common.robot).
        ``hfov_center_rad`` centres the horizontal field of view on an azimuth (0 = ahead)."""
        if not self._ranges:
            raise ValueError("no laser lines collected")
        tfs = np.stack([laser_in_base_fn(h, t) for h, t in zip(self._height, self._tilt)])
        return assemble_scan(np.stack(self._ranges), self._angle_min, self._inc, tfs, hfov_rad,
                             np.asarray(self._row), average, range_min_m, range_max_m, hfov_center_rad)
