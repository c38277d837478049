"""Offscreen gait videos: roll out a gait (or any policy) and write an mp4 with imageio.

python -m crawler_env.video --gait 0 1 0 0 0 20 --out gait.mp4 [--xml FILE] [--seconds 3]
"""

import argparse

import imageio.v2 as imageio
import numpy as np

import crawler_env
from crawler_env import gait


def rollout_frames(env, policy, seconds, width=480, height=360, camera='track', fps=50):
  """Steps a dm_control crawler env under policy(observation) -> action; returns frames and states
  (rows: time, every mass's displacement from the tail, centre of mass)."""
  dt = env.control_timestep()
  every = max(1, int(round(1.0 / (fps * dt))))
  ts = env.reset()
  frames, states = [], []
  for i in range(int(round(seconds / dt))):
    if i % every == 0:
      frames.append(env.physics.render(height, width, camera_id=camera))
    ts = env.step(policy(ts.observation))
    states.append(np.concatenate([[env.physics.data.time], env.physics.positions(), env.physics.center_of_mass()[:1]]))
    if ts.last():
      frames.append(env.physics.render(height, width, camera_id=camera))
      break
  return frames, np.array(states)


GHOST_RGBA = (0.9, 0.2, 0.2, 0.45)


def ghost_frames(physics, x_true, x_ghost, labels=None, width=480, height=360, camera='track'):
  """Frames of the crawler placed at displacements x_true (T, N), with a translucent copy of its masses'
  geoms at x_ghost (T, N) (e.g. a model's forecast) and a caption per frame. The physics' state is restored."""
  import mujoco
  from PIL import Image, ImageDraw

  m, d = physics.model.ptr, physics.data.ptr
  body, saved = physics.body, physics.get_state().copy()
  owner = {b: i for i, b in enumerate(body.body_ids)}
  frames = []
  with mujoco.Renderer(m, height, width) as r:
    for f, (xt, xg) in enumerate(zip(x_true, x_ghost)):
      d.qpos[body.qpos_adr] = xt
      d.qvel[:] = 0.0
      mujoco.mj_forward(m, d)
      r.update_scene(d, camera)
      scn = r.scene
      for g in range(scn.ngeom):
        geom = scn.geoms[g]
        i = owner.get(int(m.geom_bodyid[geom.objid])) if geom.objtype == mujoco.mjtObj.mjOBJ_GEOM else None
        if i is None or scn.ngeom >= scn.maxgeom:
          continue
        pos = np.array(geom.pos)
        pos[0] += xg[i] - xt[i]
        mujoco.mjv_initGeom(scn.geoms[scn.ngeom], geom.type, geom.size, pos, geom.mat.flatten(), np.array(GHOST_RGBA))
        scn.ngeom += 1
      img = r.render()
      if labels is not None:
        im = Image.fromarray(img)
        ImageDraw.Draw(im).text((8, 8), labels[f], fill=(0, 0, 0))
        img = np.asarray(im)
      frames.append(img)
  physics.set_state(saved)
  physics.forward()
  return frames


def write_mp4(path, frames, fps=50):
  with imageio.get_writer(path, fps=fps, codec='libx264', quality=7, macro_block_size=8) as w:
    for f in frames:
      w.append_data(f)
  return path


def gait_video(path, params, xml_file=None, seconds=3.0, fps=50, **render_kw):
  """Writes an mp4 of a fixed gait on a clean-sensor env; returns the rollout states."""
  env = crawler_env.load(xml_file, sensor_noise=False, n_harmonics=gait.n_harmonics_of(len(params)))
  params = np.asarray(params, dtype=float)
  frames, states = rollout_frames(env, lambda obs: params, seconds, fps=fps, **render_kw)
  write_mp4(path, frames, fps)
  return states


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument(
    '--gait',
    type=float,
    nargs='+',
    default=[0.16, 0.6, 0.56, -0.6, -0.58, 19.5],
    help=f'gait parameters {" ".join(gait.names())} (dphi before omega on an N > 2 body)',
  )
  p.add_argument('--xml', default=None, help='crawler MJCF (default: the shipped body)')
  p.add_argument('--out', default='gait.mp4')
  p.add_argument('--seconds', type=float, default=3.0)
  p.add_argument('--fps', type=int, default=50)
  a = p.parse_args(argv)
  if len(a.gait) < 4:
    p.error('--gait needs A0, N sines, N cosines, [dphi on a body with several actuators,] omega')
  try:
    states = gait_video(a.out, a.gait, a.xml, a.seconds, a.fps)
  except ValueError as e:  # a gait of the wrong size for the body, or a broken body (CrawlerModelError)
    p.error(str(e))
  print(f'wrote {a.out}: {len(states) * 0.01:.2f} s, centre of mass moved {states[-1, -1]:.3f} m')


if __name__ == '__main__':
  main()
