"""The README's main command in a fresh clone, timed, as a committed record (docs/results/readme/).

`python benchmarks/readme.py --help` for its options; the code is `bench.readme`.
"""

from bench.readme import main

if __name__ == '__main__':
  main()
