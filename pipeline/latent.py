"""The world model against the simulator: how well the filtered latent follows the true state, how far
its open-loop forecast drifts, and the forecast as a video (eval.json's `latent`, metrics.csv's
`eval_forecast_com_1s_m`, forecast.png and forecast.mp4).

Forecast episodes are the evaluation's seeds with the goal moved to FORECAST_DISTANCE, so that they last
past the longest horizon; the agent acts as in evaluation, and the forecast replays its recorded inputs.
"""

import dataclasses

import numpy as np

from agent.ground import POSITION_UNIT
from pipeline.episodes import make_view, run_batch
from pipeline.forecast import open_loop, step_rows

FORECAST_DISTANCE = 1.5  # m of centre-of-mass travel: past any horizon, short of the TOF wall (2 m)
START_S = 0.5  # the forecast starts from the posterior after this much of the episode
HORIZONS_S = (0.5, 1.0, 2.0)
IDENTIFY_S = (0.5, 1.0, 2.0)  # s since the episode's start at which the body-identification head is read
UNGROUNDED = (
  "this run's world model has no grounded physical block (ground.on=false): its s1, s2 are not positions, so "
  'there is no forecast crawler to draw; train with ground.on=true'
)


def forecast_config(cfg):
  return dataclasses.replace(cfg, world=dataclasses.replace(cfg.world, goal=FORECAST_DISTANCE))


def start_step(start_s, dt, n_steps, say=print):
  """The agent step a forecast starts from; a start past the episode's end is clamped, and said (say=None:
  quietly)."""
  i = int(round(start_s / dt))
  last = n_steps - 2  # at least one step left to predict
  if i > last:
    end, at = (n_steps - 1) * dt, last * dt
    if say:
      say(f'forecast start {start_s:g} s is past the episode end ({end:.2f} s): starting at {at:.2f} s')
    i = max(last, 0)
  return i


def complete_steps(episode, k):
  """The episode's agent steps from the reset that ran all their k control steps: a step the episode ended
  within holds padded readings (its last one repeated), which no sensor made."""
  return min(len(episode.steps), (len(episode.trace) - 1) // k + 1)


def truth(trace, n_steps, k):
  """The simulator's state at each agent step: centre-of-mass displacement (T,), strains (T, N - 1),
  displacements (T, N)."""
  rows = step_rows(n_steps, k, len(trace))
  x = trace.x[rows]
  return trace.s1[rows] - trace.s1[0], np.diff(x, axis=1), x


def step_mean_strain(trace, n_steps, k):
  """Each agent step's strains averaged over its K control steps (T, N - 1), what the step's mean readings
  carry; the reset's own at step 0."""
  strain = np.diff(trace.x, axis=1)
  out = [strain[0]]
  for i in range(1, n_steps):
    rows = np.arange((i - 1) * k + 1, min(i * k, len(strain) - 1) + 1)
    out.append(strain[rows].mean(0))
  return np.array(out)


def _strain_fit(strain, s2, links):
  """The worst link's RMS residual of the affine fit of the strain on s2, as a fraction of its range."""
  span = np.ptp(strain, 0)
  return max(affine_residual(strain[:, j], s2[:, j])[0] / span[j] for j in range(links) if span[j] > 0)


def affine_residual(y, x):
  """RMS residual of the least-squares fit y ~ a x + b, and (a, b)."""
  A = np.stack([x, np.ones_like(x)], 1)
  coef = np.linalg.lstsq(A, y, rcond=None)[0]
  return float(np.sqrt(np.mean((A @ coef - y) ** 2))), coef


def readings(preds, obs, n):
  """(T, K, N) decoded and observed readings of one kind."""
  T = preds.shape[0]
  return preds.reshape(T, -1, n), np.stack(obs).reshape(T, -1, n)


def episode_measures(agent, ep, k, i0, horizons, names, lat, lat_f, pred):
  """One episode's latent fit (lat: its T steps filtered) and forecast errors (lat_f, pred: filtered to step
  i0, then open loop) at each horizon (agent steps after i0)."""
  wm = agent.wm
  T = len(lat)
  steps = ep.steps[:T]
  com, strain, _ = truth(ep.trace, T, k)
  s1, s2 = lat[:, 0], lat[:, 2 : 2 + wm.links]
  com_res, coef = affine_residual(com, s1)
  # Grounded, s1 is metres by itself: its error with no fit at all.
  com_err = float(np.sqrt(np.mean((POSITION_UNIT * s1 - com) ** 2))) if wm.grounded else None
  strain_res = _strain_fit(strain, s2, wm.links)
  mean_res = _strain_fit(step_mean_strain(ep.trace, T, k), s2, wm.links)
  # Grounded, the centre of mass is the model's own s1; otherwise the fit above maps s1 to metres.
  com_f = POSITION_UNIT * lat_f[:, 0] if wm.grounded else coef[0] * lat_f[:, 0] + coef[1]
  n = ep.trace.x.shape[1]
  dec = {kind: readings(pred[kind], [s['obs'][kind] for s in steps], n) for kind in ('imu', 'tof')}
  out = dict(com_residual_m=com_res, com_filter_error_m=com_err, strain_residual_of_range=strain_res)
  out.update(step_mean_strain_residual_of_range=mean_res)
  out.update(com_error_m={}, com_drift_m={}, sensor_error={})
  for h in horizons:
    i = i0 + h
    if i >= T:
      continue
    out['com_error_m'][h] = float(abs(com_f[i] - com[i]))
    # The forecast's own drift: the distance travelled since its start, whatever the filter's error there.
    out['com_drift_m'][h] = float(abs((com_f[i] - com_f[i0]) - (com[i] - com[i0])))
    for kind, (p, o) in dec.items():
      for m, name in enumerate(names):
        rms = float(np.sqrt(np.mean((p[i, :, m] - o[i, :, m]) ** 2)))
        out['sensor_error'].setdefault(f'{kind}_{name}', {})[h] = rms
  return out


def body_code_errors(pred, code, steps):
  """The body-identification head's error on one filtered episode: the RMS over the code's entries at each
  of `steps` (agent steps since the start), and each entry's absolute error at the last of them."""
  rms = {i: float(np.sqrt(np.mean((pred[i] - code) ** 2))) for i in steps if i < len(pred)}
  last = min(max(steps), len(pred) - 1)
  return rms, np.abs(pred[last] - code)


def _median(values):
  values = [v for v in values if v is not None and np.isfinite(v)]
  return float(np.median(values)) if values else None


def measure(agent, cfg, seeds, start_s=START_S, horizons_s=HORIZONS_S, views=None, say=print, family=None):
  """The latent's fit and the forecast errors, medians over one forecast episode per seed (run in lockstep);
  with a body-identification head, its errors against each episode's body coded by its family (`family`,
  for a view of one body: the family the head learned)."""
  fcfg = forecast_config(cfg)
  seeds = list(seeds)
  views = views if views is not None else []
  while len(views) < len(seeds):
    views.append(make_view(fcfg, seeds[len(views)]))
  dt, k = views[0].dt, views[0].K
  hs = [int(round(h / dt)) for h in horizons_s]
  i0 = int(round(start_s / dt))
  episodes = run_batch(agent, views[: len(seeds)], seeds, max_agent_steps=i0 + max(hs) + 1)
  i0 = start_step(start_s, dt, min(len(e.steps) for e in episodes), say)
  # Every episode filtered, then forecast, in one batch each, cut to the shortest episode's complete steps.
  steps = [e.steps for e in episodes]
  T = min(complete_steps(e, k) for e in episodes)
  lat, _, _, filtered = open_loop(agent, steps, T)
  lat_f, _, _, pred = open_loop(agent, steps, i0 + 1)
  names = views[0].segment_names
  per = [
    episode_measures(agent, ep, k, i0, hs, names, lat[b], lat_f[b], {kd: v[b] for kd, v in pred.items()})
    for b, ep in enumerate(episodes)
  ]
  key = lambda h: f'{h * dt:g}'
  sensors = sorted({s for p in per for s in p['sensor_error']})
  body = {}
  if 'body' in filtered:
    fam = views[0].family or family
    if fam is None:
      raise ValueError('a body-identification head is read against a family: pass the one it learned')
    codes = [v.body_code if v.family else fam.code(fam.params_of(v.physics.body)) for v in views[: len(seeds)]]
    ids = [int(round(t / dt)) for t in IDENTIFY_S]
    errs = [body_code_errors(filtered['body'][b], codes[b], ids) for b in range(len(per))]
    body = dict(
      body_code_fields=fam.coded_fields(),
      body_code_rms={key(i): _median([e[0].get(i) for e in errs]) for i in ids},
      body_code_abs_error={f: _median([e[1][j] for e in errs]) for j, f in enumerate(fam.coded_fields())},
      body_code_abs_error_at_s=key(min(max(ids), T - 1)),
    )
  return dict(
    grounded=agent.wm.grounded,
    episodes=len(per),
    seeds=seeds,
    com_residual_m=_median([p['com_residual_m'] for p in per]),
    com_filter_error_m=_median([p['com_filter_error_m'] for p in per]) if agent.wm.grounded else None,
    strain_residual_of_range=_median([p['strain_residual_of_range'] for p in per]),
    step_mean_strain_residual_of_range=_median([p['step_mean_strain_residual_of_range'] for p in per]),
    forecast_start_s=i0 * dt,
    com_decoded='s1 x POSITION_UNIT' if agent.wm.grounded else 'affine fit of s1 on the filtered episode',
    forecast_com_error_m={key(h): _median([p['com_error_m'].get(h) for p in per]) for h in hs},
    forecast_com_drift_m={key(h): _median([p['com_drift_m'].get(h) for p in per]) for h in hs},
    forecast_sensor_error={
      s: {key(h): _median([p['sensor_error'][s].get(h) for p in per]) for h in hs} for s in sensors
    },
    **body,
  )


def positions_per_row(x, v, n_rows, k, control_dt):
  """Each control row's displacements (n_rows, N) from the agent steps' positions and mean velocities
  (T, N): row r lies (i k - r) control steps before the end of agent step i = ceil(r / k)."""
  r = np.arange(n_rows)
  i = np.minimum(np.ceil(r / k).astype(int), len(x) - 1)
  lag = (i * k - r) * control_dt
  return x[i] - lag[:, None] * v[i]


def forecast_video(path, agent, cfg, seed, start_s=START_S, seconds=max(HORIZONS_S), fps=50, say=print):
  """forecast.mp4: the simulated crawler with a translucent one at the model's positions (filtered up to
  the start, then open loop under the agent's own actions), the time since the forecast began on each
  frame. Needs a grounded model (positions decoded from s1, s2)."""
  from crawler_env import video

  if not agent.wm.grounded:
    raise ValueError(UNGROUNDED)
  view = make_view(forecast_config(cfg), seed)
  dt, k = view.dt, view.K
  i0 = int(round(start_s / dt))
  (ep,) = run_batch(agent, [view], [seed], max_agent_steps=i0 + int(round(seconds / dt)) + 1)
  i0 = start_step(start_s, dt, len(ep.steps), say)
  _, x, v, _ = open_loop(agent, [ep.steps], i0 + 1)
  n_rows = min(len(ep.trace), (len(ep.steps) - 1) * k + 1)
  ghost = positions_per_row(x[0], v[0], n_rows, k, dt / k)
  every = max(1, int(round(1.0 / (fps * dt / k))))
  rows = range(0, n_rows, every)
  labels = [
    f'filtering  t = {r * dt / k:.2f} s' if r <= i0 * k else f'open-loop forecast  +{(r - i0 * k) * dt / k:.2f} s'
    for r in rows
  ]
  frames = video.ghost_frames(view.physics, ep.trace.x[list(rows)], ghost[list(rows)], labels)
  video.write_mp4(path, frames, fps)
  return dict(seed=seed, forecast_start_s=i0 * dt, frames=len(frames))
