"""The wheel: the project's packages and assets, the two commands, no generic top-level module."""

import configparser
import os
import shutil
import subprocess
import sys
import zipfile

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope='module')
def wheel(tmp_path_factory):
  out = tmp_path_factory.mktemp('wheel')
  # Built from a copy: setuptools writes build/ and egg-info beside the sources, and the tree stays as it is.
  src = out / 'src'
  skip = shutil.ignore_patterns('.*', 'runs', 'build', 'dist', 'docs', 'tests', '*.egg-info', '__pycache__')
  shutil.copytree(ROOT, src, ignore=skip)
  cmd = [sys.executable, '-m', 'pip', 'wheel', str(src), '--no-deps', '--no-build-isolation', '-q', '-w', str(out)]
  r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
  assert r.returncode == 0, r.stderr[-2000:]
  (path,) = [p for p in out.iterdir() if p.suffix == '.whl']
  with zipfile.ZipFile(path) as z:
    yield z.namelist(), {n: z.read(n).decode() for n in z.namelist() if n.endswith('entry_points.txt')}


def test_the_wheel_holds_the_packages_and_no_generic_top_level_module(wheel):
  names, _ = wheel
  top = {n.split('/')[0] for n in names if not n.split('/')[0].endswith(('.dist-info', '.data'))}
  assert top == {'crawler_env', 'agent', 'rundir', 'pipeline', 'baselines'}
  assert 'crawler_env/assets/crawler.xml' in names and 'crawler_env/assets/families/crawler2.json' in names
  assert any(n.startswith('baselines/shipped/limit/') for n in names)  # the shipped bodies' references


def test_the_wheel_installs_the_two_commands_on_the_mains_the_doors_call(wheel):
  _, entry = wheel
  (text,) = entry.values()
  ep = configparser.ConfigParser()
  ep.read_string(text)
  scripts = dict(ep['console_scripts'])
  assert scripts['crawler-train'] == 'pipeline.cli:train_main'
  assert scripts['crawler-evaluate'] == 'pipeline.cli:evaluate_main'
  for door, main in (('train.py', 'train_main'), ('evaluate.py', 'evaluate_main')):
    with open(os.path.join(ROOT, door)) as f:
      assert f'from pipeline.cli import {main}' in f.read()
