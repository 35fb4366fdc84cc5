//! The fused kernels against their definitions: `erf` against libm over the whole `f32` range,
//! GELU and its gradient, the hashed dropout's statistics and backward, the fused softmax's
//! backward against Burn's composed one, the in-place matmul and its gradients against Burn's
//! matmul, and the attention module against burn-nn's.

use burn::backend::Flex;
use burn::backend::flex::FlexTensor;
use burn::nn::attention::{MhaInput, MultiHeadAttentionConfig};
use burn::prelude::*;
use burn::tensor::{TensorData, Tolerance};
use model::attention::MultiHeadAttention;
use model::kernels::{self, Kernels, fallback, math};

mod common;

use common::{randn, values};

/// Every 97th `f32` bit pattern (both signs, subnormals to infinities), a dense grid on
/// `[-8, 8]`, and the special values.
fn f32_sweep() -> Vec<f32> {
    let patterns = (0..=u32::MAX).step_by(97).map(f32::from_bits);
    let grid = (-80_000..=80_000).map(|i| i as f32 * 1e-4);
    let special = [
        0.0,
        -0.0,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::MIN_POSITIVE,
        f32::MAX,
    ];
    patterns
        .chain(grid)
        .chain(special)
        .filter(|x| !x.is_nan())
        .collect()
}

#[test]
fn erf_is_within_1e_6_of_libm_over_all_of_f32() {
    let xs = f32_sweep();
    let mut worst = (0.0f64, 0.0f32);
    for &x in &xs {
        let err = (math::erf(x) as f64 - libm::erf(x as f64)).abs();
        if err > worst.0 {
            worst = (err, x);
        }
    }
    assert!(
        worst.0 <= 1e-6,
        "erf error {:.3e} at x = {}",
        worst.0,
        worst.1
    );
    assert!(math::erf(f32::NAN).is_nan());
    assert_eq!(math::erf(f32::INFINITY), 1.0);
    assert_eq!(math::erf(f32::NEG_INFINITY), -1.0);
}

#[test]
fn exp_is_within_2e_7_relative_on_its_range() {
    for i in -87_000..88_000 {
        let x = i as f32 * 1e-3;
        let want = (x as f64).exp();
        let rel = ((math::exp(x) as f64 - want) / want).abs();
        assert!(rel <= 2e-7, "exp({x}) relative error {rel:.3e}");
    }
}

/// Exact GELU and its derivative in f64 through libm's `erf`.
fn gelu_ref(x: f64) -> (f64, f64) {
    let cdf = 0.5 * (1.0 + libm::erf(x / std::f64::consts::SQRT_2));
    let pdf = (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
    (x * cdf, cdf + x * pdf)
}

#[test]
fn gelu_and_its_gradient_match_the_erf_formula() {
    let (dev, _serial) = common::seeded(3);
    let xs: Vec<f32> = (-120_000..=120_000).map(|i| i as f32 * 1e-4).collect();
    let n = xs.len();
    let x = Tensor::<1>::from_data(TensorData::new(xs.clone(), [n]), &dev.clone().autodiff())
        .require_grad();
    let y = kernels::gelu(x.clone());
    let grads = y.clone().sum().backward();
    let dy = values(x.grad(&grads).expect("a gradient"));
    let y = values(y);
    for ((&x, &y), &dy) in xs.iter().zip(&y).zip(&dy) {
        let (want, dwant) = gelu_ref(x as f64);
        let scale = 1.0 + (x as f64).abs();
        assert!(
            (y as f64 - want).abs() <= 1e-6 * scale,
            "gelu({x}) = {y}, want {want}"
        );
        assert!(
            (dy as f64 - dwant).abs() <= 1e-6 * scale,
            "gelu'({x}) = {dy}, want {dwant}"
        );
    }
}

#[test]
fn dropout_drops_its_share_scales_the_rest_and_replays_its_mask_backwards() {
    let (dev, _serial) = common::seeded(11);
    let ad = dev.clone().autodiff();
    let n = 200_000;
    let x = (Tensor::<1>::ones([n], &ad) + 1.0).require_grad();
    let y = kernels::dropout(x.clone(), 0.25);
    let grads = (y.clone() * 3.0).sum().backward();
    let dx = values(x.grad(&grads).expect("a gradient"));
    let y = values(y);
    let dropped = y.iter().filter(|&&v| v == 0.0).count() as f64 / n as f64;
    // binomial sd of the share: sqrt(0.25 · 0.75 / n) ≈ 0.001
    assert!((dropped - 0.25).abs() < 0.005, "dropped {dropped}");
    for (&y, &dx) in y.iter().zip(&dx) {
        let on = y != 0.0;
        assert!(!on || (y - 2.0 / 0.75).abs() < 1e-6, "kept value {y}");
        assert_eq!(
            dx,
            if on { 3.0 / 0.75 } else { 0.0 },
            "the backward mask differs"
        );
    }
    // a second call draws a new mask; the same device seed replays the first
    let again = kernels::dropout(Tensor::<1>::ones([n], &dev), 0.25);
    assert_ne!(values(again), y);
    dev.seed(11);
    let replay = kernels::dropout((Tensor::<1>::ones([n], &ad) + 1.0).require_grad(), 0.25);
    assert_eq!(values(replay), y);
}

/// Masks under `with_mask_seeds` follow the thread's stream, whatever another thread draws
/// from the device meanwhile: the same seed replays them, another seed gives others.
#[test]
fn mask_seed_streams_are_per_thread() {
    let (dev, _serial) = common::seeded(5);
    let n = 4096;
    let masks = |seed: u64| {
        std::thread::scope(|scope| {
            // a thread drawing from the shared device RNG all the while
            let noisy = scope.spawn(|| {
                for _ in 0..50 {
                    kernels::dropout(Tensor::<1>::ones([64], &dev), 0.5);
                }
            });
            let mine = scope.spawn(|| {
                kernels::with_mask_seeds(seed, || {
                    let first = values(kernels::dropout(Tensor::<1>::ones([n], &dev), 0.5));
                    let second = values(kernels::dropout(Tensor::<1>::ones([n], &dev), 0.5));
                    (first, second)
                })
            });
            noisy.join().unwrap();
            mine.join().unwrap()
        })
    };
    let (a1, a2) = masks(7);
    let (b1, b2) = masks(7);
    assert!(a1 == b1 && a2 == b2, "the same stream gave other masks");
    assert_ne!(a1, a2, "two masks of one stream are equal");
    let (c1, _) = masks(8);
    assert_ne!(a1, c1, "two streams gave one mask");
    let dropped = a1.iter().filter(|&&v| v == 0.0).count() as f64 / n as f64;
    assert!((dropped - 0.5).abs() < 0.05, "dropped {dropped}");
}

#[test]
fn flex_dropout_mask_is_the_composed_backends_bit_for_bit() {
    let n = 300_007;
    let x: Vec<f32> = (0..n).map(|i| (i as f32 * 0.37).sin()).collect();
    let prim = || FlexTensor::from_data(TensorData::new(x.clone(), [n]));
    let fused = <Flex as Kernels>::dropout_hashed(prim(), 0.9, 0x1234_5678_9abc);
    let composed = fallback::dropout::<Flex>(prim(), 0.9, 0x1234_5678_9abc);
    assert_eq!(
        fused.into_data().try_to_vec::<f32>(),
        composed.into_data().try_to_vec::<f32>()
    );
}

#[test]
fn fused_softmax_backward_matches_the_composed_one() {
    let (dev, _serial) = common::seeded(5);
    let ad = dev.clone().autodiff();
    let scores = randn([3, 4, 7, 33], &dev).mul_scalar(3.0);
    let weight = randn([3, 4, 7, 33], &dev);
    let grad_of = |fused: bool| {
        let x = Tensor::<4>::from_data(scores.clone().into_data(), &ad).require_grad();
        let y = match fused {
            true => kernels::softmax_last(x.clone()),
            false => burn::tensor::activation::softmax(x.clone(), 3),
        };
        let w = Tensor::<4>::from_data(weight.clone().into_data(), &ad);
        let grads = (y.clone() * w).sum().backward();
        (
            y.into_data(),
            x.grad(&grads).expect("a gradient").into_data(),
        )
    };
    let (y, dy) = grad_of(true);
    let (y_ref, dy_ref) = grad_of(false);
    y.assert_approx_eq::<f32>(&y_ref, Tolerance::absolute(1e-6));
    dy.assert_approx_eq::<f32>(&dy_ref, Tolerance::absolute(1e-6));
}

/// `(lhs @ rhs, ∂/∂lhs, ∂/∂rhs)` of `Σ (lhs @ rhs) ⊙ w` with `kernels::matmul` (`ours`) or
/// `Tensor::matmul`; `view` takes `rhs` as the transpose of a `[…, N, K]` tensor.
fn matmul_and_grads(lhs: &Tensor<4>, rhs: &Tensor<4>, view: bool, ours: bool) -> [TensorData; 3] {
    let ad = lhs.device().autodiff();
    let leaf = |t: &Tensor<4>| Tensor::<4>::from_data(t.clone().into_data(), &ad).require_grad();
    let (a, b) = (leaf(lhs), leaf(rhs));
    let b_in = match view {
        true => b.clone().swap_dims(2, 3),
        false => b.clone(),
    };
    let y = match ours {
        true => kernels::matmul(a.clone(), b_in),
        false => a.clone().matmul(b_in),
    };
    let w = y.ones_like().mul_scalar(0.5) + y.clone().detach();
    let grads = (y.clone() * w).sum().backward();
    [
        y.into_data(),
        a.grad(&grads).expect("lhs gradient").into_data(),
        b.grad(&grads).expect("rhs gradient").into_data(),
    ]
}

#[test]
fn in_place_matmul_and_its_gradients_are_burns() {
    let (dev, _serial) = common::seeded(12);
    // (lhs, rhs, rhs given transposed): plain, batched, a broadcast weight (small and over
    // gemm's threading size), a broadcast batch on the left, attention's kᵀ view
    let cases: [([usize; 4], [usize; 4], bool); 6] = [
        ([1, 1, 7, 5], [1, 1, 5, 3], false),
        ([2, 3, 4, 6], [2, 3, 6, 5], false),
        ([3, 2, 9, 16], [1, 1, 16, 11], false),
        ([1, 2, 300, 200], [1, 1, 200, 250], false),
        ([1, 4, 3, 8], [5, 4, 8, 6], false),
        ([2, 4, 41, 16], [2, 4, 41, 16], true),
    ];
    for (ls, rs, view) in cases {
        let (lhs, rhs) = (randn(ls, &dev), randn(rs, &dev));
        let ours = matmul_and_grads(&lhs, &rhs, view, true);
        let burn = matmul_and_grads(&lhs, &rhs, view, false);
        for (o, b) in ours.iter().zip(&burn) {
            assert_eq!(o.shape(), b.shape(), "{ls:?} × {rs:?}");
            o.assert_approx_eq::<f32>(b, Tolerance::absolute(1e-4));
        }
    }
}

#[test]
fn attention_computes_burn_nn_attention_with_the_same_weights() {
    let (dev, _serial) = common::seeded(9);
    let reference = MultiHeadAttentionConfig::new(16, 4)
        .with_dropout(0.0)
        .init(&dev);
    let ours = MultiHeadAttention {
        query: reference.query.clone(),
        key: reference.key.clone(),
        value: reference.value.clone(),
        output: reference.output.clone(),
        dropout: reference.dropout.clone(),
        heads: 4,
    };
    let x = randn([2, 5, 16], &dev);
    let memory = randn([2, 3, 16], &dev);
    let mask = Tensor::<2, Bool>::from_data([[false; 5], [false, false, false, true, true]], &dev);
    let close = |a: Tensor<3>, b: Tensor<3>| {
        a.into_data()
            .assert_approx_eq::<f32>(&b.into_data(), Tolerance::absolute(1e-5));
    };
    let want = reference.forward(MhaInput::self_attn(x.clone()).mask_pad(mask.clone()));
    close(ours.forward(x.clone(), None, Some(&mask)), want.context);
    let want = reference.forward(MhaInput::new(x.clone(), memory.clone(), memory.clone()));
    close(ours.forward(x, Some(&memory), None), want.context);
}

/// A linear layer's weights after `steps` steps of `optim` on a fixed loss, and `optim`.
fn train_linear(
    mut optim: burn::optim::ModuleOptimizer,
    steps: usize,
) -> (Vec<f32>, burn::optim::ModuleOptimizer) {
    use burn::nn::LinearConfig;
    use burn::optim::GradientsParams;
    let (dev, _serial) = common::seeded(21);
    let ad = dev.autodiff();
    let mut net = LinearConfig::new(8, 300).init(&ad);
    let x = randn([16, 8], &ad);
    for step in 0..steps {
        let loss = net.forward(x.clone()).powi_scalar(2).mean();
        let grads = GradientsParams::from_grads(loss.backward(), &net);
        net = optim.step(1e-2 / (1.0 + step as f64), net, grads);
    }
    let w = values(net.weight.val());
    (w, optim)
}

#[test]
fn fused_adamw_is_burns_adamw_and_shares_its_record() {
    use burn::optim::AdamWConfig;
    use model::optim::FusedAdamW;
    let fused = || {
        FusedAdamW {
            beta_1: 0.9,
            beta_2: 0.99,
            epsilon: 1e-8,
            weight_decay: 0.05,
        }
        .init()
    };
    let burns = || {
        AdamWConfig::new()
            .with_beta_1(0.9)
            .with_beta_2(0.99)
            .with_epsilon(1e-8)
            .with_weight_decay(0.05)
            .init()
    };
    let (a, fused_optim) = train_linear(fused(), 4);
    let (b, burn_optim) = train_linear(burns(), 4);
    let worst = a
        .iter()
        .zip(&b)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(worst <= 1e-7, "fused AdamW differs from Burn's by {worst}");
    // each optimiser's record loads into the other
    let into_burn = burns()
        .from_bytes(fused_optim.into_bytes().unwrap())
        .unwrap();
    let into_fused = fused()
        .from_bytes(burn_optim.into_bytes().unwrap())
        .unwrap();
    let (n_burn, n_fused) = (into_burn.to_record().len(), into_fused.to_record().len());
    assert!(
        n_burn > 0 && n_burn == n_fused,
        "records of {n_burn} and {n_fused} entries"
    );
}
