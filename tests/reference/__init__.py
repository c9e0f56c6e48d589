"""Independent implementations the tests (and benchmarks/) compare chaints with."""
