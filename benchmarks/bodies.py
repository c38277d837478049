"""Every shipped body from scratch with one recipe, 3 seeds each, 20 held-out noise seeds per seed.

`python benchmarks/bodies.py --help` for its options; the code is `bench.bodies`.
"""

import os
import sys

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bench.bodies import main

if __name__ == '__main__':
  main()
