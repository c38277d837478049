"""The comparison: references, the agent, its adaptations and the model-free baselines, per body.

`python benchmarks/compare.py --help` for its options; the code is `bench.compare`.
"""

from bench.compare import main

if __name__ == '__main__':
  main()
