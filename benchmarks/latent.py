"""The grounded latent (`--preset cpu ground.on=true`) beside the plain `cpu` model: speed, the latent's fit, forecasts.

`python benchmarks/latent.py --help` for its options; the code is `bench.latent`.
"""

import os
import sys

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bench.latent import main

if __name__ == '__main__':
  main()
