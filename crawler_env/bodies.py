"""Crawler bodies with N segments: an MJCF generator (the names it writes are `crawler.segment_names` etc.).

  python -m crawler_env.bodies --segments 3 --out assets/variants/crawler3.xml [--mass 0.2 ...]

N point masses on slide joints in a row (base at the tail, head in front), N - 1 fixed-tendon
spring-dampers between neighbours and N - 1 motors on them (motor j pushes mass j back by -B_u u_j and
mass j - 1 forward by +B_u u_j), an accelerometer and a rangefinder on every mass. For N = 2 the output
is `assets/crawler.xml` (tests/test_bodies.py).
"""

import argparse
import math
import os

import numpy as np

from crawler_env.crawler import ASSETS_DIR, link_names, motor_names, segment_names

HALF_LENGTH = 0.02  # m, half the length of a segment's box (x)
MIN_GAP = 0.03  # m, closest the centres of neighbouring segments may come (the tendon's range)
STRETCH = 1.5  # the tendon's range stops a link at 1.5x its rest length past rest
MAST_STEP = 0.04  # m, each rangefinder sits this much above the one of the segment ahead
COM_START = 0.05  # m, world x of the centre of mass at rest (the scene's goal line is 0.5 m past it)
CTRL_LIMIT = 5.0  # N, the motors' control range


def tof_height(rank):
  """Height of a rangefinder above its segment's centre; rank = segments ahead of it. Each ray passes
  MAST_STEP above the top of the mast ahead of it, so every ray reaches the wall."""
  return 0.0 if rank == 0 else 0.06 + MAST_STEP * (rank - 1)


def _per(name, value, n):
  """A scalar or n values as n floats, each finite and > 0 (ValueError naming the field)."""
  v = np.atleast_1d(np.asarray(value, dtype=float))
  if v.size == 1:
    v = np.full(n, v.item())
  if v.size != n:
    raise ValueError(f'{name} needs 1 or {n} values, got {v.size}')
  for x in v:
    if not (math.isfinite(x) and x > 0):
      raise ValueError(f'{name} must be finite and > 0, got {x}')
  return v.tolist()


def _f(x):
  return f'{float(x):.10g}'


def _checked(
  segments,
  mass,
  stiffness,
  damping,
  rest_length,
  friction_amplitude,
  friction_anisotropy,
  friction_smoothing,
  gait_bounds,
):
  """The generator's arguments as per-mass and per-link lists (ValueError naming the first bad one)."""
  if not (isinstance(segments, (int, np.integer)) and segments >= 2):
    raise ValueError(f'segments must be an integer >= 2, got {segments!r}')
  n = int(segments)
  masses, amps = _per('mass', mass, n), _per('friction_amplitude', friction_amplitude, n)
  ks, rests = _per('stiffness', stiffness, n - 1), _per('rest_length', rest_length, n - 1)
  bs = np.atleast_1d(np.asarray(damping, dtype=float))
  bs = (np.full(n - 1, bs.item()) if bs.size == 1 else bs).tolist()
  if len(bs) != n - 1 or not all(math.isfinite(b) and b >= 0 for b in bs):
    raise ValueError(f'damping needs 1 or {n - 1} finite values >= 0, got {damping!r}')
  for j, r in enumerate(rests, 1):
    if r <= 2 * HALF_LENGTH:
      raise ValueError(
        f'rest_length of link {j} is {r} m: the segments ({2 * HALF_LENGTH} m long) would '
        f'overlap; it must be > {2 * HALF_LENGTH} m'
      )
  for name, v in (('friction_anisotropy', friction_anisotropy), ('friction_smoothing', friction_smoothing)):
    if not (math.isfinite(v) and v > 0):
      raise ValueError(f'{name} must be finite and > 0, got {v}')
  return n, masses, amps, ks, bs, rests, _per('gait_bounds', gait_bounds, 2)


def generate(
  segments=2,
  mass=0.2,
  stiffness=50.0,
  damping=0.1,
  rest_length=0.1,
  friction_amplitude=1.0,
  friction_anisotropy=2.0,
  friction_smoothing=0.01,
  imu_bias=0.05,
  gait_bounds=(0.6, 40.0),
  scene='scene.xml',
  model=None,
):
  """The MJCF text of an N-segment crawler. mass and friction_amplitude take 1 or N values;
  stiffness, damping and rest_length 1 or N - 1 (one per link, from the tail). scene: the include path."""
  n, masses, amps, ks, bs, rests, (amp_bound, omega_max) = _checked(
    segments,
    mass,
    stiffness,
    damping,
    rest_length,
    friction_amplitude,
    friction_anisotropy,
    friction_smoothing,
    gait_bounds,
  )
  x = np.concatenate([[0.0], np.cumsum(rests)])
  x = np.round(x - float(np.dot(masses, x)) / sum(masses) + COM_START, 9) + 0.0  # no -0 or 1e-18 in the file
  model = model or ('crawler' if n == 2 else f'crawler{n}')
  head = _header(n, model, scene, amps, friction_anisotropy, friction_smoothing, imu_bias, amp_bound, omega_max)
  return '\n'.join([head, *_segments(n, x, masses), *_links(n, ks, bs, rests), *_motors_and_sensors(n)])


def _header(n, model, scene, amps, friction_anisotropy, friction_smoothing, imu_bias, amp_bound, omega_max):
  """From the comment to the opening <worldbody>: options, the scene, the <custom> numbers, defaults."""
  two = n == 2
  return f"""<!-- {'Two' if two else n}-mass soft inchworm crawler (Gzenda & Chhabra, "Learning to Crawl"), written by
     `python -m crawler_env.bodies --segments {n}`.
     Numbers from the paper: m1 = m2 = 0.2 kg, k = 50 N/m, b = 0.1 N s/m, B_u = 1, F_sigma = 1.
     Choices the paper leaves open (rest length, strain range, N_f, eps_f, timestep) are
     explained in docs/model.md. -->
<mujoco model="{model}">
  <compiler angle="radian" autolimits="true"/>
  <!-- 1 ms substeps, 10 per 10 ms control step; MuJoCo contacts off: ground friction is ours. -->
  <option timestep="0.001" integrator="Euler">
    <flag contact="disable"/>
  </option>

  <include file="{scene}"/>

  <custom>
    <!-- F_sigma per mass (N), N_f, eps_f (m/s), IMU bias (m/s^2); gait box: amplitude bound (N), omega_max
         (rad/s). N_f and the gait box are calibrated by benchmarks/landscape.py --sweep (docs/model.md). -->
    <numeric name="friction_amplitude" data="{' '.join(map(_f, amps))}"/>
    <numeric name="friction_anisotropy" data="{_f(friction_anisotropy)}"/>
    <numeric name="friction_smoothing" data="{_f(friction_smoothing)}"/>
    <numeric name="imu_bias" data="{_f(imu_bias)}"/>
    <numeric name="gait_bounds" data="{_f(amp_bound)} {_f(omega_max)}"/>
  </custom>

  <default>
    <default class="segment">
      <joint type="slide" axis="1 0 0" damping="0" armature="0" limited="false"/>
      <geom type="box" size="{_f(HALF_LENGTH)} 0.03 0.02" contype="0" conaffinity="0"/>
      <site type="sphere" size="0.004" rgba="1 1 1 1"/>
    </default>
  </default>

  <worldbody>
    <!-- From the tail, at the links' rest lengths, the centre of mass at x = {_f(COM_START)}. Each rangefinder
         but the head's sits on a mast above the segments ahead of it, so every ray reaches the wall. -->"""


def _segments(n, x, masses):
  """One body per mass, from the tail: slide joint, inertia, box, IMU and TOF sites, the TOF's mast."""
  out, names = [], segment_names(n)
  colors = ['.15 .35 .8 1'] + ['.35 .55 .75 1'] * (n - 2) + ['.9 .45 .1 1']
  for i, (name, xi, m, rgba) in enumerate(zip(names, x, masses, colors)):
    h = tof_height(n - 1 - i)
    out.append(f'    <body name="{name}" pos="{_f(xi)} 0 0.02" childclass="segment">')
    out.append(f'      <joint name="{name}_x"/>')
    out.append(f'      <inertial pos="0 0 0" mass="{_f(m)}" diaginertia="1e-4 1e-4 1e-4"/>')
    out.append(f'      <geom name="{name}_geom" rgba="{rgba}"/>')
    out.append(f'      <site name="{name}_imu" pos="0 0 0"/>')
    out.append(f'      <site name="{name}_tof" pos="{_f(HALF_LENGTH)} 0 {_f(h)}" zaxis="1 0 0"/>')
    if h > 0:
      top = 0.02
      out.append(
        f'      <geom name="{name}_mast" type="cylinder" size="0.003 {_f((h - top) / 2)}" '
        f'pos="0.015 0 {_f((h + top) / 2)}" rgba="{rgba}"/>'
      )
    out.append('    </body>')
  return out


def _links(n, ks, bs, rests):
  """The spring-damper links as fixed tendons (length = strain), and the drawn soft body."""
  names, links = segment_names(n), link_names(n)
  out = ['  </worldbody>\n\n  <tendon>']
  out.append(
    '    <!-- Link j: length = x_j - x_(j-1) (its strain), rest at 0; the range keeps a '
    f'{_f(MIN_GAP * 100)} cm gap. -->'
  )
  for j, (link, k, b, r) in enumerate(zip(links, ks, bs, rests)):
    out.append(
      f'    <fixed name="{link}" stiffness="{_f(k)}" damping="{_f(b)}" springlength="0"\n'
      f'           limited="true" range="{_f(-(r - MIN_GAP))} {_f(STRETCH * r)}">'
    )
    out.append(f'      <joint joint="{names[j]}_x" coef="-1"/>')
    out.append(f'      <joint joint="{names[j + 1]}_x" coef="1"/>')
    out.append('    </fixed>')
  out.append('    <!-- Drawn only: the soft body stretching between the segments. -->')
  for j in range(n - 1):
    vis = 'body_visual' if n == 2 else f'body_visual{j + 1}'
    out.append(f'    <spatial name="{vis}" width="0.008" rgba=".3 .75 .35 1">')
    out.append(f'      <site site="{names[j]}_imu"/>')
    out.append(f'      <site site="{names[j + 1]}_imu"/>')
    out.append('    </spatial>')
  return out


def _motors_and_sensors(n):
  """One motor per link (gear -B_u), then an accelerometer and a rangefinder per mass."""
  names = segment_names(n)
  out = ['  </tendon>\n\n  <actuator>']
  out.append('    <!-- gear -B_u: +B_u u on the rear mass of the link, -B_u u on the front one. -->')
  for motor, link in zip(motor_names(n), link_names(n)):
    out.append(f'    <motor name="{motor}" tendon="{link}" gear="-1" ctrlrange="{_f(-CTRL_LIMIT)} {_f(CTRL_LIMIT)}"/>')
  out.append('  </actuator>\n\n  <sensor>')
  for name in names:
    out.append(f'    <accelerometer name="{name}_imu" site="{name}_imu"/>')
  for name in names:
    out.append(f'    <rangefinder name="{name}_tof" site="{name}_tof"/>')
  out.append('  </sensor>\n</mujoco>\n')
  return out


def text_for(path, segments=2, **kw):
  """generate(...) as the file at path holds it: the shipped scene included by a path relative to it."""
  scene = os.path.join(ASSETS_DIR, 'scene.xml')
  folder = os.path.dirname(os.path.abspath(path))
  try:
    rel = os.path.relpath(scene, folder)
  except ValueError:  # another drive
    rel = scene
  return generate(segments, scene=rel.replace(os.sep, '/'), **kw)


def save(path, text):
  """Writes an MJCF text to path (its folder made as needed); returns path."""
  os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
  with open(path, 'w') as f:
    f.write(text)
  return path


def write(path, segments=2, **kw):
  """Writes text_for(path, ...) to path."""
  return save(path, text_for(path, segments, **kw))


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--segments', type=int, default=2)
  p.add_argument('--out', required=True)
  p.add_argument('--mass', type=float, nargs='+', default=[0.2], help='kg, 1 or N values')
  p.add_argument('--stiffness', type=float, nargs='+', default=[50.0], help='N/m, 1 or N-1 values')
  p.add_argument('--damping', type=float, nargs='+', default=[0.1], help='N s/m, 1 or N-1 values')
  p.add_argument('--rest-length', type=float, nargs='+', default=[0.1], help='m, 1 or N-1 values')
  p.add_argument('--friction-amplitude', type=float, nargs='+', default=[1.0], help='N, 1 or N values')
  a = p.parse_args(argv)
  try:
    write(
      a.out,
      a.segments,
      mass=a.mass,
      stiffness=a.stiffness,
      damping=a.damping,
      rest_length=a.rest_length,
      friction_amplitude=a.friction_amplitude,
    )
  except ValueError as e:
    p.error(str(e))
  print(f'wrote {a.out}: {a.segments} segments')


if __name__ == '__main__':
  main()
