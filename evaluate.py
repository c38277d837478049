"""Evaluate a saved run: deterministic rollouts over sensor-noise seeds, eval.json, video, figures.

  python evaluate.py RUN_DIR [RUN_DIR ...] [--xml FILE] [--episodes 20] [--seed 123] [--goal 0.5]
                     [--final best|last] [--act actor|plan] [--act-latent sample|mean] [--out DIR]
                     [--no-video] [--forecast] [--forecast-start 0.5]
eval.json reports the median time to goal over the seeds with its 10th and 90th percentiles and the
fraction that arrives, against the speed oracle and the schedule limit; the same seed gives the same
numbers on every call. Several run dirs: the first is evaluated, the return figure shows mean and
spread across all. eval.json's `latent` says how well the world model knows the body: the affine-fit
residual of the true centre of mass on the filtered s1 (and of the strain on s2), and the open-loop
forecast's errors at 0.5, 1 and 2 s; --forecast also writes forecast.mp4, the simulated crawler beside a
translucent one at the (grounded) model's forecast positions. The work is done by
`pipeline.evaluation.evaluate_run`.
"""

import os

# One BLAS thread for numpy, set before it loads: its arrays here are small, and a spare BLAS thread spinning
# beside torch's made training ~20% slower on 2 cores.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import argparse
import json

from crawler_env import CrawlerModelError
from pipeline.evaluation import SHOWN, evaluate_run
from rundir import RunError


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('run_dirs', nargs='+')
  p.add_argument('--xml', help='evaluate on another body')
  p.add_argument('--episodes', type=int, help="sensor-noise seeds (default: the run's final_episodes, 20)")
  p.add_argument('--seed', type=int, default=123, help='first seed (default 123)')
  p.add_argument('--goal', help="goal distance in m (default: the run's, 0.5); the time limit scales with it")
  p.add_argument('--final', choices=['best', 'last'], help="checkpoint to evaluate (default: the run's, best)")
  p.add_argument(
    '--act', choices=['actor', 'plan'], help="deterministic policy: the actor's mode or the latent planner"
  )
  p.add_argument('--act-latent', choices=['sample', 'mean'], help='filter with a posterior sample or its mean')
  p.add_argument('--out', help='write the results here instead of into the run directory')
  p.add_argument('--no-video', action='store_true', help='skip gait.mp4 (the figures and eval.json are written)')
  p.add_argument('--forecast', action='store_true', help='write forecast.mp4 (needs a model trained with ground=True)')
  p.add_argument('--forecast-start', type=float, default=0.5, help='s of filtering before the forecast (default 0.5)')
  a = p.parse_args(argv)
  overrides = [f'{k}={v}' for k, v in (('act', a.act), ('act_latent', a.act_latent)) if v]
  overrides += ['video=false'] if a.no_video else []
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
    raise SystemExit(f'error: {e}') from None
  print(json.dumps({k: out[k] for k in SHOWN}, indent=2))
  lat = out['latent']
  keys = (
    'com_residual_m',
    'strain_residual_of_range',
    'step_mean_strain_residual_of_range',
    'forecast_com_error_m',
    'forecast_com_drift_m',
  )
  keys += tuple(k for k in ('body_code_rms', 'body_code_abs_error') if k in lat)
  print(json.dumps(dict(latent={k: lat[k] for k in keys}), indent=2))


if __name__ == '__main__':
  main()
