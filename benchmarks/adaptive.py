"""One agent for a family of bodies, zero-shot on held-out bodies against each one's own limit.

`python benchmarks/adaptive.py --help` for its options; the code is `bench.adaptive`.
"""

from bench.adaptive import main

if __name__ == '__main__':
  main()
