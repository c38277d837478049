"""Does the world model rank the schedule limit's gait above the agent's own, on each body?

`python benchmarks/imagination.py --help` for its options; the code is `bench.imagination`.
"""

from bench.imagination import main

if __name__ == '__main__':
  main()
