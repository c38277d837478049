"""The README's main command in a fresh clone, timed, as a committed record (docs/results/readme/).

`python benchmarks/readme.py --help` for its options; the code is `bench.readme`.
"""

import os
import sys

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bench.readme import main

if __name__ == '__main__':
  main()
