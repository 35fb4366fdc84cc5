"""The PyTorch side of `s2a bench control`: the full 3D-conditioned generator of the paper's
configuration, timed the same way.

It mirrors `model::control`, `model::encoders` and `model::generator_loss` on the networks of
`bench_mld.py`:
- the trajectory encoder is a 9-layer skip stack and the keypose encoder a plain 6-block stack
  (a learned output token, learned positions, frames without a condition masked out);
- the ControlNet branch and the keypose adapter are copies of the denoiser's first four blocks
  (or of the whole denoiser) with one zero-initialised `Linear` per block. The ControlNet adds
  `Linear -> Linear -> zero Linear` of the trajectory token to the latent. The adapter reads the
  text grounded by a projection of the keypose token, and takes the ControlNet's residuals
  inside its own blocks. The frozen denoiser takes the adapter's.
- the loss is the diffusion MSE on epsilon plus the trajectory and keypose losses of the joints
  decoded by the frozen VAE from x0, on batch 64 x 40 frames (six trajectory joints on every
  frame, the keypose on frame 0);
- the sample is 50 DDIM steps, each the frozen denoiser without text and the controlled one with
  text and conditions (`w_c = w`), then a 40-frame decode.

Prints one JSON object per line under the bench's own names. Usage: python bench_control.py
[--threads N]
"""

import argparse
import copy
import json

import torch
from torch import nn
import torch.nn.functional as F

from bench_mld import (
    D,
    POSITIONS,
    TEXT_DIM,
    Block,
    Denoiser,
    MotionVae,
    SkipTransformer,
    ddim_alphas,
    recover_from_ric,
    seconds,
)

JOINTS, TRAJECTORY_JOINTS = 22, [0, 10, 11, 15, 20, 21]


class ConditionEncoder(nn.Module):
    def __init__(self, skip):
        super().__init__()
        self.embedding = nn.Linear(JOINTS * 3, D)
        self.token = nn.Parameter(torch.randn(1, D))
        self.positions = nn.Parameter(torch.rand(POSITIONS, D))
        if skip:
            self.stack = SkipTransformer(cross=False)
        else:
            self.blocks = nn.ModuleList(Block(False) for _ in range(6))
            self.norm = nn.LayerNorm(D, eps=1e-5)
        self.skip = skip

    def forward(self, values, mask):
        b, n = mask.shape[:2]
        x = self.embedding((values * mask[..., None]).reshape(b, n, -1))
        x = torch.cat([self.token.expand(b, 1, D), x], 1) + self.positions[: n + 1]
        pad = torch.cat([torch.zeros(b, 1, dtype=torch.bool), mask.sum(2) <= 0], 1)
        if self.skip:
            h = self.stack(x, pad)
        else:
            h = x
            for block in self.blocks:
                h = block(h, pad)
            h = self.norm(h)
        return h[:, :1]


def zero_linear():
    layer = nn.Linear(D, D)
    nn.init.zeros_(layer.weight)
    nn.init.zeros_(layer.bias)
    return layer


class Branch(nn.Module):
    """A trainable copy of the denoiser's first `blocks` blocks (all where None)."""

    def __init__(self, base, blocks):
        super().__init__()
        self.copy = copy.deepcopy(base)
        enc = self.copy.encoder
        if blocks is not None:
            enc.inputs = nn.ModuleList(list(enc.inputs)[:blocks])
            enc.middle, enc.outputs, enc.merges = None, nn.ModuleList(), nn.ModuleList()
        layers = len(enc.inputs) + (enc.middle is not None) + len(enc.outputs)
        for p in self.copy.parameters():
            p.requires_grad_(True)
        self.cond = nn.Sequential(nn.Linear(D, D), nn.Linear(D, D), zero_linear())
        self.heads = nn.ModuleList(zero_linear() for _ in range(layers))

    def residuals(self, z, t, text, incoming=()):
        outs = self.copy.encoder.blocks(self.copy.tokens(z, t, text), residuals=incoming)
        return [head(h) for head, h in zip(self.heads, outs)]


class Controlled(nn.Module):
    def __init__(self, base, blocks):
        super().__init__()
        self.base = base
        for p in base.parameters():
            p.requires_grad_(False)
        self.trajectory_encoder = ConditionEncoder(skip=True)
        self.keypose_encoder = ConditionEncoder(skip=False)
        self.controlnet = Branch(base, blocks)
        self.adapter = Branch(base, blocks)
        self.keypose_proj = nn.Linear(D, TEXT_DIM)

    def forward(self, z, t, text, c):
        traj = self.trajectory_encoder(c["trajectory"], c["trajectory_mask"])
        r = self.controlnet.residuals(z + self.controlnet.cond(traj), t, text)
        k = self.keypose_encoder(c["keypose"], c["keypose_mask"])
        grounded = text + self.keypose_proj(F.relu(k))[:, 0]
        out = self.adapter.residuals(z, t, grounded, r)
        return self.base(z, t, text, residuals=out)


def conditions(b, n):
    tm = torch.zeros(b, n, JOINTS)
    tm[:, :, TRAJECTORY_JOINTS] = 1.0
    km = torch.zeros(b, n, JOINTS)
    km[:, 0] = 1.0
    return {
        "trajectory": torch.randn(b, n, JOINTS, 3) * tm[..., None],
        "trajectory_mask": tm,
        "keypose": torch.randn(b, n, JOINTS, 3) * km[..., None],
        "keypose_mask": km,
    }


def position_loss(pred, target, mask):
    return (((pred - target) ** 2) * mask[..., None]).sum() / mask.sum().clamp_min(1)


def pose_loss(pred, target, mask):
    frames = (mask.sum(2) > 0).float().sum().clamp_min(1)
    return (((pred - target) ** 2) * mask[..., None]).sum() / frames


def train_step(vae, model, b=64, n=40):
    alphas = ddim_alphas().float()
    trainable = [p for p in model.parameters() if p.requires_grad]
    optim = torch.optim.AdamW(trainable, lr=1e-4, eps=1e-8, weight_decay=0.0)
    motion = torch.randn(b, n, 263) * 0.1
    pad = torch.zeros(b, n, dtype=torch.bool)
    text, c = torch.randn(b, TEXT_DIM), conditions(b, n)
    t = torch.linspace(0, 999, b).long()
    a = alphas[t][:, None, None]

    def step():
        with torch.no_grad():
            mean, log_var = vae.encode(motion, pad)
            z0 = mean + torch.exp(0.5 * log_var) * torch.randn_like(mean)
        eps = torch.randn_like(z0)
        z_t = a.sqrt() * z0 + (1 - a).sqrt() * eps
        out = model(z_t, t.float(), text, c)
        recon = ((out - eps) ** 2).mean()
        x0 = (z_t - (1 - a).sqrt() * out) / a.sqrt()
        joints = recover_from_ric(vae.decode(x0, pad))
        rel = joints - joints[:, :, :1]
        loss = (
            recon
            + position_loss(joints, c["trajectory"], c["trajectory_mask"])
            + pose_loss(rel, c["keypose"], c["keypose_mask"])
        )
        optim.zero_grad(set_to_none=True)
        loss.backward()
        optim.step()

    return seconds(3, step)


def sample(vae, model, n=40):
    alphas = ddim_alphas()
    steps = list(range(999, -1, -20))
    c = conditions(1, n)
    cond, empty = torch.randn(1, TEXT_DIM), torch.randn(1, TEXT_DIM)

    @torch.no_grad()
    def run():
        z = torch.randn(1, 1, D)
        for i, step in enumerate(steps):
            tt = torch.full((1,), float(step))
            e_u, e_c = model.base(z, tt, empty), model(z, tt, cond, c)
            e = e_u + 7.5 * (e_c - e_u)
            a = alphas[step]
            a_prev = alphas[steps[i + 1]] if i + 1 < len(steps) else torch.tensor(1.0)
            x0 = (z - (1 - a).sqrt() * e) / a.sqrt()
            z = (a_prev.sqrt() * x0 + (1 - a_prev).sqrt() * e).float()
        vae.decode(z, torch.zeros(1, n, dtype=torch.bool))

    return seconds(3, run)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--threads", type=int, default=2)
    torch.set_num_threads(parser.parse_args().threads)
    torch.manual_seed(0)
    vae = MotionVae().eval()  # frozen: no dropout, no gradient to its weights
    for p in vae.parameters():
        p.requires_grad_(False)
    for blocks, suffix in [(4, "paper"), (None, "whole_branches")]:
        model = Controlled(Denoiser(), blocks)
        model.train()
        step = train_step(vae, model)
        print(json.dumps({"name": f"control_train_step_batch64_40frames_{suffix}_s", "value": step, "unit": "s"}))
        model.eval()
        s = sample(vae, model)
        print(json.dumps({"name": f"control_ddim50_cfg_sample_decode40_{suffix}_s", "value": s, "unit": "s"}))


if __name__ == "__main__":
    main()
