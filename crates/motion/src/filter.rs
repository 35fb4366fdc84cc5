//! One-dimensional Gaussian smoothing with SciPy's `gaussian_filter1d` semantics.

/// Smooths each column of `signal` (`[T][C]`) along time with a Gaussian of standard deviation
/// `sigma` frames, truncated at `truncate · sigma` (radius `⌊truncate·sigma + 0.5⌋`), normalised
/// over its taps, with `mode='nearest'` edges (the first and last rows repeat).
///
/// Matches `scipy.ndimage.gaussian_filter1d(x, sigma, axis=0, mode='nearest', truncate=truncate)`;
/// accumulation is in `f64` as SciPy does.
pub fn gaussian_filter1d<const C: usize>(
    signal: &[[f64; C]],
    sigma: f64,
    truncate: f64,
) -> Vec<[f64; C]> {
    let n = signal.len();
    if n == 0 {
        return Vec::new();
    }
    let radius = (truncate * sigma + 0.5) as isize;
    let mut weights: Vec<f64> = (-radius..=radius)
        .map(|x| (-0.5 * (x as f64 / sigma).powi(2)).exp())
        .collect();
    let total: f64 = weights.iter().sum();
    weights.iter_mut().for_each(|w| *w /= total);
    // Pad each column with its edge samples once ('nearest'); every output is then a dot
    // product of a contiguous slice with the weights.
    let r = radius as usize;
    let columns: Vec<Vec<f64>> = (0..C)
        .map(|c| {
            let mut col = Vec::with_capacity(n + 2 * r);
            col.extend(std::iter::repeat_n(signal[0][c], r));
            col.extend(signal.iter().map(|row| row[c]));
            col.extend(std::iter::repeat_n(signal[n - 1][c], r));
            col
        })
        .collect();
    (0..n)
        .map(|t| std::array::from_fn(|c| dot(&columns[c][t..t + 2 * r + 1], &weights)))
        .collect()
}

/// `Σ a_i b_i` with four interleaved partial sums (breaks the add-latency chain).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (a4, b4) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = a4
        .remainder()
        .iter()
        .zip(b4.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in a4.zip(b4) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_signal_is_unchanged_and_weights_sum_to_one() {
        let x = vec![[2.5f64, -1.0]; 7];
        for row in gaussian_filter1d(&x, 20.0, 4.0) {
            assert!((row[0] - 2.5).abs() < 1e-12 && (row[1] + 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn impulse_response_matches_scipy() {
        // scipy.ndimage.gaussian_filter1d([0,0,0,1,0,0,0], 1.0, mode='nearest'); radius 4
        let mut x = vec![[0.0f64]; 7];
        x[3][0] = 1.0;
        let y = gaussian_filter1d(&x, 1.0, 4.0);
        let expected = [
            0.00443186, 0.05399113, 0.24197145, 0.39894347, 0.24197145, 0.05399113, 0.00443186,
        ];
        for (a, b) in y.iter().zip(expected) {
            assert!((a[0] - b).abs() < 1e-7, "{} vs {}", a[0], b);
        }
    }

    #[test]
    fn nearest_mode_repeats_the_edge_sample() {
        let mut x = vec![[0.0f64]; 7];
        x[0][0] = 1.0;
        let y = gaussian_filter1d(&x, 1.0, 4.0);
        let expected = [
            0.69947173, 0.30052827, 0.05855682, 0.00456569, 0.00013383, 0.0, 0.0,
        ];
        for (a, b) in y.iter().zip(expected) {
            assert!((a[0] - b).abs() < 1e-7, "{} vs {}", a[0], b);
        }
    }
}
