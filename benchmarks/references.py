"""The shipped bodies' references (speed oracle, schedule limit) written into baselines/shipped/.

`python benchmarks/references.py --help` for its options; the code is `bench.references`.
"""

from bench.references import main

if __name__ == '__main__':
  main()
