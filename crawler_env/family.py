"""A family of crawler bodies: ranges of the generator's parameters in one JSON file, a body drawn per episode.

  {"segments": 2, "mass": [0.15, 0.7], "stiffness": {"log": [5, 500]}, "damping": [0.05, 0.2],
   "rest_length": 0.1, "friction_amplitude": [0.7, 2.5], "friction_anisotropy": 2.0}

A number is fixed, [lo, hi] is uniform, {"log": [lo, hi]} log-uniform. Per-mass fields (mass,
friction_amplitude) draw each mass on its own, per-link fields (stiffness, damping, rest_length) each link.
`resonance` (rad/s, per link) may stand in for stiffness: each link's stiffness is then mu w^2, mu the
reduced mass m_j m_j+1 / (m_j + m_j+1) of the two masses it joins, so the drawn quantity is the one that
sets the gait (for two masses exactly the body's natural frequency sqrt(k / mu)).
Fields left out keep the generator's defaults (`crawler_env.bodies.generate`). The segment count and the
gait box are one value each: every member has the same action size and the same map from [-1, 1]^d to
forces. Bodies are built through the generator and compiled in memory (about 30 ms each).
"""

import functools
import inspect
import json
import math
import os

import mujoco
import numpy as np

from crawler_env import bodies
from crawler_env.crawler import ASSETS_DIR, CrawlerModelError, Physics, reduced_masses

PER_MASS = ('mass', 'friction_amplitude')
PER_LINK = ('stiffness', 'damping', 'rest_length')
SCALAR = ('friction_anisotropy',)
RANGED = PER_MASS + PER_LINK + SCALAR
# Drawn in stiffness's place, and turned into it: the generator takes stiffness.
RESONANCE = 'resonance'
FIXED = ('segments', 'gait_bounds')
# Independent random streams, so training, evaluation and the held-out set never share a draw.
TRAIN_STREAM, EVAL_STREAM, HELD_OUT_STREAM = 1, 2, 3


class FamilyError(ValueError):
  """A family file that cannot describe crawler bodies; the message names the field."""


def _range(path, name, spec):
  """(kind, lo, hi) of one field: 'fixed', 'uniform' or 'log'."""
  kind, v = 'fixed', spec
  if isinstance(spec, dict):
    if set(spec) != {'log'}:
      raise FamilyError(f'{path}: {name}: a dict range must be {{"log": [lo, hi]}}, got {spec!r}')
    kind, v = 'log', spec['log']
  if isinstance(v, (list, tuple)):
    if len(v) != 2:
      raise FamilyError(f'{path}: {name}: a range is [lo, hi], got {v!r}')
    kind = 'uniform' if kind == 'fixed' else kind
    lo, hi = v
  else:
    lo = hi = v
  try:
    lo, hi = float(lo), float(hi)
  except (TypeError, ValueError):
    raise FamilyError(f'{path}: {name}: needs numbers, got {spec!r}') from None
  if not (math.isfinite(lo) and math.isfinite(hi)):
    raise FamilyError(f'{path}: {name}: needs finite numbers, got {spec!r}')
  if lo > hi:
    raise FamilyError(f'{path}: {name}: the range [{lo:g}, {hi:g}] is empty (lo > hi)')
  least = 0.0 if name == 'damping' else None  # damping may be 0; every other field must be > 0
  if (least is None and lo <= 0) or (least is not None and lo < least):
    raise FamilyError(f'{path}: {name}: must be {">= 0" if least is not None else "> 0"}, got {lo:g}')
  if kind == 'log' and lo <= 0:
    raise FamilyError(f'{path}: {name}: a log range needs lo > 0, got {lo:g}')
  return kind, lo, hi


class Family:
  """The ranges of one family file; `draw(rng)` -> a body's parameters, `physics(params)` -> its Physics."""

  def __init__(self, spec, path='family'):
    if not isinstance(spec, dict):
      raise FamilyError(f'{path}: a family is a JSON object of field ranges, got {type(spec).__name__}')
    self.path = path
    unknown = sorted(set(spec) - set(RANGED) - set(FIXED) - {RESONANCE})
    if unknown:
      raise FamilyError(f'{path}: unknown field(s) {unknown}; a family may set {sorted(RANGED + FIXED + (RESONANCE,))}')
    if RESONANCE in spec and 'stiffness' in spec:
      raise FamilyError(f"{path}: resonance and stiffness both set the links' stiffness; give one of them")
    seg = spec.get('segments', 2)
    if isinstance(seg, dict):
      seg = seg.get('log', seg)
    if isinstance(seg, (list, tuple)):
      if len(set(seg)) != 1:
        raise FamilyError(
          f'{path}: segments: {seg!r} mixes bodies with different segment counts, whose action sizes would '
          'differ (one agent acts on one size); train one family per segment count'
        )
      seg = seg[0]
    if not (isinstance(seg, int) and seg >= 2):
      raise FamilyError(f'{path}: segments must be an integer >= 2, got {seg!r}')
    self.segments = seg
    gb = spec.get('gait_bounds', [0.6, 40.0])
    if not (isinstance(gb, (list, tuple)) and len(gb) == 2 and all(isinstance(x, (int, float)) for x in gb)):
      raise FamilyError(
        f'{path}: gait_bounds is one (amplitude N, omega_max rad/s) pair for the whole family (the agent maps '
        f'[-1, 1]^d to one gait box), got {gb!r}'
      )
    self.gait_bounds = [float(x) for x in gb]
    self.ranges = {k: _range(path, k, spec[k]) for k in RANGED + (RESONANCE,) if k in spec}
    self.spec = dict(spec)
    self._scene = None
    self._check_corners()

  @classmethod
  def load(cls, path):
    """The family in a JSON file (FamilyError naming the file and the problem); the checked family is kept
    per file and content, so the many views of one run check it once."""
    path = os.path.abspath(os.path.expanduser(path))
    try:
      with open(path) as f:
        text = f.read()
    except OSError as e:
      raise FamilyError(f'family file {path}: cannot read it ({e.strerror or e})') from None
    return _parsed(cls, path, text)

  def count(self, name):
    return self.segments if name in PER_MASS else (self.segments - 1 if name in PER_LINK + (RESONANCE,) else 1)

  def fields(self):
    """The flat names of a drawn body's parameters (episodes.csv's columns): mass_1 .. mass_N, stiffness_1 .."""
    return [f for name in RANGED for f in self._names(name)]

  def draw(self, rng):
    """One body's parameters from a numpy Generator: {field: value or list}; every field in RANGED."""
    out = {}
    for name in RANGED:
      # resonance is drawn in stiffness's place in the stream: a family that states stiffness draws as before
      drawn = RESONANCE if name == 'stiffness' and RESONANCE in self.ranges else name
      kind, lo, hi = self.ranges.get(drawn, ('fixed', _DEFAULTS[name], _DEFAULTS[name]))
      n = self.count(name)
      if kind == 'fixed':
        vals = [lo] * n
      elif kind == 'uniform':
        vals = rng.uniform(lo, hi, n).tolist()
      else:
        vals = np.exp(rng.uniform(math.log(lo), math.log(hi), n)).tolist()
      if drawn == RESONANCE:  # the masses come first in RANGED
        vals = stiffness_for(out['mass'], vals)
      out[name] = [round(v, 6) for v in vals] if name not in SCALAR else round(vals[0], 6)
    return out

  def flat(self, params):
    """params as a list in fields() order."""
    out = []
    for name in RANGED:
      v = params[name]
      out += v if isinstance(v, list) else [v]
    return out

  def coded_fields(self):
    """The flat names of the parameters that vary across the family (the body code's entries)."""
    return [f for name, (kind, _, _) in self._coded() for f in self._names(name)]

  def code(self, params):
    """A drawn body's varying parameters, each mapped onto [-1, 1] by its range (a log range in log space):
    what a learner told the body in training (the body-identification head) predicts."""
    out = []
    for name, (kind, lo, hi) in self._coded():
      if name == RESONANCE:
        v = np.asarray(resonance_of(params['mass'], params['stiffness']))
      else:
        v = np.atleast_1d(np.asarray(params[name], np.float64))
      if kind == 'log':
        v, lo, hi = np.log(v), math.log(lo), math.log(hi)
      out += (2.0 * (v - lo) / (hi - lo) - 1.0).tolist()
    return np.asarray(out, np.float32)

  def params_of(self, body):
    """The generator's parameters of a compiled body (`Physics.body`, any MJCF), to code a body the family
    never drew (a shipped one); FamilyError if its segment count is not the family's."""
    if body.n_masses != self.segments:
      raise FamilyError(f'{self.path}: a body of {body.n_masses} masses is not of this {self.segments}-mass family')
    return dict(
      mass=list(body.mass_list),
      friction_amplitude=np.asarray(body.friction_amplitude).tolist(),
      stiffness=list(body.stiffnesses),
      damping=list(body.dampings),
      rest_length=list(body.rest_lengths),
      friction_anisotropy=float(body.anisotropy),
    )

  def _coded(self):
    return [(n, r) for n, r in self.ranges.items() if r[0] != 'fixed' and r[2] > r[1]]

  def _names(self, name):
    return [name] if name in SCALAR else [f'{name}_{i}' for i in range(1, self.count(name) + 1)]

  def xml(self, params, scene='scene.xml'):
    """The generator's MJCF text of a drawn body."""
    return bodies.generate(self.segments, gait_bounds=self.gait_bounds, scene=scene, model='crawler_family', **params)

  def physics(self, params):
    """A checked Physics of a drawn body, compiled in memory."""
    if self._scene is None:
      with open(os.path.join(ASSETS_DIR, 'scene.xml'), 'rb') as f:
        self._scene = f.read()
    text = self.xml(params)
    try:
      model = mujoco.MjModel.from_xml_string(text, {'scene.xml': self._scene})
    except ValueError as e:
      raise CrawlerModelError(f'{self.path}: a drawn body does not compile: {e}') from None
    return Physics.from_crawler_model(model, f'{self.path} (drawn body {params})')

  def text(self, params, path, note='a body drawn'):
    """The MJCF text of a drawn body as the file at path holds it (including the shipped scene); its first
    comment names the family and the parameters."""
    text = bodies.text_for(path, self.segments, gait_bounds=self.gait_bounds, model='crawler_family', **params)
    drawn = ', '.join(f'{k} = {v}' for k, v in params.items())
    head = f'<!-- {note} from the family {os.path.basename(self.path)}, by crawler_env/family.py:\n     {drawn}. -->'
    return head + text[text.index('-->') + 3 :]

  def write(self, params, path, note='a body drawn'):
    """A drawn body as an MJCF file, for tools that take a path (`text`)."""
    return bodies.save(path, self.text(params, path, note))

  def _check_corners(self):
    """Each field at each end of its range (the others at the generator's defaults), then every field at its
    lower and at its upper end, builds a crawler; else one FamilyError naming the field or the corner."""
    at = lambda name, v: v if name in SCALAR else [v] * self.count(name)

    def build(params, what):
      params = dict(_DEFAULTS, **params)
      if RESONANCE in params:
        mass = params['mass'] if isinstance(params['mass'], list) else at('mass', params['mass'])
        params['stiffness'] = stiffness_for(mass, params.pop(RESONANCE))
      try:
        self.physics(params)
      except (ValueError, CrawlerModelError) as e:
        raise FamilyError(f'{self.path}: {what} gives no crawler: {e}') from None

    for name, (_, lo, hi) in self.ranges.items():
      for end in (lo, hi):
        build({name: at(name, end)}, f'{name} = {end:g}')
    for end, which in ((1, 'lower'), (2, 'upper')):
      build({k: at(k, r[end]) for k, r in self.ranges.items()}, f'every field at its {which} end')


# A field a family leaves out keeps the generator's default.
_DEFAULTS = {k: inspect.signature(bodies.generate).parameters[k].default for k in RANGED}


@functools.lru_cache(maxsize=16)
def _parsed(cls, path, text):
  try:
    spec = json.loads(text)
  except ValueError as e:
    raise FamilyError(f'family file {path}: not JSON ({e})') from None
  return cls(spec, path)


def stiffness_for(mass, resonance):
  """Per link, the stiffness mu w^2 (N/m) that puts the link's two-mass resonance at w (rad/s)."""
  return [mu * w * w for mu, w in zip(reduced_masses(mass), resonance)]


def resonance_of(mass, stiffness):
  """Per link, sqrt(k / mu) (rad/s): stiffness_for's inverse."""
  return [math.sqrt(k / mu) for mu, k in zip(reduced_masses(mass), stiffness)]


def rng(stream, seed):
  """The Generator of one stream (TRAIN_STREAM, EVAL_STREAM, HELD_OUT_STREAM) and seed."""
  return np.random.default_rng([int(stream), int(seed)])


def held_out(family, n, seed=0):
  """n bodies drawn on the held-out stream: the family's test set, never drawn in training or selection."""
  g = rng(HELD_OUT_STREAM, seed)
  return [family.draw(g) for _ in range(n)]
