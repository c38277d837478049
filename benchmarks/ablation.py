"""The ablation: the paper's literal agent against the project's, one switch at a time.

`python benchmarks/ablation.py --help` for its options; the code is `bench.ablation`.
"""

from bench.ablation import main

if __name__ == '__main__':
  main()
