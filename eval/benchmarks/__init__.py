"""Benchmarks of the pipeline's parts, each run from the repo root as `python -m eval.benchmarks.<name>`."""
