"""Train the latent model-based crawler agent, headless.

  python train.py --logdir runs/crawl [--preset cpu] [--xml FILE] [--seed N] [field=value ...]
  python train.py --resume runs/crawl [iterations=N]
Writes config.json, metrics.csv, episodes.csv, TensorBoard scalars, checkpoint.pt (and the previous
one, checkpoint.prev.pt), checkpoint.best.pt (the best evaluation) and, at the end, eval.json (the
best checkpoint over 20 sensor-noise seeds; `final=last` for the last), gait.mp4 and the paper's
figures. The work is done by `pipeline.trainer.train`.
"""

import os

# One BLAS thread for numpy, set before it loads: its arrays here are small, and a spare BLAS thread spinning
# beside torch's made training ~20% slower on 2 cores.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import argparse
import json
import sys

from crawler_env import CrawlerModelError
from pipeline.config import PRESETS
from pipeline.evaluation import SHOWN
from pipeline.trainer import train
from rundir import RunError


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--logdir', help='run directory (created)')
  p.add_argument('--resume', metavar='DIR', help='continue the run in DIR from its last checkpoint')
  p.add_argument('--preset', default='paper', help=f'one of {sorted(PRESETS)} (default paper)')
  p.add_argument('--xml', help='crawler MJCF to train on (default: the shipped body)')
  p.add_argument('--seed', type=int)
  p.add_argument('--device', help='cpu (default) or cuda')
  p.add_argument('--init-from', metavar='RUN_DIR', help='start from the agent weights of another run')
  p.add_argument('--no-eval', action='store_true', help='skip the final evaluation and figures')
  p.add_argument('overrides', nargs='*', help='config overrides, field=value')
  a = p.parse_intermixed_args(argv)  # overrides may come before or after the flags
  if not (a.logdir or a.resume):
    p.error('--logdir or --resume is required')
  try:
    out = train(
      a.logdir, a.resume, a.preset, a.overrides, a.xml, a.seed, a.device, a.init_from, final_eval=not a.no_eval
    )
  except (RunError, CrawlerModelError, ValueError) as e:
    sys.exit(f'error: {e}')
  if out is not None:
    print(json.dumps({k: out[k] for k in SHOWN}, indent=2))


if __name__ == '__main__':
  main()
