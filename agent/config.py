"""The learner's configuration: the paper's values as defaults.

The world's part (body, noise, time limits, action repeat) is `crawler_env.agent_view.WorldConfig`, the
run's (seed, schedule, evaluation, references, logging) `pipeline.config.RunConfig`; `pipeline.config`
puts the three behind one `field=value` namespace and holds the presets.
"""

import dataclasses

# The values of the learner's fields with a closed set of them.
MODEL_INPUTS = ('action', 'force')  # model_input
KL_MODES = ('dreamer', 'paper')  # kl
IMU_FORMS = ('free', 'newton')  # ground.imu_form


@dataclasses.dataclass
class GroundConfig:
  """The grounded physical block (`agent/ground.py`), switched by `on`: s1 the centre of mass, s2 the strains,
  a physical TOF decoder and a posterior that corrects measured kinematics: the centre of mass a Kalman
  filter that the accelerometers drive and the TOF innovation corrects, the strains the network's. The
  fields after the two noises are its refinements, each measured (`docs/results-latent.md`)."""

  on: bool = False
  tof_noise: float = 0.2  # m, a TOF reading's noise (the sensors' figure, paper sigma_tof): the filter's R
  # m/s, the accelerometers' error in one agent step's change of the centre of mass's velocity (their noise
  # and the motion between readings): the filter's process noise
  velocity_noise: float = 0.002
  # The TOF offsets are the mean reading at episode starts (the crawler at rest, x = 0), not learned.
  start_offsets: bool = True
  # With start_offsets: the readings of this many agent steps after a start join the mean (0: the reset's
  # only; it repeats one reading K times). The crawler moves millimetres in the first step.
  start_steps: int = 1
  # Weight of a physical IMU term (PhysicalIMU: each mass's mean reading from the strains, their rates, the
  # forces and friction) beside the MLP decoder; 0: none. It reads the forces: model_input='force'.
  imu_physics: float = 1.0
  # Its form: 'free' (a linear map per mass, friction of all velocities) or 'newton' (equal and opposite link
  # and motor pulls over the body's masses; friction of each mass's own velocity and the step's forces).
  imu_form: str = 'newton'
  imu_spring: float = 100.0  # N/m, the Newton form's starting spring (its pull sets s2's sign early)
  # Metres per unit of s2 (the strain; m/s per unit of w2; 0: the body's strain scale, the strain at which a
  # spring holds its motor's full force, 0.1 m on the paper's body, 1.25 cm on the stiff one).
  strain_unit: float = 0.0

  @classmethod
  def bare(cls, on=True):
    """The block with none of its refinements: learned offsets, no IMU term, s2 in centimetres."""
    return cls(
      on, start_offsets=False, start_steps=0, imu_physics=0.0, imu_form='free', imu_spring=10.0, strain_unit=0.01
    )

  def refinements(self):
    """{field: value} of the group's refinements: the variant it names."""
    return {k: v for k, v in dataclasses.asdict(self).items() if k not in ('on', 'tof_noise', 'velocity_noise')}


@dataclasses.dataclass
class LearnerConfig:
  """The paper's table, and what it leaves open."""

  # World model.
  deter: int = 512  # GRU output (recurrent state h)
  hidden: int = 100  # state transition, encoder, decoder layers; the GRU's input projection (1 layer)
  reward_hidden: int = 200
  embed: int = 16  # size of each of A_t (IMU) and Z_t (TOF)
  ground: GroundConfig = dataclasses.field(default_factory=GroundConfig)
  # Weight of a body-identification head (training only): the features predict the drawn body's varying
  # parameters on [-1, 1], told by a family run's replay, so the recurrent state must tell bodies apart;
  # acting never sees them. 0: none.
  body_id: float = 0.0
  free_latent: int = 12  # latent dims beside (s1, w1, s2, w2): gait phase and what physics misses
  free_bits: float = 2.0  # I, nats
  beta_dyn: float = 0.5  # beta1 on the dynamics term (trains the prior)
  beta_rep: float = 0.5  # beta1 on the representation term too, as in the paper
  beta_pred: float = 1.0  # beta2 on reconstruction + reward + continuation NLL
  model_lr: float = 1e-4
  min_std: float = 0.05
  # Actor-critic (paper: 200 x 2 layers, lr 5e-5 / 8e-5, H = 15, eta = 1e-4).
  ac_hidden: int = 200
  actor_lr: float = 5e-5
  critic_lr: float = 8e-5
  horizon: int = 15
  gamma: float = 0.95  # per agent step (0.1 s): ~2 s of look-ahead, the paper's goal time scale
  lam: float = 0.95
  entropy: float = 1e-4
  critic_ema: float = 0.02  # slow target critic for the lambda-return bootstrap
  imag_starts: int = 512  # posterior states the imagination starts from (subsampled)
  grad_clip: float = 100.0
  ac_warmup: int = 0  # gradient steps of world model alone before the actor-critic starts
  model_input: str = 'action'  # what the GRU and F2 get: 'action' (gait parameters) or 'force' (u, the paper)
  kl: str = 'dreamer'  # KL direction: 'dreamer' (DreamerV3) or 'paper' (KL[prior || post])
  # Replay (paper: batch 32 x 64).
  batch: int = 32
  seq_len: int = 64
  replay_capacity: int = 200_000
