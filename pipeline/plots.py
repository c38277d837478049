"""The paper's figures as PNG (matplotlib, headless)."""

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def locomotion(path, t, x_base, x_head, com, goal=0.5, title='learned gait', others=None, reference=None):
  """One episode's base, head and centre of mass; others: (t, com) of the other episodes, drawn thin;
  reference: (t, com, label) of a yardstick's rollout, dashed."""
  fig, ax = plt.subplots(figsize=(6, 3.2))
  for i, (to, co) in enumerate(others or []):
    ax.plot(to, co, color='tab:green', alpha=0.25, lw=0.7, label='other seeds' if i == 0 else None)
  ax.plot(t, x_head, color='tab:orange', label='head $x_2$')
  ax.plot(t, x_base, color='tab:blue', label='base $x_1$')
  ax.plot(t, com, color='tab:green', label='centre of mass $s_1$')
  if reference is not None:
    ax.plot(reference[0], reference[1], color='k', ls='--', lw=1.2, label=reference[2])
  ax.axhline(goal, color='k', ls=':', lw=1, label='goal')
  ax.set(xlabel='time (s)', ylabel='displacement (m)', title=title)
  ax.legend(loc='upper left', fontsize=8)
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)


def schedule_comparison(path, runs, names, goal=0.5):
  """Where a gait loses time against another: per run (t, com, u, step_t, gaits), the centre of mass,
  the force, and the gait's omega and first-harmonic amplitude per agent step, on one time axis."""
  fig, axes = plt.subplots(3, 1, figsize=(7, 6.4), sharex=True)
  for i, (t, com, u, st, g) in enumerate(runs):
    c, ls = f'C{i}', '-' if i == 0 else '--'
    axes[0].plot(t, com, color=c, ls=ls, label=names[i])
    axes[1].plot(t, u, color=c, ls=ls, lw=0.8, label=names[i])
    g = np.asarray(g, float).reshape(len(st), -1)
    axes[2].step(st, g[:, -1], where='post', color=c, ls=ls, label=f'omega ({names[i]})')
    axes[2].step(
      st,
      40 * np.hypot(g[:, 1], g[:, (g.shape[1] - 2) // 2 + 1]),
      where='post',
      color=c,
      ls=ls,
      alpha=0.45,
      label=f'40 x |A1, B1| ({names[i]})',
    )
  axes[0].axhline(goal, color='k', ls=':', lw=1)
  axes[0].set(ylabel='centre of mass (m)', title='start-up, cruise, arrival')
  axes[1].set(ylabel='force u (N)')
  axes[2].set(ylabel='rad/s  |  N x 40', xlabel='time (s)')
  for a in axes:
    a.legend(fontsize=7, loc='upper left')
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)


def observations(path, t, imu, tof, names=('base', 'head')):
  """The readings of every mass (a column each, named from the tail)."""
  fig, (a, b) = plt.subplots(2, 1, figsize=(6, 4.2), sharex=True)
  colors = ['tab:blue', 'tab:orange', 'tab:green', 'tab:red', 'tab:purple', 'tab:brown']
  for i, name in enumerate(names):
    c = colors[i % len(colors)]
    a.plot(t, imu[:, i], color=c, lw=0.8, label=name)
    b.plot(t, tof[:, i], color=c, lw=0.8, label=name)
  a.set(ylabel='IMU (m/s$^2$)', title='onboard sensors (noisy)')
  b.set(ylabel='TOF (m)', xlabel='time (s)')
  a.legend(fontsize=8)
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)


def moving_average(x, window=20):
  x = np.asarray(x, float)
  c = np.cumsum(np.insert(x, 0, 0.0))
  out = np.empty_like(x)
  for i in range(len(x)):
    lo = max(0, i + 1 - window)
    out[i] = (c[i + 1] - c[lo]) / (i + 1 - lo)
  return out


def returns(path, runs, window=20, xlabel='episode', evals=None, oracle_s=None, time_limit=None, limit_s=None):
  """runs: list of (x, episode_return) arrays, one per run; mean and spread of the moving average.

  evals: per run, (env_steps, time_to_goal or nan where it failed) of its evaluations; adds a second
  panel, evaluation time to goal against env steps with the speed oracle's and the schedule limit's
  times as dashed lines.
  """
  fig, axes = plt.subplots(
    1, 2 if evals is not None else 1, figsize=(11 if evals is not None else 6, 3.4), squeeze=False
  )
  ax = axes[0, 0]
  n = min(len(r[1]) for r in runs)
  if n == 0:
    ax.text(0.5, 0.5, 'no finished episodes yet', ha='center', transform=ax.transAxes)
  else:
    ma = np.array([moving_average(r[1][:n], window) for r in runs])
    x = np.asarray(runs[0][0][:n])
    if len(runs) == 1:
      ax.plot(x, runs[0][1][:n], color='tab:blue', alpha=0.25, lw=0.8, label='episode return')
    mean, std = ma.mean(0), ma.std(0)
    ax.plot(
      x,
      mean,
      color='tab:blue',
      label=f'{window}-episode moving average' + (f' (mean of {len(runs)} runs)' if len(runs) > 1 else ''),
    )
    if len(runs) > 1:
      ax.fill_between(x, mean - std, mean + std, color='tab:blue', alpha=0.2, label='± 1 std across runs')
  ax.set(xlabel=xlabel, ylabel='return', title='training return')
  ax.legend(fontsize=8)
  if evals is not None:
    ax = axes[0, 1]
    top = time_limit or 20.0
    for i, (steps, ttg) in enumerate(evals):
      steps, ttg = np.asarray(steps, float), np.asarray(ttg, float)
      failed = ~np.isfinite(ttg)
      ax.plot(
        steps,
        np.where(failed, np.nan, ttg),
        'o-',
        ms=3,
        lw=1,
        color=f'C{i % 10}',
        label='evaluation' if i == 0 else None,
      )
      ax.plot(
        steps[failed],
        np.full(failed.sum(), top),
        'x',
        color=f'C{i % 10}',
        label='failed (drawn at the time limit)' if i == 0 and failed.any() else None,
      )
    reference_lines(ax, oracle_s, limit_s)
    ax.set_yscale('log')
    ax.set(
      xlabel='env steps', ylabel='median time to goal (s, log)', title='deterministic evaluation', ylim=(0.4, top * 1.3)
    )
    ax.legend(fontsize=8)
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)


def forecast(path, t, actual, predicted, com_model, com, t0, horizon_t, names, grounded=False):
  """Open-loop predictions from t0: sensors (one row each) and the model's centre of mass against the
  true one: a grounded model's own (s1 in metres), otherwise s1 under an affine fit on the filtered part."""
  k = actual.shape[1]
  fig, axes = plt.subplots(k + 1, 1, figsize=(6, 1.6 * (k + 1)), sharex=True)
  for i in range(k):
    axes[i].plot(t, actual[:, i], color='0.4', lw=0.8, label='actual')
    axes[i].plot(t, predicted[:, i], color='tab:red', lw=1.0, label='open-loop prediction')
    axes[i].set_ylabel(names[i], fontsize=8)
  ax = axes[-1]
  ax.plot(t, com, color='tab:green', label='true centre of mass')
  if grounded:
    ax.plot(t, com_model, color='tab:purple', label="model's centre of mass (grounded $s_1$)")
  else:
    obs = t <= t0
    A = np.stack([com_model[obs], np.ones(obs.sum())], 1)
    coef = np.linalg.lstsq(A, com[obs], rcond=None)[0] if obs.sum() > 1 else np.array([1.0, 0.0])
    ax.plot(t, com_model * coef[0] + coef[1], color='tab:purple', label='latent $s_1$ (affine fit on filtered part)')
  ax.set(ylabel='COM (m)', xlabel='time (s)')
  for a in axes:
    a.axvline(t0, color='k', ls=':', lw=1)
    a.axvline(t0 + horizon_t, color='k', ls='--', lw=0.8)
  axes[0].legend(fontsize=7, loc='upper right')
  ax.legend(fontsize=7, loc='upper left')
  axes[0].set_title('open-loop forecast (dotted: start, dashed: H steps later)', fontsize=9)
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)


def reference_lines(ax, oracle_s=None, limit_s=None):
  if oracle_s:
    ax.axhline(oracle_s, color='k', ls='--', lw=1, label=f'speed oracle (best fixed gait) {oracle_s:.2f} s')
  if limit_s:
    ax.axhline(limit_s, color='tab:red', ls='--', lw=1, label=f'schedule limit {limit_s:.2f} s')


def eval_curves(path, curves, oracle_s=None, title='', cap=200.0, limit_s=None):
  """curves: {method: [(env_steps, time to goal or nan), one per seed]}; median across seeds with the
  seed range as a band, failures drawn at `cap` (the evaluation's time limit)."""
  fig, ax = plt.subplots(figsize=(7, 3.6))
  for i, (method, runs) in enumerate(curves.items()):
    runs = [r for r in runs if len(r[0])]
    n = min(len(r[0]) for r in runs)
    x = np.asarray(runs[0][0][:n], float)
    y = np.array([np.where(np.isfinite(r[1][:n]), r[1][:n], cap) for r in runs])
    med = np.median(y, 0)
    ax.plot(x, med, '-o', ms=2.5, lw=1.2, color=f'C{i}', label=f'{method} (median of {len(runs)})')
    if len(runs) > 1:
      ax.fill_between(x, y.min(0), y.max(0), color=f'C{i}', alpha=0.15)
  reference_lines(ax, oracle_s, limit_s)
  ax.set_yscale('log')
  ax.set(
    xlabel='env steps',
    ylabel='time to goal (s, log; failed = 200)',
    ylim=(0.4, cap * 1.3),
    title=f'deterministic evaluation during training{": " + title if title else ""}',
  )
  ax.legend(fontsize=7)
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)
