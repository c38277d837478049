"""Open-loop forecasts of the world model from recorded agent steps (no simulator)."""

import numpy as np
import torch


def step_rows(n_steps, k, n_trace):
  """Control-step rows where each agent step starts; the last step may be cut short by the episode end."""
  return np.minimum(np.arange(n_steps) * k, n_trace - 1)


@torch.no_grad()
def open_loop_forecast(agent, steps, n_filter):
  """Filter n_filter steps with the posterior, then predict open loop with the recorded actions."""
  wm, dev = agent.wm, agent.device
  t = lambda x: torch.as_tensor(np.asarray(x, np.float32), device=dev)[None]
  state = wm.initial(1)
  latents, preds = [], []
  for i, st in enumerate(steps):
    action = t(st['obs']['u'] if agent.force_input else st['prev_action'])
    if i < n_filter:
      imu, tof = t(agent.norm['imu'](st['obs']['imu'])), t(agent.norm['tof'](st['obs']['tof']))
      state, _, _ = wm.obs_step(state, action, imu, tof, torch.tensor([float(i == 0)]))
    else:
      state, _ = wm.img_step(state, action, sample=False)
    f = wm.feat(state)
    preds.append(
      {k: agent.norm[k].denormalize(dec(f)[0].cpu().numpy()) for k, dec in (('imu', wm.dec_imu), ('tof', wm.dec_tof))}
    )
    latents.append(state['s'][0, 0].item())
  return preds, np.array(latents)
