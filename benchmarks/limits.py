"""The schedule limit against stronger and independent searches, per shipped body (docs/results-limits.md).

`python benchmarks/limits.py --help` for its options; the code is `bench.limits`.
"""

import os
import sys

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bench.limits import main

if __name__ == '__main__':
  main()
