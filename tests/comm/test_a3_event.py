"""The A3 event and the layer-3 filter by hand on scripted signals (TS 38.331 Sec. 5.5.3.2, 5.5.4.4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecaaf.comm.handover import A3Handover, l3_filter_weight, rsrp_dbm
from ecaaf.errors import InputError

DT_S = 0.1
SERVING_DBM = -80.0


def a3(offset_db: float = 3.0, hys_db: float = 0.0, ttt_s: float = 0.5, k: int = 0) -> A3Handover:
    return A3Handover(2, 0, offset_db, hys_db, ttt_s, k, DT_S)


def run(event: A3Handover, neighbour_dbm: list[float]) -> list[int | None]:
    """Feed (serving, neighbour) samples; the handover target per sample (None: no handover)."""
    out = []
    for n in neighbour_dbm:
        target = event.update(np.array([SERVING_DBM, n]))
        if target is not None:
            event.handed_over(target)
        out.append(target)
    return out


def script(before: int, better_samples: int, after: int, better_dbm: float) -> list[float]:
    return [SERVING_DBM] * before + [better_dbm] * better_samples + [SERVING_DBM] * after


def test_neighbour_above_offset_for_less_than_ttt_is_no_handover() -> None:
    # 1 dB above a 3 dB offset for TTT - 0.1 s = 4 samples of 0.1 s (TTT 0.5 s): no report
    got = run(a3(ttt_s=0.5), script(3, 4, 10, SERVING_DBM + 4.0))
    assert got == [None] * 17


def test_neighbour_above_offset_for_ttt_hands_over_at_the_last_sample() -> None:
    # 5 samples of 0.1 s = TTT: the handover fires at the 5th (index 3 + 4), not before, once
    got = run(a3(ttt_s=0.5), script(3, 5, 10, SERVING_DBM + 4.0))
    assert got.index(1) == 3 + 4
    assert [g for g in got if g is not None] == [1]


def test_ttt_of_a_38331_value_counts_whole_samples() -> None:
    # TTT 0.32 s at 0.1 s samples: 4 samples (0.4 s >= 0.32 s) fire, 3 (0.3 s) do not
    assert run(a3(ttt_s=0.32), script(2, 3, 5, -76.0)) == [None] * 10
    assert run(a3(ttt_s=0.32), script(2, 4, 5, -76.0)).index(1) == 2 + 3


def test_ttt_zero_fires_on_the_first_sample() -> None:
    assert run(a3(ttt_s=0.0), script(2, 1, 2, -76.0)) == [None, None, 1, None, None]


def test_offset_is_strict_and_hysteresis_adds_to_it() -> None:
    # exactly at the offset: Mn > Mp + Off fails
    assert run(a3(ttt_s=0.0), [SERVING_DBM + 3.0] * 5) == [None] * 5
    # 4 dB better with Hys 1: Mn - Hys = Mp + Off, still not entering; 4.5 dB enters
    assert run(a3(hys_db=1.0, ttt_s=0.0), [SERVING_DBM + 4.0] * 5) == [None] * 5
    assert run(a3(hys_db=1.0, ttt_s=0.0), [SERVING_DBM + 4.5])[0] == 1


def test_the_timer_restarts_when_the_condition_fails() -> None:
    # 4 + 4 samples better with one sample between: never 5 in a row
    signal = [-76.0] * 4 + [SERVING_DBM] + [-76.0] * 4 + [SERVING_DBM] * 3
    assert run(a3(ttt_s=0.5), signal) == [None] * len(signal)


def test_no_ping_pong_on_a_constant_signal_boundary() -> None:
    # two BSs with equal signal: zero handovers, whatever the offset (even 0 dB, Hys 0)
    for offset in (0.0, 3.0):
        event = a3(offset_db=offset, ttt_s=0.0)
        assert run(event, [SERVING_DBM] * 1000) == [None] * 1000
    # a boundary crossed back and forth within +-2 dB of equal with a 3 dB offset: none either
    wobble = [SERVING_DBM + 2.0 * math.sin(0.3 * i) for i in range(1000)]
    assert all(t is None for t in run(a3(ttt_s=0.0), wobble))


def test_after_a_handover_the_old_serving_bs_needs_the_offset_to_come_back() -> None:
    event = a3(ttt_s=0.0)
    assert run(event, [-76.0]) == [1]  # now served by BS 1 at -76 dBm, BS 0 at -80 dBm
    assert event.serving == 1
    assert event.update(np.array([-74.0, -76.0])) is None  # BS 0 only 2 dB better
    assert event.update(np.array([-72.5, -76.0])) == 0  # 3.5 dB better


def test_best_expired_neighbour_is_the_target() -> None:
    event = A3Handover(3, 0, 3.0, 0.0, 0.0, 0, DT_S)
    assert event.update(np.array([-80.0, -70.0, -65.0])) == 2


def test_undetected_neighbour_is_no_target() -> None:
    event = a3(ttt_s=0.0)
    assert event.update(np.array([-80.0, -70.0]), detected=np.array([True, False])) is None


def test_no_evaluation_while_interrupted_and_timers_restart() -> None:
    event = a3(ttt_s=0.2)  # 2 samples
    assert event.update(np.array([-80.0, -76.0])) is None  # held 1
    assert event.update(np.array([-80.0, -76.0]), evaluate=False) is None  # suspended: reset
    assert event.update(np.array([-80.0, -76.0])) is None  # held 1 again
    assert event.update(np.array([-80.0, -76.0])) == 1


def test_layer3_filter_by_hand() -> None:
    # k = 4 at its 200 ms reference period: a = 1/2^(4/4) = 0.5; F1 = M1
    event = A3Handover(2, 0, 3.0, 0.0, 5.12, 4, 0.2)
    for m, f in ((-80.0, -80.0), (-70.0, -75.0), (-70.0, -72.5), (-70.0, -71.25)):
        event.update(np.array([-80.0, m]))
        assert event.filtered_dbm is not None and event.filtered_dbm[1] == pytest.approx(f)
    # the same time characteristics at 0.1 s samples: two samples weigh as one of 0.2 s
    a_01 = l3_filter_weight(4, 0.1)
    assert 1 - (1 - a_01) ** 2 == pytest.approx(0.5)
    assert l3_filter_weight(0, 0.1) == 1.0  # k = 0: no filtering


def test_filter_delays_the_handover() -> None:
    # k = 4 (a = 0.5 per 0.2 s) at 0.1 s samples: after a 5 dB step, n samples later
    # F = -80 + 5 (1 - 0.5^(n/2)) dBm: 2.5 dB at n = 2 (below the 3 dB offset), 3.23 dB at n = 3
    event = A3Handover(2, 0, 3.0, 0.0, 0.0, 4, 0.1)
    event.update(np.array([-80.0, -80.0]))
    got = [event.update(np.array([-80.0, -75.0])) for _ in range(6)]
    assert got.index(1) == 2


def test_rsrp_by_hand() -> None:
    # 46 dBm over 10 MHz = 666.7 subcarriers of 15 kHz: 46 - 28.239 = 17.761 dBm per RE
    assert float(rsrp_dbm(np.array([-100.0]), 46.0, 10e6)[0]) == pytest.approx(
        46 - 10 * math.log10(10e6 / 15e3) - 100
    )
    with pytest.raises(InputError):
        rsrp_dbm(np.array([-100.0]), 46.0, 1e3)


def test_bad_input() -> None:
    with pytest.raises(InputError):
        A3Handover(2, 2, 3.0, 0.0, 0.1, 0, DT_S)
    with pytest.raises(InputError):
        a3().update(np.array([np.nan, -80.0]))
