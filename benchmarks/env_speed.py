"""Control steps per second of the crawler envs beside raw mj_step for the same substeps.

  python benchmarks/env_speed.py [--steps 20000]
Target: a control step costs at most 3x the raw MuJoCo substeps inside it.
"""

import argparse
import time

import gymnasium as gym
import mujoco
import numpy as np

import crawler_env


def rate(fn, n):
  fn(min(n, 500))  # warm up
  t = time.perf_counter()
  fn(n)
  return n / (time.perf_counter() - t)


def main():
  p = argparse.ArgumentParser()
  p.add_argument('--steps', type=int, default=20000)
  n = p.parse_args().steps
  env = crawler_env.load(sensor_noise=True, time_limit=float('inf'))
  n_sub = int(round(env.control_timestep() / env.physics.model.opt.timestep))
  m, d = env.physics.model.ptr, env.physics.data.ptr

  def raw(k):
    for _ in range(k):
      for _ in range(n_sub):
        mujoco.mj_step(m, d)

  raw_rate = rate(raw, n)
  print(f'raw mj_step x{n_sub} (one control step of physics): {raw_rate:10.0f} /s')

  for mode in ('gait', 'force'):
    a = np.zeros(6) if mode == 'gait' else np.zeros(1)
    a[-1] = 20.0 if mode == 'gait' else 0.5
    dm = crawler_env.load(action_mode=mode, time_limit=float('inf'))
    dm.reset()

    def dm_steps(k, dm=dm, a=a):
      for _ in range(k):
        dm.step(a)

    g = gym.make('crawler_env/Crawler-v0', action_mode=mode, time_limit=1e9).unwrapped
    g.reset(seed=0)
    af = a.astype(np.float32)

    def gym_steps(k, g=g, af=af):
      for _ in range(k):
        g.step(af)

    for name, fn in (('dm_control', dm_steps), ('gymnasium', gym_steps)):
      r = rate(fn, n)
      print(f'{name:10s} {mode:5s} env step: {r:10.0f} /s   cost / raw substeps = {raw_rate / r:5.2f}x')


if __name__ == '__main__':
  main()
