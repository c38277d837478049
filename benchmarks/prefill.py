"""How far random gaits carry each shipped body, from the box or its corners (the prefill's choice).

`python benchmarks/prefill.py --help` for its options; the code is `bench.prefill`.
"""

from bench.prefill import main

if __name__ == '__main__':
  main()
