"""Offloading model: map-update rate and latency of edge vs onboard SLAM, and the speed they allow.

Paper Sec. IV-B (flying speed adjustment) and Sec. V (local vs. cloud processing). Capacities
and SINR come in as plain numbers (bit/s, dB) from ``ecaaf.comm``; nothing here models the
channel.

Edge (remote) mode, per frame of ``F = frame_bits`` and a feature message of ``B`` bit:

- uplink transfer ``T_up = F / C_up``, edge processing ``T_p`` (``edge_processing_s``, paper:
  ignored, 0), downlink transfer ``T_dn = B / C_dn``; latency ``L = T_up + T_p + T_dn``;
- frame rate: *serial* (default; the paper's "additional delay ... will lower the map update
  rate": the next frame is offloaded once the previous result is back) ``f = 1 / L``; or
  *pipelined* (uplink, processing and downlink of successive frames overlap)
  ``f = 1 / max(T_up, T_p, T_dn)``. With ``T_p = T_dn = 0`` both give the paper's ``C_up / F``;
- downlink delivery, by ``offload.downlink_model``:

  - ``threshold`` (the default): a feature message is lost when the downlink SINR is below
    ``downlink_sinr_threshold_db`` (interference from non-serving BSs). Given SINR samples over
    the frames of a step (one value = every frame sees it), the loss probability ``p`` is the
    fraction below the threshold;
  - ``fading``: :mod:`ecaaf.offload.delivery` (outage over a block-fading downlink, Rician in
    LoS and Rayleigh in NLoS, HARQ retransmissions within a deadline). ``T_dn`` is then the
    expected time the downlink spends on one message (failed slots included), ``p = 1 - P``
    with ``P`` the delivery probability, and the latency of a delivered message
    ``T_up + T_p + E[downlink delay | delivered]``;

- **map-update rate** = successfully received feature messages per second = ``f (1 - p)``
  (renewal-reward: one delivery with probability ``1 - p`` per frame cycle of mean ``1 / f``).

Local (onboard) mode: ``f = local_frame_rate_hz``, no loss, latency ``1 / f`` (a frame is
processed in one frame period).

Mode selection (paper Sec. V): the mode with the *higher* map-update rate wins; on a tie the
UAV stays local (it then does not depend on the link). The crossover uplink capacity, above
which the edge wins, is :func:`crossover_uplink_bps`.

Speed limit (paper Sec. IV-B): ``v_max = min(v_uav, update_rate / frames_per_m)``; the paper's
example: 10 Mbit/s / 1 Mbit = 10 frames/s, / 2 frames/m = 5 m/s. Over space a reused map
already proves free (paper Sec. VI) the map-update rate no longer bounds the speed:
:func:`speed_limit_over_known_mps`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ecaaf.config import OffloadConfig, RadioConfig, UavConfig, VisionConfig
from ecaaf.errors import InputError
from ecaaf.offload.delivery import DownlinkDelivery

ModeName = Literal["edge", "local"]


@dataclass(frozen=True)
class OffloadTiming:
    """Rates and delays of one processing mode (times in s, rates in 1/s)."""

    mode: ModeName
    uplink_s: float
    processing_s: float
    downlink_s: float
    latency_s: float  # capture -> features usable onboard, one frame
    frame_rate_hz: float  # frames processed per second, before losses
    loss_probability: float  # fraction of feature messages lost on the downlink
    update_rate_hz: float  # successful map updates per second = frame_rate * (1 - loss)


@dataclass(frozen=True)
class ModeDecision:
    mode: ModeName
    update_rate_hz: float
    speed_limit_mps: float
    edge: OffloadTiming
    local: OffloadTiming

    @property
    def frame_rate_hz(self) -> float:
        """Frames the chosen mode processes per second, before downlink losses."""
        return (self.edge if self.mode == "edge" else self.local).frame_rate_hz


def _nonneg(name: str, value: float) -> float:
    v = float(value)
    if math.isnan(v) or v < 0:
        raise InputError(f"{name} must be a non-negative number (got {value})")
    return v


def _positive(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{name} must be a positive finite number (got {value})")
    return v


def loss_probability(downlink_sinr_db: ArrayLike, threshold_db: float) -> float:
    """Fraction of feature messages lost: SINR samples strictly below the threshold."""
    if type(downlink_sinr_db) is float:  # one value for every frame (the mission, each step)
        if math.isnan(downlink_sinr_db):
            raise InputError("downlink_sinr_db must hold at least one number and no NaN")
        return 1.0 if downlink_sinr_db < threshold_db else 0.0  # = mean of one boolean
    s = np.asarray(downlink_sinr_db, dtype=np.float64).ravel()
    if s.size == 0 or np.any(np.isnan(s)):
        raise InputError("downlink_sinr_db must hold at least one number and no NaN")
    return float(np.mean(s < threshold_db))


def downlink_delivered(downlink_sinr_db: ArrayLike, threshold_db: float) -> NDArray[np.bool_]:
    """Per message: delivered when its downlink SINR reaches the threshold."""
    s = np.asarray(downlink_sinr_db, dtype=np.float64)
    if np.any(np.isnan(s)):
        raise InputError("downlink_sinr_db must not contain NaN")
    delivered: NDArray[np.bool_] = s >= threshold_db
    return delivered


def offload_timing(
    uplink_bps: float,
    downlink_bps: float,
    downlink_sinr_db: ArrayLike,
    feature_bits: float,
    vision: VisionConfig,
    offload: OffloadConfig,
    *,
    pipelined: bool = False,
) -> OffloadTiming:
    """Edge-mode timing for the *actual* link (module doc: equations)."""
    c_up = _nonneg("uplink_bps", uplink_bps)
    c_dn = _nonneg("downlink_bps", downlink_bps)
    b = _nonneg("feature_bits", feature_bits)
    f_bits = _positive("vision.frame_bits", vision.frame_bits)
    t_p = _nonneg("offload.edge_processing_s", offload.edge_processing_s)
    t_up = f_bits / c_up if c_up > 0 else math.inf
    t_dn = (b / c_dn if c_dn > 0 else math.inf) if b > 0 else 0.0
    latency = t_up + t_p + t_dn
    bottleneck = max(t_up, t_p, t_dn) if pipelined else latency
    rate = 1.0 / bottleneck if bottleneck > 0 else math.inf
    p = loss_probability(downlink_sinr_db, offload.downlink_sinr_threshold_db)
    return OffloadTiming("edge", t_up, t_p, t_dn, latency, rate, p, rate * (1.0 - p))


def fading_offload_timing(
    uplink_bps: float,
    downlink_sinr_db: float,
    feature_bits: float,
    vision: VisionConfig,
    offload: OffloadConfig,
    delivery: DownlinkDelivery,
    *,
    los: bool | None = None,
    pipelined: bool = False,
) -> OffloadTiming:
    """Edge-mode timing with the fading delivery model (module doc; ``los=None``: Rayleigh).

    ``downlink_s`` is the expected downlink time per message (failed slots included), what the
    serial loop waits for; ``latency_s`` the expected capture-to-use delay of a delivered one.
    """
    c_up = _nonneg("uplink_bps", uplink_bps)
    b = _nonneg("feature_bits", feature_bits)
    f_bits = _positive("vision.frame_bits", vision.frame_bits)
    t_p = _nonneg("offload.edge_processing_s", offload.edge_processing_s)
    sinr = float(downlink_sinr_db)  # one value per message (a list of samples: threshold model only)
    if math.isnan(sinr):
        raise InputError("downlink_sinr_db must be a number, not NaN")
    _, prob, delay, busy = delivery.stats_one(sinr, b, los)
    t_up = f_bits / c_up if c_up > 0 else math.inf
    bottleneck = max(t_up, t_p, busy) if pipelined else t_up + t_p + busy
    rate = 1.0 / bottleneck if bottleneck > 0 else math.inf
    return OffloadTiming("edge", t_up, t_p, busy, t_up + t_p + delay, rate, 1.0 - prob, rate * prob)


def local_timing(offload: OffloadConfig) -> OffloadTiming:
    """Onboard-mode timing: the onboard frame rate, no transfers, no loss."""
    f = _positive("offload.local_frame_rate_hz", offload.local_frame_rate_hz)
    return OffloadTiming("local", 0.0, 1.0 / f, 0.0, 1.0 / f, f, 0.0, f)


def select_mode(edge: OffloadTiming, local: OffloadTiming) -> tuple[ModeName, float]:
    """The mode with the strictly higher map-update rate, local on a tie (paper Sec. V)."""
    if edge.update_rate_hz > local.update_rate_hz:
        return "edge", edge.update_rate_hz
    return "local", local.update_rate_hz


def crossover_uplink_bps(
    local_rate_hz: float,
    frame_bits: float,
    *,
    feature_bits: float = 0.0,
    downlink_bps: float = math.inf,
    processing_s: float = 0.0,
    loss: float = 0.0,
    pipelined: bool = False,
    downlink_s: float | None = None,
) -> float:
    """Uplink capacity at which the edge's update rate equals ``local_rate_hz``; ``inf`` if never.

    Serial: ``(1-p) / (F/C + T_p + T_dn) = r_L``  =>  ``C* = F / ((1-p)/r_L - T_p - T_dn)``.
    Pipelined: ``(1-p) / max(F/C, T_p, T_dn) = r_L``  =>  ``C* = F r_L / (1-p)`` provided
    ``max(T_p, T_dn) < (1-p)/r_L``. The edge wins for uplink capacities strictly above ``C*``.
    ``T_dn = B / C_dn``, or ``downlink_s`` when given (the fading model's expected busy time).
    """
    r_l = _positive("local_rate_hz", local_rate_hz)
    f_bits = _positive("frame_bits", frame_bits)
    b = _nonneg("feature_bits", feature_bits)
    c_dn = _nonneg("downlink_bps", downlink_bps)
    t_p = _nonneg("processing_s", processing_s)
    p = float(loss)
    if not 0.0 <= p <= 1.0:
        raise InputError(f"loss must lie in [0, 1] (got {loss})")
    if p >= 1.0:
        return math.inf
    if downlink_s is None:
        t_dn = (b / c_dn if c_dn > 0 else math.inf) if b > 0 else 0.0
    else:
        t_dn = _nonneg("downlink_s", downlink_s)
    budget = (1.0 - p) / r_l  # the longest frame period that still beats local
    if pipelined:
        return f_bits / budget if max(t_p, t_dn) < budget else math.inf
    slack = budget - t_p - t_dn
    return f_bits / slack if slack > 0 else math.inf


def speed_limit_mps(update_rate_hz: float, frames_per_m: float, max_speed_mps: float) -> float:
    """``v_max = min(max_speed, update_rate / frames_per_m)`` (paper Sec. IV-B)."""
    r = _nonneg("update_rate_hz", update_rate_hz)
    fpm = _positive("vision.frames_per_m", frames_per_m)
    vmax = _positive("uav.max_speed_mps", max_speed_mps)
    return min(vmax, r / fpm)


def speed_limit_over_known_mps(update_limit_mps: float, known_stop_mps: float, max_speed_mps: float) -> float:
    """The speed limit in force with a reused map (paper Sec. VI, "Map reuse"):
    ``min(max_speed, max(update_limit, known_stop))``.

    ``update_limit_mps``: the map-update limit (:func:`speed_limit_mps`); ``known_stop_mps``: the
    speed from which the UAV can still stop before its path leaves the space the reused map
    proves free (inf: none of its path within braking reach does; 0: it is not over known
    space). Over known space the UAV needs no map updates, so only the speed it can brake from
    before unknown space bounds it, and never below the map-update limit, which holds anywhere.
    """
    u = _nonneg("update_limit_mps", update_limit_mps)
    k = _nonneg("known_stop_mps", known_stop_mps)
    return min(_positive("uav.max_speed_mps", max_speed_mps), max(u, k))


class OffloadModel:
    """The configured model; :meth:`decide` is what the mission loop calls at every step.

    ``radio`` (the downlink bandwidth and the LoS Rician K) is needed by the fading delivery
    model (``offload.downlink_model = "fading"``) only; :attr:`delivery` is that model, or
    ``None`` with the threshold model.
    """

    def __init__(
        self,
        vision: VisionConfig,
        offload: OffloadConfig,
        uav: UavConfig,
        *,
        radio: RadioConfig | None = None,
        pipelined: bool = False,
    ) -> None:
        _positive("vision.frame_bits", vision.frame_bits)
        self.vision, self.offload, self.uav = vision, offload, uav
        self.pipelined = pipelined
        self.local = local_timing(offload)
        self.delivery: DownlinkDelivery | None = None
        if offload.downlink_model == "fading":
            if radio is None:
                raise InputError(
                    "offload.downlink_model = 'fading' needs the radio section (downlink bandwidth,"
                    " los_rician_k_db): pass radio="
                )
            self.delivery = DownlinkDelivery.from_config(offload, radio)

    def edge(
        self,
        uplink_bps: float,
        downlink_bps: float,
        downlink_sinr_db: ArrayLike,
        feature_bits: float,
        *,
        los: bool | None = None,
    ) -> OffloadTiming:
        """Edge-mode timing at the actual link; ``los`` (the serving link's state) picks the
        fading of the fading model (``None``: Rayleigh) and is not used by the threshold model.
        The fading model takes ``feature_bits = 0`` (no message sent yet) as
        ``offload.predicted_message_bits``: an unknown message is not an empty one."""
        if self.delivery is not None:
            return fading_offload_timing(
                uplink_bps,
                downlink_sinr_db,  # type: ignore[arg-type]
                feature_bits if feature_bits != 0 else self.offload.predicted_message_bits,
                self.vision,
                self.offload,
                self.delivery,
                los=los,
                pipelined=self.pipelined,
            )
        return offload_timing(
            uplink_bps,
            downlink_bps,
            downlink_sinr_db,
            feature_bits,
            self.vision,
            self.offload,
            pipelined=self.pipelined,
        )

    def decide(
        self,
        uplink_bps: float,
        downlink_bps: float,
        downlink_sinr_db: ArrayLike,
        feature_bits: float,
        *,
        los: bool | None = None,
    ) -> ModeDecision:
        """Mode with the higher map-update rate, its rate and the speed limit it allows."""
        edge = self.edge(uplink_bps, downlink_bps, downlink_sinr_db, feature_bits, los=los)
        mode, rate = select_mode(edge, self.local)
        v = speed_limit_mps(rate, self.vision.frames_per_m, self.uav.max_speed_mps)
        return ModeDecision(mode, rate, v, edge, self.local)

    def message_latency_s(
        self,
        rng: np.random.Generator,
        uplink_bps: float,
        downlink_bps: float,
        downlink_sinr_db: float,
        feature_bits: float,
        *,
        los: bool | None = None,
    ) -> float | None:
        """Capture-to-use delay of one offloaded frame's feature message, s, or ``None`` when the
        message is lost.

        Threshold model: the edge latency ``T_up + T_p + B / C_dn``, lost below the threshold
        (``rng`` is not used). Fading model: ``T_up + T_p`` plus the downlink delay drawn by
        :meth:`DownlinkDelivery.draw` from ``rng`` (one fixed-size draw per message).
        """
        timing = self.edge(uplink_bps, downlink_bps, downlink_sinr_db, feature_bits, los=los)
        if self.delivery is None:
            return None if timing.loss_probability >= 1.0 else timing.latency_s
        downlink_s = self.delivery.draw(rng, downlink_sinr_db, feature_bits, los)
        return None if downlink_s is None else timing.uplink_s + timing.processing_s + downlink_s

    def crossover_uplink_bps(
        self,
        downlink_bps: float,
        feature_bits: float,
        loss: float = 0.0,
        *,
        downlink_sinr_db: float | None = None,
        los: bool | None = None,
    ) -> float:
        """The uplink capacity above which the edge wins. Threshold model: ``loss`` and
        ``T_dn = B / C_dn`` as given; fading model: the loss and the downlink busy time of the
        delivery model at ``downlink_sinr_db`` (required there; ``loss`` is not used)."""
        if self.delivery is None:
            return crossover_uplink_bps(
                self.local.update_rate_hz,
                self.vision.frame_bits,
                feature_bits=feature_bits,
                downlink_bps=downlink_bps,
                processing_s=self.offload.edge_processing_s,
                loss=loss,
                pipelined=self.pipelined,
            )
        if downlink_sinr_db is None:
            raise InputError("the fading downlink model needs downlink_sinr_db for the crossover")
        _, prob, _, busy = self.delivery.stats_one(downlink_sinr_db, feature_bits, los)
        return crossover_uplink_bps(
            self.local.update_rate_hz,
            self.vision.frame_bits,
            feature_bits=feature_bits,
            processing_s=self.offload.edge_processing_s,
            loss=1.0 - prob,
            pipelined=self.pipelined,
            downlink_s=busy,
        )


def predicted_speed_limit_mps(
    model: OffloadModel,
    uplink_bps: ArrayLike,
    *,
    downlink_bps: ArrayLike | None = None,
    downlink_sinr_db: ArrayLike | None = None,
    feature_bits: float = 0.0,
    downlink_los: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """The speed limit the offloading model would allow at *predicted* link capacities.

    Vectorised form of :meth:`OffloadModel.decide` for the planner's speed field: the same
    serial/pipelined edge rate, downlink loss and local fall-back, elementwise.
    ``downlink_bps=None`` means the downlink transfer is not predicted (zero time) and
    ``downlink_sinr_db=None`` means no loss is predicted: what a UAV that does not know the
    other BSs can assume (paper Sec. V-B).

    Threshold model: a loss where the SINR is below the threshold. Fading model, where the SINR
    is given: the delivery probability and the expected downlink busy time of
    :mod:`ecaaf.offload.delivery` at that SINR (the air time follows from it, so
    ``downlink_bps`` is not used), for a message of ``feature_bits`` (``<= 0``: the configured
    ``offload.predicted_message_bits``), with the fading of ``downlink_los`` (``None``: link
    state unknown, Rayleigh, the more pessimistic of the two).
    """
    c_up = np.asarray(uplink_bps, dtype=np.float64)
    if np.any(np.isnan(c_up)) or np.any(c_up < 0):
        raise InputError("uplink_bps must be non-negative numbers")
    f_bits, t_p = model.vision.frame_bits, model.offload.edge_processing_s
    if model.delivery is not None and downlink_sinr_db is not None:
        bits = feature_bits if feature_bits > 0 else model.offload.predicted_message_bits
        st = model.delivery.stats(downlink_sinr_db, bits, downlink_los)
        with np.errstate(divide="ignore"):
            t_up = np.where(c_up > 0, f_bits / np.maximum(c_up, 1e-300), np.inf)
            busy = np.broadcast_to(st.busy_s, t_up.shape)
            period = np.maximum(np.maximum(t_up, t_p), busy) if model.pipelined else t_up + t_p + busy
            edge_rate = np.where(period > 0, 1.0 / period, np.inf) * st.probability
        rate = np.maximum(edge_rate, model.local.update_rate_hz)
        return np.minimum(model.uav.max_speed_mps, rate / model.vision.frames_per_m)
    with np.errstate(divide="ignore"):
        t_up = np.where(c_up > 0, f_bits / np.maximum(c_up, 1e-300), np.inf)
        if downlink_bps is None or feature_bits <= 0:
            t_dn = np.zeros_like(c_up)
        else:
            c_dn = np.asarray(downlink_bps, dtype=np.float64)
            t_dn = np.where(c_dn > 0, feature_bits / np.maximum(c_dn, 1e-300), np.inf)
        period = np.maximum(np.maximum(t_up, t_p), t_dn) if model.pipelined else t_up + t_p + t_dn
        edge_rate = np.where(period > 0, 1.0 / period, np.inf)
    if downlink_sinr_db is not None:
        lost = np.asarray(downlink_sinr_db, dtype=np.float64) < model.offload.downlink_sinr_threshold_db
        edge_rate = np.where(lost, 0.0, edge_rate)
    rate = np.maximum(edge_rate, model.local.update_rate_hz)
    return np.minimum(model.uav.max_speed_mps, rate / model.vision.frames_per_m)
