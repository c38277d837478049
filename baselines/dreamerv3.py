"""sheeprl's DreamerV3, unmodified, on the agent's gym id; its checkpoints measured by the one protocol.

  python -m baselines.dreamerv3 --logdir DIR [--xml FILE] [--seed 0] [--env-steps 12000] [--eval-every 2000]
                                [--recipe size1m|S] [--accelerator cpu|gpu] [--set algo.horizon=15 ...]
Runs `python -m sheeprl exp=dreamer_v3 env=gym env.id=crawler_env:crawler_env/CrawlerGait-v0` with the
body (`env.wrapper.xml`), the training world (`env.wrapper.train=True`), the budget in agent steps and a
checkpoint every --eval-every control steps, trained on the CPU or on one CUDA GPU (--accelerator gpu).
--recipe: `size1m` (default), DreamerV3's authors' setting for proprioceptive control in sheeprl's keys
(RECIPES), or `S`, sheeprl's DMC setting (the S model at replay ratio 0.5; the GPU command); sheeprl's
defaults otherwise; --set adds any sheeprl override. Each checkpoint is then
evaluated in order by the protocol (`crawler_env/protocol.py`), on the CPU, the greedy action of its player
through `AgentView`; the best is kept (`best.ckpt`), the others removed.
A stopped trial goes on: run the same command on the same DIR and sheeprl resumes from the last whole
checkpoint (its replay buffer saved beside it), or, when training had finished, only the evaluation runs.
Writes eval.json, progress.json (the evaluations, wall-clock of training from the checkpoints' times,
without the work a stop threw away) and sheeprl's logs under DIR/logs.
"""

import argparse
import glob
import json
import os
import re
import shutil
import subprocess
import sys
import time

import numpy as np

import crawler_env
import rundir
from baselines import limit, oracle
from baselines.cache import model_hash
from crawler_env import protocol
from crawler_env.agent_view import MILESTONES, AgentView, WorldConfig, flat_obs, time_ratio
from crawler_env.gym_env import GAIT_ENV_ID
from crawler_env.stats import median_index

SHEEPRL = '0.8.4'  # the version the comparison's records were made with (pyproject's peers extra pins it)
# DreamerV3's recipes in sheeprl's keys. size1m: its authors' for proprioceptive control (danijar/dreamerv3
# configs.yaml, dmc_proprio with size1m at train ratio 1024): the RSSM's deter 512, hidden 64 and 4 classes,
# 64 units a layer; train ratio 1024 is replayed steps per agent step, so at sheeprl's batch of 16 sequences of
# 64 its replay ratio (gradient steps per agent step) is 1.0; learning starts with the agent's (after its 200
# prefill agent steps, not sheeprl's 1,024). Layers per network: sheeprl's S (2); sheeprl has one depth for
# every MLP, where the authors' heads have their own. S: sheeprl's DMC setting (exp dreamer_v3_dmc_*).
RECIPES = dict(
  size1m=(
    'algo=dreamer_v3_S',
    'algo.dense_units=64',
    'algo.world_model.recurrent_model.recurrent_state_size=512',
    'algo.world_model.transition_model.hidden_size=64',
    'algo.world_model.representation_model.hidden_size=64',
    'algo.world_model.discrete_size=4',
    'algo.per_rank_batch_size=16',
    'algo.per_rank_sequence_length=64',
    'algo.replay_ratio=1.0',
    'algo.learning_starts=200',
  ),
  S=('algo=dreamer_v3_S', 'algo.replay_ratio=0.5'),
)
BEST = 'best.ckpt'
SEGMENTS = 'segments.json'  # the trial's sheeprl overrides, its body and the start of each run (one per resume)
BODY = '+env.wrapper.xml='  # the body's path: it moves with the repository's copy (a Ray worker's, each session)
ACCELERATORS = ('cpu', 'gpu')  # sheeprl's fabric.accelerator for training; evaluation runs on the CPU


def overrides(xml, seed, agent_steps, every, extra=(), accelerator='cpu', recipe='size1m'):
  """sheeprl's command-line overrides for one trial."""
  if recipe not in RECIPES:
    raise ValueError(f'unknown recipe {recipe!r}; DreamerV3 runs {" or ".join(RECIPES)}')
  return [
    'exp=dreamer_v3',
    'env=gym',
    f'env.id=crawler_env:{GAIT_ENV_ID}',
    f'+env.wrapper.xml={xml or ""}',
    '+env.wrapper.train=True',
    'env.num_envs=1',
    'env.sync_env=True',
    'env.capture_video=False',
    'env.frame_stack=1',
    *RECIPES[recipe],
    'algo.cnn_keys.encoder=[]',
    'algo.mlp_keys.encoder=[state]',
    'algo.cnn_keys.decoder=[]',
    'algo.mlp_keys.decoder=[state]',
    f'algo.total_steps={agent_steps}',
    f'checkpoint.every={every}',
    'checkpoint.keep_last=100000',
    'checkpoint.save_last=True',
    'buffer.checkpoint=True',  # a resumed run trains on the buffer it had
    'buffer.memmap=False',
    f'fabric.accelerator={accelerator}',
    'fabric.devices=1',
    'metric.log_level=0',
    f'seed={seed}',
    'root_dir=sheeprl',
    'run_name=run',
    *extra,
  ]


def check_accelerator(accelerator):
  """One clear error, before sheeprl starts, for an accelerator it would not train on."""
  if accelerator not in ACCELERATORS:
    raise ValueError(f'unknown accelerator {accelerator!r}; DreamerV3 trains on {" or ".join(ACCELERATORS)}')
  if accelerator == 'gpu':
    import torch

    if not torch.cuda.is_available():
      raise ValueError(f'--accelerator gpu, but torch {torch.__version__} sees no CUDA GPU here')


def checkpoints(logdir):
  """[(agent steps, path)] of the run's checkpoints, in order (over every resumed run of it)."""
  out = []
  for p in glob.glob(os.path.join(logdir, 'logs', 'runs', 'sheeprl', 'run', '*', 'checkpoint', 'ckpt_*_0.ckpt')):
    m = re.search(r'ckpt_(\d+)_0\.ckpt$', p)
    out.append((int(m.group(1)), p))
  return sorted(out)


def remove_checkpoint(path):
  """A checkpoint and its replay buffer's file."""
  from sheeprl.utils import fs

  fs.remove_checkpoint(path, os.path.dirname(path))


def whole(ckpts):
  """The checkpoints less a last one that a stop cut off while it was written (removed)."""
  import torch

  while ckpts:
    try:
      torch.load(ckpts[-1][1], map_location='cpu', weights_only=False)
      return ckpts
    except Exception:  # a truncated file: the checkpoint before it is where the run goes on
      remove_checkpoint(ckpts.pop()[1])
  return ckpts


def training_clock(starts, ckpts):
  """{path: seconds of training up to that checkpoint}: each run's time from its start to the checkpoint,
  after the earlier runs' time up to their last checkpoint (what came after it was thrown away and redone)."""
  starts = sorted(starts)
  since = {}  # path: (its run, seconds into that run)
  for _, p in ckpts:
    t = os.path.getmtime(p)
    i = max([j for j, s in enumerate(starts) if s <= t], default=0)
    since[p] = i, t - starts[i]
  done = [max([d for j, d in since.values() if j == i], default=0.0) for i in range(len(starts))]
  return {p: sum(done[:i]) + d for p, (i, d) in since.items()}


def segments(logdir, args, body):
  """The trial's record of its runs; a DIR holding a run with other overrides, or of another body (by its
  compiled model: the path it is read from may move), is one error."""
  path = os.path.join(logdir, SEGMENTS)
  if not os.path.isfile(path):
    if checkpoints(logdir):
      raise ValueError(f'{logdir} holds sheeprl checkpoints of an unknown run; remove it or use another --logdir')
    return dict(overrides=args, body=body, starts=[])
  with open(path) as f:
    segs = json.load(f)
  was, now = ([a for a in o if not a.startswith(BODY)] for o in (segs['overrides'], args))
  if was != now:
    changed = sorted(set(was) ^ set(now))
    msg = f'{logdir} holds a DreamerV3 run with other settings ({", ".join(changed)})'
    raise ValueError(f'{msg}; remove it or run the command that made it')
  if segs.setdefault('body', body) != body:  # a record without one predates the check
    raise ValueError(f'{logdir} holds a DreamerV3 run of another body; remove it or pass the body that made it')
  segs['overrides'] = args
  return segs


def relocate(logdir, xml):
  """Points the run's saved configurations at the body where it is now: a resumed sheeprl run and its
  player take the body's path from the configuration of the checkpoint, not from the command line."""
  from omegaconf import OmegaConf

  for p in glob.glob(os.path.join(logdir, 'logs', 'runs', 'sheeprl', 'run', '*', 'config.yaml')):
    cfg = OmegaConf.load(p)
    if cfg.env.wrapper.get('xml') != xml:
      cfg.env.wrapper.xml = xml
      OmegaConf.save(cfg, p)


def load_player(path, n):
  """sheeprl's DreamerV3 player from a checkpoint, for n environments in lockstep."""
  import gymnasium as gym
  from lightning import Fabric
  from omegaconf import OmegaConf
  from sheeprl.algos.dreamer_v3.agent import build_agent
  from sheeprl.utils import fs
  from sheeprl.utils.env import make_env
  from sheeprl.utils.utils import dotdict

  cfg = dotdict(OmegaConf.to_container(fs.load_yaml(fs.run_config(path)), resolve=True))
  fabric = Fabric(accelerator='cpu', devices=1)
  state = fs.load_checkpoint(fabric, path, weights_only=False)
  env = make_env(cfg, cfg.seed, 0, None, 'test', vector_env_idx=0)()
  obs_space, act_space = env.observation_space, env.action_space
  env.close()
  assert isinstance(act_space, gym.spaces.Box), act_space
  *_, player = build_agent(fabric, tuple(act_space.shape), True, cfg, obs_space, state['world_model'], state['actor'])
  player.num_envs = n
  return player, cfg.algo.mlp_keys.encoder[0]


def evaluator(path, xml=None, time_limit=None, oracle_s=None, limit_s=None, width=20, robust=False):
  """The protocol's evaluate(seeds) for a checkpoint's greedy player (noisy sensors, no process noise;
  robust: the robustness evaluation's world). The player's latent draws come from torch's generator
  seeded with each batch's first seed."""
  import torch

  world = WorldConfig(xml=xml or '', time_limit=time_limit or WorldConfig.time_limit)
  player, key = load_player(path, width)

  def act(obs, first):
    if first:
      player.init_states()
    zero = next(flat_obs(o) for o in obs if o is not None) * 0
    rows = [flat_obs(o) if o is not None else zero for o in obs] + [zero] * (width - len(obs))
    with torch.no_grad():
      x = {key: torch.as_tensor(np.stack(rows), dtype=torch.float32).view(1, width, -1)}
      a = torch.cat(player.get_actions(x, greedy=True), -1).view(width, -1).numpy()
    return list(np.clip(a[: len(obs)], -1, 1))

  seeded = lambda chunk: torch.manual_seed(chunk[0])
  return protocol.lockstep_evaluator(world, act, oracle_s, limit_s, width, robust, seeded)


def train(
  logdir,
  xml=None,
  seed=0,
  env_steps=12_000,
  eval_every=2_000,
  eval_time_limit=20.0,
  final_time_limit=None,
  extra=(),
  eval_episodes=protocol.EVAL_EPISODES,
  select_episodes=protocol.SELECT_EPISODES,
  final_episodes=protocol.FINAL_EPISODES,
  refs=None,
  accelerator='cpu',
  recipe='size1m',
):
  """Trains DreamerV3 for env_steps control steps, then measures its checkpoints by the protocol; returns
  eval.json."""
  protocol.check_held_out(protocol.HELD_OUT_SEED, final_episodes, select_episodes)
  check_accelerator(accelerator)
  body = model_hash(crawler_env.load(xml).physics)  # a broken body is one error before sheeprl starts
  logdir = os.path.abspath(logdir)
  os.makedirs(logdir, exist_ok=True)
  oracle_s, limit_s = refs or (oracle.reference(xml)['time_to_goal_s'], limit.reference(xml)['time_to_goal_s'])
  k = AgentView(WorldConfig(xml=xml or ''), seed=0, record=False).K
  agent_steps = env_steps // k
  where = xml and os.path.abspath(xml)
  args = overrides(where, seed, agent_steps, max(eval_every // k, 1), extra, accelerator, recipe)
  segs = segments(logdir, args, body)
  relocate(logdir, where or '')
  ckpts = whole(checkpoints(logdir))
  if not ckpts or ckpts[-1][0] < agent_steps:  # else training finished and a stop came in the evaluation
    resume = [f'checkpoint.resume_from={ckpts[-1][1]}'] if ckpts else []
    segs['starts'].append(time.time())
    rundir.write_json(logdir, SEGMENTS, segs)
    cmd = [sys.executable, '-m', 'sheeprl', *args, *resume]
    env = dict(os.environ, OMP_NUM_THREADS=os.environ.get('OMP_NUM_THREADS', '1'), HYDRA_FULL_ERROR='1')
    with open(os.path.join(logdir, 'sheeprl.log'), 'a') as f:
      rc = subprocess.run(cmd, cwd=logdir, env=env, stdout=f, stderr=subprocess.STDOUT).returncode
    if rc != 0:
      raise RuntimeError(f'sheeprl failed ({rc}); see {os.path.join(logdir, "sheeprl.log")}')
    ckpts = checkpoints(logdir)
  if not ckpts:
    raise RuntimeError(f'sheeprl wrote no checkpoint under {logdir}/logs')
  clock = training_clock(segs['starts'], ckpts)
  progress = dict(
    dict.fromkeys(MILESTONES), oracle_time_to_goal_s=oracle_s, limit_time_to_goal_s=limit_s, evaluations=[]
  )
  current = {}
  select = protocol.Selection(lambda s: current['evaluate'](s), eval_episodes, select_episodes)
  best = dict(env_steps=None)
  for steps, path in ckpts:
    current['evaluate'] = evaluator(path, xml, eval_time_limit, oracle_s, limit_s)
    _, st, sel, better = select(steps * k)
    protocol.note(progress, st, oracle_s, limit_s, env_steps=steps * k, wall_s=clock[path])
    if better:
      shutil.copy(path, os.path.join(logdir, BEST))
      shutil.copy(
        os.path.join(os.path.dirname(os.path.dirname(path)), 'config.yaml'), os.path.join(logdir, 'config.yaml')
      )
      best.update(env_steps=steps * k, selection=sel)
  os.makedirs(os.path.join(logdir, 'checkpoint'), exist_ok=True)
  kept = os.path.join(logdir, 'checkpoint', BEST)
  shutil.move(os.path.join(logdir, BEST), kept)  # sheeprl finds a checkpoint's config one folder up
  seeds, results, st = protocol.final(
    evaluator(kept, xml, final_time_limit, oracle_s, limit_s), final_episodes, select_episodes=select_episodes
  )
  robust = protocol.robustness(evaluator(kept, xml, final_time_limit, oracle_s, limit_s, robust=True), seeds, limit_s)
  med = st['time_to_goal_s']
  out = dict(
    results[median_index(results)],
    **st,
    method='dreamerv3',
    xml=xml or 'default',
    sheeprl=SHEEPRL,
    recipe=recipe,
    settings=list(RECIPES[recipe]) + list(extra),
    accelerator=accelerator,  # where it trained: its wall-clock is that device's
    reached_goal=med is not None,
    mean_speed_mps=st['median_speed_mps'],
    oracle_ratio=time_ratio(med, oracle_s),
    limit_ratio=time_ratio(med, limit_s),
    checkpoint=os.path.relpath(kept, logdir),
    checkpoint_env_steps=best['env_steps'],
    selection=best.get('selection'),
    seeds=seeds,
    **robust,
    all_episodes=results,
    env_steps=ckpts[-1][0] * k,
    wall_s=clock[ckpts[-1][1]],
    runs=len(segs['starts']),  # 1 unless a stop came in its training
  )
  rundir.write_json(logdir, rundir.PROGRESS, progress)
  rundir.write_json(logdir, rundir.EVAL, out)  # a sweep treats a directory with eval.json as finished
  for _, path in ckpts:
    remove_checkpoint(path)  # measured, and large; the best is kept beside config.yaml
  return out


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--logdir', required=True)
  p.add_argument('--xml')
  p.add_argument('--seed', type=int, default=0)
  p.add_argument('--env-steps', type=int, default=12_000)
  p.add_argument('--eval-every', type=int, default=2_000)
  p.add_argument('--eval-time-limit', type=float, default=20.0)
  p.add_argument('--final-time-limit', type=float)
  p.add_argument('--recipe', default='size1m', choices=list(RECIPES), help='the model and ratio (default size1m)')
  p.add_argument('--accelerator', default='cpu', choices=ACCELERATORS, help='where sheeprl trains (default cpu)')
  p.add_argument('--set', dest='extra', action='append', default=[], metavar='KEY=VALUE', help='a sheeprl override')
  a = p.parse_args(argv)
  try:
    out = train(**vars(a))  # the options are named as train's parameters
  except (crawler_env.CrawlerModelError, ValueError) as e:  # a broken body, another run's folder, no GPU
    raise SystemExit(f'error: {e}') from None
  print(json.dumps({k: out[k] for k in ('reached_goal', 'time_to_goal_s', 'limit_ratio', 'checkpoint_env_steps')}))


if __name__ == '__main__':
  main()
