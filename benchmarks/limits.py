"""The schedule limit against stronger and independent searches, per shipped body (docs/results-limits.md).

`python benchmarks/limits.py --help` for its options; the code is `bench.limits`.
"""

from bench.limits import main

if __name__ == '__main__':
  main()
