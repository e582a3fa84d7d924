"""The benchmark suite: `python -m bench [--quick]` prints one table of figures against
baselines measured in the same run and writes bench/results.json (see bench.suite); every
bench_NAME.py module exposes `results(quick: bool) -> list[dict]`."""
