"""The benchmark scripts that hold their own code (benchmarks/NAME.py), loaded as modules for the tests."""

import importlib.util
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def load(name):
  """benchmarks/NAME.py as the module `benchmarks_NAME` (loaded once)."""
  key = f'benchmarks_{name}'
  if key not in sys.modules:
    spec = importlib.util.spec_from_file_location(key, os.path.join(ROOT, 'benchmarks', f'{name}.py'))
    module = importlib.util.module_from_spec(spec)
    sys.modules[key] = module
    spec.loader.exec_module(module)
  return sys.modules[key]
