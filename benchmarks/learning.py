"""Learning benchmarks.

  python benchmarks/learning.py [--preset cpu] [--seed 0] [--logdir runs/bench_learning] [field=value ...]
  python benchmarks/learning.py --throughput [--steps 20] [--threads 0]
  python benchmarks/learning.py --step-cost [--steps 25] [--against REV] [field=value ...]
  python benchmarks/learning.py --wall [--presets cpu,cpu:entropy=0.001] [--seeds 3] [--root runs/bench_wall]
                                [field=value ...]
(--wall keeps each preset's trials in ROOT/PRESET-HASH/, HASH naming the config the preset resolves to; a
preset may carry its own overrides after colons: --presets cpu,cpu:model_input=action.)
The first trains one run and prints when its evaluation first reached the goal and first came within
1.25x of the speed oracle, the final time to goal and its oracle ratio, and gradient steps per second.
--throughput times `Agent.train` on synthetic batches at the `cpu` and `paper` sizes, the plain
per-step loops (the reference maths) against the optimised step, alone and overlapped as the
trainer runs it on 2+ cores, and prints gradient steps per second, the first step's time (where compilation
happens) and each part's ms. --step-cost times the world model's update of a train step (`Agent.timing`'s
world_model_s: loss, backward and the optimiser's step, one thread) of the `cpu` preset's grounded default beside
the plain model (ground.on=false), and with --against REV beside the grounded model running REV's fused loop
(`WorldModel.observe_fused` from git show REV:agent/world_model.py), the variants alternating step by step in one
process so that the machine's speed changes touch each alike; prints the 20th percentile and the median ms of
each. --wall trains N seeds of each preset side by side in one run (trials on the sweep runner, one core each;
finished ones are reused) and prints, per seed and as the median, the wall-clock and env steps until the deterministic
evaluation (median over its seeds) is first within 1.5x of the schedule limit, the final evaluation's
ratio to the limit and the gradient steps per second. Prints, does not assert.
"""

import argparse
import os
import subprocess
import sys
import time

import numpy as np

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import rundir
from bench.common import ROOT


def synthetic_batch(cfg, view, seed=0):
  """A replay-shaped (batch, seq_len) batch of random readings, actions and rewards, with the view's own
  actuator readings (forces, gait clock and phase) where the preset feeds the model forces."""
  r = np.random.default_rng(seed)
  B, T = cfg.batch, cfg.seq_len
  f = lambda *s: r.normal(size=s).astype(np.float32)
  own = view.own_dims if view.own else {}
  return dict(
    imu=f(B, T, view.obs_dims['imu']),
    tof=f(B, T, view.obs_dims['tof']),
    prev_action=r.uniform(-1, 1, (B, T, view.act_dim)).astype(np.float32),
    reward=f(B, T),
    is_first=(r.uniform(size=(B, T)) < 0.02).astype(np.float32),
    is_terminal=np.zeros((B, T), np.float32),
    **{k: np.abs(f(B, T, d)) for k, d in own.items()},
  )


def make_agent(preset, overrides, seed=0):
  """(agent, learner config, view) of a preset on the default body, as train.py builds them."""
  import torch

  from pipeline.config import make_config
  from pipeline.episodes import make_agent as build
  from pipeline.episodes import make_view

  cfg = make_config(preset, ['ac_warmup=0', *overrides])
  view = make_view(cfg, seed, train=True, record=False)
  torch.manual_seed(seed)
  agent = build(cfg, view)
  for k in agent.norm:
    agent.norm[k].update(np.zeros(agent.norm[k].mean.shape))
    agent.norm[k].update(np.ones(agent.norm[k].mean.shape))
  return agent, cfg.learner, view


def throughput(preset, overrides, steps, overlap=False, per_step=False):
  """(first step s, gradient steps / s after it, ms per step of the world model's and the actor-critic's
  part) of Agent.train on a fixed synthetic batch; overlap: the steps as the trainer runs them on 2+ cores
  (each actor-critic update in a second process beside the next model update, one intra-op thread each;
  the parts then overlap); per_step: the world model's per-step loops, the reference maths, in place of the
  fused ones."""
  import torch

  agent, cfg, view = make_agent(preset, overrides)
  if per_step:
    agent.wm.observe_fused, agent.wm.imagine_fused = agent.wm.observe, agent.wm.imagine
  batch = synthetic_batch(cfg, view)
  t = time.perf_counter()
  agent.train(batch)
  first = time.perf_counter() - t
  agent.train(batch)
  threads = torch.get_num_threads()
  if overlap:
    torch.set_num_threads(1)
    agent.train_many([batch] * 2, overlap=True, threads=1)  # starts the actor-critic's process
  t = time.perf_counter()
  agent.timing = dict.fromkeys(agent.timing, 0.0)
  agent.train_many([batch] * steps, overlap=overlap, threads=1)
  rate = steps / (time.perf_counter() - t)
  agent.close()
  torch.set_num_threads(threads)
  return first, rate, {k: 1000 * v / steps for k, v in agent.timing.items()}


def main_throughput(a):
  import torch

  if a.threads:
    torch.set_num_threads(a.threads)
  print(f'torch {torch.__version__}, {torch.get_num_threads()} threads')
  print('| preset | step | first step (s) | gradient steps / s | speed-up | world model (ms) | actor-critic (ms) |')
  print('|---|---|---|---|---|---|---|')
  for preset in ('cpu', 'paper'):
    n = a.steps if preset == 'cpu' else max(a.steps // 4, 3)
    base = None
    rows = [('plain (per-step loops)', True, False), ('optimised (default)', False, False)]
    rows.append(('optimised, overlapped (2+ cores)', False, True))
    for name, per_step, overlap in rows:
      first, rate, ms = throughput(preset, a.overrides, n, overlap, per_step)
      base = base or rate
      parts = f'{ms["world_model_s"]:.0f} | {ms["actor_critic_s"]:.0f}'
      print(f'| {preset} | {name} | {first:.2f} | {rate:.2f} | {rate / base:.2f}x | {parts} |', flush=True)


def _loop_at(rev):
  """`WorldModel.observe_fused` as commit rev's agent/world_model.py has it."""
  import importlib.util
  import tempfile

  src = subprocess.run(['git', 'show', f'{rev}:agent/world_model.py'], cwd=ROOT, capture_output=True, text=True)
  if src.returncode:
    raise SystemExit(f'--against {rev}: {src.stderr.strip()}')
  with tempfile.NamedTemporaryFile('w', suffix='.py', delete=False) as f:
    f.write(src.stdout)
  spec = importlib.util.spec_from_file_location(f'world_model_{rev}', f.name)
  module = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(module)
  os.unlink(f.name)
  return module.WorldModel.observe_fused


def main_step_cost(a):
  import types

  import torch

  torch.set_num_threads(1)
  variants = [('plain (ground.on=false)', ['ground.on=false'], None), ('grounded (default)', [], None)]
  if a.against:
    variants.append((f"grounded, {a.against}'s fused loop", [], _loop_at(a.against)))
  runs = []
  for name, over, loop in variants:
    agent, cfg, view = make_agent('cpu', [*a.overrides, *over])
    if loop is not None:
      agent.wm.observe_fused = types.MethodType(loop, agent.wm)
    batch = synthetic_batch(cfg, view)
    try:
      for _ in range(2):
        agent.train(batch)
    except (TypeError, AttributeError, KeyError) as e:
      if loop is None:
        raise
      raise SystemExit(
        f"--against {a.against}: its fused loop does not run on today's model ({e}); compare one of the same model"
      )
    runs.append((name, agent, batch, []))
  for _ in range(a.steps):
    for _, agent, batch, ms in runs:
      before = agent.timing['world_model_s']
      agent.train(batch)
      ms.append(1000 * (agent.timing['world_model_s'] - before))
  base = np.percentile(runs[0][3], 20)
  print(f'torch {torch.__version__}, 1 thread, {a.steps} alternating steps each')
  print('| model | world-model step, p20 (ms) | median (ms) | p20 against the plain model |')
  print('|---|---|---|---|')
  for name, _, _, ms in runs:
    p20 = np.percentile(ms, 20)
    print(f'| {name} | {p20:.1f} | {np.median(ms):.1f} | {p20 / base - 1:+.1%} |')


def main_run(a):
  t = time.time()
  subprocess.run(
    [
      sys.executable,
      os.path.join(ROOT, 'train.py'),
      '--logdir',
      a.logdir,
      '--preset',
      a.preset,
      '--seed',
      str(a.seed),
      *a.overrides,
    ],
    check=True,
  )
  total = time.time() - t
  progress = rundir.read_json(a.logdir, rundir.PROGRESS)
  c, ev = progress['counters'], rundir.read_json(a.logdir, rundir.EVAL)
  print(
    f'preset {a.preset}, seed {a.seed}: {c["iteration"]} iterations, {c["env_steps"]} env steps, '
    f'{c["grad_steps"]} gradient steps, {c["episodes"]} episodes; speed oracle '
    f'{progress["oracle_time_to_goal_s"]} s'
  )
  for key, label in (('first_goal', 'first goal-reaching evaluation'), ('first_near_oracle', 'first within 1.25x')):
    f = progress.get(key)
    print(
      f'{label}: '
      + (
        f'{f["env_steps"]} env steps, {f["grad_steps"]} gradient steps, {f["wall_s"]:.0f} s '
        f'(time to goal {f["time_to_goal_s"]:.2f} s)'
        if f
        else 'never'
      )
    )
  ttg, ratio = ev['time_to_goal_s'], ev['oracle_ratio']
  print(
    f'final evaluation: reached_goal={ev["reached_goal"]}, time_to_goal={ttg if ttg is None else round(ttg, 2)} s, '
    f'oracle ratio={ratio if ratio is None else round(ratio, 2)}, mean_speed={ev["mean_speed_mps"]:.3f} m/s, '
    f'return={ev["episode_return"]:.2f}, gait={[round(x, 2) for x in ev["gait_params_first"]]}'
  )
  print(
    f'gradient steps per second (whole run, incl. env and eval): {c["grad_steps"] / c["wall_s"]:.2f}; '
    f'training wall-clock {c["wall_s"]:.0f} s, total with final evaluation {total:.0f} s'
  )


def config_hash(preset, overrides):
  """8 hex digits of the config a preset and overrides resolve to."""
  import hashlib
  import json

  from pipeline.config import make_config

  text = json.dumps(make_config(preset, overrides).to_dict(), sort_keys=True)
  return hashlib.sha256(text.encode()).hexdigest()[:8]


def wall_trials(a):
  """The --wall trials, N seeds of each --presets entry, in a directory named by its resolved config."""
  from bench.runner import Trial, python

  presets = a.presets.split(',')
  # An entry is a preset with its own overrides after colons (cpu:model_input=action).
  args = {p: (p.split(':')[0], a.overrides + p.split(':')[1:]) for p in presets}
  # A finished trial is reused only under the config it was made with: a preset whose values change
  # gets a new directory.
  tag = {p: f'{n}-{config_hash(n, o)}' for p, (n, o) in args.items()}
  trials = [
    Trial(
      f'{p}/{s}',
      os.path.join(a.root, tag[p], f'seed{s}'),
      python('train.py', '--logdir', '{run}', '--preset', args[p][0], '--seed', str(s), 'threads=1', *args[p][1]),
    )
    for p in presets
    for s in range(a.seeds)
  ]
  return presets, trials


def _inf(x):
  return np.inf if x is None else x


def main_wall(a):
  from bench.runner import run_trials
  from crawler_env.stats import median_time

  presets, trials = wall_trials(a)
  for name, status, detail in run_trials(trials, 'auto', cpus_per_trial=1, cwd=ROOT):
    print(f'{status:8s} {name}: {detail}', flush=True)
  print(
    '| preset | seed | wall-clock to <= 1.5x limit (s) | env steps to it | final / limit | final p90 / median | '
    'grad steps / s |'
  )
  print('|---|---|---|---|---|---|---|')
  med = {}
  for p in presets:
    walls, steps, finals, rates = [], [], [], []
    for t in (t for t in trials if t.name.startswith(p + '/')):
      progress, ev = rundir.read_json(t.run_dir, rundir.PROGRESS), rundir.read_json(t.run_dir, rundir.EVAL)
      if not (progress and ev):
        continue
      f = progress.get('first_within_1.5x_limit')
      c = progress['counters']
      rate = c['grad_steps'] / c['wall_s']  # whole training loop: env, evaluations and gradient steps
      walls.append(f['wall_s'] if f else np.inf)
      steps.append(f['env_steps'] if f else np.inf)
      finals.append(ev['limit_ratio'] if ev['limit_ratio'] is not None else np.inf)
      rates.append(rate)
      print(
        f'| {p} | {t.name.split("/")[1]} | {walls[-1]:.0f} | {steps[-1]:.0f} | {finals[-1]:.2f} | '
        f'{ev["p90_over_median"] or float("inf"):.2f} | {rate:.2f} |'
      )
    if walls:
      # A seed that never got there is inf here and ranks last, as in every table's median.
      med[p] = [_inf(median_time([v if np.isfinite(v) else None for v in x])) for x in (walls, steps, finals, rates)]
      print(f'| {p} | median | {med[p][0]:.0f} | {med[p][1]:.0f} | {med[p][2]:.2f} | | {med[p][3]:.2f} |')
  if len(med) == 2:
    (pa, a_), (pb, b_) = med.items()
    print(f'median wall-clock to 1.5x: {pa} / {pb} = {a_[0] / b_[0]:.2f}; final / limit {a_[2]:.2f} vs {b_[2]:.2f}')


def main():
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--preset', default='cpu')
  p.add_argument('--seed', type=int, default=0)
  p.add_argument('--logdir', default=os.path.join(ROOT, 'runs', 'bench_learning'))
  p.add_argument('--throughput', action='store_true')
  p.add_argument('--steps', type=int, help='--throughput: 20 by default; --step-cost: 25')
  p.add_argument('--threads', type=int, default=0, help='torch threads for --throughput (0: torch default)')
  p.add_argument('--step-cost', action='store_true')
  p.add_argument('--against', help="--step-cost: also time the grounded model with this git revision's fused loop")
  p.add_argument('--wall', action='store_true')
  p.add_argument(
    '--presets',
    default='cpu,cpu:model_input=action',
    help='--wall: comma-separated presets, baseline first; PRESET:field=value:... gives one its own overrides',
  )
  p.add_argument('--seeds', type=int, default=3)
  p.add_argument('--root', default=os.path.join(ROOT, 'runs', 'bench_wall'))
  p.add_argument('overrides', nargs='*')
  a = p.parse_args()
  if a.step_cost:
    a.steps = a.steps or 25
    return main_step_cost(a)
  a.steps = a.steps or 20
  main_throughput(a) if a.throughput else main_wall(a) if a.wall else main_run(a)


if __name__ == '__main__':
  main()
