"""Train the latent model-based crawler agent, headless: `python train.py --logdir runs/crawl`.

The repository's door to `crawler-train` (`pipeline/cli.py`, where the options are described).
"""

from pipeline.cli import train_main

if __name__ == '__main__':
  train_main()
