"""The model-free peers' sweep on the default body (SAC, CrossQ, TQC; 3 settings each).

`python benchmarks/peers.py --help` for its options; the code is `bench.peers`.
"""

from bench.peers import main

if __name__ == '__main__':
  main()
