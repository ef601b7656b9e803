"""SLAM results as map features: what the edge server (or the onboard SLAM) returns per frame.

Paper Sec. III-B (i)-(ii): the ES extracts "map features and localization results" from the
offloaded video and sends them back on the downlink; Sec. V ("local vs. cloud processing"):
onboard SLAM "is simpler and has inferior map quality". SLAM itself is not re-implemented
(the paper defers to Kim & Sukkarieh 2007); it is emulated from the depth frame:

- **pose**: the estimate ``p_hat = p + e``, ``e ~ N(0, sigma^2 I_3)`` (``sigma`` =
  ``VisionConfig.pose_noise_m`` at the edge, ``local_pose_noise_m`` onboard). Every measured
  point is expressed in the estimated frame, so the whole frame shifts by the same ``e``
  (features shift consistently; heights are clipped at the ground, 0);
- **exact heights**: cells whose roof or ground a ray hit (height = z of the hit point);
- **lower bounds**: cells whose wall a ray hit (the roof is at least the hit height);
- **upper bounds (free space)**: cells a ray crossed above the roof (the roof is at most the
  lowest ray height there);
- **inferior onboard quality**: every ``local_decimation``-th ray per image axis, hits beyond
  ``local_max_range_m`` unseen (the ray is free only up to that range), more pose noise.

**Feature-message encoding** (it travels on the downlink; :func:`feature_message_bits`): a
header of ``HEADER_BITS`` = 224 bit (pose estimate 3 x float32, frame id uint32, three record
counts uint32), then three sections (exact, lower, upper). A section lists its cells in
increasing flat raster index ``ix*ny + iy``; the index is sent as the gap to the previous one
(the first as index + 1), Elias-gamma coded (``2 floor(log2 g) + 1`` bit: neighbouring cells
cost 1-5 bit instead of a fixed 18 bit for 400 x 400), followed by the height quantised to
``HEIGHT_QUANTUM_M`` = 1 cm in ``HEIGHT_BITS`` = 18 bit (0 ... 2621.43 m). The code is
lossless for the indices and decodable; the size is that of the actual records. Quantisation
is applied to the values themselves: exact heights round to nearest (error <= 0.5 cm), lower
bounds round down and upper bounds round up, so the bounds stay valid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from ecaaf.config import VisionConfig
from ecaaf.errors import InputError
from ecaaf.geometry.raycast import (
    KIND_EXIT,
    KIND_NONE,
    TraceResult,
    TraceScratch,
    carve_segments,
)
from ecaaf.mapping.explored import QUALITY_EDGE, QUALITY_LOCAL
from ecaaf.vision.camera import DepthFrame

HEADER_BITS = 224
HEIGHT_QUANTUM_M = 0.01
HEIGHT_BITS = 18
_HEIGHT_MAX_CODE = 2**HEIGHT_BITS - 1

Mode = Literal["edge", "local"]


@dataclass(frozen=True, eq=False)
class SlamFeatures:
    """Map features of one frame, in the SLAM's (estimated) frame; heights in metres.

    ``ix, iy, heights_m``: cells whose height was measured exactly (roof or ground seen).
    ``lower_ix, lower_iy, lower_m``: wall hits (``h >= lower_m``).
    ``free_ix, free_iy, free_upper_m``: free-space passes (``h <= free_upper_m``).
    Each cell appears at most once per evidence kind.
    """

    ix: NDArray[np.intp]
    iy: NDArray[np.intp]
    heights_m: NDArray[np.float64]
    lower_ix: NDArray[np.intp]
    lower_iy: NDArray[np.intp]
    lower_m: NDArray[np.float64]
    free_ix: NDArray[np.intp]
    free_iy: NDArray[np.intp]
    free_upper_m: NDArray[np.float64]
    pose_m: NDArray[np.float64]  # estimated camera position (3,)
    true_pose_m: NDArray[np.float64]  # for evaluation only: the simulator's truth
    quality: int  # ecaaf.mapping.explored.QUALITY_EDGE or QUALITY_LOCAL
    source: Mode
    size_bits: int
    map_shape: tuple[int, int]

    @property
    def records(self) -> int:
        return int(self.ix.size + self.lower_ix.size + self.free_ix.size)


def elias_gamma_bits(gaps: NDArray[np.int64]) -> int:
    """Total Elias-gamma code length of positive integers: sum of ``2 floor(log2 g) + 1``."""
    g = np.asarray(gaps, dtype=np.int64)
    if g.size == 0:
        return 0
    if g.min() < 1:
        raise InputError("Elias-gamma codes need positive integers")
    # floor(log2 g) exactly: frexp gives g = m 2^e with m in [0.5, 1) (exact for g < 2^53)
    nbits = np.frexp(g.astype(np.float64))[1].astype(np.int64) - 1
    return int(np.sum(2 * nbits + 1))


def section_bits(flat_sorted: NDArray[np.int64]) -> int:
    """Bits of one section: gap-coded increasing flat indices plus an 18-bit height each."""
    f = np.asarray(flat_sorted, dtype=np.int64)
    if f.size == 0:
        return 0
    gaps = np.diff(f, prepend=-1)
    return elias_gamma_bits(gaps) + HEIGHT_BITS * int(f.size)


def feature_message_bits(
    exact_flat: NDArray[np.int64], lower_flat: NDArray[np.int64], free_flat: NDArray[np.int64]
) -> int:
    """Size of a feature message, bit (module doc): header + three gap-coded sections."""
    return HEADER_BITS + sum(
        section_bits(np.sort(np.asarray(f, dtype=np.int64))) for f in (exact_flat, lower_flat, free_flat)
    )


def quantise_nearest(h_m: NDArray[np.float64]) -> NDArray[np.float64]:
    q = np.clip(np.rint(h_m / HEIGHT_QUANTUM_M), 0, _HEIGHT_MAX_CODE)
    return q * HEIGHT_QUANTUM_M


def quantise_down(h_m: NDArray[np.float64]) -> NDArray[np.float64]:
    q = np.clip(np.floor(h_m / HEIGHT_QUANTUM_M), 0, _HEIGHT_MAX_CODE)
    return q * HEIGHT_QUANTUM_M


def quantise_up(h_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """Round up; returns +inf where the code would overflow (such a bound carries no record)."""
    q = np.ceil(h_m / HEIGHT_QUANTUM_M)
    return np.where(q > _HEIGHT_MAX_CODE, np.inf, np.maximum(q, 0) * HEIGHT_QUANTUM_M)


class SlamProcessor:
    """Emulated SLAM of one quality (``mode``): ``process(frame)`` gives :class:`SlamFeatures`.

    ``rng`` draws the pose noise (derive it with ``scenario.rng("vision", mode)``).
    """

    def __init__(self, cfg: VisionConfig, mode: Mode, rng: np.random.Generator) -> None:
        if mode not in ("edge", "local"):
            raise InputError(f"SLAM mode must be 'edge' or 'local' (got {mode!r})")
        self.cfg = cfg
        self.mode: Mode = mode
        self.rng = rng
        if mode == "edge":
            self.pose_noise_m = float(cfg.pose_noise_m)
            self.range_m = float(cfg.max_range_m)
            self.decimation = 1
            self.quality = QUALITY_EDGE
        else:
            self.pose_noise_m = float(cfg.local_pose_noise_m)
            self.range_m = min(float(cfg.local_max_range_m), float(cfg.max_range_m))
            self.decimation = int(cfg.local_decimation)
            self.quality = QUALITY_LOCAL
        if self.decimation < 1:
            raise InputError(f"vision.local_decimation must be >= 1 (got {self.decimation})")
        self._scratch: TraceScratch | None = None

    def process(self, frame: DepthFrame, pose_noise_m: float | None = None) -> SlamFeatures:
        """The frame's features; ``pose_noise_m`` (1-sigma, m) replaces the configured pose noise
        for this frame (a pose-noise spike, which the SLAM reports like its covariance: the
        features are eroded for it), None = the configured one."""
        sigma = self.pose_noise_m if pose_noise_m is None else float(pose_noise_m)
        e = self.rng.normal(0.0, sigma, size=3) if sigma > 0 else np.zeros(3, dtype=np.float64)
        full = self.decimation == 1 and self.range_m >= frame.max_range_m
        if full and not np.any(e):
            tr = frame.trace  # same rays, same frame: the camera's own reduction is the answer
            pose = frame.position_m.copy()
        else:
            tr, pose = self._retrace(frame, e)
        return self._features(tr, pose, frame, sigma)

    def _retrace(self, frame: DepthFrame, e: NDArray[np.float64]) -> tuple[TraceResult, NDArray[np.float64]]:
        """Re-bin the kept rays from the estimated pose (the frame shifted by ``e``)."""
        d = self.decimation
        h, w = frame.range_m.shape
        rows = np.arange(0, h, d)
        cols = np.arange(0, w, d)
        dirs = frame.directions[np.ix_(rows, cols)].reshape(-1, 3)
        length = frame.trace.length_m.reshape(h, w)[np.ix_(rows, cols)].ravel().copy()
        kind = frame.kind[np.ix_(rows, cols)].ravel().copy()
        beyond = length > self.range_m
        kind[beyond] = KIND_NONE  # hits beyond the onboard range are not seen...
        length[beyond] = self.range_m  # ...but the ray is known free up to it
        pose = frame.position_m + e
        # an estimate outside the mapped area is held at its edge (the walk starts inside it)
        sx, sy = frame.map_shape[0] * frame.cell_m, frame.map_shape[1] * frame.cell_m
        origin = pose.copy()
        origin[0] = min(max(origin[0], 0.0), np.nextafter(sx, 0.0))
        origin[1] = min(max(origin[1], 0.0), np.nextafter(sy, 0.0))
        if self._scratch is None or self._scratch.shape != frame.map_shape:
            self._scratch = TraceScratch(frame.map_shape)
        kind = np.where(kind == KIND_EXIT, KIND_NONE, kind).astype(np.int8)
        tr = carve_segments(frame.map_shape, frame.cell_m, origin, dirs, length, kind, self._scratch)
        return tr, pose

    def _erode_near_matter(
        self,
        tr: TraceResult,
        frame: DepthFrame,
        has_exact: NDArray[np.bool_],
        has_lower: NDArray[np.bool_],
        has_free: NDArray[np.bool_],
        sigma_m: float,
    ) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """Drop ground and free-space readings within 3 sigma of the localisation error of any
        cell where this frame hit matter (a wall, or a roof above ground).

        A pose error shifts the whole frame: ground seen at the foot of a wall then lands in
        the building's own cells and would claim them free — the one error that can fly the
        UAV into a wall. Readings of matter are kept (a shifted roof or wall is conservative).
        """
        ny = frame.map_shape[1]
        r = math.ceil(3.0 * sigma_m / frame.cell_m) + 1  # + the cell a shift lands in
        cells = tr.cells
        matter = has_lower | (has_exact & (tr.exact_m > 0))
        if r == 0 or not matter.any():
            return has_exact, has_free
        ix, iy = cells // ny, cells % ny
        x0, y0 = int(ix.min()), int(iy.min())
        box = np.zeros((int(ix.max()) - x0 + 1, int(iy.max()) - y0 + 1), dtype=bool)
        box[ix[matter] - x0, iy[matter] - y0] = True
        near = ndimage.binary_dilation(box, structure=np.ones((2 * r + 1, 2 * r + 1), dtype=bool))
        near_cell = near[ix - x0, iy - y0]
        ground = has_exact & (tr.exact_m <= 0)
        return has_exact & ~(ground & near_cell), has_free & ~near_cell

    def _features(
        self, tr: TraceResult, pose: NDArray[np.float64], frame: DepthFrame, sigma_m: float
    ) -> SlamFeatures:
        ny = frame.map_shape[1]
        cells = tr.cells
        has_exact = tr.exact_m > -np.inf
        has_lower = tr.lower_m > -np.inf
        up = quantise_up(tr.upper_m)
        has_free = np.isfinite(up)
        if sigma_m > 0:
            has_exact, has_free = self._erode_near_matter(tr, frame, has_exact, has_lower, has_free, sigma_m)
        ex_cells, lo_cells, fr_cells = cells[has_exact], cells[has_lower], cells[has_free]
        size = feature_message_bits(ex_cells, lo_cells, fr_cells)
        return SlamFeatures(
            ix=(ex_cells // ny).astype(np.intp),
            iy=(ex_cells % ny).astype(np.intp),
            heights_m=quantise_nearest(tr.exact_m[has_exact]),
            lower_ix=(lo_cells // ny).astype(np.intp),
            lower_iy=(lo_cells % ny).astype(np.intp),
            lower_m=quantise_down(tr.lower_m[has_lower]),
            free_ix=(fr_cells // ny).astype(np.intp),
            free_iy=(fr_cells % ny).astype(np.intp),
            free_upper_m=up[has_free],
            pose_m=pose,
            true_pose_m=frame.position_m.copy(),
            quality=self.quality,
            source=self.mode,
            size_bits=size,
            map_shape=frame.map_shape,
        )
