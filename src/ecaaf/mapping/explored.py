"""ExploredMap: what the UAV knows of the city (paper Sec. IV-A, "explored 3D map").

A 2.5D raster on the city's grid: ``heights_m[ix, iy]`` (0 = ground) is meaningful only where
``known[ix, iy]`` is True; unknown cells hold NaN heights so that reading one by mistake
cannot pass for ground. The map never holds a cell that was not observed: cells are written
only through :meth:`ExploredMap.observe`, which reports exactly the cells whose belief changed
so the radio map can update incrementally.

Conflict rule when a cell is observed again: the latest observation wins (it is the freshest
and, from the edge server, the better-localised one), except that an observation flagged as
lower quality (onboard SLAM) never overwrites a cell last written by a higher-quality one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ecaaf.errors import InputError
from ecaaf.io import atomic_write

#: Observation quality levels: higher may overwrite lower, never the reverse.
QUALITY_LOCAL = 1
QUALITY_EDGE = 2
QUALITY_TRUTH = 3


@dataclass(eq=False)
class ExploredMap:
    cell_m: float
    heights_m: NDArray[np.float64]  # (nx, ny); NaN where unknown
    known: NDArray[np.bool_]  # (nx, ny)
    quality: NDArray[np.int8]  # (nx, ny); 0 where unknown

    @classmethod
    def empty(cls, shape: tuple[int, int], cell_m: float) -> ExploredMap:
        return cls(
            cell_m,
            np.full(shape, np.nan, dtype=np.float64),
            np.zeros(shape, dtype=bool),
            np.zeros(shape, dtype=np.int8),
        )

    @classmethod
    def from_truth(cls, heights_m: NDArray[np.float64], cell_m: float) -> ExploredMap:
        """A fully known map (GlobeMap's belief, or a test's ground truth)."""
        h = np.array(heights_m, dtype=np.float64)
        return cls(cell_m, h, np.ones(h.shape, dtype=bool), np.full(h.shape, QUALITY_TRUTH, dtype=np.int8))

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.known.shape[0]), int(self.known.shape[1]))

    def coverage(self) -> float:
        """Fraction of cells known."""
        return float(self.known.mean())

    def copy(self) -> ExploredMap:
        return ExploredMap(self.cell_m, self.heights_m.copy(), self.known.copy(), self.quality.copy())

    def observe(
        self,
        ix: NDArray[np.intp],
        iy: NDArray[np.intp],
        heights_m: NDArray[np.float64],
        quality: int = QUALITY_EDGE,
    ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Merge observed cell heights; return the (ix, iy) of cells whose belief changed.

        Repeated cells inside one call: the highest observed height wins (a roof seen by one ray
        and the street seen past its edge by another cannot both be right for a whole cell; the
        roof is the safe choice).
        """
        ix = np.asarray(ix, dtype=np.intp).ravel()
        iy = np.asarray(iy, dtype=np.intp).ravel()
        h = np.asarray(heights_m, dtype=np.float64).ravel()
        if not (ix.shape == iy.shape == h.shape):
            raise InputError("observe: ix, iy and heights_m must have the same length")
        if ix.size == 0:
            return ix, iy
        nx, ny = self.shape
        if ix.min() < 0 or iy.min() < 0 or ix.max() >= nx or iy.max() >= ny:
            raise InputError("observe: cell index outside the map")
        if not np.all(np.isfinite(h)) or h.min() < 0:
            raise InputError("observe: heights must be finite and non-negative")
        flat = ix * ny + iy
        order = np.lexsort((-h, flat))
        flat, h = flat[order], h[order]
        first = np.ones(flat.size, dtype=bool)
        first[1:] = flat[1:] != flat[:-1]
        flat, h = flat[first], h[first]
        q_old = self.quality.ravel()[flat]
        allowed = q_old <= quality
        flat, h = flat[allowed], h[allowed]
        hv, kv, qv = self.heights_m.ravel(), self.known.ravel(), self.quality.ravel()
        changed = ~kv[flat] | (hv[flat] != h)
        hv[flat] = h
        kv[flat] = True
        qv[flat] = quality
        cf = flat[changed]
        return cf // ny, cf % ny

    def save(self, path: str | Path) -> None:
        """Write a compressed ``.npz`` (heights_m with NaN for unknown, known, quality, cell_m)."""

        def write(fh: object) -> None:
            np.savez_compressed(
                fh,  # type: ignore[arg-type]
                heights_m=self.heights_m,
                known=self.known,
                quality=self.quality,
                cell_m=np.float64(self.cell_m),
            )

        atomic_write(Path(path), write)

    @classmethod
    def load(
        cls, path: str | Path, shape: tuple[int, int] | None = None, cell_m: float | None = None
    ) -> ExploredMap:
        """Read a map saved by :meth:`save`; check it against the expected grid when given."""
        p = Path(path)
        if not p.is_file():
            raise InputError(f"explored-map file not found: {p}")
        try:
            with np.load(p, allow_pickle=False) as z:
                heights, known, quality, c = (
                    z["heights_m"],
                    z["known"],
                    z["quality"],
                    float(z["cell_m"]),
                )
        except (OSError, KeyError, ValueError) as err:
            raise InputError(f"{p}: not an ecaaf explored-map file ({err})") from None
        if heights.ndim != 2 or heights.shape != known.shape or heights.shape != quality.shape:
            raise InputError(f"{p}: arrays heights_m/known/quality must be 2-D and of one shape")
        if shape is not None and tuple(heights.shape) != tuple(shape):
            raise InputError(
                f"{p}: explored map has shape {tuple(heights.shape)}, the city grid is {tuple(shape)}"
            )
        if cell_m is not None and abs(c - cell_m) > 1e-9:
            raise InputError(f"{p}: explored map has {c} m cells, the city grid has {cell_m} m")
        known = known.astype(bool)
        if np.any(~np.isfinite(heights[known])) or np.any(heights[known] < 0):
            raise InputError(f"{p}: known cells must have finite, non-negative heights")
        heights = heights.astype(np.float64)
        heights[~known] = np.nan
        return cls(c, heights, known, quality.astype(np.int8))
