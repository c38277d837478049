"""The benchmark scripts (benchmarks/NAME.py), loaded as modules for the tests."""

from bench.common import script as load

__all__ = ['load']
