//! The key table from our tensors to the official checkpoint's (`shared/specs/official-checkpoint.md`):
//! for each of our tensor paths (as burn-store names them, enum variants skipped) the official key
//! it is filled from and how, or the reason it keeps its own value; and the official keys that
//! nothing reads, each by name.
//!
//! Renames: `in_proj_weight`/`in_proj_bias` split in three rows (query, key, value), every
//! `nn.Linear` weight transposed into Burn's `[in, out]`, LayerNorm `weight`/`bias` → `gamma`/`beta`,
//! learned positions `pe [500, 1, d]` → `[500, d]`; `norm1/norm2/norm3` → self-attention /
//! (cross-attention) / feed-forward norms, `linear1/linear2` → the feed-forward's inner / outer,
//! `multihead_attn` → cross-attention, `linear_blocks` → the skip merges, `middle_block` → the middle.

/// How an official tensor becomes ours.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transform {
    /// The same values in the same shape.
    Copy,
    /// A `[out, in]` matrix as `[in, out]`.
    Transpose,
    /// Rows `part·n/3 .. (part+1)·n/3` of a packed `in_proj` (query 0, key 1, value 2),
    /// transposed when it is a matrix.
    Packed(usize),
    /// `[max, 1, d]` positions as `[max, d]`.
    Positions,
}

/// Where one of our tensors comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Source {
    /// The official key.
    pub key: String,
    /// How its values are laid out as ours.
    pub transform: Transform,
}

impl Source {
    fn new(key: String, transform: Transform) -> Self {
        Self { key, transform }
    }
}

/// What a LayerNorm parameter is called there.
fn norm_param(ours: &str) -> Option<&'static str> {
    match ours {
        "gamma" => Some("weight"),
        "beta" => Some("bias"),
        _ => None,
    }
}

/// A `Linear`'s parameter: weights transposed, biases copied.
fn linear(official: &str, param: &str) -> Option<Source> {
    match param {
        "weight" => Some(Source::new(
            format!("{official}.weight"),
            Transform::Transpose,
        )),
        "bias" => Some(Source::new(format!("{official}.bias"), Transform::Copy)),
        _ => None,
    }
}

/// A LayerNorm's parameter.
fn layer_norm(official: &str, param: &str) -> Option<Source> {
    norm_param(param).map(|p| Source::new(format!("{official}.{p}"), Transform::Copy))
}

/// An attention's parameter (`query|key|value|output` `.weight|bias`) from `nn.MultiheadAttention`
/// at `official`.
fn attention(official: &str, rest: &str) -> Option<Source> {
    let (part, param) = rest.split_once('.')?;
    let packed = match part {
        "query" => 0,
        "key" => 1,
        "value" => 2,
        "output" => return linear(&format!("{official}.out_proj"), param),
        _ => return None,
    };
    let key = match param {
        "weight" => format!("{official}.in_proj_weight"),
        "bias" => format!("{official}.in_proj_bias"),
        _ => return None,
    };
    Some(Source::new(key, Transform::Packed(packed)))
}

/// A [`crate::skip::Block`]'s tensor `rest` from the official layer at `official` (an encoder
/// layer, or a decoder layer where `decoder`).
pub fn block(official: &str, rest: &str, decoder: bool) -> Option<Source> {
    let (field, tail) = rest.split_once('.')?;
    match field {
        "self_attention" => attention(&format!("{official}.self_attn"), tail),
        "norm_self" => layer_norm(&format!("{official}.norm1"), tail),
        "feed_forward" => {
            let (lin, param) = tail.split_once('.')?;
            match lin {
                "linear_inner" => linear(&format!("{official}.linear1"), param),
                "linear_outer" => linear(&format!("{official}.linear2"), param),
                _ => None,
            }
        }
        "norm_ff" => {
            let norm = if decoder { "norm3" } else { "norm2" };
            layer_norm(&format!("{official}.{norm}"), tail)
        }
        "cross" if decoder => {
            let (part, tail) = tail.split_once('.')?;
            match part {
                "attention" => attention(&format!("{official}.multihead_attn"), tail),
                "norm" => layer_norm(&format!("{official}.norm2"), tail),
                _ => None,
            }
        }
        _ => None,
    }
}

/// A [`crate::skip::SkipTransformer`]'s tensor `rest` from the official skip stack at `official`.
pub fn skip(official: &str, rest: &str, decoder: bool) -> Option<Source> {
    let (field, tail) = rest.split_once('.')?;
    let indexed = |name: &str| {
        let (i, tail) = tail.split_once('.')?;
        i.parse::<usize>().ok()?;
        block(&format!("{official}.{name}.{i}"), tail, decoder)
    };
    match field {
        "input_blocks" => indexed("input_blocks"),
        "output_blocks" => indexed("output_blocks"),
        "middle" => block(&format!("{official}.middle_block"), tail, decoder),
        "merges" => {
            let (i, param) = tail.split_once('.')?;
            i.parse::<usize>().ok()?;
            linear(&format!("{official}.linear_blocks.{i}"), param)
        }
        "norm" => layer_norm(&format!("{official}.norm"), tail),
        _ => None,
    }
}

/// A [`crate::Denoiser`]'s tensor `rest` from the official `MldDenoiser` (or the adapter's own
/// copy of its layers) at `official`.
pub fn denoiser(official: &str, rest: &str) -> Option<Source> {
    let (field, tail) = rest.split_once('.').unwrap_or((rest, ""));
    match field {
        "time_in" => linear(&format!("{official}.time_embedding.linear_1"), tail),
        "time_out" => linear(&format!("{official}.time_embedding.linear_2"), tail),
        "cond_proj" => linear(&format!("{official}.time_embedding.cond_proj"), tail),
        "text_proj" => linear(&format!("{official}.emb_proj.1"), tail),
        "positions" => Some(Source::new(
            format!("{official}.query_pos.pe"),
            Transform::Positions,
        )),
        "encoder" => skip(&format!("{official}.encoder"), tail, false),
        _ => None,
    }
}

/// A [`crate::ConditionEncoder`]'s tensor `rest` from the official trajectory encoder at
/// `official` (`MldTrajEncoder`, `skip_stack`: a skip stack, positions `query_pos_encoder`) or
/// keypose encoder (`PoseEncoder`: plain `encoder.layers`, positions `query_pos`).
pub fn condition_encoder(official: &str, rest: &str, skip_stack: bool) -> Option<Source> {
    let (field, tail) = rest.split_once('.').unwrap_or((rest, ""));
    match field {
        "embedding" => linear(&format!("{official}.skel_embedding"), tail),
        "token" => Some(Source::new(
            format!("{official}.global_motion_token"),
            Transform::Copy,
        )),
        "positions" => {
            let table = if skip_stack {
                "query_pos_encoder"
            } else {
                "query_pos"
            };
            Some(Source::new(
                format!("{official}.{table}.pe"),
                Transform::Positions,
            ))
        }
        "stack" if skip_stack => skip(&format!("{official}.encoder"), tail, false),
        "stack" => {
            let (part, rest) = tail.split_once('.')?;
            match part {
                "blocks" => {
                    let (i, rest) = rest.split_once('.')?;
                    i.parse::<usize>().ok()?;
                    block(&format!("{official}.encoder.layers.{i}"), rest, false)
                }
                "norm" => layer_norm(&format!("{official}.encoder.norm"), rest),
                _ => None,
            }
        }
        _ => None,
    }
}

/// A [`crate::ControlledDenoiser`]'s tensor `rest` (the full method, whole branches): the frozen
/// base inside the official adapter, the encoders, the trajectory ControlNet, and the adapter
/// with its keypose projection.
pub fn generator(rest: &str) -> Option<Source> {
    let (field, tail) = rest.split_once('.')?;
    let indexed = |official: &str, tail: &str| {
        let (i, param) = tail.split_once('.')?;
        i.parse::<usize>().ok()?;
        linear(&format!("{official}.{i}"), param)
    };
    let branch = |copy: &str, cond: Option<&str>, heads: &str| {
        let (part, tail) = tail.split_once('.')?;
        match part {
            "copy" => denoiser(copy, tail),
            "cond" => indexed(cond?, tail),
            "heads" => indexed(heads, tail),
            _ => None,
        }
    };
    match field {
        "base" => denoiser("denoiser.denoiser", tail),
        "trajectory_encoder" => condition_encoder("traj_encoder", tail, true),
        "keypose_encoder" => condition_encoder("denoiser.pose_encoder", tail, false),
        "controlnet" => branch(
            "controlnet",
            Some("controlnet.controlnet_cond_embedding"),
            "controlnet.controlnet_down_mid_blocks",
        ),
        "adapter" => branch("denoiser", None, "denoiser.controlnet_down_mid_blocks"),
        "keypose_proj" => linear("denoiser.controlnet_cond_embedding_pose.1", tail),
        _ => None,
    }
}

/// A [`crate::Mapper`]'s tensor `rest`: the 2D trajectory and keypose encoders.
pub fn mapper(rest: &str) -> Option<Source> {
    let (field, tail) = rest.split_once('.')?;
    match field {
        "trajectory" => condition_encoder("traj_encoder_2d", tail, true),
        "keypose" => condition_encoder("denoiser.pose_encoder_2d", tail, false),
        _ => None,
    }
}

/// Our generator's tensors that have no official counterpart and keep their own values, each
/// with the reason (matched by prefix).
const KEPT: [(&str, &str); 2] = [
    (
        "controlnet.copy.encoder.norm.",
        "the official ControlNet's stack has no final norm; ours is frozen and never read",
    ),
    (
        "adapter.cond.",
        "the adapter's latent-condition MLP, read only by the global-keypose variant",
    ),
];

/// The reason one of our generator's tensors `rest` keeps its value, if it is on [`KEPT`].
pub fn kept(rest: &str) -> Option<&'static str> {
    KEPT.iter()
        .find(|(prefix, _)| rest.starts_with(prefix))
        .map(|(_, why)| *why)
}

/// A [`crate::MotionVae`]'s tensor `rest` from the official `MldVae` at `official`.
pub fn vae(official: &str, rest: &str) -> Option<Source> {
    let (field, tail) = rest.split_once('.').unwrap_or((rest, ""));
    let positions = |table: &str| {
        Some(Source::new(
            format!("{official}.{table}.pe"),
            Transform::Positions,
        ))
    };
    match field {
        "embedding" => linear(&format!("{official}.skel_embedding"), tail),
        "distribution_tokens" => Some(Source::new(
            format!("{official}.global_motion_token"),
            Transform::Copy,
        )),
        "positions" => positions("query_pos_encoder"),
        "query_positions" => positions("query_pos_decoder"),
        "encoder" => skip(&format!("{official}.encoder"), tail, false),
        "decoder" => skip(&format!("{official}.decoder"), tail, true),
        "head" => linear(&format!("{official}.final_layer"), tail),
        _ => None,
    }
}

/// Official keys no module of ours reads, each with the reason (matched by the key's
/// pattern: a prefix, or a `.`-separated part anywhere).
const DROPPED: [(&str, &str); 5] = [
    (
        "t2m_",
        "the T2M evaluator's copies (the evaluator loads from finest.tar)",
    ),
    ("text_encoder.", "sentence-T5 (loaded from its own folder)"),
    (
        "moe_fusion",
        "an older commit's fusion layers, never built by the release",
    ),
    (
        "mem_pos",
        "PoseEncoder's memory positions, never read by its forward",
    ),
    (
        "rel_pos_layer",
        "PoseEncoder's relative-position MLP, never read by its forward",
    ),
];

/// The reason an official `key` is dropped, if it is on [`DROPPED`].
pub fn dropped(key: &str) -> Option<&'static str> {
    DROPPED
        .iter()
        .find(|(pattern, _)| {
            key.starts_with(pattern) || key.split('.').any(|part| part == *pattern)
        })
        .map(|(_, why)| *why)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_map_by_the_official_names() {
        let s = skip("vae.decoder", "output_blocks.1.cross.norm.gamma", true).unwrap();
        assert_eq!(s.key, "vae.decoder.output_blocks.1.norm2.weight");
        let s = skip("vae.decoder", "output_blocks.1.norm_ff.beta", true).unwrap();
        assert_eq!(s.key, "vae.decoder.output_blocks.1.norm3.bias");
        let s = skip("x.encoder", "middle.norm_ff.gamma", false).unwrap();
        assert_eq!(s.key, "x.encoder.middle_block.norm2.weight");
        let s = skip("x", "input_blocks.0.self_attention.value.weight", false).unwrap();
        assert_eq!(
            (s.key.as_str(), s.transform),
            (
                "x.input_blocks.0.self_attn.in_proj_weight",
                Transform::Packed(2)
            )
        );
        let s = skip("x", "merges.0.weight", false).unwrap();
        assert_eq!(
            (s.key.as_str(), s.transform),
            ("x.linear_blocks.0.weight", Transform::Transpose)
        );
        let s = denoiser("denoiser.denoiser", "cond_proj.weight").unwrap();
        assert_eq!(s.key, "denoiser.denoiser.time_embedding.cond_proj.weight");
        let s = condition_encoder(
            "denoiser.pose_encoder",
            "stack.blocks.3.feed_forward.linear_outer.bias",
            false,
        )
        .unwrap();
        assert_eq!(s.key, "denoiser.pose_encoder.encoder.layers.3.linear2.bias");
        assert!(skip("x", "input_blocks.a.norm_self.gamma", false).is_none());
        assert!(block("x", "cross.norm.gamma", false).is_none());
        let s = generator("adapter.heads.8.weight").unwrap();
        assert_eq!(s.key, "denoiser.controlnet_down_mid_blocks.8.weight");
        let s = generator("controlnet.cond.2.bias").unwrap();
        assert_eq!(s.key, "controlnet.controlnet_cond_embedding.2.bias");
        let s = generator("adapter.copy.positions").unwrap();
        assert_eq!(
            (s.key.as_str(), s.transform),
            ("denoiser.query_pos.pe", Transform::Positions)
        );
        let s = mapper("trajectory.positions").unwrap();
        assert_eq!(s.key, "traj_encoder_2d.query_pos_encoder.pe");
        assert!(generator("adapter.cond.0.weight").is_none());
        assert!(kept("adapter.cond.0.weight").is_some());
    }

    #[test]
    fn drops_are_named() {
        assert!(dropped("t2m_textencoder.pos_emb.weight").is_some());
        assert!(dropped("denoiser.pose_encoder.mem_pos.pe").is_some());
        assert!(dropped("denoiser.pose_encoder_2d.rel_pos_layer.0.weight").is_some());
        assert!(dropped("denoiser.encoder.norm.weight").is_none());
        assert!(dropped("vae.skel_embedding.weight").is_none());
    }
}
