//! The movement autoencoder of the T2M evaluator: `MovementConvEncoder` turns features
//! `[B, T, 259]` into movement codes `[B, T/4, 512]` with two stride-2 convolutions, and
//! `MovementConvDecoder` (used only to pretrain the encoder) maps them back.

use burn::nn::conv::{Conv1d, Conv1dConfig, ConvTranspose1d, ConvTranspose1dConfig};
use burn::nn::{Dropout, DropoutConfig, Linear, LinearConfig, PaddingConfig1d};
use burn::prelude::*;
use burn::tensor::activation::leaky_relu;

use crate::kernels::dropout_layer;

/// Slope of every LeakyReLU in the evaluator.
pub const LEAKY_SLOPE: f64 = 0.2;

/// Conv1d(k 4, stride 2, padding 1): halves the frames.
fn halving(c_in: usize, c_out: usize, device: &Device) -> Conv1d {
    Conv1dConfig::new(c_in, c_out, 4)
        .with_stride(2)
        .with_padding(PaddingConfig1d::Explicit(1, 1))
        .init(device)
}

/// ConvTranspose1d(k 4, stride 2, padding 1): doubles the frames.
fn doubling(c_in: usize, c_out: usize, device: &Device) -> ConvTranspose1d {
    ConvTranspose1dConfig::new([c_in, c_out], 4)
        .with_stride(2)
        .with_padding(1)
        .init(device)
}

/// `MovementConvEncoder(259, 512, 512)`: conv, dropout, LeakyReLU twice, then a per-step
/// linear layer. The official keys `main.0`, `main.3`, `out_net` load into `conv1`, `conv2`,
/// `out_net`.
#[derive(Module, Debug)]
pub struct MovementEncoder {
    /// First halving convolution `[D → H]`.
    pub conv1: Conv1d,
    /// Second halving convolution `[H → O]`.
    pub conv2: Conv1d,
    /// Per-step output layer `[O → O]`.
    pub out_net: Linear,
    /// Dropout after each convolution (training only).
    pub dropout: Dropout,
}

impl MovementEncoder {
    /// An encoder from `d_input` features through `hidden` to `output` channels, with
    /// `dropout` (0.2 officially).
    pub fn init(
        d_input: usize,
        hidden: usize,
        output: usize,
        dropout: f64,
        device: &Device,
    ) -> Self {
        Self {
            conv1: halving(d_input, hidden, device),
            conv2: halving(hidden, output, device),
            out_net: LinearConfig::new(output, output).init(device),
            dropout: DropoutConfig::new(dropout).init(),
        }
    }

    /// Movement codes `[B, T/4, O]` of normalised features `[B, T, D]` (T a multiple of 4).
    pub fn forward(&self, features: Tensor<3>) -> Tensor<3> {
        let x = features.swap_dims(1, 2);
        let x = leaky_relu(
            dropout_layer(&self.dropout, self.conv1.forward(x)),
            LEAKY_SLOPE,
        );
        let x = leaky_relu(
            dropout_layer(&self.dropout, self.conv2.forward(x)),
            LEAKY_SLOPE,
        );
        self.out_net.forward(x.swap_dims(1, 2))
    }
}

/// `MovementConvDecoder(512, 512, 259)`: two doubling transposed convolutions with LeakyReLU,
/// then a per-frame linear layer.
#[derive(Module, Debug)]
pub struct MovementDecoder {
    /// First doubling convolution `[O → H]`.
    pub deconv1: ConvTranspose1d,
    /// Second doubling convolution `[H → D]`.
    pub deconv2: ConvTranspose1d,
    /// Per-frame output layer `[D → D]`.
    pub out_net: Linear,
}

impl MovementDecoder {
    /// A decoder from `input` channels through `hidden` to `d_output` features.
    pub fn init(input: usize, hidden: usize, d_output: usize, device: &Device) -> Self {
        Self {
            deconv1: doubling(input, hidden, device),
            deconv2: doubling(hidden, d_output, device),
            out_net: LinearConfig::new(d_output, d_output).init(device),
        }
    }

    /// Features `[B, 4S, D]` of movement codes `[B, S, O]`.
    pub fn forward(&self, codes: Tensor<3>) -> Tensor<3> {
        let x = codes.swap_dims(1, 2);
        let x = leaky_relu(self.deconv1.forward(x), LEAKY_SLOPE);
        let x = leaky_relu(self.deconv2.forward(x), LEAKY_SLOPE);
        self.out_net.forward(x.swap_dims(1, 2))
    }
}
