"""The top view of ``ecaaf/CityFlight-v0`` (``render_mode="rgb_array"``), drawn in numpy.

One pixel per map cell (repeated to at least 256 px), north up: unobserved cells grey, cells
proven free white, mapped buildings blue (darker = taller), cells with only bounds light grey;
the path flown blue, the UAV red, the destination green, base stations black (the serving one
orange).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ecaaf.mapping.explored import ExploredMap

FloatArray = NDArray[np.float64]

#: The smallest side of the image, px.
MIN_SIDE_PX = 256


def _disc(img: NDArray[np.uint8], cx: float, cy: float, radius: int, rgb: tuple[int, int, int]) -> None:
    h, w, _ = img.shape
    yy, xx = np.ogrid[:h, :w]
    img[(xx - cx) ** 2 + (yy - cy) ** 2 <= radius * radius] = rgb


def top_view_rgb(
    explored: ExploredMap,
    path_m: FloatArray,
    goal_m: FloatArray,
    stations_m: FloatArray,
    serving: int,
    *,
    ceiling_m: float,
) -> NDArray[np.uint8]:
    """The (H, W, 3) uint8 image (module docstring); ``path_m`` (k, 3) the positions flown."""
    lower, upper = explored.lower_m, explored.upper_m
    nx, ny = lower.shape
    img = np.full((nx, ny, 3), 150, dtype=np.uint8)  # unobserved
    bounded = explored.observed
    img[bounded] = (205, 205, 205)
    img[explored.known & (upper <= 0.0)] = (255, 255, 255)
    building = explored.known & (lower > 0.0)
    shade = (1.0 - np.clip(lower / max(ceiling_m, 1e-9), 0.0, 1.0) * 0.7)[building]
    img[building] = np.column_stack([60 * shade, 110 * shade, 230 * shade]).astype(np.uint8)
    img = np.transpose(img, (1, 0, 2))[::-1].copy()  # rows = y (north up), columns = x
    scale = max(1, -(-MIN_SIDE_PX // min(nx, ny)))
    if scale > 1:
        img = np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)
    px = scale / explored.cell_m

    def pixel(xy: FloatArray) -> tuple[float, float]:
        return float(xy[0]) * px, img.shape[0] - 1 - float(xy[1]) * px

    path = np.asarray(path_m, dtype=np.float64).reshape(-1, 3)
    if path.shape[0] > 1:  # the polyline sampled every half pixel of arc length
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1))])
        s = np.linspace(0.0, arc[-1], max(2, int(arc[-1] * px * 2) + 1))
        cols = np.rint(np.interp(s, arc, path[:, 0]) * px).astype(np.intp)
        rows = np.rint(img.shape[0] - 1 - np.interp(s, arc, path[:, 1]) * px).astype(np.intp)
        ok = (rows >= 0) & (rows < img.shape[0]) & (cols >= 0) & (cols < img.shape[1])
        img[rows[ok], cols[ok]] = (30, 60, 200)
    r = max(2, scale * 2)
    for k, bs in enumerate(np.asarray(stations_m).reshape(-1, 3)):
        _disc(img, *pixel(bs[:2]), r, (255, 140, 0) if k == serving else (0, 0, 0))
    _disc(img, *pixel(np.asarray(goal_m)[:2]), r, (0, 170, 0))
    if path.shape[0]:
        _disc(img, *pixel(path[-1, :2]), r, (220, 0, 0))
    return img
