"""Benchmarks of ecaaf against its peers: medians over repeats, peers interleaved in the same run,
JSON output. Not part of the installed package: run them from the repository root,
``python -m benchmarks [NAME ...] [--repeats N] [--json F] [--list]`` (``make bench``).

Add a benchmark with :func:`benchmarks.harness.register` in a module listed in
:data:`BENCH_MODULES`. The modules are imported when the benchmarks are listed or run; optional
peers (Open3D, GDAL) are imported inside the benchmark that uses them, so only that benchmark
needs them (the ``bench`` extra installs Open3D).
"""

BENCH_MODULES = [
    "benchmarks.foundation",
    "benchmarks.comm",
    "benchmarks.vision",
    "benchmarks.radiomap",
    "benchmarks.planning",
    "benchmarks.field_window",
    "benchmarks.mission",
    "benchmarks.links",
    "benchmarks.gym_env",
    "benchmarks.city_scale",
]
