"""The grounded latent (`--preset cpu ground=True`) beside the plain `cpu` model: speed, the latent's fit, forecasts.

`python benchmarks/latent.py --help` for its options; the code is `bench.latent`.
"""

from bench.latent import main

if __name__ == '__main__':
  main()
