"""A few frames of a gait video as one PNG strip, for docs/figures/.

python scripts/video_frames.py RUN/gait.mp4 --out docs/figures/crawler3_gait.png [--frames 5]
"""

import argparse

import imageio.v2 as imageio
import numpy as np


def strip(path, n):
  """n frames evenly spaced over the video (first and last included), side by side, with their times."""
  reader = imageio.get_reader(path)
  fps = reader.get_meta_data().get('fps', 50)
  frames = [f for f in reader]
  reader.close()
  if not frames:
    raise SystemExit(f'error: {path} has no frames')
  idx = np.linspace(0, len(frames) - 1, min(n, len(frames))).round().astype(int)
  return [frames[i] for i in idx], [i / fps for i in idx]


def main():
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('video')
  p.add_argument('--out', required=True)
  p.add_argument('--frames', type=int, default=5)
  p.add_argument('--title', default='')
  a = p.parse_args()
  import matplotlib

  matplotlib.use('Agg')
  import matplotlib.pyplot as plt

  frames, times = strip(a.video, a.frames)
  fig, axes = plt.subplots(1, len(frames), figsize=(2.6 * len(frames), 2.4))
  for ax, f, t in zip(np.atleast_1d(axes), frames, times):
    ax.imshow(f)
    ax.set_title(f't = {t:.2f} s', fontsize=8)
    ax.axis('off')
  if a.title:
    fig.suptitle(a.title, fontsize=9)
  fig.tight_layout()
  fig.savefig(a.out, dpi=110)
  print(f'wrote {a.out}: {len(frames)} frames')


if __name__ == '__main__':
  main()
