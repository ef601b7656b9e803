"""The link-model benchmark replays one path through both models of each pair and reports the
extra share of a mission step against the 10 % target."""

from __future__ import annotations

from benchmarks.harness import available
from benchmarks.links import TARGET_EXTRA_SHARE, bench_links


def test_links_benchmark_registered() -> None:
    assert "links" in available()


def test_links_benchmark_times_each_model_on_the_same_path() -> None:
    res = bench_links(repeats=1)
    names = [c.name for c in res.cases]
    assert names == [
        "truth-isotropic",
        "truth-aimed",
        "tables-isotropic",
        "tables-aimed",
        "offload-threshold",
        "offload-fading",
    ]
    for c in res.cases:
        assert c.median_s > 0
        if c.name.startswith("tables-"):  # built once per mission: a share of the whole mission
            assert 0 < c.extra["share_of_mission"] < 1
        else:
            assert c.extra["us_per_step"] > 0 and 0 < c.extra["share_of_step"] < 1
    extra = res.notes["extra_share_of_mission"]
    assert set(extra) == {"aimed_antenna", "fading_delivery", "aimed_tables"}
    assert res.notes["target_extra_share"] == TARGET_EXTRA_SHARE
    assert res.notes["met"] == all(v <= TARGET_EXTRA_SHARE for v in extra.values())
