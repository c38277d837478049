import imageio.v2 as imageio
import numpy as np

from crawler_env import video


def test_gait_video_has_moving_frames(tmp_path):
  path = tmp_path / 'gait.mp4'
  states = video.gait_video(str(path), [0.16, 0.6, 0.56, -0.6, -0.58, 19.5], seconds=1.0, fps=25)
  frames = np.array([f for f in imageio.get_reader(str(path))])
  assert frames.shape[0] >= 24 and frames.shape[-1] == 3
  assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 1.0
  assert states[-1, 3] > 0.05   # centre of mass moved


def test_cli_writes_file(tmp_path, capsys):
  out = tmp_path / 'cli.mp4'
  video.main(['--gait', '0', '0.8', '0', '0', '0', '22', '--seconds', '0.3', '--out', str(out)])
  assert out.stat().st_size > 1000 and 'centre of mass moved' in capsys.readouterr().out
