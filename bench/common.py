"""What the benchmark scripts share: the repository root, table cells, and their command lines as a
reader of docs/ can run them (paths relative to the repository)."""

import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def shipped_bodies():
  """{name: xml} of every body the project ships: the default one and assets/variants/."""
  import crawler_env

  return dict(default=crawler_env.DEFAULT_XML, **crawler_env.variants())


def fmt(x, nd=2):
  """A table cell: '–' for None, thousands for nd=0."""
  return '–' if x is None else (f'{x:,.0f}' if nd == 0 else f'{x:.{nd}f}')


def repo_path(arg):
  """An argument that is a path inside the repository, written relative to it (others unchanged)."""
  if os.path.isabs(arg) and os.path.commonpath([os.path.abspath(arg), ROOT]) == ROOT:
    return os.path.relpath(arg, ROOT)
  return arg


def command(script, argv):
  """`python SCRIPT ARGS` with repository paths made relative (also inside --flag=PATH)."""
  args = []
  for a in argv:
    if a.startswith('--') and '=' in a:
      k, v = a.split('=', 1)
      a = f'{k}={repo_path(v)}'
    args.append(repo_path(a))
  return ' '.join(['python', script, *args])
