"""The memory a run needs, estimated from the scenario before anything is allocated, and the cap
it is checked against (a run that would not fit is refused in one line instead of dying of a
``MemoryError`` or of the kernel's OOM killer part-way).

The estimate counts the arrays whose size the scenario sets, for one mission at a time (a
campaign worker flies its test's strategies one after the other):

* the height raster, ``(size_x / cell) x (size_y / cell)`` cells: the true city (float64), the
  explored map (lower and upper bounds float64, quality int8), the radio map's copies of those
  bounds (2 x float64) and its free-distance raster (uint8): :data:`RASTER_BYTES_PER_CELL`;
* the radio map, ``n_bs x nx x ny x nz`` points on the ``radiomap`` grid: the LoS and NLoS gain
  and capacity tables, the map's state, gain and capacity (float32 / int8) and the direction
  bins (int32) per BS, :data:`RADIO_BYTES_PER_POINT`; per grid point once the point
  coordinates (3 x float64) and one BS's two gain tables in float64 while they are built,
  :data:`RADIO_BUILD_BYTES_PER_POINT`; per BS and column the four clear-altitude rasters
  (float64) and the dirty flag, :data:`RADIO_BYTES_PER_COLUMN`;
* the planner's time-to-go field, ``nx x ny x nz`` cells of the ``planning.field`` grid (on an
  area wider than ``window_m``: the window's cells and the coarse field's): the
  fast-marching arrays (times, state, inverse speed, heap, positions, sources) and the distance
  transform's feature indices, :data:`FIELD_BYTES_PER_CELL`.

Not counted: the interpreter, numba, CasADi and their caches (a few hundred MiB that do not
depend on the scenario) and the traces (a few MiB per simulated hour).

The cap: ``--max-memory-gib`` of the ``ecaaf`` command or ``$ECAAF_MAX_MEMORY_GIB``; default the
machine's physical memory (or the cgroup's limit, when lower).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ecaaf.errors import InputError

if TYPE_CHECKING:
    from ecaaf.config.scenario import Scenario

MEMORY_CAP_ENV = "ECAAF_MAX_MEMORY_GIB"
GIB = 2**30

#: float64 truth + 2 x float64 + int8 explored map + 2 x float64 radio-map bounds + uint8 free distance.
RASTER_BYTES_PER_CELL = 8 + 17 + 16 + 1
#: 4 gain/capacity tables float32, bins int32, map state and state int8, gain and capacity float32.
RADIO_BYTES_PER_POINT = 4 * 4 + 4 + 2 * 1 + 2 * 4
#: The grid's point coordinates (3 x float64) and one BS's LoS/NLoS gains (2 x float64) during the build.
RADIO_BUILD_BYTES_PER_POINT = 3 * 8 + 2 * 8
#: z_lower, z_upper and the two running maxima (float64) and the dirty flag (uint8).
RADIO_BYTES_PER_COLUMN = 4 * 8 + 1
#: Fast marching: times float64, state int8, inverse speed float64, sources int32, heap value
#: float64 and index int32, heap position int32; the distance transform's 3 x int32 features.
FIELD_BYTES_PER_CELL = 8 + 1 + 8 + 4 + 8 + 4 + 4 + 3 * 4

_cap_gib: list[float | None] = [None]


def set_memory_cap_gib(gib: float | None) -> None:
    """Set the cap for this process, GiB; None = ``$ECAAF_MAX_MEMORY_GIB`` or the machine's memory."""
    if gib is not None and not (isinstance(gib, int | float) and math.isfinite(gib) and gib > 0):
        raise InputError(f"--max-memory-gib must be a positive number, got {gib!r}")
    _cap_gib[0] = None if gib is None else float(gib)


def physical_memory_bytes() -> int | None:
    """The machine's physical memory, bytes, lowered to the cgroup's memory limit where one is set."""
    total: int | None = None
    try:
        total = int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        total = None
    for limit_file in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(limit_file).read_text(encoding="ascii").strip()
        except OSError:
            continue
        if text.isdigit() and int(text) > 0:
            total = int(text) if total is None else min(total, int(text))
    return total


def memory_cap_bytes() -> int | None:
    """The cap in bytes (module doc); None where no cap is set and the machine's memory is unknown."""
    gib = _cap_gib[0]
    if gib is None:
        env = os.environ.get(MEMORY_CAP_ENV, "").strip()
        if env:
            try:
                gib = float(env)
            except ValueError:
                raise InputError(f"${MEMORY_CAP_ENV} must be a number of GiB, got {env!r}") from None
            if not (math.isfinite(gib) and gib > 0):
                raise InputError(f"${MEMORY_CAP_ENV} must be a positive number of GiB, got {env!r}")
    if gib is not None:
        return int(gib * GIB)
    return physical_memory_bytes()


def format_bytes(n: float) -> str:
    for unit, size in (("GiB", GIB), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{int(n)} B"


def check_memory(need_bytes: float, what: str) -> None:
    """Raise :class:`InputError` when ``need_bytes`` exceed the cap, saying how much ``what`` needs."""
    cap = memory_cap_bytes()
    if cap is not None and need_bytes > cap:
        raise InputError(
            f"{what} would need about {format_bytes(need_bytes)} of memory, above the cap of "
            f"{format_bytes(cap)} (--max-memory-gib or ${MEMORY_CAP_ENV} raise it)"
        )


def axis_points(lo_m: float, hi_m: float, step_m: float) -> int:
    """Points of the grid axis lo, lo + step, ... up to hi, hi included (the radio map's axes)."""
    n = math.floor((hi_m - lo_m) / step_m + 1e-9) + 1
    return n + (1 if hi_m - (lo_m + (n - 1) * step_m) > 1e-9 else 0)


@dataclass(frozen=True)
class MemoryEstimate:
    """Bytes per part of one mission (module doc) and the number of missions held at once."""

    parts: dict[str, int]
    missions: int = 1

    @property
    def total_bytes(self) -> int:
        return self.missions * sum(self.parts.values())

    def describe(self) -> str:
        largest = sorted(self.parts.items(), key=lambda kv: -kv[1])
        each = ", ".join(f"{name} {format_bytes(b)}" for name, b in largest)
        return f"{self.missions} missions at once, each: {each}" if self.missions > 1 else each


def estimate_mission_memory(scenario: Scenario, missions: int = 1) -> MemoryEstimate:
    """The scenario-sized arrays of one mission (module doc), for ``missions`` held at once."""
    a = scenario.area
    cells = round(a.size_x_m / a.cell_m) * round(a.size_y_m / a.cell_m)
    rc = scenario.radiomap
    nxr, nyr = axis_points(0.0, a.size_x_m, rc.xy_step_m), axis_points(0.0, a.size_y_m, rc.xy_step_m)
    points = nxr * nyr * axis_points(rc.z_min_m, rc.z_max_m, rc.z_step_m)
    n_bs = scenario.stations.count
    fc, uav = scenario.planning.field, scenario.uav
    fx, fy = math.ceil(a.size_x_m / fc.xy_step_m - 1e-9), math.ceil(a.size_y_m / fc.xy_step_m - 1e-9)
    fxy = fx * fy
    nw = max(1, round(fc.window_m / fc.xy_step_m))
    if nw < fx or nw < fy:  # the window's cells and the coarse field's (ecaaf.planning.field.window)
        k = fc.coarse_factor
        fxy = min(fx, nw) * min(fy, nw) + -(-fx // k) * -(-fy // k)
    fz = max(2, math.ceil((uav.max_altitude_m - uav.min_altitude_m) / fc.z_step_m - 1e-9) + 1)
    parts = {
        "height rasters": cells * RASTER_BYTES_PER_CELL,
        "radio map": n_bs * (points * RADIO_BYTES_PER_POINT + nxr * nyr * RADIO_BYTES_PER_COLUMN)
        + points * RADIO_BUILD_BYTES_PER_POINT,
        "time-to-go field": fxy * fz * FIELD_BYTES_PER_CELL,
    }
    return MemoryEstimate(parts, max(1, int(missions)))


def check_scenario_memory(scenario: Scenario, what: str, missions: int = 1) -> MemoryEstimate:
    """:func:`estimate_mission_memory` checked against the cap; the estimate when it fits."""
    est = estimate_mission_memory(scenario, missions)
    cap = memory_cap_bytes()
    if cap is not None and est.total_bytes > cap:
        raise InputError(
            f"{what} would need about {format_bytes(est.total_bytes)} of memory for its grids "
            f"({est.describe()}), above the cap of {format_bytes(cap)} "
            f"(coarser area.cell_m or radiomap steps, fewer --workers, or --max-memory-gib)"
        )
    return est
