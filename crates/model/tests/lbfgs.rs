//! L-BFGS parity with PyTorch: Burn's `LBFGS` (the optimiser of second-order inference
//! guidance) against `torch.optim.LBFGS` on an 8-D Rosenbrock function and a masked quadratic
//! through a fixed linear map, in float64. The reference is every objective evaluation of one
//! `step()` call (iterations and line-search probes alike), written by
//! `scripts/lbfgs_reference.sh` into `tests/fixtures/lbfgs_torch.json`.

use burn::module::{Module, Param};
use burn::optim::{GradientsParams, LBFGSConfig, LineSearchFn};
use burn::prelude::*;
use burn::tensor::DType;
use serde::Deserialize;

#[derive(Deserialize)]
struct Run {
    losses: Vec<f64>,
    x: Vec<f64>,
}

#[derive(Deserialize)]
struct Problem {
    start: Vec<f64>,
    max_iter: usize,
    max_eval: usize,
    float64: Run,
}

#[derive(Deserialize)]
struct Quadratic {
    a: Vec<Vec<f64>>,
    b: Vec<f64>,
    mask: Vec<f64>,
}

#[derive(Deserialize)]
struct Settings {
    lr: f64,
    history_size: usize,
    tolerance_grad: f64,
    tolerance_change: f64,
}

#[derive(Deserialize)]
struct Reference {
    settings: Settings,
    masked_quadratic: Quadratic,
    problems: std::collections::BTreeMap<String, Problem>,
}

#[derive(Module, Debug)]
struct Point {
    x: Param<Tensor<1>>,
}

fn reference() -> Reference {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/lbfgs_torch.json"
    );
    let text = std::fs::read_to_string(path).expect("the checked-in PyTorch reference");
    serde_json::from_str(&text).expect("the reference parses")
}

fn f64_tensor<const D: usize>(values: Vec<f64>, shape: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::from_data(TensorData::new(values, shape), (device, DType::F64))
}

fn rosenbrock(x: Tensor<1>) -> Tensor<1> {
    let n = x.dims()[0];
    let head = x.clone().slice(0..n - 1);
    let tail = x.slice(1..n);
    let a = (tail - head.clone().powi_scalar(2))
        .powi_scalar(2)
        .mul_scalar(100.0);
    let b = head.neg().add_scalar(1.0).powi_scalar(2);
    (a + b).sum()
}

/// Every evaluation of one L-BFGS `step()` from `start` on `objective`, and the final point.
fn run(
    r: &Reference,
    p: &Problem,
    objective: &dyn Fn(Tensor<1>) -> Tensor<1>,
) -> (Vec<f64>, Vec<f64>) {
    let device = Device::flex().autodiff();
    let s = &r.settings;
    let n = p.start.len();
    let point = Point {
        x: Param::from_tensor(f64_tensor(p.start.clone(), [n], &device)),
    };
    let mut optimiser = LBFGSConfig::new()
        .with_max_iter(p.max_iter)
        .with_max_eval(Some(p.max_eval))
        .with_history_size(s.history_size)
        .with_tolerance_grad(s.tolerance_grad)
        .with_tolerance_change(s.tolerance_change)
        .with_line_search_fn(LineSearchFn::StrongWolfe)
        .init();
    let mut losses = Vec::new();
    let (point, _) = optimiser.step(s.lr, point, |m: Point| {
        let loss = objective(m.x.val());
        let value = loss.clone().into_scalar::<f64>();
        losses.push(value);
        (value, GradientsParams::from_grads(loss.backward(), &m))
    });
    let x = point
        .x
        .val()
        .into_data()
        .convert::<f64>()
        .try_to_vec::<f64>()
        .unwrap();
    (losses, x)
}

fn assert_close(what: &str, ours: &[f64], torch: &[f64]) {
    assert_eq!(
        ours.len(),
        torch.len(),
        "{what}: {ours:?} against {torch:?}"
    );
    for (i, (a, b)) in ours.iter().zip(torch).enumerate() {
        let rel = (a - b).abs() / b.abs().max(1e-12);
        assert!(
            rel < 1e-5,
            "{what}[{i}]: ours {a} against PyTorch {b} ({rel:.2e} relative)"
        );
    }
}

#[test]
fn lbfgs_follows_pytorch_on_rosenbrock_and_a_masked_quadratic() {
    let r = reference();
    let q = &r.masked_quadratic;
    let device = Device::flex().autodiff();
    let (rows, cols) = (q.a.len(), q.a[0].len());
    let a = f64_tensor(q.a.concat(), [rows, cols], &device);
    let b = f64_tensor(q.b.clone(), [rows], &device);
    let m = f64_tensor(q.mask.clone(), [rows], &device);
    let count: f64 = q.mask.iter().sum();
    let quadratic = |x: Tensor<1>| {
        let ax = a
            .clone()
            .matmul(x.unsqueeze_dim::<2>(1))
            .squeeze_dim::<1>(1);
        let residual = ax - b.clone();
        (residual.powi_scalar(2) * m.clone())
            .sum()
            .div_scalar(count)
    };
    let objectives: [(&str, &dyn Fn(Tensor<1>) -> Tensor<1>); 2] = [
        ("rosenbrock", &rosenbrock),
        ("masked_quadratic", &quadratic),
    ];
    for (name, objective) in objectives {
        let p = &r.problems[name];
        let (losses, x) = run(&r, p, objective);
        assert_close(&format!("{name} losses"), &losses, &p.float64.losses);
        assert_close(&format!("{name} final x"), &x, &p.float64.x);
        assert!(
            losses.len() > 5,
            "{name}: a real run, {} evaluations",
            losses.len()
        );
        assert!(
            losses.last().unwrap() < &(0.1 * losses[0]),
            "{name} descends"
        );
    }
}
