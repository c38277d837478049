"""benchmarks/readme.py finds the README's training line and splits it where training starts."""

import json

import pytest
from benchmark_scripts import load

readme_command = load('readme').readme_command


def test_the_readme_line_splits_into_install_and_training(tmp_path):
  readme = tmp_path / 'README.md'
  readme.write_text(
    'x\n```bash\n  python3 -m venv .venv && pip install -e . && MUJOCO_GL=egl python train.py --logdir r --preset cpu\n'
    '```\n'
    'python -m pytest -q && pip install -e .\n'
  )
  install, training, line = readme_command(str(readme))
  assert install == 'python3 -m venv .venv && pip install -e .'
  assert training == 'MUJOCO_GL=egl python train.py --logdir r --preset cpu'
  assert line == f'{install} && {training}'
  readme.write_text('pip install -e . && python train.py a\npip install x && python train.py b\n')
  with pytest.raises(SystemExit, match='found 2'):
    readme_command(str(readme))


def test_the_shipped_readme_has_its_line():
  install, training, _ = readme_command()
  # The pinned CPU torch first (a bare torch requirement would fetch a CUDA build), without byte-compiling.
  assert install.index('pip install --no-compile torch==2.13.0') < install.index('pip install --no-compile -e .')
  assert training.startswith('MUJOCO_GL=egl python train.py')


def _record(**over):
  """A readme record as `main` writes it (the latent fields left to `over`)."""
  rec = dict(
    commit='abcdef1234567',
    made='2026-12-16 13:00',
    total_s=540.0,
    install_s=150.0,
    profile=dict(references_s=10.0, training_total_s=370.0, final_evaluation_total_s=20.0, total_s=390.0),
    time_to_goal_s=1.5,
    time_to_goal_p90_s=1.53,
    limit_ratio=1.5 / 1.33,
    mj_steps_per_s=200000.0,
  )
  return dict(rec, **over)


def _table(tmp_path, monkeypatch, rec):
  """The page's lines made from rec alone, against a current limit of 1.25 s, and rec's row."""
  from pipeline import references

  (tmp_path / 'a.json').write_text(json.dumps(rec))
  monkeypatch.setattr(references, 'limit_s', lambda cfg, compute=True: 1.25)
  lines = load('readme').table(str(tmp_path)).splitlines()
  return lines, next(line for line in reversed(lines) if line.startswith('| abcdef1'))


def test_the_table_gives_each_records_parts_and_ratios(tmp_path, monkeypatch):
  lines, row = _table(tmp_path, monkeypatch, _record())
  # Its commit is no commit of this history: the page says its figures are other code's.
  assert lines[-1].startswith('Code: 0 of 1 records') and '1 at commits not in this history' in lines[-1]
  # A record from before the latent columns shows none.
  parts = '| abcdef1 | 2026-12-16 13:00 | 9.0 | 150 | 10 | 360 | 20 | 1.50 | 1.13 | 1.20 | 1.02 | 200,000 |'
  assert row == parts + ' – | – | – / – |'


def test_a_record_keeps_the_latent_figures_of_eval_json(tmp_path, monkeypatch):
  mod = load('readme')
  ev = dict(
    latent=dict(
      grounded=True, com_residual_m=0.0071, com_filter_error_m=0.012, forecast_com_error_m={'1': 0.0094, '2': 0.0625}
    )
  )
  got = mod.latent_figures(ev)
  assert got == dict(
    grounded=True, s1_fit_residual_m=0.0071, s1_error_m=0.012, forecast_com_1s_m=0.0094, forecast_com_2s_m=0.0625
  )
  # A plain run's eval.json has no filter error; one without `latent` has nothing.
  assert mod.latent_figures(dict(latent=dict(grounded=False, com_residual_m=0.2)))['s1_error_m'] is None
  assert mod.latent_figures({}) == dict.fromkeys(['grounded', *(f for f, _ in mod.LATENT)])
  _, row = _table(tmp_path, monkeypatch, _record(**got))
  assert row.endswith('| 200,000 | true | 0.7 | 0.9 / 6.2 |')
