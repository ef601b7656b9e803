"""The UAV's depth camera: a frame rendered from the *true* city by exact ray casting.

Paper Sec. III-B (i) "an onboard visual sensor to capture video" and Sec. V-A (FOV 120 deg).
The camera is a gimbal-stabilised azimuth/elevation ray grid (a depth-sensor abstraction,
like a scanning range camera): ``width_px`` columns span the horizontal FOV and ``height_px``
rows the vertical FOV, *inclusively*: column 0 looks ``fov_h/2`` left of the heading, the last
column ``fov_h/2`` right of it, row 0 ``fov_v/2`` above the pitched axis, the last row
``fov_v/2`` below it (a single column or row looks along the axis). The heading is, by default,
the direction of the velocity; ``pitch_deg`` (negative = down) tilts the axis.

Ray of row i, column j in the world frame (x east, y north, z up), with azimuth
``az_j = yaw + a_j`` (a left positive) and elevation ``el_i = pitch + e_i``:
``d = (cos el cos az, cos el sin az, sin el)``. Every ray stays inside (-90, 90) deg of elevation
(``|pitch| + fov_v/2 < 90``). Columns share an azimuth, which the exact caster exploits
(:func:`ecaaf.geometry.raycast.cast_grid`; per-ray walk: :func:`~ecaaf.geometry.raycast.cast_rays`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ecaaf.config import VisionConfig
from ecaaf.errors import InputError
from ecaaf.geometry.raycast import KIND_GROUND, KIND_ROOF, KIND_WALL, TraceResult, TraceScratch, cast_grid
from ecaaf.world.city import City


@dataclass(frozen=True, eq=False)
class DepthFrame:
    """One rendered depth frame (arrays are ``(height_px, width_px)``, row 0 = top).

    ``range_m``: distance to the hit, ``inf`` where nothing was hit within ``max_range_m`` or
    the ray left the mapped area. ``hit_m``: hit points in world coordinates (NaN where no hit).
    ``kind``: :data:`ecaaf.geometry.raycast.KIND_NAMES` codes. ``trace`` keeps the per-ray path
    lengths and the per-cell evidence (exact readings, wall lower bounds, free-space upper
    bounds) of the true pose, which noise-free SLAM uses directly.
    """

    position_m: NDArray[np.float64]  # true camera position (3,)
    yaw_rad: float
    pitch_rad: float
    directions: NDArray[np.float64]  # (H, W, 3) unit rays, world frame
    range_m: NDArray[np.float64]  # (H, W)
    hit_m: NDArray[np.float64]  # (H, W, 3)
    kind: NDArray[np.int8]  # (H, W)
    hit_ix: NDArray[np.int64]  # (H, W), -1 without a hit
    hit_iy: NDArray[np.int64]
    max_range_m: float
    cell_m: float
    map_shape: tuple[int, int]
    frame_bits: float  # size of the frame when offloaded (paper Sec. IV-B: 1 Mbit)
    trace: TraceResult

    @property
    def hit(self) -> NDArray[np.bool_]:
        return np.isfinite(self.range_m)

    @property
    def rays(self) -> int:
        return int(self.range_m.size)


class DepthCamera:
    """Depth camera of :class:`VisionConfig` geometry; ``render`` casts every ray of one frame."""

    def __init__(self, cfg: VisionConfig) -> None:
        # VisionConfig validates its own fields; a model built with model_construct() is not
        # validated, so re-check what the ray geometry relies on.
        for name, value, lo, hi in (
            ("fov_h_deg", cfg.fov_h_deg, 0.0, 180.0),
            ("fov_v_deg", cfg.fov_v_deg, 0.0, 180.0),
        ):
            if not (lo < value < hi):
                raise InputError(f"vision.{name} must lie in (0, 180) deg (got {value})")
        for name, ivalue in (("width_px", cfg.width_px), ("height_px", cfg.height_px)):
            if ivalue < 1:
                raise InputError(f"vision.{name} must be a positive number of rays (got {ivalue})")
        if not cfg.max_range_m > 0:
            raise InputError(f"vision.max_range_m must be positive (got {cfg.max_range_m})")
        if not cfg.frame_bits > 0:
            raise InputError(f"vision.frame_bits must be positive (got {cfg.frame_bits})")
        if abs(cfg.pitch_deg) + cfg.fov_v_deg / 2.0 >= 90.0:
            raise InputError(
                f"vision.pitch_deg ({cfg.pitch_deg}) +- fov_v_deg/2 ({cfg.fov_v_deg / 2}) must stay inside"
                " (-90, 90) deg of elevation"
            )
        self.cfg = cfg
        self._scratch: TraceScratch | None = None
        self._az_offsets_rad = np.deg2rad(_span(cfg.fov_h_deg, cfg.width_px))  # + left
        self._elevations_rad = np.deg2rad(cfg.pitch_deg + _span(cfg.fov_v_deg, cfg.height_px))
        # the elevations' trigonometry is fixed by the configuration: once, not per frame
        el = self._elevations_rad[:, None]
        self._cos_el, self._sin_el = np.cos(el), np.sin(el)

    def ray_directions(self, yaw_rad: float) -> NDArray[np.float64]:
        """World-frame unit rays (H, W, 3) for heading ``yaw_rad`` (from +x, counter-clockwise)."""
        az = yaw_rad + self._az_offsets_rad
        cos_el = self._cos_el
        d = np.empty((cos_el.shape[0], az.shape[0], 3))
        d[..., 0] = cos_el * np.cos(az)
        d[..., 1] = cos_el * np.sin(az)
        d[..., 2] = self._sin_el
        return d

    def render(
        self,
        city: City,
        position_m: NDArray[np.float64],
        yaw_rad: float | None = None,
        *,
        velocity_mps: NDArray[np.float64] | None = None,
    ) -> DepthFrame:
        """Render a frame at ``position_m``; heading ``yaw_rad`` or, if omitted, along ``velocity_mps``.

        Raises :class:`InputError` for a position outside the map, at or below the roof under it
        (inside a building or the ground), or a heading that cannot be determined.
        """
        pos = np.asarray(position_m, dtype=np.float64).reshape(-1)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise InputError("position_m must be three finite coordinates (x, y, z) in metres")
        sx, sy = city.size_m
        if not (0 <= pos[0] <= sx and 0 <= pos[1] <= sy):
            raise InputError(
                f"position_m = ({pos[0]:.3f}, {pos[1]:.3f}) lies outside the map [0, {sx}] x [0, {sy}] m"
            )
        roof = float(city.height_at(pos[:2]))
        if not pos[2] > roof:
            what = "inside a building" if roof > 0 else "at or below the ground"
            raise InputError(f"position_m z = {pos[2]:.3f} m is {what} (roof under it at {roof:.3f} m)")
        yaw = _heading(yaw_rad, velocity_mps)
        if self._scratch is None or self._scratch.shape != city.shape:
            self._scratch = TraceScratch(city.shape)
        dirs = self.ray_directions(yaw)
        flat_dirs = dirs.reshape(-1, 3)
        tr = cast_grid(
            city.heights_m,
            city.cell_m,
            pos,
            yaw + self._az_offsets_rad,
            self._elevations_rad,
            self.cfg.max_range_m,
            self._scratch,
        )
        hit = (tr.kind == KIND_GROUND) | (tr.kind == KIND_ROOF) | (tr.kind == KIND_WALL)
        rng = np.where(hit, tr.length_m, np.inf)
        # pos + length * direction, one coordinate at a time: the same operations as the (N, 3)
        # broadcast, whose 3-long inner loop made it a third of the frame's time
        pts = np.empty_like(flat_dirs)
        for c in range(3):
            np.multiply(tr.length_m, flat_dirs[:, c], out=pts[:, c])
            pts[:, c] += pos[c]
        pts[~hit] = np.nan
        hw = dirs.shape[:2]
        return DepthFrame(
            position_m=pos.copy(),
            yaw_rad=yaw,
            pitch_rad=math.radians(self.cfg.pitch_deg),
            directions=dirs,
            range_m=rng.reshape(hw),
            hit_m=pts.reshape((*hw, 3)),
            kind=tr.kind.reshape(hw),
            hit_ix=tr.hit_ix.reshape(hw),
            hit_iy=tr.hit_iy.reshape(hw),
            max_range_m=float(self.cfg.max_range_m),
            cell_m=float(city.cell_m),
            map_shape=city.shape,
            frame_bits=float(self.cfg.frame_bits),
            trace=tr,
        )


def _span(fov_deg: float, n: int) -> NDArray[np.float64]:
    """n angles from +fov/2 down to -fov/2 inclusive (one ray: the axis)."""
    if n == 1:
        return np.zeros(1)
    return np.linspace(fov_deg / 2.0, -fov_deg / 2.0, n)


def _heading(yaw_rad: float | None, velocity_mps: NDArray[np.float64] | None) -> float:
    if yaw_rad is not None:
        if not math.isfinite(yaw_rad):
            raise InputError(f"yaw_rad must be finite (got {yaw_rad})")
        return float(yaw_rad)
    if velocity_mps is None:
        raise InputError("render needs yaw_rad or velocity_mps (the camera looks along the velocity)")
    v = np.asarray(velocity_mps, dtype=np.float64).reshape(-1)
    if v.shape not in ((2,), (3,)) or not np.all(np.isfinite(v)):
        raise InputError("velocity_mps must be two or three finite components, m/s")
    if math.hypot(v[0], v[1]) < 1e-9:
        raise InputError("velocity_mps has no horizontal component: pass yaw_rad explicitly")
    return math.atan2(v[1], v[0])
