"""Gymnasium face of the crawler: flat sensor observation, true state in info."""

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from crawler_env import crawler

ENV_ID = 'crawler_env/Crawler-v0'
# The agent's interface (crawler_env.agent_view.AgentViewEnv): a gait in [-1, 1]^6 held for K steps.
GAIT_ENV_ID = 'crawler_env/CrawlerGait-v0'
OBS_KEYS = ('imu', 'tof')


class CrawlerEnv(gym.Env):
  """obs = (IMU of every mass, TOF of every mass), tail first; success terminates, 200 s truncates.
  info: the true state (strain and strain_velocity per link; floats on the two-mass body)."""

  metadata = {'render_modes': ['rgb_array'], 'render_fps': 100}

  def __init__(
    self,
    xml_file=None,
    action_mode='gait',
    sensor_noise=True,
    process_noise=None,
    render_mode=None,
    time_limit=crawler.DEFAULT_TIME_LIMIT,
    width=480,
    height=360,
    camera='track',
    **task_kwargs,
  ):
    if render_mode not in (None, 'rgb_array'):
      raise ValueError(f'render_mode must be None or "rgb_array", got {render_mode!r}')
    self.render_mode = render_mode
    self._env = crawler.load(
      xml_file,
      action_mode=action_mode,
      sensor_noise=sensor_noise,
      process_noise=process_noise,
      time_limit=time_limit,
      **task_kwargs,
    )
    self.physics, self.task = self._env.physics, self._env.task
    spec = self._env.action_spec()
    self.action_space = spaces.Box(spec.minimum.astype(np.float32), spec.maximum.astype(np.float32), dtype=np.float32)
    self.observation_space = spaces.Box(-np.inf, np.inf, (2 * self.physics.body.n_masses,), dtype=np.float32)
    self._render_args = dict(width=width, height=height, camera_id=camera)
    self.metadata = dict(self.metadata, render_fps=int(round(1 / self._env.control_timestep())))

  @property
  def dm_env(self):
    return self._env

  def _obs(self, ts):
    return np.concatenate([ts.observation[k] for k in OBS_KEYS]).astype(np.float32)

  def _info(self):
    p, t = self.physics, self.task
    s1, w1 = p.center_of_mass()
    n = p.body.n_links
    strain = p.strain()
    s, w = strain[:n], strain[n:]
    if n == 1:
      s, w = s.item(), w.item()
    info = dict(
      com_position=s1,
      com_velocity=w1,
      strain=s,
      strain_velocity=w,
      positions=p.positions(),
      velocities=p.velocities(),
      time=p.data.time,
      u=t.u[0] if n == 1 else list(t.u),
      is_success=t.success,
    )
    info.update(t.reward_terms)
    return info

  def reset(self, *, seed=None, options=None):
    super().reset(seed=seed)
    if seed is not None:
      self.task.reseed(seed)
    elif not hasattr(self, '_seeded'):
      self.task.reseed(int(self.np_random.integers(2**31)))
    self._seeded = True
    ts = self._env.reset()
    return self._obs(ts), self._info()

  def step(self, action):
    ts = self._env.step(action)
    terminated = bool(self.task.success)
    truncated = ts.last() and not terminated
    return self._obs(ts), float(ts.reward), terminated, truncated, self._info()

  def render(self):
    if self.render_mode == 'rgb_array':
      return self.physics.render(**self._render_args)
    return None

  def close(self):
    self.physics.free()


def register():
  if ENV_ID not in gym.registry:
    gym.register(ENV_ID, entry_point='crawler_env.gym_env:CrawlerEnv')
  if GAIT_ENV_ID not in gym.registry:
    gym.register(GAIT_ENV_ID, entry_point='crawler_env.agent_view:AgentViewEnv')
