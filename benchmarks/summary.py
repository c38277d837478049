"""The README's results table and docs/results.md, generated from the record-made pages; --check says if stale.

`python benchmarks/summary.py --help` for its options; the code is `bench.summary`.
"""

import os
import sys

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bench.summary import main

if __name__ == '__main__':
  sys.exit(main())
