"""Performance benchmarks of the co-simulation (issue 8): ``python3 -m benchmarks.run --help``
(from the checkout root), see benchmarks/README.md."""
