"""The shipped bodies' references written into the package, so a fresh clone does not search for them.

  python benchmarks/references.py [--preset cpu] [--bodies default,stiff_body,...] [--xml FILE ...]
                                  [--set action_repeat=1 --set gait_phase=absolute]
For every shipped body (and each --xml, e.g. the body family's held-out bodies): the speed oracle and the
schedule limit at the preset's interface and budgets
(`pipeline.references.for_run`, searched now unless the user's cache has them), copied into
baselines/shipped/ under the same keys the cache uses. Rerun it when a body, the search or a preset's
budget changes (tests/test_limit.py checks that every shipped body has its entries and that each replays
to the time it states). --set: another interface, e.g. the ablation's literal one
(`--bodies default,easy_grip --set action_repeat=1 --set gait_phase=absolute`).
"""

import argparse
import os
import sys

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from baselines import cache
from bench.common import fmt, repo_path, shipped_bodies
from pipeline import references
from pipeline.config import make_config


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--preset', default='cpu')
  p.add_argument('--bodies', help='comma-separated names (default: every shipped body; "none": only --xml)')
  p.add_argument('--xml', action='append', default=[], help='another body (a repository path); repeatable')
  p.add_argument('--set', action='append', default=[], help='a run-config override (field=value); repeatable')
  a = p.parse_args(argv)
  known = shipped_bodies()
  names = [] if a.bodies == 'none' else a.bodies.split(',') if a.bodies else sorted(known)
  todo = [(n, known[n]) for n in names] + [(repo_path(x), repo_path(x)) for x in a.xml]
  for name, xml in todo:
    cfg = make_config(a.preset, [f'xml={xml}', *a.set])
    refs = references.for_run(cfg)
    for kind, key in references.cache_keys(cfg):
      cache.ship(kind, key, 'default' if name == 'default' else repo_path(xml))
    print(f'{name}{" " + " ".join(a.set) if a.set else ""}: oracle {fmt(refs.oracle_s)} s, limit {fmt(refs.limit_s)} s')


if __name__ == '__main__':
  main()
