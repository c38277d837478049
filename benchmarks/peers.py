"""The model-free peers' sweep on the default body (SAC, CrossQ, TQC; 3 settings each).

`python benchmarks/peers.py --help` for its options; the code is `bench.peers`.
"""

import os
import sys

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bench.peers import main

if __name__ == '__main__':
  main()
