"""The ablation: the paper's literal agent against the project's, one switch at a time.

`python benchmarks/ablation.py --help` for its options; the code is `bench.ablation`.
"""

import os
import sys

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bench.ablation import main

if __name__ == '__main__':
  main()
