"""Writes the reference of the LCM parity test (crates/model/tests/fixtures/lcm_diffusers.json):
diffusers' LCMScheduler as MotionLCM and the Sketch2Anim release configure it (1000 training steps,
scaled-linear betas 0.00085..0.012, set_alpha_to_one False, original_inference_steps 50), and the
official guidance-scale embedding, imported from the official source at OFFICIAL_SRC.

- timesteps and boundary scalings for 1, 2, 4 and 8 steps;
- one full 2- and one 4-step trajectory from a fixed z_T with a fixed noise function
  eps(z, t) = 0.3 z + 0.1 sin(0.01 t + 0.5 j) (j the flat element index), the between-step noise
  fixed too (diffusers' draw is replaced by n_s,j = cos(1.3 j + 0.7 s));
- get_guidance_scale_embedding of w - 1 for w in (1, 2, 7.5, 15), width 256.

    OFFICIAL_SRC=/path/to/Sketch2Animation python scripts/lcm_reference.py OUT.json

The commit recorded is `git rev-parse HEAD` of OFFICIAL_SRC, or OFFICIAL_COMMIT where the copy
is not a git checkout.
"""
import json
import os
import subprocess
import sys

import diffusers
import torch
from diffusers import LCMScheduler
from diffusers.schedulers import scheduling_lcm

SHAPE = (2, 1, 8)


def scheduler():
    return LCMScheduler(num_train_timesteps=1000, beta_start=0.00085, beta_end=0.012,
                        beta_schedule="scaled_linear", clip_sample=False, set_alpha_to_one=False,
                        original_inference_steps=50, prediction_type="epsilon")


def flat_index():
    return torch.arange(SHAPE[0] * SHAPE[1] * SHAPE[2], dtype=torch.float32).reshape(SHAPE)


def eps_fn(z, t):
    return 0.3 * z + 0.1 * torch.sin(0.01 * float(t) + 0.5 * flat_index())


def trajectory(steps):
    s = scheduler()
    s.set_timesteps(steps)
    z = torch.sin(0.37 * flat_index() + 0.2)
    drawn = {"n": 0}

    def fixed_noise(shape, generator=None, device=None, dtype=None, **_):
        k = drawn["n"]
        drawn["n"] += 1
        return torch.cos(1.3 * flat_index() + 0.7 * k).to(dtype)

    scheduling_lcm.randn_tensor = fixed_noise
    out = {"z_T": z.flatten().tolist(), "steps": []}
    for t in s.timesteps:
        res = s.step(eps_fn(z, int(t)), t, z)
        out["steps"].append({"t": int(t), "prev": res.prev_sample.flatten().tolist(),
                             "denoised": res.denoised.flatten().tolist()})
        z = res.prev_sample
    return out


def main(path):
    src = os.environ["OFFICIAL_SRC"]
    sys.path.insert(0, src)
    from mld.utils.utils import get_guidance_scale_embedding
    commit = subprocess.run(["git", "-C", src, "rev-parse", "HEAD"], capture_output=True,
                            text=True).stdout.strip() or os.environ.get("OFFICIAL_COMMIT", "unknown")
    timesteps = {}
    for n in (1, 2, 4, 8):
        s = scheduler()
        s.set_timesteps(n)
        ts = [int(t) for t in s.timesteps]
        timesteps[str(n)] = {"timesteps": ts, "c_skip": [], "c_out": []}
        for t in ts:
            c_skip, c_out = s.get_scalings_for_boundary_condition_discrete(t)
            timesteps[str(n)]["c_skip"].append(float(c_skip))
            timesteps[str(n)]["c_out"].append(float(c_out))
    ws = [1.0, 2.0, 7.5, 15.0]
    emb = get_guidance_scale_embedding(torch.tensor(ws) - 1, embedding_dim=256)
    fixture = {
        "generator": f"scripts/lcm_reference.py, diffusers {diffusers.__version__}, torch {torch.__version__}, "
                     f"official source {commit}",
        "shape": list(SHAPE),
        "timesteps": timesteps,
        "trajectories": {"2": trajectory(2), "4": trajectory(4)},
        "guidance_embedding": {"w": ws, "dim": 256, "values": emb.tolist()},
    }
    with open(path, "w") as f:
        json.dump(fixture, f)


if __name__ == "__main__":
    main(sys.argv[1])
