"""How hard is a body: box centre, random gaits, speed oracle, schedule limit.

`python benchmarks/landscape.py --help` for its options; the code is `bench.landscape`.
"""

from bench.landscape import main

if __name__ == '__main__':
  main()
