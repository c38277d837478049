"""The actor-critic's updates in a second process, beside the world model's (Agent.train_many(overlap=True)).

Two threads of one process share Python's lock: a step's small ops spend much of their time in Python, so
the two updates on two threads kept 1.4 of 2 cores busy. A process of its own has no such lock. It holds a
replica of the agent; the caller keeps the authoritative one and sends its actor-critic state at the start
of a train_many and takes the worker's back at the end, so acting, checkpoints and evaluation never see the
worker. The world model's weights go through a memory-mapped file (one copy per step), the actor-critic's
inputs (start states and every random number, drawn by the caller) through a pipe: the worker draws nothing.
"""

import mmap
import os
import subprocess
import sys
import tempfile
import traceback
import weakref
from multiprocessing.connection import Connection

import numpy as np
import torch


def _arrays(x):
  """Tensors (nested in dicts, lists and tuples) as numpy arrays, which pickle without shared memory."""
  if isinstance(x, torch.Tensor):
    return x.detach().cpu().numpy()
  if isinstance(x, dict):
    return {k: _arrays(v) for k, v in x.items()}
  if isinstance(x, (list, tuple)):
    return type(x)(_arrays(v) for v in x)
  return x


def _tensors(x, device):
  """_arrays' inverse."""
  if isinstance(x, np.ndarray):
    return torch.from_numpy(x).to(device)
  if isinstance(x, dict):
    return {k: _tensors(v, device) for k, v in x.items()}
  if isinstance(x, (list, tuple)):
    return type(x)(_tensors(v, device) for v in x)
  return x


def _layout(tensors):
  """[(offset, dtype, shape)] of the tensors packed into one byte buffer; its size."""
  out, offset = [], 0
  for t in tensors:
    offset = -(-offset // 8) * 8
    out.append((offset, t.dtype, tuple(t.shape)))
    offset += t.numel() * t.element_size()
  return out, max(offset, 1)


def _views(buf, layout):
  """Tensors over the buffer, one per layout entry."""
  return [
    torch.frombuffer(buf, dtype=d, count=int(np.prod(shape)), offset=o).view(shape)
    if np.prod(shape)
    else torch.zeros(shape, dtype=d)
    for o, d, shape in layout
  ]


def _serve(conn):
  """The worker's loop: ('init', agent class, its args, threads, weights file, layout), then ('load', state),
  ('step', inputs), ('state',) or ('close',). The class arrives pickled by name, so this module imports
  no learner."""
  agent = weights = None
  while True:
    try:
      op, *args = conn.recv()
    except EOFError:  # the caller is gone
      return
    if op == 'close':
      return
    try:
      if op == 'init':
        cls, init_args, threads, path, layout = args
        torch.set_num_threads(threads)
        agent = cls(*init_args)
        agent.wm.requires_grad_(False)
        with open(path, 'r+b') as f:
          weights = _views(mmap.mmap(f.fileno(), 0), layout)
        conn.send(('ok', None))
      elif op == 'load':
        agent.load_ac_state(_tensors(args[0], agent.device))
        conn.send(('ok', None))
      elif op == 'step':
        with torch.no_grad():
          for mine, w in zip(agent.wm.state_dict().values(), weights):
            mine.copy_(w)
        seconds = agent.timing['actor_critic_s']
        metrics = agent.ac_step(agent.wm, _tensors(args[0], agent.device))
        conn.send(('ok', (metrics, agent.timing['actor_critic_s'] - seconds)))
      elif op == 'state':
        conn.send(('ok', _arrays(agent.ac_state())))
    except Exception:  # the caller raises it, with the worker's traceback
      conn.send(('error', traceback.format_exc()))


class ACWorker:
  """A process that runs ac_step for an agent built as cls(*init_args) (the Agent class and its own
  arguments), at `threads` intra-op threads. step() returns once its inputs are sent; result() waits for the step.

  A plain subprocess (`python -m agent.ac_worker`), not multiprocessing's spawn, which would run the
  caller's main script again in the child unless the script guards itself."""

  def __init__(self, cls, init_args, wm, threads):
    self.threads, self.device = threads, torch.device(init_args[5])
    # The model's weights: a file both processes map (in memory where /dev/shm exists), gone once both hold it.
    layout, size = _layout(wm.state_dict().values())
    try:
      fd, path = tempfile.mkstemp(prefix='crawler-wm-', dir='/dev/shm')
    except OSError:  # no shared-memory folder: a file in the temporary folder, in the page cache all the same
      fd, path = tempfile.mkstemp(prefix='crawler-wm-')
    self.weights_path = path  # unlinked once the worker maps it
    os.ftruncate(fd, size)
    self.weights = _views(mmap.mmap(fd, size), layout)
    os.close(fd)
    down_r, down_w = os.pipe()
    up_r, up_w = os.pipe()
    cmd = [sys.executable, '-m', 'agent.ac_worker', str(down_r), str(up_w)]
    self.proc = subprocess.Popen(cmd, pass_fds=(down_r, up_w), stdin=subprocess.DEVNULL)
    os.close(down_r)
    os.close(up_w)
    self.conn = _Duplex(Connection(up_r, writable=False), Connection(down_w, readable=False))
    self.busy = False
    self._finalizer = weakref.finalize(self, ACWorker._stop, self.conn, self.proc)
    try:
      self._call('init', cls, init_args, threads, path, layout)
    finally:
      os.unlink(path)

  def _call(self, *msg):
    self._send(*msg)
    return self._reply()

  def _send(self, *msg):
    try:
      self.conn.send(msg)
    except OSError as e:
      raise RuntimeError(f'the actor-critic worker process is gone (exit code {self.proc.poll()}): {e}') from None

  def _reply(self):
    try:
      status, out = self.conn.recv()
    except (EOFError, OSError):
      raise RuntimeError(f'the actor-critic worker process died (exit code {self.proc.wait()})') from None
    if status == 'error':
      raise RuntimeError(f'the actor-critic worker failed:\n{out}')
    return out

  def load(self, state):
    self._call('load', _arrays(state))

  def state(self):
    return _tensors(self._call('state'), self.device)

  def step(self, wm, inputs):
    """Starts the actor-critic step on inputs under wm's current weights (sent before this returns)."""
    assert not self.busy, 'one step at a time'
    batch, idx, start, noise = inputs
    # All the step reads of the batch: the gait clocks, and is_first for its (batch, length) shape.
    reads = {k: batch[k] for k in ('clock', 'phase', 'is_first') if k in batch}
    with torch.no_grad():
      for shared, live in zip(self.weights, wm.state_dict().values()):
        shared.copy_(live)
    self._send('step', _arrays((reads, idx, start, noise)))
    self.busy = True

  def result(self):
    """(metrics, seconds) of the step in flight."""
    self.busy = False
    return self._reply()

  @staticmethod
  def _stop(conn, proc):
    try:
      conn.send(('close',))
    except OSError:
      pass
    try:
      proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
      proc.kill()
      proc.wait()
    conn.close()

  def close(self):
    self._finalizer()


class _Duplex:
  """One connection object over two one-way pipes."""

  def __init__(self, r, w):
    self.r, self.w = r, w

  def send(self, obj):
    self.w.send(obj)

  def recv(self):
    return self.r.recv()

  def close(self):
    self.r.close()
    self.w.close()


def _main():
  r, w = int(sys.argv[1]), int(sys.argv[2])
  try:
    _serve(_Duplex(Connection(r, writable=False), Connection(w, readable=False)))
  except (BrokenPipeError, EOFError):  # the caller is gone mid-step: nothing to report to
    pass


if __name__ == '__main__':
  _main()
