"""Does a learner beat the schedule limit? Its fastest held-out episode replayed open loop, then polished.

`python benchmarks/learned.py --help` for its options; the code is `bench.learned`.
"""

from bench.learned import main

if __name__ == '__main__':
  main()
