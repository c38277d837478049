"""The two commands, `crawler-train` and `crawler-evaluate` (and the repository's `train.py`, `evaluate.py`).

crawler-train --logdir runs/crawl [--preset cpu] [--xml FILE] [--seed N] [field=value ...]
crawler-train --resume runs/crawl [iterations=N]
  Writes config.json, metrics.csv, episodes.csv, TensorBoard scalars, checkpoint.pt (and the previous one,
  checkpoint.prev.pt), checkpoint.best.pt (the best evaluation) and, at the end, eval.json (the best
  checkpoint over 20 sensor-noise seeds; `final=last` for the last), gait.mp4 and the paper's figures. A
  directory that holds a run is refused: --resume goes on with it, --overwrite replaces it.

crawler-evaluate RUN_DIR [RUN_DIR ...] [--xml FILE] [--episodes 20] [--seed 123] [--goal 0.5]
  Deterministic rollouts over sensor-noise seeds: eval.json with the median time to goal, its 10th and 90th
  percentiles and the fraction that arrives, against the speed oracle and the schedule limit (the same seed
  gives the same numbers on every call); gait.mp4 and the figures. Several run dirs: the first is evaluated,
  the return figure shows mean and spread across all. eval.json's `latent` says how well the world model
  knows the body: the affine-fit residual of the true centre of mass on the filtered s1 (and of the strain
  on s2), and the open-loop forecast's errors at 0.5, 1 and 2 s; --forecast also writes forecast.mp4.
"""

import os

# One BLAS thread for numpy, set before it loads: its arrays here are small, and a spare BLAS thread spinning
# beside torch's made training ~20% slower on 2 cores.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import argparse
import json
import sys

from crawler_env import CrawlerModelError
from pipeline.config import DEFAULT_PRESET, PRESETS
from pipeline.evaluation import SHOWN, evaluate_run
from pipeline.trainer import train
from rundir import RunError

LATENT_SHOWN = (
  'grounded',
  'com_filter_error_m',
  'com_residual_m',
  'strain_residual_of_range',
  'step_mean_strain_residual_of_range',
  'forecast_com_error_m',
  'forecast_com_drift_m',
)


def _parser(prog, usage):
  return argparse.ArgumentParser(prog=prog, description=usage, formatter_class=argparse.RawDescriptionHelpFormatter)


def train_main(argv=None):
  p = _parser('crawler-train', 'Train the latent model-based crawler agent, headless.')
  p.add_argument('--logdir', help='new run directory')
  p.add_argument('--resume', metavar='DIR', help='continue the run in DIR from its last checkpoint')
  p.add_argument('--overwrite', action='store_true', help='replace the run that --logdir already holds')
  p.add_argument(
    '--preset', default=DEFAULT_PRESET, choices=sorted(PRESETS), help=f'the recipe (default {DEFAULT_PRESET})'
  )
  p.add_argument('--xml', help='crawler MJCF to train on (default: the shipped body)')
  p.add_argument('--seed', type=int)
  p.add_argument('--device', help='cpu (default) or cuda')
  p.add_argument('--init-from', metavar='RUN_DIR', help='start from the agent weights of another run')
  p.add_argument('--no-eval', action='store_true', help='skip the final evaluation and figures')
  p.add_argument('overrides', nargs='*', help='config overrides, field=value (a group field: ground.on=true)')
  a = p.parse_intermixed_args(argv)  # overrides may come before or after the flags
  if not (a.logdir or a.resume):
    p.error('--logdir or --resume is required')
  try:
    out = train(
      logdir=a.logdir,
      resume=a.resume,
      preset=a.preset,
      overrides=a.overrides,
      xml=a.xml,
      seed=a.seed,
      device=a.device,
      init_from=a.init_from,
      final_eval=not a.no_eval,
      overwrite=a.overwrite,
    )
  except (RunError, CrawlerModelError, ValueError) as e:
    sys.exit(f'error: {e}')
  if out is not None:
    print(json.dumps({k: out[k] for k in SHOWN}, indent=2))


def evaluate_main(argv=None):
  p = _parser('crawler-evaluate', 'Evaluate a saved run: eval.json, video and figures.')
  p.add_argument('run_dirs', nargs='+')
  p.add_argument('--xml', help='evaluate on another body')
  p.add_argument('--episodes', type=int, help="sensor-noise seeds (default: the run's final_episodes, 20)")
  p.add_argument('--seed', type=int, default=123, help='first seed (default 123)')
  p.add_argument('--goal', help="goal distance in m (default: the run's, 0.5); the time limit scales with it")
  p.add_argument('--final', choices=['best', 'last'], help="checkpoint to evaluate (default: the run's, best)")
  p.add_argument('--out', help='write the results here instead of into the run directory')
  p.add_argument('--no-video', action='store_true', help='skip gait.mp4 (the figures and eval.json are written)')
  p.add_argument('--forecast', action='store_true', help='write forecast.mp4 (a model with ground.on=true)')
  p.add_argument('--forecast-start', type=float, default=0.5, help='s of filtering before the forecast (default 0.5)')
  a = p.parse_args(argv)
  overrides = ['video=false'] if a.no_video else []
  try:
    out = evaluate_run(
      a.run_dirs[0],
      xml=a.xml,
      episodes=a.episodes,
      runs=a.run_dirs,
      seed=a.seed,
      out_dir=a.out,
      checkpoint=a.final,
      goal=a.goal,
      overrides=overrides,
      forecast_video=a.forecast,
      forecast_start=a.forecast_start,
    )
  except (RunError, CrawlerModelError, ValueError) as e:
    sys.exit(f'error: {e}')
  print(json.dumps({k: out[k] for k in SHOWN}, indent=2))
  lat = out['latent']
  keys = LATENT_SHOWN + tuple(k for k in ('body_code_rms', 'body_code_abs_error') if k in lat)
  print(json.dumps(dict(latent={k: lat[k] for k in keys}), indent=2))
