"""The tree's shape: no import circle, nothing imports a command script, each package imports only what its
layer may (docs/layout.md), private names stay private."""

import ast
import os
import re

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGES = ('crawler_env', 'agent', 'rundir', 'pipeline', 'baselines', 'bench', 'benchmarks', 'scripts')
SCRIPTS = ('train', 'evaluate')
# What each package may import of the project's (itself aside); the scripts and doors sit on top.
MAY_IMPORT = {
  'crawler_env': set(),
  'agent': set(),
  'rundir': set(),
  'baselines': {'crawler_env', 'rundir'},
  'pipeline': {'crawler_env', 'agent', 'rundir', 'baselines'},
  'bench': {'crawler_env', 'agent', 'rundir', 'baselines', 'pipeline'},
  'scripts': {'crawler_env', 'agent', 'rundir', 'baselines', 'pipeline'},
  # The benchmarks, each a script with its own code.
  'benchmarks': {'crawler_env', 'agent', 'rundir', 'baselines', 'pipeline', 'bench'},
}
# Names of other libraries' objects that are public by their own documentation.
ALLOWED_PRIVATE = {'_replace', '_asdict', '_fields', '_make', '_exit'}


def modules():
  """{dotted module name: path} of every project module outside tests."""
  out = {s: os.path.join(ROOT, s + '.py') for s in SCRIPTS}
  for pkg in PACKAGES:
    for dirpath, _, files in os.walk(os.path.join(ROOT, pkg)):
      for f in files:
        if f.endswith('.py'):
          rel = os.path.relpath(os.path.join(dirpath, f), ROOT)[:-3].replace(os.sep, '.')
          out[rel[: -len('.__init__')] if rel.endswith('.__init__') else rel] = os.path.join(dirpath, f)
  return out


def imports(path, names):
  """Project modules imported by the file at path (module-level and inside functions)."""
  tree = ast.parse(open(path).read(), path)
  found = set()
  for node in ast.walk(tree):
    if isinstance(node, ast.Import):
      cands = [a.name for a in node.names]
    elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
      cands = [node.module] + [f'{node.module}.{a.name}' for a in node.names]
    else:
      continue
    for c in cands:
      while c and c not in names:
        c = c.rpartition('.')[0]
      if c:
        found.add(c)
  return found


def graph():
  mods = modules()
  return {m: imports(p, mods) - {m} for m, p in mods.items()}


def find_cycle(g):
  """One import circle as a list of modules, or None (a package's __init__ importing its own
  submodules is part of the package, not a circle)."""

  def inside(a, b):
    return b.startswith(a + '.')

  edges = {m: {d for d in deps if not inside(m, d)} for m, deps in g.items()}
  state, stack = {}, []

  def visit(m):
    state[m] = 1
    stack.append(m)
    for d in sorted(edges.get(m, ())):
      if state.get(d) == 1:
        return stack[stack.index(d) :] + [d]
      if d not in state:
        c = visit(d)
        if c:
          return c
    stack.pop()
    state[m] = 2
    return None

  for m in sorted(edges):
    if m not in state:
      c = visit(m)
      if c:
        return c
  return None


def test_cycle_finder_finds_a_planted_circle():
  assert find_cycle({'a': {'b'}, 'b': {'c'}, 'c': {'a'}}) == ['a', 'b', 'c', 'a']
  assert find_cycle({'a': {'b'}, 'b': set(), 'p': {'p.x'}, 'p.x': {'b'}}) is None


def test_no_import_circle_and_nothing_imports_a_script():
  g = graph()
  assert {'pipeline.trainer', 'pipeline.evaluation', 'crawler_env.agent_view', 'agent.agent'} <= set(g)
  assert find_cycle(g) is None, ' -> '.join(find_cycle(g))
  doors = set(SCRIPTS) | {m for m in g if m.startswith('benchmarks.')}
  importers = {m: sorted(d & doors) for m, d in g.items() if d & doors}
  assert not importers, importers


def test_each_package_imports_only_its_layer():
  g = graph()
  for m, deps in g.items():
    pkg = m.split('.')[0]
    if pkg in MAY_IMPORT:
      wrong = sorted(d for d in deps if d.split('.')[0] not in MAY_IMPORT[pkg] | {pkg})
      assert not wrong, f'{m} imports {wrong}; {pkg} may import {sorted(MAY_IMPORT[pkg])}'


def test_tests_import_packages_not_doors():
  """A test reaches the benchmarks' shared code through `bench` and a benchmark's own code through
  `tests/benchmark_scripts.py` (the layer rule sees both), never a door by another road."""
  mods = modules()
  doors = set(SCRIPTS) | {m for m in mods if m.startswith('benchmarks.')}
  tests = os.path.join(ROOT, 'tests')
  for f in sorted(os.listdir(tests)):
    # This file names the pattern it looks for; benchmark_scripts.py is the one loader of scripts.
    if f.endswith('.py') and f not in (os.path.basename(__file__), 'benchmark_scripts.py'):
      text = open(os.path.join(tests, f)).read()
      assert not re.search(r'import_module\([\'"](benchmarks|train|evaluate)\b|spec_from_file_location', text), f
      assert not imports(os.path.join(tests, f), mods) & doors, f


def own_names(tree):
  """Underscore names the module defines itself (functions, methods, attributes it assigns)."""
  names = set()
  for node in ast.walk(tree):
    if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
      names.add(node.name)
    elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
      names.add(node.attr)
    elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
      names.add(node.id)
  return names


def private_uses(path):
  """`x._name` where x is not self or cls and the module does not define _name: one module reaching
  into another's private names."""
  tree = ast.parse(open(path).read(), path)
  out, own = [], own_names(tree)
  for node in ast.walk(tree):
    if isinstance(node, ast.Attribute) and node.attr.startswith('_') and not node.attr.startswith('__'):
      base = node.value
      if isinstance(base, ast.Name) and base.id in ('self', 'cls', 'super'):
        continue
      if isinstance(base, ast.Call) and isinstance(base.func, ast.Name) and base.func.id == 'super':
        continue
      if node.attr in ALLOWED_PRIVATE or node.attr in own:
        continue
      out.append(f'{os.path.relpath(path, ROOT)}:{node.lineno}: .{node.attr}')
    if isinstance(node, ast.ImportFrom):
      out += [
        f'{os.path.relpath(path, ROOT)}:{node.lineno}: import {a.name}'
        for a in node.names
        if a.name.startswith('_') and not a.name.startswith('__')
      ]
  return out


def test_private_use_finder_sees_one():
  import tempfile

  with tempfile.NamedTemporaryFile('w', suffix='.py', delete=False) as f:
    f.write(
      'from x import _y\nimport crawler\nt = crawler._GOAL\nclass A:\n  def _g(self):\n    return self._z\n'
      '  @classmethod\n  def h(cls, other):\n    return other._g(), other._w\n'
    )
  try:
    assert sorted(u.split(': ')[1] for u in private_uses(f.name)) == ['._GOAL', '._w', 'import _y']
  finally:
    os.remove(f.name)


@pytest.mark.parametrize('module', sorted(modules()))
def test_no_module_uses_another_modules_private_names(module):
  assert private_uses(modules()[module]) == []


def test_every_benchmark_script_runs_its_main():
  """Each benchmarks/*.py is a command: run as a script it calls its main (a script without the block would
  exit 0 having done nothing)."""
  folder = os.path.join(ROOT, 'benchmarks')
  for f in sorted(os.listdir(folder)):
    if f.endswith('.py'):
      tree = ast.parse(open(os.path.join(folder, f)).read())
      mains = [
        n
        for n in tree.body
        if isinstance(n, ast.If) and ast.unparse(n.test) == "__name__ == '__main__'" and 'main(' in ast.unparse(n)
      ]
      assert mains, f'benchmarks/{f} never calls its main'
