"""Learning speed: one training run, gradient-step throughput, or wall-clock to the limit over seeds.

`python benchmarks/learning.py --help` for its options; the code is `bench.learning`.
"""

from bench.learning import main

if __name__ == '__main__':
  main()
