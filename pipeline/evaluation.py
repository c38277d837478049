"""Evaluate a saved run: deterministic rollouts over many sensor-noise seeds, eval.json (the median with
its spread), the median episode's video and the paper's figures, the learned gait against the limit."""

import dataclasses
import os

import numpy as np

import rundir
from baselines import limit
from crawler_env import gait, protocol
from crawler_env.agent_view import time_ratio
from crawler_env.crawler import check_goal
from crawler_env.family import Family
from crawler_env.stats import median_index
from pipeline import adaptation, forecast, latent, plots, references
from pipeline.config import load_config, validate
from pipeline.episodes import EVAL_BATCH, load_weights, make_agent, make_view, run_batch
from pipeline.profiling import Stopwatch

# What the commands print of eval.json.
SHOWN = (
  'checkpoint',
  'episodes',
  'reached_goal_fraction',
  'time_to_goal_s',
  'time_to_goal_p10_s',
  'time_to_goal_p90_s',
  'oracle_ratio',
  'limit_ratio',
  'mean_speed_mps',
  'robust_time_to_goal_s',
)


def evaluate_agent(agent, cfg, seeds, oracle_s=None, limit_s=None, views=None, curves=None, robust=False):
  """Summaries of one deterministic episode per seed (sensor noise and latent draws from the seed),
  stepped together EVAL_BATCH at a time; views: a list of cfg's
  views to reuse, extended as needed; curves, if a list, gets each episode's (t, centre of mass);
  robust: the robustness evaluation's world (a randomised start, the training process noise)."""
  seeds = list(seeds)
  views = views if views is not None else []
  width = EVAL_BATCH
  while len(views) < min(width, len(seeds)):
    views.append(make_view(cfg, seeds[len(views)], robust=robust))
  out = []
  for i in range(0, len(seeds), width):
    chunk = seeds[i : i + width]
    episodes = run_batch(agent, views[: len(chunk)], chunk, oracle_s, limit_s)
    for ep in episodes:
      out.append(ep.summary)
      if curves is not None:
        curves.append((ep.trace.t, ep.trace.s1))
  return out


@dataclasses.dataclass
class Shown:
  """The median episode, shown in the video and figures, and the other episodes' curves beside it."""

  seed: int
  summary: dict
  steps: list
  trace: object
  others: list  # (t, centre of mass) of every other episode
  n_seeds: int


def load_run(logdir, xml, goal, overrides, checkpoint, seed):
  """(config, view, agent with the chosen checkpoint's weights, which checkpoint, its counters, the family its
  body-identification head learned or None)."""
  cfg = load_config(logdir, overrides)
  family = Family.load(cfg.world.bodies) if cfg.world.bodies and cfg.learner.body_id else None
  if xml:  # one body, also for an agent trained on a family
    cfg.world.xml, cfg.world.bodies = os.path.abspath(xml), ''
  if goal is not None:
    cfg.world.goal = check_goal(goal)
  validate(cfg, training=False)
  which = checkpoint or cfg.run.final
  view = make_view(cfg, seed)
  agent = make_agent(cfg, view, family)
  try:
    counters = load_weights(agent, logdir, which)
  except rundir.RunError:
    if which != 'best':
      raise
    which, counters = 'last (no best checkpoint)', load_weights(agent, logdir, 'last')
  return cfg, view, agent, which, counters, family


def evaluate_run(
  logdir,
  xml=None,
  episodes=None,
  runs=None,
  seed=protocol.HELD_OUT_SEED,
  out_dir=None,
  checkpoint=None,
  goal=None,
  overrides=None,
  profile=None,
  forecast_video=False,
  forecast_start=latent.START_S,
):
  """Evaluates the run's 'best' (default: the run's `final` setting) or 'last' checkpoint over `episodes`
  seeds (default: the run's final_episodes) from `seed` on; writes eval.json, gait.mp4 (the median
  episode) and figures into out_dir (default logdir); returns eval.json's dict. overrides: `field=value`
  items for the run's config, e.g. video=false.
  profile: a dict that gets the seconds of each part (episodes, the shown episode with video frames,
  figures). forecast_video: also write forecast.mp4 (a grounded model's forecast from forecast_start s)."""
  watch = Stopwatch()
  with watch('final_references_s'):
    cfg, view, agent, which, counters, family = load_run(logdir, xml, goal, overrides, checkpoint, seed)
    if forecast_video and not agent.wm.grounded:
      raise ValueError(latent.UNGROUNDED)
    out_dir = out_dir or logdir
    os.makedirs(out_dir, exist_ok=True)
    n = episodes or cfg.run.final_episodes
    if n < 1:
      raise ValueError(f'episodes must be >= 1, got {n}')
    refs = references.for_run(cfg)
  with watch('final_episodes_s'):
    seeds, results, stats, curves = _held_out_episodes(agent, cfg, view, refs, n, seed)
  with watch('final_robust_episodes_s'):
    robust = _robustness(agent, cfg, refs, seeds)
  with watch('final_latent_s'):
    lat = latent.measure(agent, cfg, seeds, forecast_start, family=family)
  with watch('final_adaptation_s'):
    lim, adapt = _adaptation(cfg, view, refs, curves)
  mi = median_index(results)
  with watch('video_s'):
    shown = _show(agent, cfg, view, refs, seeds[mi], out_dir)
  shown.others, shown.n_seeds = [c for i, c in enumerate(curves) if i != mi], len(seeds)
  with watch('figures_s'):
    _figures(agent, cfg, view, shown, refs, lim, runs or [logdir], seed, out_dir, forecast_start)
    if forecast_video:
      lat['video'] = latent.forecast_video(os.path.join(out_dir, 'forecast.mp4'), agent, cfg, seed + 1, forecast_start)
  out = _summary(cfg, view, refs, shown, stats, robust, lat, adapt, which, counters, seeds, results)
  if profile is not None:
    profile.update(watch.seconds)
  # Written last: a sweep treats a directory with eval.json as finished.
  rundir.write_json(out_dir, rundir.EVAL, out)
  return out


def _held_out_episodes(agent, cfg, view, refs, n, seed):
  """The protocol's final evaluation: (seeds, each episode's summary, their stats, each one's centre-of-mass
  curve)."""
  curves = []
  run_seeds = lambda s: evaluate_agent(agent, cfg, s, refs.oracle_s, refs.limit_s, [view], curves)
  seeds, results, stats = protocol.final(run_seeds, n, seed, cfg.run.select_episodes)
  return seeds, results, stats, curves


def _robustness(agent, cfg, refs, seeds):
  """The same seeds from a randomised start with the training process noise on."""
  run_robust = lambda s: evaluate_agent(agent, cfg, s, refs.oracle_s, refs.limit_s, robust=True)
  return protocol.robustness(run_robust, seeds, refs.limit_s)


def _adaptation(cfg, view, refs, curves):
  """(the limit's schedule replayed once or None, eval.json's `adaptation`: speed against time)."""
  lim = limit.replay(refs.limit, cfg.world) if refs.limit_s is not None else None
  lim_curve = None if lim is None else (lim.trace.t, lim.trace.s1)
  return lim, adaptation.measure(curves, view.dt, cfg.world.goal, refs.limit_s, lim_curve)


def _summary(cfg, view, refs, shown, stats, robust, lat, adapt, which, counters, seeds, results):
  """eval.json's dict."""
  med = stats['time_to_goal_s']
  return dict(
    shown.summary,
    **stats,
    method='agent',
    xml=cfg.world.xml or 'default',
    bodies=cfg.world.bodies or None,
    goal_m=cfg.world.goal,
    reached_goal=med is not None,
    mean_speed_mps=stats['median_speed_mps'],
    oracle_ratio=time_ratio(med, refs.oracle_s),
    limit_ratio=time_ratio(med, refs.limit_s),
    checkpoint=which,
    checkpoint_iteration=counters.get('iteration'),
    seeds=seeds,
    **robust,
    latent=lat,
    adaptation=adapt,
    shown_episode_seed=shown.seed,
    shown_episode_time_s=shown.summary['time_to_goal_s'],
    all_episodes=results,
    gait_param_names=gait.names((view.act_dim - 2) // 2),
  )


def _show(agent, cfg, view, refs, seed, out_dir):
  """The median episode run again (deterministic, as evaluate_agent ran it) with frames; its video, if
  the run makes one."""
  view.render_every = 2 if cfg.run.video else 0
  (ep,) = run_batch(agent, [view], [seed], refs.oracle_s, refs.limit_s)
  summary, steps, trace = ep.summary, ep.steps, ep.trace
  frames, view.render_every = view.frames, 0
  if frames:
    from crawler_env import video

    video.write_mp4(os.path.join(out_dir, 'gait.mp4'), frames, fps=50)
  return Shown(seed, summary, steps, trace, [], 1)


def _figures(agent, cfg, view, shown, refs, lim, run_list, seed, out_dir, forecast_start=latent.START_S):
  """locomotion, gait_vs_limit, observations, returns and forecast figures; lim: the limit's schedule replayed
  (an Episode), or None."""
  trace, dt, goal = shown.trace, view.dt, cfg.world.goal
  gaits = [view.gait(st['prev_action']) for st in shown.steps[1:]]
  runs = [(trace.t, trace.s1, trace.u[:, 0], np.arange(len(gaits)) * dt, gaits)]
  names, ref = [f'agent (median of {shown.n_seeds} seeds)'], None
  if lim is not None:
    lt, lg = lim.trace, lim.gaits
    ref = (lt.t, lt.s1, f'schedule limit {refs.limit_s:.2f} s')
    runs.append((lt.t, lt.s1, lt.u[:, 0], np.arange(len(lg)) * dt, lg))
    names.append('schedule limit')
  plots.locomotion(
    os.path.join(out_dir, 'locomotion.png'),
    trace.t,
    trace.x1,
    trace.x2 + view.rest_length,
    trace.s1,
    goal=goal,
    title=f'learned gait: median of {shown.n_seeds} seeds',
    others=shown.others,
    reference=ref,
  )
  plots.schedule_comparison(os.path.join(out_dir, 'gait_vs_limit.png'), runs, names, goal=goal)
  plots.observations(os.path.join(out_dir, 'observations.png'), trace.t, trace.imu, trace.tof, view.segment_names)
  plots.returns(
    os.path.join(out_dir, 'returns.png'),
    [rundir.episode_returns(r) for r in run_list],
    evals=[rundir.eval_times(r) for r in run_list],
    oracle_s=refs.oracle_s,
    limit_s=refs.limit_s,
    time_limit=cfg.world.time_limit,
  )
  _forecast_figure(agent, cfg, seed, out_dir, forecast_start)


def _forecast_figure(agent, cfg, seed, out_dir, start_s=latent.START_S):
  """The posterior filters up to start_s, then the model predicts 3 s open loop under the agent's recorded
  actions, against the simulator's readings and centre of mass (goal moved to FORECAST_DISTANCE)."""
  view = make_view(latent.forecast_config(cfg), seed + 1)
  dt, K, n = view.dt, view.K, view.n_masses
  i0 = int(round(start_s / dt))
  (ep,) = run_batch(agent, [view], [seed + 1], max_agent_steps=i0 + int(round(3.0 / dt)) + 1)
  i0 = latent.start_step(start_s, dt, len(ep.steps))
  lat, _, _, preds = forecast.open_loop(agent, [ep.steps], i0 + 1)
  ft, T = ep.trace, len(ep.steps)
  sensors = np.concatenate([ft.imu, ft.tof], 1)
  actual = sensors[1 : 1 + K * (T - 1)]
  pred = np.concatenate([preds['imu'][0, 1:].reshape(-1, K, n), preds['tof'][0, 1:].reshape(-1, K, n)], 2)
  pred = pred.reshape(-1, 2 * n)[: len(actual)]
  tt = ft.t[1 : 1 + len(actual)]
  com = latent.truth(ft, T, K)[0]
  # Grounded: the model's own centre of mass; otherwise s1 mapped by an affine fit on the filtered part.
  grounded = agent.wm.grounded
  model_com = latent.POSITION_UNIT * lat[0, :, 0] if grounded else lat[0, :, 0]
  plots.forecast(
    os.path.join(out_dir, 'forecast.png'),
    tt,
    actual,
    pred,
    np.repeat(model_com[1:], K)[: len(tt)],
    np.repeat(com[1:], K)[: len(tt)],
    t0=i0 * dt,
    horizon_t=cfg.learner.horizon * dt,
    names=[f'{k} {m}' for k in ('IMU', 'TOF') for m in view.segment_names],
    grounded=grounded,
  )
