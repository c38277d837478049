"""benchmarks/readme.py finds the README's training line and splits it where training starts."""

import pytest

from bench.readme import readme_command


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
  assert 'pip install torch==2.13.0' in install and training.startswith('MUJOCO_GL=egl python train.py')
