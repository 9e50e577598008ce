"""Performance benchmarks of the co-simulation (issue 8): ``python benchmarks/run.py --help``."""
