"""The benchmark harness measures side by side and writes JSON."""

import json
import time

from ecaaf.bench.harness import compare


def test_compare_orders_and_ratios() -> None:
    res = compare({"fast": lambda: None, "slow": lambda: time.sleep(0.002)}, repeats=5, warmup=0)
    assert [r.name for r in res] == ["fast", "slow"]
    assert res[0].ratio_to_reference == 1.0
    assert res[1].median_s >= 0.002 and res[1].ratio_to_reference > 1


def test_bench_cli_writes_json(tmp_path) -> None:
    from ecaaf.cli import main

    out = tmp_path / "b.json"
    assert main(["bench", "city", "--repeats", "2", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["results"][0]["name"] == "city"
    assert all(c["median_s"] > 0 for c in doc["results"][0]["cases"])
