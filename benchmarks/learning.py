"""Learning benchmark: trains one run and prints when it first reached the goal and how well.

  python benchmarks/learning.py [--preset cpu] [--seed 0] [--logdir runs/bench_learning] [field=value ...]
Prints env steps, gradient steps and wall-clock to the first goal-reaching evaluation, the final
time-to-goal and mean speed, and gradient steps per second. Does not assert.
"""

import argparse
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
from agent import run_dir  # noqa: E402


def main():
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--preset', default='cpu')
  p.add_argument('--seed', type=int, default=0)
  p.add_argument('--logdir', default=os.path.join(ROOT, 'runs', 'bench_learning'))
  p.add_argument('overrides', nargs='*')
  a = p.parse_args()
  t = time.time()
  subprocess.run([sys.executable, os.path.join(ROOT, 'train.py'), '--logdir', a.logdir, '--preset', a.preset,
                  '--seed', str(a.seed), *a.overrides], check=True)
  total = time.time() - t
  progress = run_dir.read_json(a.logdir, run_dir.PROGRESS)
  c, first = progress['counters'], progress['first_goal']
  ev = run_dir.read_json(a.logdir, run_dir.EVAL)
  print(f'preset {a.preset}, seed {a.seed}: {c["iterations"] if "iterations" in c else c["iteration"]} iterations, '
        f'{c["env_steps"]} env steps, {c["grad_steps"]} gradient steps, {c["episodes"]} episodes')
  if first:
    print(f'first goal-reaching evaluation: {first["env_steps"]} env steps, {first["grad_steps"]} gradient steps, '
          f'{first["wall_s"]:.0f} s wall-clock (time to goal {first["time_to_goal_s"]:.2f} s)')
  else:
    print('no evaluation reached the goal')
  ttg = ev['time_to_goal_s']
  print(f'final evaluation: reached_goal={ev["reached_goal"]}, time_to_goal={ttg if ttg is None else round(ttg, 2)} s, '
        f'mean_speed={ev["mean_speed_mps"]:.3f} m/s, return={ev["episode_return"]:.2f}, '
        f'gait={[round(x, 2) for x in ev["gait_params_first"]]}')
  print(f'gradient steps per second (whole run, incl. env and eval): {c["grad_steps"] / c["wall_s"]:.2f}; '
        f'training wall-clock {c["wall_s"]:.0f} s, total with final evaluation {total:.0f} s')


if __name__ == '__main__':
  main()
