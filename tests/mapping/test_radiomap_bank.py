"""The link-table bank (:mod:`ecaaf.mapping.radiomap.bank`): what it serves is the same bits as
computing the tables on the BS's own grid, it declines what it cannot vouch for, and a changed
scenario or BS height is never served another one's entry."""

from __future__ import annotations

import numpy as np
import pytest

from ecaaf.config import Scenario, scenario_from_dict
from ecaaf.mapping.explored import ExploredMap
from ecaaf.mapping.radiomap import (
    FreeSpaceLinkModel,
    LinkTableBank,
    RadioMap,
    comm_link_model,
    direction_bins,
    grid_axis,
)
from ecaaf.world import build_city


def scenario(**radio: object) -> Scenario:
    """A 120 m area on the default 2 m x 5 m grid: offset tables of a few hundred thousand points."""
    data: dict[str, object] = {"seed": 4, "area": {"size_x_m": 120.0, "size_y_m": 100.0}}
    if radio:
        data["radio"] = radio
    return scenario_from_dict(data)


def grid(sc: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a, rc = sc.area, sc.radiomap
    return (
        grid_axis(0.0, a.size_x_m, rc.xy_step_m),
        grid_axis(0.0, a.size_y_m, rc.xy_step_m),
        grid_axis(rc.z_min_m, rc.z_max_m, rc.z_step_m),
    )


def direct(sc: Scenario, bs: np.ndarray, link: object) -> tuple[np.ndarray, ...]:
    """(gain LoS, gain NLoS, capacity LoS, capacity NLoS, bins) as a radio map computes and
    stores them without a bank."""
    x, y, z = grid(sc)
    pts = np.stack(np.meshgrid(x, y, z, indexing="ij"), axis=-1)
    g_los, g_nlos = link.gain_tables_db(bs, pts)  # type: ignore[attr-defined]
    cap = link.capacity_bps  # type: ignore[attr-defined]
    rc = sc.radiomap
    f32 = np.float32
    return (g_los.astype(f32), g_nlos.astype(f32), cap(g_los).astype(f32), cap(g_nlos).astype(f32),
            direction_bins(bs, pts, rc.nlos_azimuth_bin_deg, rc.nlos_elevation_bin_deg))  # fmt: skip


def served(bank: LinkTableBank, sc: Scenario, bs: np.ndarray, link: object):  # type: ignore[no-untyped-def]
    rc = sc.radiomap
    return bank.tables(link, bs, *grid(sc), rc.nlos_azimuth_bin_deg, rc.nlos_elevation_bin_deg)  # type: ignore[arg-type]


@pytest.mark.parametrize("antenna", ["isotropic", "aimed"])
def test_served_tables_are_the_bits_of_a_direct_computation(antenna: str) -> None:
    sc = scenario()
    sc = sc.model_copy(update={"uav": sc.uav.model_copy(update={"antenna": antenna})})
    bank = LinkTableBank()
    # every parity of a street crossing's cell centre (x.5 m on the 2 m grid), the corners, a BS
    # on a grid node and one between nodes at no half metre
    positions = [(40.5, 50.5), (41.5, 50.5), (40.5, 51.5), (41.5, 51.5), (0.5, 99.5), (119.5, 0.5), (60.0, 41.0),
                 (37.25, 62.75), (38.75, 60.25)]  # fmt: skip
    for x, y in positions:
        bs = np.array([x, y, 25.0])
        link = comm_link_model(sc, aim_xyz=bs)  # the serving BS's table, as a mission builds it
        got = served(bank, sc, bs, link)
        assert got is not None, (x, y)
        mine = (got.gain_los_db, got.gain_nlos_db, got.capacity_los_bps, got.capacity_nlos_bps, got.bins)
        for a, b, name in zip(mine, direct(sc, bs, link), ("gL", "gN", "cL", "cN", "bins"), strict=True):
            assert a.dtype == b.dtype and a.shape == b.shape
            np.testing.assert_array_equal(a, b, err_msg=f"{name} at {(x, y)}")
            assert a.flags.c_contiguous and a.flags.writeable  # the map's own copy
    # (x.5, y.5) x 4 parities, then the (0, 1), (1.25, 0.75) and (0.75, 0.25) m phases: seven lattices
    assert bank.builds == 7 and bank.hits == len(positions) and len(bank) == 4  # LRU of 4


def test_a_changed_scenario_or_bs_height_gets_its_own_entry() -> None:
    bank = LinkTableBank()
    bs = np.array([40.5, 50.5, 25.0])
    sc1, sc2 = scenario(), scenario(carrier_ghz=3.5)
    for sc, at in ((sc1, bs), (sc2, bs), (sc1, np.array([40.5, 50.5, 30.0]))):
        link = comm_link_model(sc, aim_xyz=at)
        got = served(bank, sc, at, link)
        assert got is not None
        np.testing.assert_array_equal(got.gain_los_db, direct(sc, at, link)[0])
    assert bank.builds == 3 and len(bank) == 3
    # and the first is served again, unchanged
    got = served(bank, sc1, bs, comm_link_model(sc1, aim_xyz=bs))
    assert got is not None and bank.builds == 3
    np.testing.assert_array_equal(got.gain_nlos_db, direct(sc1, bs, comm_link_model(sc1, aim_xyz=bs))[1])


def test_declines_what_it_cannot_vouch_for() -> None:
    sc = scenario()
    sc = sc.model_copy(update={"uav": sc.uav.model_copy(update={"antenna": "aimed"})})
    bank = LinkTableBank()
    bs, other = np.array([40.5, 50.5, 25.0]), np.array([90.5, 20.5, 25.0])
    rc = sc.radiomap
    bins = (rc.nlos_azimuth_bin_deg, rc.nlos_elevation_bin_deg)
    x, y, z = grid(sc)
    # an aimed beam pointing at another BS: the gains depend on the BS's place
    assert bank.tables(comm_link_model(sc, aim_xyz=other), bs, x, y, z, *bins) is None
    # a model without offset gains
    assert bank.tables(FreeSpaceLinkModel.from_scenario(sc), bs, x, y, z, *bins) is None
    link = comm_link_model(sc)
    # a non-uniform axis (the far edge appended), a BS beyond the grid
    assert bank.tables(link, bs, grid_axis(0.0, 119.0, 2.0), y, z, *bins) is None
    assert bank.tables(link, np.array([-3.0, 50.5, 25.0]), x, y, z, *bins) is None
    assert bank.tables(link, np.array([40.5, 130.0, 25.0]), x, y, z, *bins) is None
    assert bank.builds == 0 and bank.declined == 5


def test_a_bs_at_an_arbitrary_place_is_served_the_direct_bits_or_declined() -> None:
    sc = scenario()
    bank = LinkTableBank(max_entries=1)
    rng = np.random.default_rng(7)
    for x, y in rng.uniform(0.0, 100.0, (4, 2)):
        bs = np.array([x, y, 25.0])
        link = comm_link_model(sc, aim_xyz=bs)
        got = served(bank, sc, bs, link)
        if got is not None:
            np.testing.assert_array_equal(got.gain_los_db, direct(sc, bs, link)[0])
            np.testing.assert_array_equal(got.capacity_nlos_bps, direct(sc, bs, link)[3])
            np.testing.assert_array_equal(got.bins, direct(sc, bs, link)[4])
    assert bank.hits + bank.declined == 4 and len(bank) <= 1


def test_a_radio_map_built_with_a_bank_equals_one_built_without() -> None:
    sc = scenario()
    city = build_city(sc)
    bank = LinkTableBank()
    for explored in (ExploredMap.empty(city.shape, city.cell_m, prior_max_m=sc.city.height_max_m),
                     ExploredMap.from_truth(city.heights_m, city.cell_m)):  # fmt: skip
        for active in (None, [1]):
            serving = city.stations[1].position_m
            link = comm_link_model(sc, aim_xyz=serving)
            plain = RadioMap.build(explored, city.stations, sc, link=link, active=active)
            banked = RadioMap.build(explored, city.stations, sc, link=link, active=active, bank=bank)
            for name in ("gain_los_db", "gain_nlos_db", "capacity_los_bps", "capacity_nlos_bps", "bins",
                         "state", "gain_db", "capacity_bps", "z_lower_m", "z_upper_m"):  # fmt: skip
                a, b = getattr(plain, name), getattr(banked, name)
                rows = list(plain.active)  # the inactive BSs' rows are never written
                np.testing.assert_array_equal(a[rows], b[rows], err_msg=name)
    assert bank.hits > 0


def test_bad_size_is_an_input_error() -> None:
    from ecaaf.errors import InputError

    for bad in (0, 65, 2.0, True):
        with pytest.raises(InputError, match="max_entries"):
            LinkTableBank(max_entries=bad)  # type: ignore[arg-type]
