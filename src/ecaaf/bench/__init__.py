"""Benchmarks: medians over repeats, peers interleaved in the same run, JSON output.

Add a benchmark with :func:`ecaaf.bench.harness.register`; ``ecaaf bench`` lists and runs them.
Benchmark modules are imported lazily from :data:`BENCH_MODULES` so that optional peers
(Open3D, GDAL) are only needed by the benchmark that uses them.
"""

BENCH_MODULES = [
    "ecaaf.bench.foundation",
    "ecaaf.bench.comm",
    "ecaaf.bench.vision",
    "ecaaf.bench.radiomap",
    "ecaaf.bench.planning",
    "ecaaf.bench.mission",
]
