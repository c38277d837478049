"""Every shipped body from scratch with one recipe, 3 seeds each, 20 held-out noise seeds per seed.

`python benchmarks/bodies.py --help` for its options; the code is `bench.bodies`.
"""

from bench.bodies import main

if __name__ == '__main__':
  main()
