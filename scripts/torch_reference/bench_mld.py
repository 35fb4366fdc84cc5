"""The PyTorch side of `s2a bench mld`: the same paper-configuration shapes, timed the same way.

The networks mirror `crates/model` (see `model::skip`, `model::vae`, `model::denoiser`):
post-norm blocks (self-attention, cross-attention in decoder blocks, a GELU feed-forward, each
sub-layer `x = LN(x + Dropout(f(x)))`, dropout 0.1), U-Net long skips merged by `Linear(2d -> d)`,
d 256, ff 1024, 4 heads, 9 layers per stack, a latent of one token. The VAE step is the
workspace's loss (SmoothL1 of the features and of the joints recovered from them, KL 1e-4), the
denoiser step an MSE on one latent token with the text as a token, the sample 50 DDIM steps with
classifier-free guidance (a batch of 2 per step) and a 40-frame decode. AdamW with eps 1e-8 and no weight decay, as the
bench. Each timing is the median of timed calls after one warm-up call.

Prints one JSON object per line, {"name", "value", "unit"}, under the bench's own names.
Usage: python bench_mld.py [--threads N]
"""

import argparse
import json
import math
import statistics
import time

import torch
from torch import nn
import torch.nn.functional as F

D, FF, HEADS, LAYERS, DROPOUT = 256, 1024, 4, 9, 0.1
FEATURES, TEXT_DIM, POSITIONS = 263, 384, 500


class Block(nn.Module):
    def __init__(self, cross):
        super().__init__()
        self.attn = nn.MultiheadAttention(D, HEADS, dropout=DROPOUT, batch_first=True)
        self.norm_self = nn.LayerNorm(D, eps=1e-5)
        self.cross = nn.MultiheadAttention(D, HEADS, dropout=DROPOUT, batch_first=True) if cross else None
        self.norm_cross = nn.LayerNorm(D, eps=1e-5) if cross else None
        self.ff = nn.Sequential(nn.Linear(D, FF), nn.GELU(), nn.Dropout(DROPOUT), nn.Linear(FF, D))
        self.norm_ff = nn.LayerNorm(D, eps=1e-5)
        self.drop = nn.Dropout(DROPOUT)

    def forward(self, x, pad=None, memory=None):
        a = self.attn(x, x, x, key_padding_mask=pad, need_weights=False)[0]
        x = self.norm_self(x + self.drop(a))
        if self.cross is not None and memory is not None:
            a = self.cross(x, memory, memory, need_weights=False)[0]
            x = self.norm_cross(x + self.drop(a))
        return self.norm_ff(x + self.drop(self.ff(x)))


class SkipTransformer(nn.Module):
    def __init__(self, cross):
        super().__init__()
        n = LAYERS // 2
        self.inputs = nn.ModuleList(Block(cross) for _ in range(n))
        self.middle = Block(cross)
        self.outputs = nn.ModuleList(Block(cross) for _ in range(n))
        self.merges = nn.ModuleList(nn.Linear(2 * D, D) for _ in range(n))
        self.norm = nn.LayerNorm(D, eps=1e-5)

    def blocks(self, x, pad=None, memory=None, residuals=()):
        """Every block's output in order, residual `i` added after block `i` (a ControlNet's)."""
        outs = []

        def add(h):
            i = len(outs)
            outs.append(h + residuals[i] if i < len(residuals) else h)
            return outs[-1]

        for block in self.inputs:
            x = add(block(x, pad, memory))
        if self.middle is not None:
            x = add(self.middle(x, pad, memory))
        n = len(self.inputs)
        for k, (block, merge) in enumerate(zip(self.outputs, self.merges)):
            x = add(block(merge(torch.cat([x, outs[n - 1 - k]], -1)), pad, memory))
        return outs

    def forward(self, x, pad=None, memory=None, residuals=()):
        return self.norm(self.blocks(x, pad, memory, residuals)[-1])


class MotionVae(nn.Module):
    def __init__(self):
        super().__init__()
        self.embedding = nn.Linear(FEATURES, D)
        self.tokens = nn.Parameter(torch.randn(2, D))
        self.positions = nn.Parameter(torch.rand(POSITIONS, D))
        self.encoder = SkipTransformer(cross=False)
        self.query_positions = nn.Parameter(torch.rand(POSITIONS, D))
        self.decoder = SkipTransformer(cross=True)
        self.head = nn.Linear(D, FEATURES)

    def encode(self, x, pad):
        b, t, _ = x.shape
        h = torch.cat([self.tokens.expand(b, 2, D), self.embedding(x)], 1) + self.positions[: t + 2]
        pad = torch.cat([torch.zeros(b, 2, dtype=torch.bool), pad], 1)
        h = self.encoder(h, pad)
        return h[:, :1], h[:, 1:2]

    def decode(self, z, pad):
        b, t = pad.shape
        queries = self.query_positions[:t].expand(b, t, D)
        return self.head(self.decoder(queries, pad, z)) * (~pad).unsqueeze(-1)


def qrot(q, v):
    """Rotates `v` (..., 3) by unit quaternions `q` (..., 4), w first."""
    qv = q[..., 1:]
    uv = torch.cross(qv, v, dim=-1)
    return v + 2 * (q[..., :1] * uv + torch.cross(qv, uv, dim=-1))


def recover_from_ric(data, joints=22):
    """HumanML3D's joints (..., T, 22, 3) from 263-dim features (..., T, 263)."""
    angle = torch.cumsum(F.pad(data[..., :-1, 0], (1, 0)), -1)
    zeros = torch.zeros_like(angle)
    inverse = torch.stack([torch.cos(angle), zeros, -torch.sin(angle), zeros], -1)
    step = F.pad(data[..., :-1, 1:3], (0, 0, 1, 0))
    step = torch.stack([step[..., 0], torch.zeros_like(step[..., 0]), step[..., 1]], -1)
    root = torch.cumsum(qrot(inverse, step), -2)
    root = torch.stack([root[..., 0], data[..., 3], root[..., 2]], -1)
    local = data[..., 4 : 4 + (joints - 1) * 3].reshape(*data.shape[:-1], joints - 1, 3)
    local = qrot(inverse.unsqueeze(-2).expand(*local.shape[:-1], 4), local)
    local = local + torch.stack([root[..., 0], zeros, root[..., 2]], -1).unsqueeze(-2)
    return torch.cat([root.unsqueeze(-2), local], -2)


def masked_smooth_l1(a, b, valid):
    per = F.smooth_l1_loss(a, b, reduction="none").flatten(2).mean(-1)
    return (per * valid).sum() / valid.sum()


class Denoiser(nn.Module):
    def __init__(self):
        super().__init__()
        self.time_in, self.time_out = nn.Linear(D, D), nn.Linear(D, D)
        self.text_proj = nn.Linear(TEXT_DIM, D)
        self.positions = nn.Parameter(torch.rand(POSITIONS, D))
        self.encoder = SkipTransformer(cross=False)
        half = D // 2
        self.register_buffer("freqs", torch.exp(-math.log(10_000) * torch.arange(half) / half))

    def tokens(self, z, t, text):
        args = t[:, None] * self.freqs[None]
        time = self.time_out(F.silu(self.time_in(torch.cat([args.cos(), args.sin()], 1))))
        x = torch.cat([z, time[:, None], self.text_proj(F.relu(text))[:, None]], 1)
        return x + self.positions[: x.shape[1]]

    def forward(self, z, t, text, residuals=()):
        return self.encoder(self.tokens(z, t, text), residuals=residuals)[:, :1]


def seconds(runs, f):
    f()
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        f()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def ddim_alphas(steps=1000, beta_start=0.00085, beta_end=0.012):
    betas = torch.linspace(beta_start**0.5, beta_end**0.5, steps, dtype=torch.float64) ** 2
    return torch.cumprod(1 - betas, 0)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--threads", type=int, default=2)
    threads = parser.parse_args().threads
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    out = []

    def emit(name, value, unit):
        out.append({"name": name, "value": value, "unit": unit})

    vae = MotionVae()
    optim = torch.optim.AdamW(vae.parameters(), lr=1e-4, eps=1e-8, weight_decay=0.0)
    x = torch.randn(64, 196, FEATURES) * 0.1
    pad = torch.zeros(64, 196, dtype=torch.bool)
    valid = (~pad).float()

    def vae_step():
        mean, log_var = vae.encode(x, pad)
        z = mean + torch.exp(0.5 * log_var) * torch.randn_like(mean)
        rec = vae.decode(z, pad)
        joints = masked_smooth_l1(recover_from_ric(rec), recover_from_ric(x).detach(), valid)
        kl = 0.5 * (mean**2 + log_var.exp() - log_var - 1).mean()
        loss = masked_smooth_l1(rec, x, valid) + joints + 1e-4 * kl
        optim.zero_grad(set_to_none=True)
        loss.backward()
        optim.step()

    emit("vae_train_step_batch64_196frames_paper_s", seconds(2, vae_step), "s")

    den = Denoiser()
    optim = torch.optim.AdamW(den.parameters(), lr=1e-4, eps=1e-8, weight_decay=0.0)
    z, eps = torch.randn(64, 1, D), torch.randn(64, 1, D)
    t, text = torch.rand(64) * 999, torch.randn(64, TEXT_DIM)

    def den_step():
        loss = ((den(z, t, text) - eps) ** 2).mean()
        optim.zero_grad(set_to_none=True)
        loss.backward()
        optim.step()

    emit("denoiser_train_step_batch64_paper_s", seconds(10, den_step), "s")

    den.eval()
    vae.eval()
    alphas = ddim_alphas()
    steps = list(range(999, -1, -20))  # 50 DDIM steps
    cond, empty = torch.randn(1, TEXT_DIM), torch.randn(1, TEXT_DIM)

    @torch.no_grad()
    def sample():
        z = torch.randn(1, 1, D)
        texts = torch.cat([cond, empty])
        for i, step in enumerate(steps):
            # the conditional and unconditional predictions in one batch of 2, as the bench
            both = den(torch.cat([z, z]), torch.full((2,), float(step)), texts)
            e = both[1:] + 7.5 * (both[:1] - both[1:])
            a, a_prev = alphas[step], alphas[steps[i + 1]] if i + 1 < len(steps) else torch.tensor(1.0)
            x0 = (z - (1 - a).sqrt() * e) / a.sqrt()
            z = (a_prev.sqrt() * x0 + (1 - a_prev).sqrt() * e).float()
        vae.decode(z, torch.zeros(1, 40, dtype=torch.bool))

    emit("ddim50_cfg_sample_decode40_paper_s", seconds(5, sample), "s")

    tokens = 64 * 198
    a, w = torch.randn(tokens, 256), torch.randn(256, 1024)
    h, scores = torch.randn(tokens, 1024), torch.randn(64, 4, 198, 198)
    q, k = torch.randn(64, 4, 198, 64), torch.randn(64, 4, 64, 198)
    mm = seconds(3, lambda: a @ w) * 1e3
    emit("op_matmul_12672x256x1024_ms", mm, "ms")
    emit("op_matmul_12672x256x1024_gflops", 2.0 * tokens * 256 * 1024 / mm / 1e6, "GFLOP/s")
    emit("op_gelu_erf_12672x1024_ms", seconds(3, lambda: F.gelu(h)) * 1e3, "ms")
    emit("op_softmax_64x4x198x198_ms", seconds(3, lambda: torch.softmax(scores, 3)) * 1e3, "ms")
    emit("op_attention_scores_64x4x198x64x198_ms", seconds(3, lambda: q @ k) * 1e3, "ms")
    for m in out:
        print(json.dumps(m))


if __name__ == "__main__":
    main()
