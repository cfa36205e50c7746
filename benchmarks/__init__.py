"""Benchmark scripts: the agent comparison (run.py) and the speed table (perf.py)."""
