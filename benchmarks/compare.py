"""The comparison: references, the agent, its adaptations and the model-free baselines, per body.

`python benchmarks/compare.py --help` for its options; the code is `bench.compare`.
"""

import os
import sys

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bench.compare import main

if __name__ == '__main__':
  main()
