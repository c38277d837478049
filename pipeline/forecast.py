"""Open-loop forecasts of the world model from recorded agent steps (no simulator)."""

import numpy as np
import torch


def step_rows(n_steps, k, n_trace):
  """Control-step rows where each agent step starts; the last step may be cut short by the episode end."""
  return np.minimum(np.arange(n_steps) * k, n_trace - 1)


@torch.no_grad()
def open_loop(agent, episodes, n_filter):
  """Filter agent steps 0 .. n_filter - 1 of each episode with the posterior's mean, then predict open loop
  (the prior's mean) under the recorded model inputs. episodes: lists of steps (dict(obs, prev_action)),
  cut to the shortest. Returns the latent states (B, T, S), the physical block's positions and velocities
  (B, T, N) each if the model is grounded (else None), and the decoded readings {'imu', 'tof'} (B, T, dim)
  in the observations' units, with 'reward' (B, T) decoded, and 'body' (B, T, code) where the model has a
  body-identification head."""
  wm, dev = agent.wm, agent.device
  T = min(len(e) for e in episodes)
  t = lambda xs: torch.as_tensor(np.stack(xs).astype(np.float32), device=dev)
  state = wm.initial(len(episodes))
  latents, pos, vel, preds = [], [], [], {'imu': [], 'tof': [], 'reward': []}
  if wm.dec_body is not None:
    preds['body'] = []
  for i in range(T):
    rows = [e[i] for e in episodes]
    action = t([r['obs']['u'] for r in rows]) if agent.force_input else t([r['prev_action'] for r in rows])
    if i < n_filter:
      imu = t([agent.norm['imu'](r['obs']['imu']) for r in rows])
      tof = t([agent.norm['tof'](r['obs']['tof']) for r in rows])
      first = torch.full((len(rows),), float(i == 0), device=dev)
      state, _, _ = wm.obs_step(state, action, imu, tof, first, sample=False)
    else:
      state, _ = wm.img_step(state, action, sample=False)
    f = wm.feat(state)
    latents.append(state['s'].cpu().numpy())
    if wm.grounded:
      x, v = wm.dec_tof.kinematics(state['s'])
      pos.append(x.cpu().numpy())
      vel.append(v.cpu().numpy())
    for k, dec in (('imu', wm.decode_imu), ('tof', wm.dec_tof)):
      preds[k].append(agent.norm[k].denormalize(dec(f).cpu().numpy()))
    preds['reward'].append(wm.dec_reward(f)[:, 0].cpu().numpy())
    if wm.dec_body is not None:
      preds['body'].append(wm.dec_body(f).cpu().numpy())
  stack = lambda xs: np.stack(xs, 1)
  grounded = (stack(pos), stack(vel)) if wm.grounded else (None, None)
  return stack(latents), *grounded, {k: stack(v) for k, v in preds.items()}
