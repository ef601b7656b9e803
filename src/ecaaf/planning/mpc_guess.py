"""The MPC's initial guess and the face rule of its linear collision model (see :mod:`.mpc`)."""

from __future__ import annotations

import numpy as np

from ecaaf.planning.belief import FloatArray


def consistent_warm_start(
    x0: FloatArray, warm_v: FloatArray, dt_s: float, max_accel_mps2: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Positions, velocities, accelerations that satisfy the dynamics exactly from ``x0``.

    The caller's warm start is a shifted plan whose velocities were capped to the new speed
    limits, so its positions no longer integrate its velocities (gaps up to ~2 m, measured):
    fatrop then spends its first iterations on the dynamics gaps with short steps. Here the
    accelerations are the capped velocities' differences (clipped to 0.99 a_max) integrated
    from x0, so the dynamics hold exactly and the speeds follow the cap where a_max allows.
    """
    n = np.asarray(warm_v).shape[0] - 1
    v_ref = np.array(warm_v, dtype=float)
    v_ref[0] = x0[3:]
    a = np.diff(v_ref, axis=0) / dt_s
    norm = np.linalg.norm(a, axis=1)
    a *= np.minimum(1.0, 0.99 * max_accel_mps2 / np.maximum(norm, 1e-12))[:, None]
    p, v = np.empty((n + 1, 3)), np.empty((n + 1, 3))
    p[0], v[0] = x0[:3], x0[3:]
    for k in range(n):
        p[k + 1] = p[k] + v[k] * dt_s + a[k] * (dt_s**2 / 2)
        v[k + 1] = v[k] + a[k] * dt_s
    return p, v, a


def _checked_points(p: FloatArray, v: FloatArray, a: FloatArray, dt_s: float) -> FloatArray:
    """(2N, 3): each stage's midpoint then its end point (the NLP's clearance order)."""
    n = np.asarray(a).shape[0]
    pts = np.empty((2 * n, 3))
    pts[0::2] = p[:-1] + v[:-1] * (dt_s / 2) + a * (dt_s**2 / 8)
    pts[1::2] = p[1:]
    return pts


def _face_distances(boxes: FloatArray, pts: FloatArray) -> FloatArray:
    """(2N, B, 5) signed distances of points beyond each box's five faces."""
    b, q = boxes[None, :, :], pts[:, None, :]
    return np.stack(
        [
            b[..., 0] - q[..., 0],
            q[..., 0] - b[..., 2],
            b[..., 1] - q[..., 1],
            q[..., 1] - b[..., 3],
            q[..., 2] - b[..., 4],
        ],
        axis=-1,
    )


def initial_slack(
    boxes: FloatArray,
    selection: FloatArray | None,
    guess: tuple[FloatArray, FloatArray, FloatArray],
    margin_m: FloatArray,
    dt_s: float,
    lse_sharpness_per_m: float,
) -> FloatArray:
    """(N,) per stage, the guess's largest violation of its soft collision constraints + 1 cm
    (so the solver starts strictly inside the relaxed set): the face model's selected faces
    (``selection``, from :func:`face_selection`), else the LSE lower bound of ``max(s)``."""
    s = _face_distances(boxes, _checked_points(*guess, dt_s))
    if selection is not None:
        clear = np.sum(selection.reshape(s.shape) * s, axis=-1).min(axis=1)
    else:
        k = lse_sharpness_per_m
        m = s.max(axis=-1, keepdims=True)
        clear = (m[..., 0] + np.log(np.exp(k * (s - m)).sum(axis=-1)) / k - np.log(5.0) / k).min(axis=1)
    viol = margin_m - clear.reshape(-1, 2).min(axis=1)
    return np.asarray(np.maximum(viol, 0.0) + 0.01)


def face_selection(boxes: FloatArray, p: FloatArray, v: FloatArray, a: FloatArray, dt_s: float) -> FloatArray:
    """(2N, B, 5) one-hot: per checked point of the warm start, each box's farthest face.

    Checked points are each stage's midpoint then its end point (the order of the NLP's
    clearance constraints).
    """
    s = _face_distances(boxes, _checked_points(p, v, a, dt_s))
    return np.asarray(np.eye(5)[np.argmax(s, axis=-1)])
