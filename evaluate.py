"""Evaluate a saved run: `python evaluate.py runs/crawl` writes eval.json, gait.mp4 and the figures.

The repository's door to `crawler-evaluate` (`pipeline/cli.py`, where the options are described).
"""

from pipeline.cli import evaluate_main

if __name__ == '__main__':
  evaluate_main()
