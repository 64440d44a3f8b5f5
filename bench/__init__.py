"""valve-health benchmarks: ``python -m bench`` (or ``make bench``) prints and writes the figures."""
