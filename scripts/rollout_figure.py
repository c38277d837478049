"""Rollout picture for docs/model.md: head, base and centre of mass under a fixed gait.

python scripts/rollout_figure.py [--gait 0.16 0.6 0.56 -0.6 -0.58 19.5] [--out docs/rollout.png]
"""

import argparse

import numpy as np

import crawler_env
from pipeline import plots


def main():
  p = argparse.ArgumentParser()
  p.add_argument('--gait', type=float, nargs='+', default=[0.16, 0.6, 0.56, -0.6, -0.58, 19.5])
  p.add_argument('--out', default='docs/rollout.png')
  p.add_argument('--seconds', type=float, default=4.0)
  a = p.parse_args()
  env = crawler_env.load(sensor_noise=False, goal_distance=1e9)
  env.reset()
  rows = []
  for _ in range(int(a.seconds / 0.01)):
    env.step(a.gait)
    rows.append([env.physics.data.time, *env.physics.positions(), env.physics.center_of_mass()[0]])
  r = np.array(rows)
  # Head drawn at its rest offset ahead of the base so the body's extent is visible.
  plots.locomotion(
    a.out, r[:, 0], r[:, 1], r[:, 2] + env.physics.body.rest_length, r[:, 3], title=f'fixed gait a = {a.gait}, clean'
  )
  print(f'wrote {a.out}; centre of mass at {a.seconds} s: {r[-1, 3]:.3f} m')


if __name__ == '__main__':
  main()
