"""Probabilistic radio map: the exact map where all is known, hand-computed rays, Monte Carlo over
random cities with the known part fixed, monotonicity, incremental == rebuild, expected tables."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from ecaaf.config import Scenario
from ecaaf.errors import InputError
from ecaaf.geometry.los import LOS, NLOS, segment_states
from ecaaf.mapping.explored import ExploredMap
from ecaaf.mapping.plosmap import NO_LOT, CityPrior, HeightPrior, ProbabilisticRadioMap
from ecaaf.mapping.plosmap.map import SERIAL_COLUMNS
from ecaaf.mapping.plosmap.prior import Layout
from ecaaf.mapping.radiomap import FreeSpaceLinkModel, RadioMap
from ecaaf.offload.model import OffloadModel, predicted_speed_limit_mps
from ecaaf.world.city import City, generate_manhattan
from ecaaf.world.stations import BaseStation

RADIOMAP = {"xy_step_m": 4, "z_min_m": 10, "z_max_m": 50, "z_step_m": 10}


def small(seed: int = 3, **stations: object) -> tuple[Scenario, City]:
    """100 m x 100 m with 13 m lots and 5 m streets (beta = 3000 /km^2): 36 lots, rays cross several."""
    sc = Scenario.model_validate(
        {
            "seed": seed,
            "area": {"size_x_m": 100, "size_y_m": 100},
            "city": {"buildings_per_km2": 3000},
            "stations": {"count": 1, **stations},
            "radiomap": RADIOMAP,
        }
    )
    return sc, generate_manhattan(sc)


def build(
    explored: ExploredMap,
    sc: Scenario,
    city: City,
    prior: CityPrior | None = None,
    speed_model: Callable[[np.ndarray], np.ndarray] | None = None,
) -> ProbabilisticRadioMap:
    link = FreeSpaceLinkModel.from_scenario(sc)
    return ProbabilisticRadioMap.build(
        explored, city.stations, sc, prior=prior, link=link, speed_model=speed_model
    )


def grid_points(pm: ProbabilisticRadioMap) -> np.ndarray:
    return np.stack(np.meshgrid(pm.x_m, pm.y_m, pm.z_m, indexing="ij"), axis=-1)


def corner_station(sc: Scenario) -> tuple[float, float]:
    """A street corner on the cell lattice: rays along grid lines and through the BS's corner."""
    lots = CityPrior.from_scenario(sc).lots
    for i in range(8, lots.shape[0] - 8):
        for j in range(8, lots.shape[1] - 8):
            if np.all(lots[i - 1 : i + 1, j - 1 : j + 1] == NO_LOT) and i % 4 == 0 and j % 4 == 0:
                return float(i), float(j)
    raise AssertionError("no street corner on the radio-map lattice")


def explore(rng: np.random.Generator, city: City, explored: ExploredMap, n: int, size: int = 8):
    """Camera-like patches of exact heights, wall hits below the roof and free passes above it."""
    h = city.heights_m
    nx, ny = city.shape
    for _ in range(n):
        cx, cy = rng.integers(0, nx), rng.integers(0, ny)
        ix, iy = np.meshgrid(np.arange(max(cx - size, 0), min(cx + size, nx)),
                             np.arange(max(cy - size, 0), min(cy + size, ny)), indexing="ij")  # fmt: skip
        ix, iy = ix.ravel(), iy.ravel()
        kind = rng.integers(0, 3, ix.size)
        t = h[ix, iy]
        a, b, c = kind == 0, kind == 1, kind == 2
        ch = [explored.observe_exact(ix[a], iy[a], t[a])]
        ch.append(explored.observe_lower(ix[b], iy[b], t[b] * rng.random(b.sum())))
        ch.append(explored.observe_upper(ix[c], iy[c], t[c] + 20.0 * rng.random(c.sum())))
        yield np.concatenate([x[0] for x in ch]), np.concatenate([x[1] for x in ch])


# -- the exact map where everything is known ----------------------------------------------------
@pytest.mark.parametrize("layout", ["lots", "poisson"])
def test_fully_known_map_equals_the_exact_radio_map(layout: Layout) -> None:
    """Every cell known: P is 1 exactly where the exact radio map says LoS and 0 where it says
    NLoS, for a BS on a street corner of the lattice (rays along grid lines, through its corner)
    as well as the default placement; the capacity is the exact map's, and the exact per-point
    query equals the table at the nodes."""
    for stations in ({}, {"positions_m": [corner_station(small()[0])]}):
        sc, city = small(**stations)
        full = ExploredMap.from_truth(city.heights_m, city.cell_m)
        pm = build(full, sc, city, prior=CityPrior.from_scenario(sc, city.stations, layout=layout))
        rm = RadioMap.build(full, city.stations, sc, link=FreeSpaceLinkModel.from_scenario(sc))
        p = pm.p_los
        assert set(np.unique(p).tolist()) == {0.0, 1.0}
        np.testing.assert_array_equal(p == 1.0, rm.state == LOS)
        np.testing.assert_array_equal(pm.expected_capacity_bps, rm.capacity_bps)
        pts = grid_points(pm)
        np.testing.assert_array_equal(pm.los_probability(0, pts), p[0])


def test_proven_states_hold_on_partial_maps() -> None:
    """Where the explored map proves LoS, P = 1; where it proves NLoS, P = 0; else P in [0, 1]."""
    sc, city = small()
    rng = np.random.default_rng(1)
    explored = ExploredMap.empty(city.shape, city.cell_m, sc.city.height_max_m)
    for _ in explore(rng, city, explored, 10):
        pass
    rm = RadioMap.build(explored, city.stations, sc, link=FreeSpaceLinkModel.from_scenario(sc))
    for layout in ("lots", "poisson"):
        p = build(explored, sc, city, prior=CityPrior.from_scenario(sc, city.stations, layout=layout)).p_los
        assert np.all((p >= 0.0) & (p <= 1.0))
        assert np.all(p[rm.state == LOS] == 1.0) and np.all(p[rm.state == NLOS] == 0.0)
        assert np.any((p > 0.0) & (p < 1.0))


@pytest.mark.parametrize("layout", ["lots", "poisson"])
def test_block_jumps_change_nothing(layout: Layout) -> None:
    """The traversal's jumps over bare blocks and blocks of one uncertain lot give the tables of
    the cell-by-cell traversal bit for bit, on partial maps, for a BS on a lattice corner too,
    after updates as well."""
    for stations in ({}, {"positions_m": [corner_station(small()[0])]}):
        sc, city = small(seed=6, **stations)
        rng = np.random.default_rng(4)
        explored = ExploredMap.empty(city.shape, city.cell_m, sc.city.height_max_m)
        frames = explore(rng, city, explored, 6)
        next(frames)
        prior = CityPrior.from_scenario(sc, city.stations, layout=layout)
        link = FreeSpaceLinkModel.from_scenario(sc)
        maps = [
            ProbabilisticRadioMap.build(explored, city.stations, sc, prior=prior, link=link, jump_cells=n)
            for n in (0, 4, 8)
        ]
        for ix, iy in frames:
            for pm in maps:
                pm.update(explored, ix, iy)
            for pm in maps[1:]:
                np.testing.assert_array_equal(pm.p_los, maps[0].p_los)
        pts = rng.uniform([0, 0, 0], [100, 100, 60], (500, 3))
        np.testing.assert_array_equal(maps[2].los_probability(0, pts), maps[0].los_probability(0, pts))


# -- hand-computed rays ---------------------------------------------------------------------------
def test_one_lot_between_bs_and_uav_by_hand() -> None:
    """A wall of one lot (x in [15, 20) m) between a 25 m BS and a UAV at 10 m: the ray is lowest
    where it leaves the lot, z = 25 - 15 * 14.5 / 30 = 17.75 m, so P = P(H <= 17.75). A wall hit
    at 10 m on one lot cell conditions the whole lot; a free pass at 15 m over another lot cell
    (one the ray never crosses) proves the lot lower than the ray: P = 1."""
    sc = Scenario.model_validate(
        {"area": {"size_x_m": 40, "size_y_m": 12}, "stations": {"count": 1}, "radiomap": RADIOMAP}
    )
    lots = np.full((40, 12), NO_LOT, np.int32)
    lots[15:20, :] = 0
    gamma, h_min, h_max = sc.city.height_scale_m, sc.city.height_min_m, sc.city.height_max_m
    bs = BaseStation(0, 5.5, 5.5, 25.0)
    prior = CityPrior.with_lots(HeightPrior(gamma, h_min, h_max), lots, 1.0, [bs])
    explored = ExploredMap.empty((40, 12), 1.0, h_max)
    pm = ProbabilisticRadioMap.build(
        explored, [bs], sc, prior=prior, link=FreeSpaceLinkModel.from_scenario(sc)
    )
    uav = np.array([35.5, 5.5, 10.0])
    t = 25.0 - 15.0 * 14.5 / 30.0

    def surv(h: float) -> float:
        return math.exp(-0.5 * (h / gamma) ** 2)

    assert pm.los_probability(0, uav) == pytest.approx(1.0 - surv(t), rel=1e-12)
    pm.update(explored, *explored.observe_lower(np.array([16]), np.array([1]), np.array([10.0])))
    assert pm.los_probability(0, uav) == pytest.approx((surv(10.0) - surv(t)) / surv(10.0), rel=1e-12)
    pm.update(explored, *explored.observe_upper(np.array([18]), np.array([11]), np.array([15.0])))
    assert pm.los_probability(0, uav) == 1.0
    # the grid's own rays agree with the per-point ones after the updates
    pts = grid_points(pm)
    np.testing.assert_array_equal(pm.los_probability(0, pts), pm.p_los[0])


def test_poisson_level_ray_by_hand() -> None:
    """No street grid, nothing known, a level ray at the BS height z over L metres: buildings are
    crossed at the ITU-R P.1410 rate lambda = sqrt(alpha beta) / 1000 per metre, each blocks with
    P(H > z), so P = exp(-lambda L P(H > z)); below h_min every building blocks."""
    sc, city = small()
    prior = CityPrior.from_scenario(sc, city.stations, layout="poisson")
    lam = math.sqrt(sc.city.built_up_fraction * sc.city.buildings_per_km2) / 1000.0
    assert prior.crossing_rate_per_m == pytest.approx(lam)
    explored = ExploredMap.empty(city.shape, city.cell_m, sc.city.height_max_m)
    pm = build(explored, sc, city, prior=prior)
    bs = city.stations[0].position_m
    z = bs[2]
    for dx, dy in ((40.0, 0.3), (-30.0, 25.0)):
        length = math.hypot(dx, dy)
        expect = math.exp(-lam * length * math.exp(-0.5 * (z / sc.city.height_scale_m) ** 2))
        got = float(pm.los_probability(0, bs + np.array([dx, dy, 0.0])))
        assert got == pytest.approx(expect, rel=1e-9)
    # a proven-ground street on the whole ray removes the hazard
    low = np.array([bs[0] + 40.0, bs[1], z])
    ix = np.arange(int(bs[0]), int(bs[0]) + 41)
    pm.update(explored, *explored.observe_exact(ix, np.full(ix.size, int(bs[1])), np.zeros(ix.size)))
    assert float(pm.los_probability(0, low)) == 1.0


# -- Monte Carlo ----------------------------------------------------------------------------------
def test_monte_carlo_over_random_cities_with_the_known_part_fixed() -> None:
    """Cities drawn from the lots model (one clipped-Rayleigh height per lot, conditioned on the
    explored bounds; streets bare) with the explored part fixed; each city's exact LoS
    (:func:`segment_states`) over every grid ray. The map's P lies within the Monte Carlo CI on
    every ray (|z| < 4.5, ~1800 uncertain rays); rays with P in {0, 1} never disagree. A per-cell independence model fails the same check."""
    sc, city = small(seed=3)
    rng = np.random.default_rng(7)
    explored = ExploredMap.empty(city.shape, city.cell_m, sc.city.height_max_m)
    for _ in explore(rng, city, explored, 6):
        pass
    prior = CityPrior.from_scenario(sc, city.stations)
    pm = build(explored, sc, city, prior=prior)
    p = pm.p_los[0].reshape(-1)
    pts = grid_points(pm).reshape(-1, 3)
    bs = np.broadcast_to(city.stations[0].position_m, pts.shape)
    n = 1500
    hits = np.zeros(pts.shape[0])
    for heights in prior.sample_heights(explored.lower_m, explored.upper_m, rng, n):
        assert np.all(heights >= explored.lower_m) and np.all(heights <= explored.upper_m)
        hits += segment_states(heights, heights, city.cell_m, bs, pts) == LOS
    freq = hits / n
    sure = (p == 0.0) | (p == 1.0)
    np.testing.assert_array_equal(freq[sure], p[sure])
    mid = (p > 0.01) & (p < 0.99)
    assert mid.sum() > 1000
    z = (freq[mid] - p[mid]) / np.sqrt(p[mid] * (1.0 - p[mid]) / n)
    assert np.abs(z).max() < 4.5  # the rays share lots, so their z-scores are correlated: no pooled test
    # power: cells of a lot taken as independent buildings is far outside the CI
    cells = np.arange(prior.lots.size, dtype=np.int32).reshape(prior.lots.shape)
    indep = CityPrior.with_lots(
        prior.height, np.where(prior.lots >= 0, cells, NO_LOT), city.cell_m, city.stations
    )
    q = build(explored, sc, city, prior=indep).p_los[0].reshape(-1)
    se = np.sqrt(np.maximum(q * (1.0 - q), 1e-12) / n)
    assert np.abs((freq - q) / se).max() > 20.0


def test_height_law_and_its_sampler() -> None:
    """The clipped Rayleigh law's conditional CDF against draws of clip(Rayleigh) itself (atoms at
    h_min and h_max included), and the lot sampler's marginals against that CDF."""
    law = HeightPrior(35.0, 5.0, 80.0)
    rng = np.random.default_rng(3)
    draws = np.clip(rng.rayleigh(35.0, 400_000), 5.0, 80.0)
    for lo, hi in ((0.0, 150.0), (20.0, 150.0), (0.0, 30.0), (5.0, 5.0), (60.0, 80.0)):
        sel = draws[(draws >= lo) & (draws <= hi)]
        t = np.array([0.0, 4.9, 5.0, 12.0, 25.0, 40.0, 70.0, 79.9, 80.0, 100.0])
        emp = (sel[:, None] <= t).mean(axis=0)
        np.testing.assert_allclose(law.cdf_given(t, lo, hi), emp, atol=4e-3)
    # no prior mass in [1, 3] (every building is >= 5 m): uniform on the proven bounds
    np.testing.assert_allclose(law.cdf_given(np.array([0.5, 2.0, 3.0]), 1.0, 3.0), [0.0, 0.5, 1.0])
    lots = np.zeros((4, 4), np.int32)
    lots[:, 2:] = 1
    prior = CityPrior.with_lots(law, lots, 1.0)
    lower = np.zeros((4, 4))
    lower[0, 3] = 30.0  # a wall hit on lot 1
    h = prior.sample_heights(lower, np.full((4, 4), 150.0), rng, 20_000)
    assert np.all(h[:, :, :2] == h[:, :1, :1]) and np.all(h[:, :, 2:] == h[:, :1, 2:3])  # one height per lot
    for lot, lo in ((0, 0.0), (1, 30.0)):
        x = h[:, 0, 2 * lot]
        for t in (10.0, 35.0, 60.0):
            assert abs(np.mean(x <= t) - law.cdf_given(t, lo, 150.0)) < 0.015


# -- monotonicity, incremental == rebuild ---------------------------------------------------------
@pytest.mark.parametrize("layout", ["lots", "poisson"])
def test_more_known_blocking_lowers_p_more_known_free_space_raises_it(layout: Layout) -> None:
    sc, city = small()
    rng = np.random.default_rng(5)
    explored = ExploredMap.empty(city.shape, city.cell_m, sc.city.height_max_m)
    for _ in explore(rng, city, explored, 5):
        pass
    prior = CityPrior.from_scenario(sc, city.stations, layout=layout)
    pm = build(explored, sc, city, prior=prior)
    before = pm.p_los.copy()
    nx, ny = city.shape
    ix, iy = rng.integers(0, nx, 400), rng.integers(0, ny, 400)
    far = np.hypot(ix + 0.5 - city.stations[0].x_m, iy + 0.5 - city.stations[0].y_m) > 3.0
    ix, iy = ix[far], iy[far]
    raised = explored.lower_m[ix, iy] + rng.uniform(0.0, 40.0, ix.size)
    pm.update(explored, *explored.observe_lower(ix, iy, raised))  # wall hits: more known matter
    after = pm.p_los.copy()
    assert np.all(after <= before + 1e-12) and np.any(after < before - 1e-3)
    jx, jy = rng.integers(0, nx, 400), rng.integers(0, ny, 400)
    lowered = np.maximum(explored.lower_m[jx, jy], explored.upper_m[jx, jy] - rng.uniform(0.0, 80.0, jx.size))
    pm.update(explored, *explored.observe_upper(jx, jy, lowered))  # free passes: more known space
    freed = pm.p_los
    assert np.all(freed >= after - 1e-12) and np.any(freed > after + 1e-3)


@pytest.mark.parametrize("layout", ["lots", "poisson"])
def test_incremental_update_equals_rebuild(layout: Layout) -> None:
    """Frames of evidence, then exact heights re-measured both ways; between them queries read a
    few columns (lazy recompute). After each, every table equals a rebuild's bit for bit, and an
    update marks fewer columns than the grid holds."""
    sc, city = small(seed=4)
    rng = np.random.default_rng(11)
    explored = ExploredMap.empty(city.shape, city.cell_m, sc.city.height_max_m)
    prior = CityPrior.from_scenario(sc, city.stations, layout=layout)
    om = OffloadModel(sc.vision, sc.offload, sc.uav, radio=sc.radio)

    def speed(c: np.ndarray) -> np.ndarray:
        return predicted_speed_limit_mps(om, c)

    pm = build(explored, sc, city, prior=prior, speed_model=speed)
    n_cols = pm.x_m.size * pm.y_m.size
    assert pm.flush() == n_cols
    lo = np.array([pm.x_m[0], pm.y_m[0], pm.z_m[0]])
    hi = np.array([pm.x_m[-1], pm.y_m[-1], pm.z_m[-1]])
    marked = []
    for k, (ix, iy) in enumerate(explore(rng, city, explored, 8, size=5)):
        marked.append(pm.update(explored, ix, iy))
        q = pm.query(0, rng.uniform(lo, hi, (20, 3)))
        assert np.all((q.p_los >= 0) & (q.p_los <= 1))
        if k % 2 == 1:
            ref = build(explored, sc, city, prior=prior, speed_model=speed)
            for name in ("p_los", "expected_capacity_bps", "expected_speed_mps", "expected_slowness_s_per_m"):
                np.testing.assert_array_equal(getattr(pm, name), getattr(ref, name), err_msg=name)
    known = np.flatnonzero(explored.known.ravel())
    pick = rng.choice(known, 100, replace=False)
    mx, my = pick // city.shape[1], pick % city.shape[1]
    bx, by = city.stations[0].x_m, city.stations[0].y_m
    keep = np.hypot(mx + 0.5 - bx, my + 0.5 - by) > 3.0
    mx, my = mx[keep], my[keep]
    h = explored.lower_m[mx, my]
    pm.update(explored, *explored.observe_exact(mx, my, np.where(h > 0, 0.0, 20.0)))
    ref = build(explored, sc, city, prior=prior, speed_model=speed)
    np.testing.assert_array_equal(pm.p_los, ref.p_los)
    assert min(marked) < n_cols
    assert pm.update(explored, np.array([], int), np.array([], int)) == 0


# -- expected capacity and speed --------------------------------------------------------------
def test_expected_capacity_and_speed_follow_from_p() -> None:
    """E[C] = P C_L + (1 - P) C_N, E[v] = P v_L + (1 - P) v_N, E[1/v] = P/v_L + (1 - P)/v_N with the
    offloading model's limits; queries at the nodes return the tables; E[v] >= 1/E[1/v]."""
    sc, city = small()
    rng = np.random.default_rng(2)
    explored = ExploredMap.empty(city.shape, city.cell_m, sc.city.height_max_m)
    for _ in explore(rng, city, explored, 4):
        pass
    om = OffloadModel(sc.vision, sc.offload, sc.uav, radio=sc.radio)
    pm = build(explored, sc, city, speed_model=lambda c: predicted_speed_limit_mps(om, c))
    p = pm.p_los[0]
    c_l, c_n = pm.capacity_los_bps[0].astype(float), pm.capacity_nlos_bps[0].astype(float)
    v_l, v_n = pm.speed_los_mps[0].astype(float), pm.speed_nlos_mps[0].astype(float)
    np.testing.assert_allclose(v_l, predicted_speed_limit_mps(om, pm.capacity_los_bps[0]), rtol=1e-6)
    np.testing.assert_allclose(pm.expected_capacity_bps[0], p * c_l + (1 - p) * c_n, rtol=1e-6)
    np.testing.assert_allclose(pm.expected_speed_mps[0], p * v_l + (1 - p) * v_n, rtol=1e-6)
    np.testing.assert_allclose(pm.expected_slowness_s_per_m[0], p / v_l + (1 - p) / v_n, rtol=1e-6)
    assert np.all(pm.expected_speed_mps[0] * pm.expected_slowness_s_per_m[0] >= 1 - 1e-5)  # Jensen
    pts = grid_points(pm)[::3, ::2]
    q = pm.query(0, pts)
    np.testing.assert_allclose(q.p_los, p[::3, ::2], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(q.speed_mps, pm.expected_speed_mps[0][::3, ::2], rtol=1e-6)
    s_l, s_n = pm.state_speeds_mps(0, pts)
    np.testing.assert_allclose(s_l, v_l[::3, ::2], rtol=1e-6)
    np.testing.assert_allclose(s_n, v_n[::3, ::2], rtol=1e-6)


def test_station_on_a_lot_caps_its_height_and_bad_input_is_refused() -> None:
    sc, city = small()
    prior = CityPrior.from_scenario(sc, city.stations)
    lot = int(prior.lots[20, 20])
    assert lot != NO_LOT
    roof = BaseStation(0, 20.5, 20.5, 31.0)
    assert CityPrior.with_lots(prior.height, prior.lots, 1.0, [roof]).lot_cap_m[lot] == 31.0
    assert np.all(np.isinf(prior.lot_cap_m))  # street stations stand on no lot
    explored = ExploredMap.empty(city.shape, city.cell_m, sc.city.height_max_m)
    pm = build(explored, sc, city)
    with pytest.raises(InputError, match="outside the radio-map grid"):
        pm.query(0, np.array([[1.0, 1.0, 60.0]]))
    with pytest.raises(InputError, match="no tables"):
        pm.query(1, np.array([[1.0, 1.0, 20.0]]))
    with pytest.raises(InputError, match="speed model"):
        pm.state_speeds_mps(0, np.array([[1.0, 1.0, 20.0]]))
    with pytest.raises(InputError, match="explored map"):
        pm.update(ExploredMap.empty((3, 3), 1.0, 10.0), np.array([0]), np.array([0]))
    with pytest.raises(InputError, match="explored map"):
        build(ExploredMap.empty((3, 3), 1.0, 10.0), sc, city)
    with pytest.raises(InputError, match="gamma_m"):
        HeightPrior(0.0, 5.0, 150.0)
    with pytest.raises(InputError, match="layout"):
        CityPrior.from_scenario(sc, layout="grid")  # type: ignore[arg-type]


def test_few_points_on_the_calling_thread_equal_the_parallel_kernel() -> None:
    """Exact rays for a few points (the calling thread) give the bits of the same points in a
    query large enough for the thread pool; the table columns' two paths are compared by
    test_incremental_update_equals_rebuild (updates mark few columns, a build all of them)."""
    sc, city = small(seed=4)
    rng = np.random.default_rng(5)
    explored = ExploredMap.empty(city.shape, city.cell_m, sc.city.height_max_m)
    for _ in explore(rng, city, explored, 3, size=5):
        pass
    pm = build(explored, sc, city)
    n = SERIAL_COLUMNS + 100
    pts = np.column_stack([rng.uniform(0, 100, n), rng.uniform(0, 100, n), rng.uniform(10, 50, n)])
    many = pm.los_probability(0, pts)
    few = np.concatenate([pm.los_probability(0, pts[k : k + 10]) for k in range(0, 200, 10)])
    np.testing.assert_array_equal(few, many[:200])
    assert np.any((many > 0.0) & (many < 1.0)) and np.any(many == 0.0)  # a field worth comparing
