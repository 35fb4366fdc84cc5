"""Writes tests/fixtures/official/: the official Sketch2Anim modules themselves, built at micro
sizes with periodic weights, saved as the release saves them, run on fixed inputs.

The modules are imported from a checkout of zhongleilz/Sketch2Animation (OFFICIAL_SRC); none of
their code is copied here. Their constructors take the fixture's sizes (d 32, ff 64, 4 heads,
3-block skip stacks, 2-layer keypose encoders, text width 24, w-embedding 16) except
`PoseEncoder`, which the adapter builds with hard-coded sizes: the fixture hands it the same
micro sizes. The checkpoint is Lightning's layout (`state_dict` plus other top-level entries)
with the official key prefixes, plus one `t2m_` tensor that the importer must drop.

Outputs, per module of `s2a forward` (inputs `in_*.npy`, outputs `out_<module>_<name>.npy`):
vae.encode, vae.decode, denoiser, controlled (3d and 2d, with the ControlNet and adapter
residuals), trajectory_encoder, keypose_encoder, mapper.trajectory, mapper.keypose; and four
whole 2-step LCM samples through the release's own `MLD._diffusion_control_reverse_2d_keypose`
(3D and 2D conditions, with and without its L-BFGS guidance) from a recorded z_T and step noise.

    OFFICIAL_SRC=/path/to/Sketch2Animation python make_reference.py OUT_DIR
"""
import gzip
import io
import json
import os
import subprocess
import sys
import types

import numpy as np

from camera import rotation
import torch
from torch import nn

SRC = os.environ["OFFICIAL_SRC"]
sys.path.insert(0, SRC)
torch.Tensor.cuda = lambda self, *a, **k: self  # the release's guidance moves tensors to CUDA

from diffusers import LCMScheduler  # noqa: E402
from diffusers.schedulers import scheduling_lcm  # noqa: E402

from mld.data.humanml.scripts.motion_process import recover_from_ric  # noqa: E402
from mld.models.architectures import mld_denoiser  # noqa: E402
from mld.models.architectures.mld_denoiser import MldDenoiser, MldDenoiser_PoseAware  # noqa: E402
from mld.models.architectures.mld_traj_encoder import MldTrajEncoder  # noqa: E402
from mld.models.architectures.mld_vae import MldVae  # noqa: E402
from mld.models.architectures.pose_encoder import PoseEncoder  # noqa: E402
from mld.models.modeltype.mld import MLD  # noqa: E402
from mld.utils.utils import get_guidance_scale_embedding  # noqa: E402

D, FF, HEADS, LAYERS, POSE_LAYERS, TEXT, WDIM = 32, 64, 4, 3, 2, 24, 16
B, T, NFEATS = 2, 12, 263
GUIDANCE = 7.5
PRIMES = [89, 97, 101, 103, 107, 109, 113, 127, 131, 137, 139, 149, 151, 157, 163, 167]

mld_denoiser.PoseEncoder = lambda **kw: PoseEncoder(
    latent_dim=[1, D], ff_size=FF, num_layers=POSE_LAYERS, num_heads=HEADS, **kw)

common = dict(latent_dim=[1, D], ff_size=FF, num_layers=LAYERS, num_heads=HEADS, dropout=0.1,
              normalize_before=False, activation="gelu", position_embedding="learned")
denoiser_args = dict(common, flip_sin_to_cos=True, return_intermediate_dec=False, arch="trans_enc",
                     freq_shift=0, text_encoded_dim=TEXT, time_cond_proj_dim=WDIM)


class Release(nn.Module):
    """The release's modules under the prefixes its MLD gives them."""

    def __init__(self):
        super().__init__()
        self.vae = MldVae(nfeats=NFEATS, arch="encoder_decoder", **common)
        self.denoiser = MldDenoiser_PoseAware(is_keypose_2d=True, **denoiser_args)
        self.controlnet = MldDenoiser(is_controlnet=True, **denoiser_args)
        self.traj_encoder = MldTrajEncoder(nfeats=22, **common)
        self.traj_encoder_2d = MldTrajEncoder(nfeats=22, **common)


def fill(module):
    """bound · ((7·i + k) mod p / p · 2 − 1) over each tensor's flat index i (bound 1/√fan_in;
    LayerNorm weights 1 ± 0.1; learned positions and tokens 0.5 ± 0.5), so that a transposed or
    misplaced tensor changes the answer. The zero-initialised heads are filled too."""
    for k, (name, p) in enumerate(sorted(module.state_dict().items())):
        n = p.numel()
        prime = PRIMES[k % len(PRIMES)]
        pattern = ((7 * np.arange(n) + k) % prime) / prime * 2.0 - 1.0
        fan = p[0].numel() if p.dim() > 1 else p.shape[0]
        values = pattern / np.sqrt(fan)
        if "norm" in name and name.endswith("weight"):
            values = 1.0 + 0.1 * pattern
        if name.endswith(".pe") or name.endswith("global_motion_token"):
            values = 0.5 + 0.5 * pattern
        with torch.no_grad():
            module.state_dict()[name].copy_(torch.tensor(values, dtype=torch.float32).reshape(p.shape))


def periodic(shape, a, b, scale=1.0):
    n = int(np.prod(shape))
    return (scale * np.sin(a * np.arange(n) + b)).astype(np.float32).reshape(shape)


def save(out, name, array):
    np.save(os.path.join(out, name + ".npy"), np.ascontiguousarray(array))


def inputs():
    """Fixed inputs: lengths 12 and 9; the trajectory on joints 0 and 10 on most frames, the
    keypose on frame 2 (case 0) and 5 (case 1); 2D as (x, y, 1)."""
    lengths = np.array([T, 9], dtype=np.int64)
    features = periodic((B, T, NFEATS), 0.013, 0.4)
    for b, n in enumerate(lengths):
        features[b, n:] = 0.0
    hint = np.zeros((B, T, 22, 3), dtype=np.float32)
    hint_2d = np.zeros((B, T, 22, 3), dtype=np.float32)
    for b in range(B):
        for t in range(lengths[b] - 1):
            for j in (0, 10):
                hint[b, t, j] = periodic((3,), 0.7, 0.3 * t + j + b, 0.8)
                hint_2d[b, t, j, :2] = periodic((2,), 0.9, 0.2 * t + j + b, 0.8)
                hint_2d[b, t, j, 2] = 1.0
    pose = np.zeros((B, T, 22, 3), dtype=np.float32)
    pose_2d = np.zeros((B, T, 22, 3), dtype=np.float32)
    pose_mask = np.zeros((B, T), dtype=np.float32)
    for b, k in enumerate((2, 5)):
        pose[b, k] = periodic((22, 3), 0.31, 1.1 + b, 0.9)
        pose_2d[b, k, :, :2] = periodic((22, 2), 0.43, 0.6 + b, 0.9)
        pose_2d[b, k, :, 2] = 1.0
        pose_mask[b, k] = 1.0
    return dict(
        features=features,
        lengths=lengths,
        z=periodic((B, 1, D), 0.29, 0.1, 1.2),
        t=np.array([999, 499], dtype=np.float32),
        text=periodic((B, 1, TEXT), 0.53, 0.2, 0.3),
        w=np.array([GUIDANCE, 3.0], dtype=np.float32),
        hint=hint.reshape(B, T, 66),
        hint_2d=hint_2d.reshape(B, T, 66),
        pose=pose.reshape(B, T, 66),
        pose_2d=pose_2d.reshape(B, T, 66),
        pose_mask=pose_mask,
        rotation=np.stack([rotation(20, 30), rotation(15, 40)]).astype(np.float32),
    )


def mask_of(lengths):
    return torch.arange(T)[None, :] < torch.tensor(lengths)[:, None]


def modules(m, x, out):
    """Each module of `s2a forward` on the fixed inputs."""
    t = lambda k: torch.tensor(x[k])  # noqa: E731
    lengths = [int(v) for v in x["lengths"]]
    with torch.no_grad():
        z, dist = m.vae.encode(t("features"), lengths)
        save(out, "out_vae.encode_mu", dist.loc.permute(1, 0, 2).numpy())
        save(out, "out_vae.encode_logvar", (2 * torch.log(dist.scale)).permute(1, 0, 2).numpy())
        feats = m.vae.decode(t("z").permute(1, 0, 2), lengths)
        save(out, "out_vae.decode_features", feats.numpy())
        cond = get_guidance_scale_embedding(t("w") - 1, embedding_dim=WDIM)
        eps = m.denoiser.denoiser(t("z"), t("t"), t("text"), timestep_cond=cond)
        save(out, "out_denoiser_eps", eps.numpy())
        encoders = dict(trajectory_encoder=(m.traj_encoder, "hint"),
                        **{"mapper.trajectory": (m.traj_encoder_2d, "hint_2d")})
        for name, (enc, key) in encoders.items():
            h = t(key)
            token = enc(h, mask=h.sum(-1) != 0)
            save(out, f"out_{name}_token", token.permute(1, 0, 2).numpy())
        for name, (enc, key) in {"keypose_encoder": (m.denoiser.pose_encoder, "pose"),
                                 "mapper.keypose": (m.denoiser.pose_encoder_2d, "pose_2d")}.items():
            token = enc(t(key), mask=t("pose_mask").bool()[..., None])
            save(out, f"out_{name}_token", token.permute(1, 0, 2).numpy())
        for source in ("3d", "2d"):
            controlled(m, x, out, source, cond)


def controlled(m, x, out, source, cond):
    """One pass of the ControlNet, the adapter and the base, as the release's sampler makes it
    (the text tensor updated in place by the adapter), recording both residual lists."""
    t = lambda k: torch.tensor(x[k])  # noqa: E731
    hint, pose = ("hint", "pose") if source == "3d" else ("hint_2d", "pose_2d")
    encoder = m.traj_encoder if source == "3d" else m.traj_encoder_2d
    m.denoiser.is_keypose_2d = source == "2d"
    h = t(hint)
    traj = encoder(h, mask=h.sum(-1) != 0).permute(1, 0, 2)
    text = t("text").clone()
    r = m.controlnet(t("z"), t("t"), text, timestep_cond=cond, controlnet_cond=traj)
    seen = {}
    base = m.denoiser.denoiser.forward

    def recording(*a, **k):
        seen["adapter"] = k["controlnet_residuals"]
        return base(*a, **k)

    m.denoiser.denoiser.forward = recording
    eps = m.denoiser(t("z"), t("t"), text, timestep_cond=cond, pose_cond=t(pose),
                     pose_mask=t("pose_mask")[..., None], controlnet_residuals=r)
    m.denoiser.denoiser.forward = base
    save(out, f"out_controlled_{source}_eps", eps.numpy())
    save(out, f"out_controlled_{source}_controlnet_residuals", torch.stack(r).numpy())
    save(out, f"out_controlled_{source}_adapter_residuals", torch.stack(seen["adapter"]).numpy())


def release_sampler(m, stats):
    """The release's MLD with just what `_diffusion_control_reverse_2d_keypose` and its guidance
    read (no datamodule, evaluators or text encoder)."""
    mld = MLD.__new__(MLD)
    nn.Module.__init__(mld)
    mld.vae, mld.denoiser, mld.controlnet = m.vae, m.denoiser, m.controlnet
    mld.traj_encoder, mld.traj_encoder_2d = m.traj_encoder, m.traj_encoder_2d
    mld.cfg = types.SimpleNamespace(model=types.SimpleNamespace(
        scheduler=types.SimpleNamespace(num_inference_timesteps=2, eta=0.0)))
    mld.latent_dim, mld.guidance_scale, mld.njoints = [1, D], GUIDANCE, 22
    mld.scheduler = LCMScheduler(num_train_timesteps=1000, beta_start=0.00085, beta_end=0.012,
                                 beta_schedule="scaled_linear", clip_sample=False,
                                 set_alpha_to_one=False, original_inference_steps=50)
    mld.is_controlnet, mld.is_traj_2d, mld.control_scale = True, True, 1.0
    mld.raw_mean = torch.tensor(stats["Mean_raw"])
    mld.raw_std = torch.tensor(stats["Std_raw"])
    mld.mse_loss = torch.nn.MSELoss(reduction="mean")
    mean, std = torch.tensor(stats["Mean"]), torch.tensor(stats["Std"])
    mld.feats2joints = lambda f: recover_from_ric(f * std + mean, 22)
    return mld


def record_first_guidance(mld):
    """Wraps the release's guidance so that its first call (t = 999) records ε before it, z_t,
    the objective's gradient at that ε, and every objective value its L-BFGS evaluates."""
    first = {"guide": mld.guide_traj_bfgs_2d, "objective": mld.bfgs_traj_2d, "trace": []}

    def objective(*a, **k):
        v = first["objective"](*a, **k)
        if "gradient" in first and len(first["trace"]) < 64 and first.get("open"):
            first["trace"].append(float(v))
        return v

    def guide(noise_pred, latents, lengths, timestep, **k):
        if "gradient" not in first:
            eps = noise_pred.clone().detach().requires_grad_(True)
            with torch.enable_grad():
                loss = first["objective"](eps, latents, timestep, *guidance_args(mld, k, latents))
                loss.backward()
            first.update(eps=noise_pred.numpy().copy(), latents=latents.numpy().copy(),
                         gradient=eps.grad.numpy().copy(), open=True)
            out = first["guide"](noise_pred, latents, lengths, timestep, **k)
            first["open"] = False
            return out
        return first["guide"](noise_pred, latents, lengths, timestep, **k)

    mld.bfgs_traj_2d = objective
    mld.guide_traj_bfgs_2d = guide
    return first


def guidance_args(mld, k, latents):
    """The hint, mask, lengths and rotation `guide_traj_bfgs_2d` hands `bfgs_traj_2d`."""
    hint = k["hint"]
    mask = hint.view(hint.shape[0], hint.shape[1], 22, 3).sum(dim=-1, keepdim=True) != 0
    hint = (hint * mld.raw_std + mld.raw_mean).view(hint.shape[0], hint.shape[1], 22, 3) * mask
    lengths = [hint.shape[1]] * latents.shape[0]
    return hint, mask, lengths, k["rotation"]


def samples(m, x, out, stats):
    """Whole 2-step samples; z_T and the between-step noise are recorded as the release draws them."""
    mld = release_sampler(m, stats)
    t = lambda k: torch.tensor(x[k])  # noqa: E731
    lengths = [T, T]
    # a trajectory on every frame of both cases, for the guidance's fixed-length decode
    full = np.tile(x["hint_2d"][:, :1], (1, T, 1))
    full_3d = np.tile(x["hint"][:, :1], (1, T, 1))
    save(out, "in_sample_hint_2d", full)
    save(out, "in_sample_hint", full_3d)
    for source in ("3d", "2d"):
        for guided in (False, True):
            name = f"sample_{source}_{'guided' if guided else 'plain'}"
            torch.manual_seed(1234)
            drawn = []
            randn, step_noise = torch.randn, scheduling_lcm.randn_tensor

            def recording_randn(*a, **k):
                v = randn(*a, **k)
                drawn.append(v.clone())
                return v

            def recording_noise(shape, generator=None, device=None, dtype=None, **k):
                v = randn(shape, dtype=dtype)
                drawn.append(v.clone())
                return v

            torch.randn, scheduling_lcm.randn_tensor = recording_randn, recording_noise
            mld.is_traj_grad = guided
            first = record_first_guidance(mld) if guided else None
            m.denoiser.is_keypose_2d = source == "2d"
            pose = t("pose") if source == "3d" else t("pose_2d")
            try:
                with torch.no_grad():  # as the demo calls it
                    z = mld._diffusion_control_reverse_2d_keypose(
                        t("text").clone(), lengths,
                        hint=torch.tensor(full_3d) if source == "3d" else None,
                        hint_2d=torch.tensor(full), pose_2d=pose,
                        pose_2d_mask=t("pose_mask")[..., None], rotation=t("rotation"))
            finally:
                torch.randn, scheduling_lcm.randn_tensor = randn, step_noise
            assert len(drawn) == 2, f"{name}: expected z_T and one step noise, drew {len(drawn)}"
            with torch.no_grad():
                feats = m.vae.decode(z, lengths)
            save(out, f"in_{name}_noise", torch.stack(drawn).numpy())
            if first is not None:
                mld.guide_traj_bfgs_2d = first["guide"]
                mld.bfgs_traj_2d = first["objective"]
                for key in ("eps", "latents", "gradient"):
                    save(out, f"{'in' if key != 'gradient' else 'out'}_{name}_first_{key}", first[key])
                save(out, f"out_{name}_first_trace", np.array(first["trace"], dtype=np.float32))
            save(out, f"out_{name}_z", z.permute(1, 0, 2).detach().numpy())
            save(out, f"out_{name}_features", feats.numpy())


def save_ckpt(path, obj):
    buf = io.BytesIO()
    torch.save(obj, buf)
    with open(path, "wb") as f, gzip.GzipFile(fileobj=f, mode="wb", mtime=0) as gz:
        gz.write(buf.getvalue())


def bad_checkpoints(state, out):
    """Checkpoints the importer must refuse by name, each small: the VAE and the few keys its
    checks read first. `bad_mld_only`: the VAE and base denoiser alone (no ControlNet keys);
    `bad_non_lcm`: no w-embedding (`cond_proj`); `bad_missing_one`: the VAE without
    `vae.final_layer.bias`; `bad_wrong_shape`: `vae.final_layer.weight` one row short."""
    vae = {k: v for k, v in state.items() if k.startswith("vae.")}
    lcm = "denoiser.denoiser.time_embedding.cond_proj.weight"
    probes = {k: state[k] for k in ("controlnet.controlnet_cond_embedding.0.weight",
                                    "traj_encoder.skel_embedding.weight",
                                    "denoiser.denoiser.emb_proj.1.weight", lcm)}
    base = {k: v for k, v in state.items() if k.startswith("denoiser.denoiser.")}
    save_ckpt(os.path.join(out, "bad_mld_only.ckpt.gz"), dict(state_dict={**vae, **base}))
    no_w = {k: v for k, v in probes.items() if k != lcm}
    save_ckpt(os.path.join(out, "bad_non_lcm.ckpt.gz"), dict(state_dict={**vae, **no_w}))
    missing = {k: v for k, v in vae.items() if k != "vae.final_layer.bias"}
    save_ckpt(os.path.join(out, "bad_missing_one.ckpt.gz"), dict(state_dict={**missing, **probes}))
    wrong = dict(vae)
    wrong["vae.final_layer.weight"] = wrong["vae.final_layer.weight"][:-1].clone()
    save_ckpt(os.path.join(out, "bad_wrong_shape.ckpt.gz"), dict(state_dict={**wrong, **probes}))


def statistics():
    return dict(
        Mean=periodic((NFEATS,), 0.17, 0.2, 0.05),
        Std=(1.0 + 0.3 * np.abs(periodic((NFEATS,), 0.11, 0.5))).astype(np.float32),
        Mean_raw=periodic((66,), 0.23, 0.7, 0.3),
        Std_raw=(0.5 + 0.4 * np.abs(periodic((66,), 0.19, 0.1))).astype(np.float32),
    )


def main(out):
    os.makedirs(out, exist_ok=True)
    torch.manual_seed(0)
    m = Release()
    fill(m)
    m.eval()
    state = dict(m.state_dict())
    state["t2m_textencoder.pos_emb.weight"] = torch.zeros(15, 3)
    save_ckpt(os.path.join(out, "official.ckpt.gz"), dict(epoch=99, global_step=1000, state_dict=state))
    bad_checkpoints(state, out)
    stats = statistics()
    for name, v in stats.items():
        save(out, name, v)
    x = inputs()
    for name, v in x.items():
        save(out, "in_" + name, v)
    modules(m, x, out)
    samples(m, x, out, stats)
    commit = subprocess.run(["git", "-C", SRC, "rev-parse", "HEAD"], capture_output=True,
                            text=True).stdout.strip() or os.environ.get("OFFICIAL_COMMIT", "unknown")
    import diffusers
    with open(os.path.join(out, "README.md"), "w") as f:
        f.write(
            "# Official forward-pass fixtures\n\n"
            "Written by `scripts/official_reference/make_reference.sh` from zhongleilz/Sketch2Animation "
            f"at {commit}, torch {torch.__version__}, diffusers {diffusers.__version__}. The official "
            "modules at micro sizes (d 32, ff 64, 4 heads, 3-block skip stacks, 2-layer keypose encoders, "
            "text width 24, w-embedding 16) with periodic weights; `official.ckpt.gz` is their state dict "
            "in Lightning's layout; `bad_*.ckpt.gz` are checkpoints the importer must refuse. `in_*.npy` are the inputs, `out_<module>_<name>.npy` the official "
            "outputs. Read by `tests/official.rs`.\n")


if __name__ == "__main__":
    main(sys.argv[1])
