"""The shipped bodies' references written into the package, so a fresh clone does not search for them.

  python benchmarks/references.py [--preset cpu] [--bodies default,stiff_body,...]
For every shipped body: the speed oracle and the schedule limit at the preset's interface and budgets
(`pipeline.references.for_run`, searched now unless the user's cache has them), copied into
baselines/shipped/ under the same keys the cache uses. Rerun it when a body, the search or a preset's
budget changes (tests/test_limit.py checks that every shipped body has its entries and that each replays
to the time it states).
"""

import argparse

from baselines import cache, limit, oracle
from bench.common import fmt, repo_path, shipped_bodies
from crawler_env import rollout
from pipeline import references
from pipeline.config import make_config


def keys(cfg):
  """(kind, key) of the references for_run(cfg) asks for."""
  run, world = cfg.run, cfg.world
  xml = world.xml or None
  out = []
  if run.oracle_evals:
    out.append(('oracle', oracle.body_key(rollout.physics_for(xml), run.oracle_evals, 0)))
  if run.limit_candidates:
    key = limit.reference_key(
      xml,
      world.action_repeat,
      world.gait_phase,
      run.oracle_evals,
      candidates=run.limit_candidates,
      rounds=run.limit_rounds,
    )
    out.append(('limit', key))
  return out


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--preset', default='cpu')
  p.add_argument('--bodies', help='comma-separated names (default: every shipped body)')
  a = p.parse_args(argv)
  known = shipped_bodies()
  names = a.bodies.split(',') if a.bodies else sorted(known)
  for name in names:
    xml = known[name]
    cfg = make_config(a.preset, [f'xml={xml}'])
    refs = references.for_run(cfg)
    for kind, key in keys(cfg):
      cache.ship(kind, key, 'default' if name == 'default' else repo_path(xml))
    print(f'{name}: oracle {fmt(refs.oracle_s)} s, limit {fmt(refs.limit_s)} s')


if __name__ == '__main__':
  main()
