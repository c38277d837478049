import imageio.v2 as imageio
import numpy as np

from crawler_env import video


def test_gait_video_has_moving_frames(tmp_path):
  path = tmp_path / 'gait.mp4'
  states = video.gait_video(str(path), [0.16, 0.6, 0.56, -0.6, -0.58, 19.5], seconds=1.0, fps=25)
  frames = np.array([f for f in imageio.get_reader(str(path))])
  assert frames.shape[0] >= 24 and frames.shape[-1] == 3
  assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 1.0
  assert states[-1, 3] > 0.05  # centre of mass moved


def test_cli_writes_file(tmp_path, capsys):
  out = tmp_path / 'cli.mp4'
  video.main(['--gait', '0', '0.8', '0', '0', '0', '22', '--seconds', '0.3', '--out', str(out)])
  assert out.stat().st_size > 1000 and 'centre of mass moved' in capsys.readouterr().out


def test_cli_on_a_three_segment_body_and_a_gait_of_the_wrong_size(tmp_path, capsys):
  import pytest

  import crawler_env

  xml = crawler_env.variants()['crawler3']
  out = tmp_path / 'c3.mp4'
  # The three-segment oracle's travelling wave (docs/results.md): 0.5 m in 2.10 s.
  video.main(
    [
      '--xml',
      xml,
      '--gait',
      '0.44',
      '0.47',
      '0.57',
      '0.59',
      '-0.59',
      '1.64',
      '14.12',
      '--seconds',
      '2.0',
      '--out',
      str(out),
      '--fps',
      '10',
    ]
  )
  moved = float(capsys.readouterr().out.split('moved ')[1].split(' m')[0])
  assert 0.45 < moved < 0.5
  with pytest.raises(SystemExit):
    video.main(['--xml', xml, '--gait', '0', '0.8', '0', '0', '0', '22', '--out', str(tmp_path / 'x.mp4')])
  assert 'must have shape (7,)' in capsys.readouterr().err
