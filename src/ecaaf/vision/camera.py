"""The UAV's depth camera: a frame rendered from the *true* city by exact ray casting.

Paper Sec. III-B (i) "an onboard visual sensor to capture video" and Sec. V-A (FOV 120 deg).
The camera is an equiangular ray grid (a depth sensor abstraction, like a range camera's
per-pixel rays): ``width_px`` columns span the horizontal FOV and ``height_px`` rows the
vertical FOV, *inclusively*: column 0 looks ``+fov_h/2`` to the left of the optical axis,
the last column ``fov_h/2`` to the right, row 0 ``fov_v/2`` above it, the last row ``fov_v/2``
below (a single column or row looks along the axis). The axis is pitched by ``pitch_deg``
(negative = down) and yawed by the heading, by default the direction of the velocity.

Ray directions in the world frame (x east, y north, z up), for azimuth a (left positive) and
elevation e in the camera frame, pitch p and yaw psi:
``d = Rz(psi) Ry(p) (cos e cos a, cos e sin a, sin e)``.
Each ray is cast exactly against the 2.5D raster (:mod:`ecaaf.geometry.raycast`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ecaaf.config import VisionConfig
from ecaaf.errors import InputError
from ecaaf.geometry.raycast import (
    KIND_GROUND,
    KIND_ROOF,
    KIND_WALL,
    TraceResult,
    TraceScratch,
    cast_rays,
)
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
        self.cfg = cfg
        self._scratch: TraceScratch | None = None
        self._local = self._local_directions()

    def _local_directions(self) -> NDArray[np.float64]:
        """Unit rays in the un-pitched, un-yawed camera frame, (H, W, 3)."""
        c = self.cfg
        az = np.deg2rad(_span(c.fov_h_deg, c.width_px))  # + left
        el = np.deg2rad(_span(c.fov_v_deg, c.height_px))  # + up
        e, a = np.meshgrid(el, az, indexing="ij")
        return np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1)

    def ray_directions(self, yaw_rad: float) -> NDArray[np.float64]:
        """World-frame unit rays (H, W, 3) for heading ``yaw_rad`` (from +x, counter-clockwise)."""
        p = math.radians(self.cfg.pitch_deg)
        cp, sp = math.cos(p), math.sin(p)
        cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
        # Ry(p) with positive p tilting the axis up: x' = x cos p - z sin p, z' = x sin p + z cos p
        ry = np.array([[cp, 0.0, -sp], [0.0, 1.0, 0.0], [sp, 0.0, cp]])
        rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        d: NDArray[np.float64] = self._local @ (rz @ ry).T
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
        tr = cast_rays(city.heights_m, city.cell_m, pos, flat_dirs, self.cfg.max_range_m, self._scratch)
        hit = (tr.kind == KIND_GROUND) | (tr.kind == KIND_ROOF) | (tr.kind == KIND_WALL)
        rng = np.where(hit, tr.length_m, np.inf)
        pts = np.where(hit[:, None], pos + tr.length_m[:, None] * flat_dirs, np.nan)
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
