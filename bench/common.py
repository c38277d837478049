"""What the benchmark scripts share: the repository root, table cells, and their command lines as a
reader of docs/ can run them (paths relative to the repository)."""

import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RERUN_STALE_HELP = "also rerun the trials whose record this checkout's code did not make (`bench.records.fresh`)"


def shipped_bodies():
  """{name: xml} of every body the project ships: the default one and assets/variants/."""
  import crawler_env

  return dict(default=crawler_env.DEFAULT_XML, **crawler_env.variants())


def fmt(x, nd=2):
  """A table cell: '–' for None, thousands for nd=0."""
  return '–' if x is None else (f'{x:,.0f}' if nd == 0 else f'{x:.{nd}f}')


def cm(x, nd=1):
  """A table cell of metres in centimetres ('–' for None)."""
  return fmt(None if x is None else 100 * x, nd)


def repo_path(arg):
  """An argument that is a path inside the repository, written relative to it (others unchanged)."""
  if os.path.isabs(arg) and os.path.commonpath([os.path.abspath(arg), ROOT]) == ROOT:
    return os.path.relpath(arg, ROOT)
  return arg


def command(script, argv):
  """`python SCRIPT ARGS` with repository paths made relative (also inside --flag=PATH); without
  --rerun-stale, which picks what runs, not what the page shows."""
  args = []
  for a in argv:
    if a == '--rerun-stale':
      continue
    if a.startswith('--') and '=' in a:
      k, v = a.split('=', 1)
      a = f'{k}={repo_path(v)}'
    args.append(repo_path(a))
  return ' '.join(['python', script, *args])


def trial_parser(doc, name, seeds=3, records=None, out=None, cpus=True):
  """The options every trial benchmark's main shares: --seeds, --root (runs/NAME), --records
  (docs/results/NAME), --out (docs/results-NAME.md), --engine, --address, --cpus-per-trial, --table-only."""
  import argparse

  p = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--seeds', type=int, default=seeds)
  p.add_argument('--root', default=os.path.join(ROOT, 'runs', name), help='run directories (default runs/NAME)')
  p.add_argument('--records', default=records or os.path.join(ROOT, 'docs', 'results', name), help='trial records')
  p.add_argument('--out', default=out or os.path.join(ROOT, 'docs', f'results-{name}.md'), help='the page')
  p.add_argument('--engine', default='auto', choices=['auto', 'ray', 'serial'])
  p.add_argument('--address', help='Ray cluster address (default: a local Ray)')
  if cpus:
    p.add_argument('--cpus-per-trial', type=int, default=1)
  p.add_argument('--table-only', action='store_true', help='write the page from the records, run nothing')
  p.add_argument('--rerun-stale', action='store_true', help=RERUN_STALE_HELP)
  return p


def script(name):
  """benchmarks/NAME.py as the module `benchmarks_NAME` (loaded once): a benchmark that builds on another's
  plan, and the tests, reach its code this way."""
  import importlib.util
  import sys

  key = f'benchmarks_{name}'
  if key not in sys.modules:
    spec = importlib.util.spec_from_file_location(key, os.path.join(ROOT, 'benchmarks', f'{name}.py'))
    module = importlib.util.module_from_spec(spec)
    sys.modules[key] = module
    spec.loader.exec_module(module)
  return sys.modules[key]
