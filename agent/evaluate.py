"""Evaluate a saved run: deterministic rollout, eval.json, gait video and the paper's figures.

  python -m agent.evaluate RUN_DIR [RUN_DIR ...] [--xml FILE] [--episodes N]
Several run dirs: the first is evaluated, the return figure shows mean and spread across all.
"""

import argparse
import csv
import json
import os

import numpy as np
import torch

from agent import plots

FORECAST_DISTANCE = 1.5   # m of centre-of-mass travel


def _episode_returns(run_dir):
  path = os.path.join(run_dir, 'episodes.csv')
  if not os.path.isfile(path):
    return np.zeros(0), np.zeros(0)
  with open(path) as f:
    rows = list(csv.DictReader(f))
  return np.arange(1, len(rows) + 1), np.array([float(r['return']) for r in rows])


def step_rows(n_steps, k, n_trace):
  """Control-step rows where each agent step starts; the last step may be cut short by the episode end."""
  return np.minimum(np.arange(n_steps) * k, n_trace - 1)


@torch.no_grad()
def open_loop_forecast(agent, steps, n_filter):
  """Filter n_filter steps with the posterior, then predict open loop with the recorded actions."""
  wm, dev = agent.wm, agent.device
  t = lambda x: torch.as_tensor(np.asarray(x, np.float32), device=dev)[None]
  state = wm.initial(1)
  latents, preds = [], []
  for i, st in enumerate(steps):
    action = t(st['prev_action'])
    if i < n_filter:
      imu, tof = t(agent.norm['imu'](st['obs']['imu'])), t(agent.norm['tof'](st['obs']['tof']))
      state, _, _ = wm.obs_step(state, action, imu, tof, torch.tensor([float(i == 0)]))
    else:
      state, _ = wm.img_step(state, action, sample=False)
    f = wm.feat(state)
    preds.append({k: agent.norm[k].denormalize(dec(f)[0].cpu().numpy())
                  for k, dec in (('imu', wm.dec_imu), ('tof', wm.dec_tof))})
    latents.append(state['s'][0, 0].item())
  return preds, np.array(latents)


def evaluate_run(run_dir, agent=None, xml=None, episodes=1, runs=None, seed=123, out_dir=None):
  """Writes eval.json, gait.mp4 and figures into out_dir (default run_dir); returns the eval summary."""
  import train  # the wiring: the agent package itself never imports the simulator
  cfg = train.load_config(run_dir)
  out_dir = out_dir or run_dir
  os.makedirs(out_dir, exist_ok=True)
  if xml:
    cfg.xml = os.path.abspath(xml)
  env = train.AgentEnv(cfg, seed=seed, time_limit=cfg.time_limit)
  if agent is None:
    agent = train.make_agent(cfg, env)
    agent.load_state_dict(train.load_checkpoint(run_dir)['agent'], optimizers=False)
  results, first = [], None
  for i in range(episodes):
    env.render_every = 2 if i == 0 and cfg.video else 0
    summary, steps, trace = train.run_episode(agent, env)
    results.append(summary)
    if i == 0:
      first, frames = (summary, steps, trace), env.frames
  summary, steps, trace = first
  out = dict(summary, episodes=episodes, xml=cfg.xml or 'default',
             reached_goal_fraction=float(np.mean([r['reached_goal'] for r in results])),
             mean_time_to_goal_s=(float(np.mean([r['time_to_goal_s'] for r in results if r['reached_goal']]))
                                  if any(r['reached_goal'] for r in results) else None),
             all_episodes=results, gait_param_names=['A0'] + [f'A{k}' for k in range(1, (env.act_dim - 2) // 2 + 1)]
             + [f'B{k}' for k in range(1, (env.act_dim - 2) // 2 + 1)] + ['omega'])
  if frames:
    from crawler_env import video
    video.write_mp4(os.path.join(out_dir, 'gait.mp4'), frames, fps=50)
  t = trace[:, 0]
  plots.locomotion(os.path.join(out_dir, 'locomotion.png'), t, trace[:, 1], trace[:, 2] + 0.1, trace[:, 3])
  plots.observations(os.path.join(out_dir, 'observations.png'), t, trace[:, 4:6], trace[:, 6:8])
  plots.returns(os.path.join(out_dir, 'returns.png'), [_episode_returns(r) for r in (runs or [run_dir])])
  # Open-loop forecast: filter 5 agent steps, then predict up to 3H steps. The goal is moved to 1.5 m
  # so the rollout goes on past 0.5 m but ends before the TOF wall (2 m), where the rays would see nothing.
  fenv = train.AgentEnv(cfg, seed=seed + 1, time_limit=cfg.time_limit, goal_distance=FORECAST_DISTANCE)
  n_filter, n_pred = 5, 3 * cfg.horizon
  _, fsteps, ftrace = train.run_episode(agent, fenv, max_agent_steps=n_filter + n_pred)
  preds, s1 = open_loop_forecast(agent, fsteps, n_filter)
  K = cfg.action_repeat
  actual = ftrace[1:1 + K * (len(fsteps) - 1), 4:8]
  pred = np.concatenate([np.concatenate([p['imu'].reshape(K, 2), p['tof'].reshape(K, 2)], 1)
                         for p in preds[1:]])[:len(actual)]
  tt = ftrace[1:1 + len(actual), 0]
  com_agent = ftrace[step_rows(len(fsteps), K, len(ftrace)), 3]
  s1_t = np.repeat(s1, K)[:len(tt)]
  com_t = np.repeat(com_agent, K)[:len(tt)]
  plots.forecast(os.path.join(out_dir, 'forecast.png'), tt, actual, pred, s1_t, com_t,
                 t0=n_filter * env.dt, horizon_t=cfg.horizon * env.dt,
                 names=['IMU base', 'IMU head', 'TOF base', 'TOF head'])
  # Written last: a sweep treats a directory with eval.json as finished.
  with open(os.path.join(out_dir, 'eval.json'), 'w') as f:
    json.dump(out, f, indent=2)
  return out


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('run_dirs', nargs='+')
  p.add_argument('--xml', help='evaluate on another body')
  p.add_argument('--episodes', type=int, default=1)
  p.add_argument('--out', help='write the results here instead of into the run directory')
  a = p.parse_args(argv)
  import train
  try:
    out = evaluate_run(a.run_dirs[0], xml=a.xml, episodes=a.episodes, runs=a.run_dirs, out_dir=a.out)
  except (train.RunError, ValueError) as e:
    raise SystemExit(f'error: {e}') from None
  print(json.dumps({k: out[k] for k in ('reached_goal', 'time_to_goal_s', 'mean_speed_mps', 'episode_return',
                                        'gait_params_first')}, indent=2))


if __name__ == '__main__':
  main()
