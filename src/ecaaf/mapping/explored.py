"""ExploredMap: what the UAV knows of the city (paper Sec. IV-A, "explored 3D map").

A 2.5D raster on the city's grid that keeps, per cell, an interval that surely contains the
roof height: ``lower_m <= true height <= upper_m``.

- never observed: ``lower_m = 0``, ``upper_m = prior_max_m`` (the tallest building thought
  possible) — the cell is *unknown*;
- a ray that ends on the ground or a roof measures the height exactly: ``lower = upper = h`` —
  the cell is *known*;
- a ray that hits a wall at height z proves ``h >= z`` (raises ``lower_m``);
- a ray that crosses the cell's column at height z without hitting proves ``h <= z``
  (lowers ``upper_m``).

``known = (lower_m == upper_m)`` and ``heights_m`` (NaN where unknown) give the plain
"height + known mask" view. The LoS engine uses the interval directly: a segment below
``lower_m`` is surely blocked (NLoS), one above ``upper_m`` everywhere is surely clear (LoS),
anything else is *assumed LoS* (paper: unknown space is assumed LoS until CSI says otherwise).

The map never holds a cell that was not observed: bounds move only through the ``observe_*``
methods and :meth:`ExploredMap.merge` (one frame's SLAM features, ``ecaaf.vision.slam``: exact,
then lower, then upper evidence), each of which returns exactly the cells whose interval
changed so that the radio map can update incrementally.

Conflict rule (noisy poses can give contradicting evidence): intervals only shrink; hits
(exact heights and wall hits) are direct measurements of matter and win over free-space
passes, and a wall hit more than ``EXACT_CONTRADICTION_M`` above an exact height voids that
height, because a false "free" is the unsafe error. A new exact height replaces an older exact
height unless it comes from a lower-quality source (onboard SLAM never overwrites edge SLAM).
"""

from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from ecaaf.config.resources import check_memory
from ecaaf.errors import InputError
from ecaaf.io import NPZ_READ_ERRORS, atomic_write, npz_declared_arrays

#: The arrays of a saved explored map (:meth:`ExploredMap.save`).
_SAVED = ("lower_m", "upper_m", "quality", "cell_m", "prior_max_m")

#: Observation quality levels: higher may overwrite lower, never the reverse.
QUALITY_NONE = 0
QUALITY_LOCAL = 1
QUALITY_EDGE = 2
QUALITY_TRUTH = 3
#: How far above an exact height a wall hit must lie to void it (onboard pose noise is 0.5 m).
EXACT_CONTRADICTION_M = 1.0

Cells = tuple[NDArray[np.intp], NDArray[np.intp]]


class SlamFeaturesLike(Protocol):
    """What :meth:`ExploredMap.merge` reads (``ecaaf.vision.slam.SlamFeatures`` provides it)."""

    @property
    def ix(self) -> NDArray[np.intp]: ...

    @property
    def iy(self) -> NDArray[np.intp]: ...

    @property
    def heights_m(self) -> NDArray[np.float64]: ...

    @property
    def lower_ix(self) -> NDArray[np.intp]: ...

    @property
    def lower_iy(self) -> NDArray[np.intp]: ...

    @property
    def lower_m(self) -> NDArray[np.float64]: ...

    @property
    def free_ix(self) -> NDArray[np.intp]: ...

    @property
    def free_iy(self) -> NDArray[np.intp]: ...

    @property
    def free_upper_m(self) -> NDArray[np.float64]: ...

    @property
    def quality(self) -> int: ...

    @property
    def map_shape(self) -> tuple[int, int]: ...


@dataclass(eq=False)
class ExploredMap:
    cell_m: float
    lower_m: NDArray[np.float64]  # (nx, ny) proven lower bound of the roof height
    upper_m: NDArray[np.float64]  # (nx, ny) proven upper bound of the roof height
    quality: NDArray[np.int8]  # (nx, ny) quality of the last exact height, 0 = none
    prior_max_m: float  # upper bound of never-observed cells

    @classmethod
    def empty(cls, shape: tuple[int, int], cell_m: float, prior_max_m: float) -> ExploredMap:
        if prior_max_m <= 0:
            raise InputError("prior_max_m must be positive")
        return cls(
            cell_m,
            np.zeros(shape, dtype=np.float64),
            np.full(shape, float(prior_max_m), dtype=np.float64),
            np.zeros(shape, dtype=np.int8),
            float(prior_max_m),
        )

    @classmethod
    def from_truth(cls, heights_m: NDArray[np.float64], cell_m: float) -> ExploredMap:
        """A fully known map (GlobeMap's belief, or a test's ground truth)."""
        h = np.array(heights_m, dtype=np.float64)
        return cls(
            cell_m, h, h.copy(), np.full(h.shape, QUALITY_TRUTH, dtype=np.int8), float(max(h.max(), 1.0))
        )

    # -- views -------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.lower_m.shape[0]), int(self.lower_m.shape[1]))

    @property
    def known(self) -> NDArray[np.bool_]:
        return self.lower_m == self.upper_m

    @property
    def heights_m(self) -> NDArray[np.float64]:
        """Exact heights of known cells, NaN elsewhere."""
        return np.where(self.known, self.lower_m, np.nan)

    @property
    def observed(self) -> NDArray[np.bool_]:
        """Cells with any evidence at all (a bound moved away from the prior)."""
        return (self.lower_m > 0) | (self.upper_m < self.prior_max_m)

    def unobserved_upper_m(self) -> NDArray[np.float64]:
        """Upper height bounds of the cells whose height is not known exactly, -inf where it is:
        what a UAV must stop before when mapped buildings are its policy's to avoid."""
        return np.where(self.known, -np.inf, self.upper_m)

    def coverage(self) -> float:
        """Fraction of cells whose height is known exactly."""
        # the count over the size: the float known.mean() gives (an exact integer sum divided
        # once), at a third of its cost (the mission asks after every merge)
        return np.count_nonzero(self.known) / self.lower_m.size

    def copy(self) -> ExploredMap:
        return ExploredMap(
            self.cell_m, self.lower_m.copy(), self.upper_m.copy(), self.quality.copy(), self.prior_max_m
        )

    # -- evidence ------------------------------------------------------------------------------
    def observe_exact(
        self,
        ix: NDArray[np.intp],
        iy: NDArray[np.intp],
        heights_m: NDArray[np.float64],
        quality: int = QUALITY_EDGE,
    ) -> Cells:
        """Cells whose roof (or ground, 0) was measured; within one call the highest reading wins."""
        flat, h = self._reduce(ix, iy, heights_m, highest=True)
        return self._cells(self._apply_exact(flat, h, quality))

    def observe_lower(
        self,
        ix: NDArray[np.intp],
        iy: NDArray[np.intp],
        heights_m: NDArray[np.float64],
        quality: int = QUALITY_EDGE,
    ) -> Cells:
        """Wall hits: the roof is at least this high; a hit above ``upper_m`` resets it to the
        prior, and one clearly above an exact height of at most this ``quality`` voids it."""
        flat, h = self._reduce(ix, iy, heights_m, highest=True)
        return self._cells(self._apply_lower(flat, h, quality))

    def observe_upper(
        self, ix: NDArray[np.intp], iy: NDArray[np.intp], heights_m: NDArray[np.float64]
    ) -> Cells:
        """Free-space passes: the roof is at most this high (never below the proven lower bound)."""
        flat, h = self._reduce(ix, iy, heights_m, highest=False)
        return self._cells(self._apply_upper(flat, h))

    def merge(self, features: SlamFeaturesLike) -> Cells:
        """Fuse one frame's SLAM features (paper Sec. IV-A: "merges new map features into the local map").

        Same rules as calling :meth:`observe_exact` (at the features' quality), then
        :meth:`observe_lower`, then :meth:`observe_upper`: exact readings first, so that within
        one frame a measurement of matter is never undone by a free-space pass. Features hold
        each cell at most once per kind (SLAM reduces them), so no sort is needed. Returns the
        union of the cells whose interval changed, sorted by flat index.
        """
        nx, ny = self.shape
        if tuple(features.map_shape) != (nx, ny):
            raise InputError(
                f"merge: features are on a {tuple(features.map_shape)} grid, the map is {(nx, ny)}"
            )
        parts = (
            (features.ix, features.iy, features.heights_m),
            (features.lower_ix, features.lower_iy, features.lower_m),
            (features.free_ix, features.free_iy, features.free_upper_m),
        )
        flats = []
        for ix, iy, h in parts:
            ix = np.asarray(ix, dtype=np.intp)
            iy = np.asarray(iy, dtype=np.intp)
            h = np.asarray(h, dtype=np.float64)
            if not (ix.shape == iy.shape == h.shape):
                raise InputError("merge: feature index and height arrays differ in length")
            if ix.size and (ix.min() < 0 or iy.min() < 0 or ix.max() >= nx or iy.max() >= ny):
                raise InputError("merge: feature cell index outside the map")
            if h.size and (not np.all(np.isfinite(h)) or h.min() < 0):
                raise InputError("merge: feature heights must be finite and non-negative")
            flats.append((ix * ny + iy, h))
        changed = np.zeros(nx * ny, dtype=bool)
        changed[self._apply_exact(*flats[0], int(features.quality))] = True
        changed[self._apply_lower(*flats[1], int(features.quality))] = True
        changed[self._apply_upper(*flats[2])] = True
        return self._cells(np.flatnonzero(changed))

    # rules on unique flat indices; each returns the flat indices that changed
    def _apply_exact(self, flat: NDArray[np.intp], h: NDArray[np.float64], quality: int) -> NDArray[np.intp]:
        lo, up, q = self.lower_m.ravel(), self.upper_m.ravel(), self.quality.ravel()
        allowed = q[flat] <= quality
        flat, h = flat[allowed], h[allowed]
        changed = (lo[flat] != h) | (up[flat] != h)
        lo[flat] = h
        up[flat] = h
        q[flat] = quality
        return flat[changed]

    def _apply_lower(self, flat: NDArray[np.intp], h: NDArray[np.float64], quality: int) -> NDArray[np.intp]:
        lo, up, q = self.lower_m.ravel(), self.upper_m.ravel(), self.quality.ravel()
        # An exact height is not revised by a bound, unless a wall hit lies clearly above it:
        # matter was measured where the reading said free, so the reading was wrong (a noisy
        # onboard pose put ground hits in a 70 m building's corner cells, mapped them "known
        # ground", ignored the wall hits after it, and the UAV flew in: campaign test 8 /
        # Baseline with last session's MPC settings). The cell then holds the hit as its
        # lower bound and the prior above, like a contradicted free-space pass. Only hits of at
        # least the reading's quality count: noisy onboard hits never void exact edge heights.
        exact = q[flat] > QUALITY_NONE
        wrong = exact & (q[flat] <= quality) & (h > lo[flat] + EXACT_CONTRADICTION_M)
        q[flat[wrong]] = QUALITY_NONE
        up[flat[wrong]] = self.prior_max_m
        keep = ~exact | wrong
        flat, h = flat[keep], h[keep]
        new_lo = np.maximum(lo[flat], h)
        # A hit above the proven upper bound means an earlier free-space pass was wrong (noisy
        # pose): the roof is then only known to be at least the hit, so the upper bound returns
        # to the prior instead of collapsing onto the hit (which would claim a wrong exact height).
        new_up = np.where(new_lo > up[flat], self.prior_max_m, up[flat])
        changed = (new_lo != lo[flat]) | (new_up != up[flat])
        lo[flat] = new_lo
        up[flat] = new_up
        return flat[changed]

    def _apply_upper(self, flat: NDArray[np.intp], h: NDArray[np.float64]) -> NDArray[np.intp]:
        lo, up = self.lower_m.ravel(), self.upper_m.ravel()
        exact = self.quality.ravel()[flat] > QUALITY_NONE
        flat, h = flat[~exact], h[~exact]
        new_up = np.maximum(np.minimum(up[flat], h), lo[flat])
        changed = new_up != up[flat]
        up[flat] = new_up
        return flat[changed]

    def _reduce(
        self, ix: NDArray[np.intp], iy: NDArray[np.intp], h: NDArray[np.float64], highest: bool
    ) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
        ix = np.asarray(ix, dtype=np.intp).ravel()
        iy = np.asarray(iy, dtype=np.intp).ravel()
        hv = np.asarray(h, dtype=np.float64).ravel()
        if not (ix.shape == iy.shape == hv.shape):
            raise InputError("observe: ix, iy and heights_m must have the same length")
        if ix.size == 0:
            return ix, hv
        nx, ny = self.shape
        if ix.min() < 0 or iy.min() < 0 or ix.max() >= nx or iy.max() >= ny:
            raise InputError("observe: cell index outside the map")
        if not np.all(np.isfinite(hv)) or hv.min() < 0:
            raise InputError("observe: heights must be finite and non-negative")
        flat = ix * ny + iy
        order = np.lexsort((-hv if highest else hv, flat))
        flat, hv = flat[order], hv[order]
        first = np.ones(flat.size, dtype=bool)
        first[1:] = flat[1:] != flat[:-1]
        return flat[first], hv[first]

    def _cells(self, flat: NDArray[np.intp]) -> Cells:
        ny = self.shape[1]
        return flat // ny, flat % ny

    # -- persistence ---------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write a compressed ``.npz``: lower_m, upper_m, quality, cell_m, prior_max_m."""

        def write(fh: object) -> None:
            np.savez_compressed(
                fh,  # type: ignore[arg-type]
                lower_m=self.lower_m,
                upper_m=self.upper_m,
                quality=self.quality,
                cell_m=np.float64(self.cell_m),
                prior_max_m=np.float64(self.prior_max_m),
            )

        atomic_write(Path(path), write)

    @classmethod
    def load(
        cls, path: str | Path, shape: tuple[int, int] | None = None, cell_m: float | None = None
    ) -> ExploredMap:
        """Read a map saved by :meth:`save`; check it against the expected grid when given.

        The arrays' shapes and dtypes are read from their headers and checked (against ``shape``,
        and their inflated size against the memory cap, :mod:`ecaaf.config.resources`) before
        any array is inflated: a small archive can declare arrays of many GiB."""
        p = Path(path)
        if not p.is_file():
            raise InputError(f"explored-map file not found: {p}")
        if not zipfile.is_zipfile(p):  # np.load would take other bytes for a pickle or .npy
            raise InputError(f"{p}: not an ecaaf explored-map file (not an .npz archive)")
        declared = npz_declared_arrays(p, "an ecaaf explored-map file")
        missing = [k for k in _SAVED if k not in declared]
        if missing:
            raise InputError(f"{p}: not an ecaaf explored-map file (no array {missing[0]!r})")
        grid = [declared[k][0] for k in ("lower_m", "upper_m", "quality")]
        if len(grid[0]) != 2 or len(set(grid)) != 1:
            raise InputError(f"{p}: arrays lower_m/upper_m/quality must be 2-D and of one shape")
        if shape is not None and tuple(grid[0]) != tuple(shape):
            raise InputError(f"{p}: explored map has shape {tuple(grid[0])}, the city grid is {tuple(shape)}")
        if any(declared[k][0] != () for k in ("cell_m", "prior_max_m")):
            raise InputError(f"{p}: cell_m and prior_max_m must be scalars")
        for k in _SAVED:
            kinds = "biu" if k == "quality" else "biuf"
            if np.dtype(declared[k][1]).kind not in kinds:
                raise InputError(
                    f"{p}: array {k!r} has dtype {declared[k][1]}, not {'an integer' if k == 'quality' else 'a number'}"
                )
        # Inflated, then converted to float64 / int8 beside the file's arrays.
        cells = int(np.prod(grid[0]))
        check_memory(sum(declared[k][2] for k in _SAVED) + cells * 17, f"explored map {p}")
        try:
            with np.load(p, allow_pickle=False) as z:
                lower, upper, quality = z["lower_m"], z["upper_m"], z["quality"]
                c, prior = float(z["cell_m"]), float(z["prior_max_m"])
        except NPZ_READ_ERRORS as err:
            # EOFError too: click would turn it into an "aborted" exit instead of this message
            raise InputError(f"{p}: not an ecaaf explored-map file ({type(err).__name__}: {err})") from None
        if lower.ndim != 2 or lower.shape != upper.shape or lower.shape != quality.shape:
            raise InputError(f"{p}: arrays lower_m/upper_m/quality must be 2-D and of one shape")
        if shape is not None and tuple(lower.shape) != tuple(shape):
            raise InputError(
                f"{p}: explored map has shape {tuple(lower.shape)}, the city grid is {tuple(shape)}"
            )
        if cell_m is not None and abs(c - cell_m) > 1e-9:
            raise InputError(f"{p}: explored map has {c} m cells, the city grid has {cell_m} m")
        return cls.from_arrays(lower, upper, quality, c, prior, str(p))

    @classmethod
    def from_arrays(
        cls,
        lower_m: NDArray[np.floating],
        upper_m: NDArray[np.floating],
        quality: NDArray[np.integer],
        cell_m: float,
        prior_max_m: float,
        source: str = "explored map",
    ) -> ExploredMap:
        """A map from its arrays (copies), checked as :meth:`load` checks a file's; errors are
        an :class:`InputError` "``source``: ..."."""
        lower, upper, c, prior = lower_m, upper_m, cell_m, prior_max_m
        if lower.ndim != 2 or lower.shape != upper.shape or lower.shape != quality.shape:
            raise InputError(f"{source}: arrays lower_m/upper_m/quality must be 2-D and of one shape")
        if (
            not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)))
            or np.any(lower < 0)
            or np.any(lower > upper)
        ):
            raise InputError(f"{source}: bounds must be finite with 0 <= lower_m <= upper_m")
        if not (math.isfinite(c) and c > 0 and math.isfinite(prior) and prior >= 0):
            raise InputError(
                f"{source}: cell_m must be a positive and prior_max_m a non-negative finite number"
            )
        if np.any(quality < np.iinfo(np.int8).min) or np.any(quality > np.iinfo(np.int8).max):
            raise InputError(f"{source}: quality must fit in int8")
        return cls(
            float(c),
            np.array(lower, dtype=np.float64),
            np.array(upper, dtype=np.float64),
            np.array(quality, dtype=np.int8),
            float(prior),
        )
