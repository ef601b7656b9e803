"""A mission's map state in one file, for map reuse (paper Sec. VI, "Map reuse").

What a later mission needs to start from what an earlier one learnt of the same city:

- the explored map (:class:`~ecaaf.mapping.explored.ExploredMap`: per cell the proven interval of
  the roof height and the quality of its exact heights);
- the CSI corrections: per base station, the (azimuth, elevation) bins that its CSI verdicts
  marked NLoS for good (:meth:`ecaaf.mapping.radiomap.RadioMap.apply_csi`), with the bin sizes.

The radio maps are *not* stored: a radio map is a function of the explored map, the CSI bins,
the stations and the link model (its incremental update equals a rebuild bit for bit), so the
loading mission rebuilds them, for whichever serving BS it has, with its own link model.

The file is an ``.npz`` archive (numpy, no pickles), written atomically:

=================  =======================  ==============================================
array              dtype, shape             meaning
=================  =======================  ==============================================
``format``         str                      ``"ecaaf-map"``
``format_version`` int64 ()                 :data:`FORMAT_VERSION`
``strategy``       str                      the strategy whose mission made it
``city_shape``     int64 (2,)               the city grid (nx, ny)
``cell_m``         float64 ()               its cell size, m
``origin_m``       float64 (2,)             the area frame's origin (always 0, 0)
``city_sha256``    str                      :func:`city_digest` of the true city
``bs_xyz_m``       float64 (n_bs, 3)        the stations the CSI bins belong to, m
``lower_m``        float64 (nx, ny)         explored map: proven lower bounds, m
``upper_m``        float64 (nx, ny)         explored map: proven upper bounds, m
``quality``        int8 (nx, ny)            explored map: quality of the exact heights
``prior_max_m``    float64 ()               explored map: the bound of unobserved cells, m
``csi_bin_deg``    float64 (2,)             CSI bin sizes (azimuth, elevation), deg
``csi_nlos_bins``  bool (n_bs, n_bins)      CSI-marked NLoS bins per station
=================  =======================  ==============================================

A file is checked whole before use: another format or version, a truncated or corrupt archive,
arrays of the wrong shape or dtype, or values an explored map cannot hold are an
:class:`~ecaaf.errors.InputError` naming the file; :meth:`MapState.check_city` refuses a map of
another city (grid, cell, stations or buildings).
"""

from __future__ import annotations

import hashlib
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ecaaf.config.resources import check_memory
from ecaaf.errors import InputError
from ecaaf.io import NPZ_READ_ERRORS, atomic_write, npz_declared_arrays
from ecaaf.mapping.explored import ExploredMap
from ecaaf.world.city import City

#: The file's kind and the version this module writes and reads.
FORMAT_NAME = "ecaaf-map"
FORMAT_VERSION = 1

_WHAT = "an ecaaf map file"
#: Array -> (dtype kinds allowed, number of dimensions).
_ARRAYS: dict[str, tuple[str, int]] = {
    "format": ("U", 0),
    "format_version": ("iu", 0),
    "strategy": ("U", 0),
    "city_shape": ("iu", 1),
    "cell_m": ("f", 0),
    "origin_m": ("f", 1),
    "city_sha256": ("U", 0),
    "bs_xyz_m": ("f", 2),
    "lower_m": ("f", 2),
    "upper_m": ("f", 2),
    "quality": ("i", 2),
    "prior_max_m": ("f", 0),
    "csi_bin_deg": ("f", 1),
    "csi_nlos_bins": ("b", 2),
}


def city_digest(city: City) -> str:
    """SHA-256 (hex) of what makes a city the same city for a saved map: its grid, cell size,
    every cell's roof height and the stations' positions (bit for bit)."""
    h = hashlib.sha256(b"ecaaf-city-1")
    h.update(np.asarray(city.shape, dtype="<i8").tobytes())
    h.update(np.asarray(city.cell_m, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(city.heights_m, dtype="<f8").tobytes())
    bs = np.array([s.position_m for s in city.stations], dtype="<f8").reshape(-1, 3)
    h.update(bs.tobytes())
    return h.hexdigest()


def csi_bin_count(az_bin_deg: float, el_bin_deg: float) -> int:
    """Number of (azimuth, elevation) CSI bins of a station (the radio map's)."""
    return math.ceil(360.0 / az_bin_deg) * math.ceil(180.0 / el_bin_deg)


@dataclass(frozen=True, eq=False)
class MapState:
    """What one mission knew of its city at its end; ``==`` compares every array bit for bit."""

    strategy: str
    city_shape: tuple[int, int]
    cell_m: float
    city_sha256: str
    bs_xyz_m: NDArray[np.float64]  # (n_bs, 3)
    explored: ExploredMap
    csi_bin_deg: tuple[float, float]  # (azimuth, elevation)
    csi_nlos_bins: NDArray[np.bool_]  # (n_bs, n_bins)

    def __post_init__(self) -> None:
        n_bs = self.bs_xyz_m.shape[0]
        want = (n_bs, csi_bin_count(*self.csi_bin_deg))
        if self.csi_nlos_bins.shape != want:
            raise InputError(f"csi_nlos_bins has shape {self.csi_nlos_bins.shape}, expected {want}")
        if self.explored.shape != self.city_shape:
            raise InputError(f"explored map is {self.explored.shape} cells, the city grid {self.city_shape}")

    @classmethod
    def of(
        cls,
        strategy: str,
        city: City,
        explored: ExploredMap,
        csi_bin_deg: tuple[float, float],
        csi_nlos_bins: NDArray[np.bool_] | None = None,
    ) -> MapState:
        """The state of a mission in ``city``: a copy of ``explored`` and the CSI bins (none
        marked when ``None``)."""
        bs = np.array([s.position_m for s in city.stations], dtype=np.float64).reshape(-1, 3)
        bins = (
            np.zeros((bs.shape[0], csi_bin_count(*csi_bin_deg)), dtype=np.bool_)
            if csi_nlos_bins is None
            else np.array(csi_nlos_bins, dtype=np.bool_)
        )
        return cls(
            strategy,
            city.shape,
            float(city.cell_m),
            city_digest(city),
            bs,
            explored.copy(),
            (float(csi_bin_deg[0]), float(csi_bin_deg[1])),
            bins,
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MapState):
            return NotImplemented
        a, b = self.explored, other.explored
        return (
            self.strategy == other.strategy
            and self.city_shape == other.city_shape
            and self.cell_m == other.cell_m
            and self.city_sha256 == other.city_sha256
            and self.csi_bin_deg == other.csi_bin_deg
            and _same(self.bs_xyz_m, other.bs_xyz_m)
            and _same(self.csi_nlos_bins, other.csi_nlos_bins)
            and a.cell_m == b.cell_m
            and a.prior_max_m == b.prior_max_m
            and _same(a.lower_m, b.lower_m)
            and _same(a.upper_m, b.upper_m)
            and _same(a.quality, b.quality)
        )

    __hash__ = None  # type: ignore[assignment]

    def check_city(self, city: City, source: str = "saved map") -> None:
        """Raise :class:`InputError` (one line) unless this map was made in ``city``."""
        nx, ny = self.city_shape
        cx, cy = city.shape
        if (nx, ny) != (cx, cy) or abs(self.cell_m - city.cell_m) > 1e-9:
            raise InputError(
                f"{source} is of another city: a {nx} x {ny} grid of {self.cell_m:g} m cells "
                f"({nx * self.cell_m:g} x {ny * self.cell_m:g} m), this city is {cx} x {cy} of "
                f"{city.cell_m:g} m ({cx * city.cell_m:g} x {cy * city.cell_m:g} m)"
            )
        digest = city_digest(city)
        if digest != self.city_sha256:
            raise InputError(
                f"{source} is of another city of the same size (buildings or stations differ: "
                f"city digest {self.city_sha256[:12]}, this city's {digest[:12]}); "
                "use the seed and city settings it was made with"
            )

    # -- file --------------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write the map file (module doc) atomically."""
        e = self.explored
        arrays: dict[str, Any] = {
            "format": np.array(FORMAT_NAME),
            "format_version": np.int64(FORMAT_VERSION),
            "strategy": np.array(self.strategy),
            "city_shape": np.array(self.city_shape, dtype=np.int64),
            "cell_m": np.float64(self.cell_m),
            "origin_m": np.zeros(2),
            "city_sha256": np.array(self.city_sha256),
            "bs_xyz_m": np.asarray(self.bs_xyz_m, dtype=np.float64),
            "lower_m": e.lower_m,
            "upper_m": e.upper_m,
            "quality": e.quality,
            "prior_max_m": np.float64(e.prior_max_m),
            "csi_bin_deg": np.array(self.csi_bin_deg, dtype=np.float64),
            "csi_nlos_bins": self.csi_nlos_bins,
        }

        def write(fh: object) -> None:
            np.savez_compressed(fh, **arrays)  # type: ignore[arg-type]

        atomic_write(Path(path), write)

    @classmethod
    def load(cls, path: str | Path) -> MapState:
        """Read a map file written by :meth:`save`, checked whole (module doc)."""
        p = Path(path)
        if not p.is_file():
            raise InputError(f"map file not found: {p}")
        if not zipfile.is_zipfile(p):  # a truncated archive loses its central directory
            raise InputError(f"{p}: not {_WHAT} (not a complete .npz archive)")
        declared = npz_declared_arrays(p, _WHAT)
        for k in ("format", "format_version"):
            if k not in declared:
                raise InputError(f"{p}: not {_WHAT} (no array {k!r})")
        small = _read(p, ("format", "format_version"), declared)
        if str(small["format"]) != FORMAT_NAME:
            raise InputError(f"{p}: not {_WHAT} (format {str(small['format'])!r})")
        version = int(small["format_version"])
        if version != FORMAT_VERSION:
            raise InputError(
                f"{p}: map file format version {version}, this ecaaf reads version {FORMAT_VERSION}"
            )
        for k, (kinds, ndim) in _ARRAYS.items():
            if k not in declared:
                raise InputError(f"{p}: not {_WHAT} (no array {k!r})")
            shape, dtype, _ = declared[k]
            if len(shape) != ndim or np.dtype(dtype).kind not in kinds:
                raise InputError(
                    f"{p}: array {k!r} is {len(shape)}-D {dtype}, expected {ndim}-D of kind {kinds!r}"
                )
        grid = declared["lower_m"][0]
        if declared["upper_m"][0] != grid or declared["quality"][0] != grid:
            raise InputError(f"{p}: arrays lower_m/upper_m/quality must be of one shape")
        check_memory(sum(v[2] for v in declared.values()) + int(np.prod(grid)) * 17, f"map file {p}")
        a = _read(p, tuple(_ARRAYS), declared)
        shape = tuple(int(v) for v in a["city_shape"])
        if len(shape) != 2 or shape != tuple(grid):
            raise InputError(f"{p}: city_shape {shape} does not match the explored map's {tuple(grid)}")
        if a["origin_m"].shape != (2,) or np.any(a["origin_m"] != 0.0):
            raise InputError(f"{p}: origin_m must be (0, 0) (the area frame), got {a['origin_m'].tolist()}")
        bs = a["bs_xyz_m"]
        if bs.shape[1:] != (3,) or not np.all(np.isfinite(bs)):
            raise InputError(f"{p}: bs_xyz_m must be finite, of shape (n_bs, 3)")
        deg = a["csi_bin_deg"]
        if deg.shape != (2,) or not (np.all(np.isfinite(deg)) and np.all(deg > 0)):
            raise InputError(f"{p}: csi_bin_deg must be two positive numbers")
        explored = ExploredMap.from_arrays(
            a["lower_m"], a["upper_m"], a["quality"], float(a["cell_m"]), float(a["prior_max_m"]), str(p)
        )
        digest = str(a["city_sha256"])
        if len(digest) != 64 or any(c not in "0123456789abcdef" for c in digest):
            raise InputError(f"{p}: city_sha256 is not a SHA-256 hex digest")
        try:
            return cls(
                str(a["strategy"]),
                (shape[0], shape[1]),
                explored.cell_m,
                digest,
                np.ascontiguousarray(bs, dtype=np.float64),
                explored,
                (float(deg[0]), float(deg[1])),
                np.ascontiguousarray(a["csi_nlos_bins"], dtype=np.bool_),
            )
        except InputError as err:
            raise InputError(f"{p}: {err}") from None


def _same(a: NDArray[Any], b: NDArray[Any]) -> bool:
    return a.shape == b.shape and a.dtype == b.dtype and bool(np.array_equal(a, b))


def _read(p: Path, names: tuple[str, ...], declared: dict[str, Any]) -> dict[str, NDArray[Any]]:
    """The arrays ``names`` of the archive (their headers already read); a corrupt member is an
    :class:`InputError` naming the file."""
    try:
        with np.load(p, allow_pickle=False) as z:
            return {k: z[k] for k in names if k in declared}
    except NPZ_READ_ERRORS as err:
        raise InputError(f"{p}: not {_WHAT} ({type(err).__name__}: {err})") from None
