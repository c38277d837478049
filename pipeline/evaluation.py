"""Evaluate a saved run: deterministic rollouts, eval.json, gait video and the paper's figures."""

import os

import numpy as np

from agent import forecast, plots, run_dir
from crawler_env import gait
from pipeline.config import load_config
from pipeline.episodes import load_weights, make_agent, make_view, run_episode
from pipeline.references import speed_oracle

FORECAST_DISTANCE = 1.5   # m of centre-of-mass travel


def evaluate_run(logdir, agent=None, xml=None, episodes=1, runs=None, seed=123, out_dir=None):
  """Writes eval.json, gait.mp4 and figures into out_dir (default logdir); returns the eval summary."""
  cfg = load_config(logdir)
  out_dir = out_dir or logdir
  os.makedirs(out_dir, exist_ok=True)
  if xml:
    cfg.world.xml = os.path.abspath(xml)
  view = make_view(cfg, seed)
  if agent is None:
    agent = load_weights(make_agent(cfg, view), logdir)
  oracle_s = speed_oracle(cfg)
  results, first = [], None
  for i in range(episodes):
    view.render_every = 2 if i == 0 and cfg.run.video else 0
    summary, steps, trace = run_episode(agent, view, oracle_s=oracle_s)
    results.append(summary)
    if i == 0:
      first, frames = (summary, steps, trace), view.frames
  summary, steps, trace = first
  reached = [r['time_to_goal_s'] for r in results if r['reached_goal']]
  out = dict(summary, method='agent', episodes=episodes, xml=cfg.world.xml or 'default',
             reached_goal_fraction=float(np.mean([r['reached_goal'] for r in results])),
             mean_time_to_goal_s=float(np.mean(reached)) if reached else None,
             all_episodes=results, gait_param_names=gait.names((view.act_dim - 2) // 2))
  if frames:
    from crawler_env import video
    video.write_mp4(os.path.join(out_dir, 'gait.mp4'), frames, fps=50)
  plots.locomotion(os.path.join(out_dir, 'locomotion.png'), trace.t, trace.x1, trace.x2 + view.rest_length, trace.s1)
  plots.observations(os.path.join(out_dir, 'observations.png'), trace.t, trace.imu, trace.tof)
  run_list = runs or [logdir]
  plots.returns(os.path.join(out_dir, 'returns.png'), [run_dir.episode_returns(r) for r in run_list],
                evals=[run_dir.eval_times(r) for r in run_list], oracle_s=oracle_s, time_limit=cfg.world.time_limit)
  _forecast_figure(agent, cfg, view, seed, out_dir)
  # Written last: a sweep treats a directory with eval.json as finished.
  run_dir.write_json(out_dir, run_dir.EVAL, out)
  return out


def _forecast_figure(agent, cfg, view, seed, out_dir):
  """Filter 5 agent steps, then predict up to 3H steps open loop. The goal is moved to 1.5 m so the
  rollout goes on past 0.5 m but ends before the TOF wall (2 m), where the rays would see nothing."""
  fview = make_view(cfg, seed + 1, goal_distance=FORECAST_DISTANCE)
  n_filter, n_pred = 5, 3 * cfg.learner.horizon
  _, fsteps, ft = run_episode(agent, fview, max_agent_steps=n_filter + n_pred)
  preds, s1 = forecast.open_loop_forecast(agent, fsteps, n_filter)
  K = view.K
  sensors = np.concatenate([ft.imu, ft.tof], 1)
  actual = sensors[1:1 + K * (len(fsteps) - 1)]
  pred = np.concatenate([np.concatenate([p['imu'].reshape(K, 2), p['tof'].reshape(K, 2)], 1)
                         for p in preds[1:]])[:len(actual)]
  tt = ft.t[1:1 + len(actual)]
  com_agent = ft.s1[forecast.step_rows(len(fsteps), K, len(ft))]
  plots.forecast(os.path.join(out_dir, 'forecast.png'), tt, actual, pred, np.repeat(s1, K)[:len(tt)],
                 np.repeat(com_agent, K)[:len(tt)], t0=n_filter * view.dt, horizon_t=cfg.learner.horizon * view.dt,
                 names=['IMU base', 'IMU head', 'TOF base', 'TOF head'])
