"""Evaluate a saved run: deterministic rollout, eval.json, gait video and the paper's figures.

  python evaluate.py RUN_DIR [RUN_DIR ...] [--xml FILE] [--episodes N] [--out DIR]
Several run dirs: the first is evaluated, the return figure shows mean and spread across all.
The work is done by `pipeline.evaluation.evaluate_run`.
"""

import argparse
import json

from agent.run_dir import RunError
from crawler_env import CrawlerModelError
from pipeline.evaluation import evaluate_run


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('run_dirs', nargs='+')
  p.add_argument('--xml', help='evaluate on another body')
  p.add_argument('--episodes', type=int, default=1)
  p.add_argument('--out', help='write the results here instead of into the run directory')
  a = p.parse_args(argv)
  try:
    out = evaluate_run(a.run_dirs[0], xml=a.xml, episodes=a.episodes, runs=a.run_dirs, out_dir=a.out)
  except (RunError, CrawlerModelError, ValueError) as e:
    raise SystemExit(f'error: {e}') from None
  print(json.dumps({k: out[k] for k in ('reached_goal', 'time_to_goal_s', 'oracle_ratio', 'mean_speed_mps',
                                        'episode_return', 'gait_params_first')}, indent=2))


if __name__ == '__main__':
  main()
