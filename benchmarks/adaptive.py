"""One agent for a family of bodies, zero-shot on held-out bodies against each one's own limit.

`python benchmarks/adaptive.py --help` for its options; the code is `bench.adaptive`.
"""

import os
import sys

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bench.adaptive import main

if __name__ == '__main__':
  main()
