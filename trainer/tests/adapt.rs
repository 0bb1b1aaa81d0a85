//! Biased regularisation (`train_primal_biased`): adapting a source model, checked against
//! the optimality conditions of `0.5 |w - w_s|^2 + sum_i C_i max(0, 1 - y_i (w.x_i + b))^2`,
//! against the unbiased solver when the source is zero, and for the behaviour that makes it
//! adaptation: small C stays at the source, large C follows the data.

use placed_trainer::primal::{PrimalParams, train_primal, train_primal_biased};
use placed_trainer::{Loss, Problem, SvmParams};

/// `n` samples of `d` features: two overlapping Gaussian-ish classes along a direction.
fn data(n: usize, d: usize, seed: u64) -> (Vec<f32>, Vec<i8>) {
    let mut s = seed;
    let mut next = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 40) as f32 / (1u64 << 24) as f32) - 0.5
    };
    let mut x = Vec::with_capacity(n * d);
    let mut y = Vec::with_capacity(n);
    for i in 0..n {
        let label: i8 = if i % 3 == 0 { 1 } else { -1 };
        for j in 0..d {
            let signal = if j < 4 { 0.6 * label as f32 } else { 0.0 };
            x.push(signal + 2.0 * next());
        }
        y.push(label);
    }
    (x, y)
}

fn params(c: f64) -> SvmParams {
    SvmParams::new(Loss::SquaredHinge, c).with_eps(1e-6)
}

/// The gradient of the biased objective at the returned model, relative to its scale.
fn relative_gradient(
    (x, y, d): (&[f32], &[i8], usize),
    c: f64,
    (w, b): (&[f32], f32),
    (ws, bs): (&[f32], f32),
) -> f64 {
    let mut g: Vec<f64> = w.iter().zip(ws).map(|(a, s)| f64::from(a - s)).collect();
    let mut gb = f64::from(b - bs);
    let mut scale = 0f64;
    for (i, row) in x.chunks_exact(d).enumerate() {
        let yi = f64::from(y[i]);
        let f: f64 = row
            .iter()
            .zip(w)
            .map(|(a, b)| f64::from(*a) * f64::from(*b))
            .sum::<f64>()
            + f64::from(b);
        if yi * f < 1.0 {
            let coef = 2.0 * c * (f - yi);
            for (gj, xj) in g.iter_mut().zip(row) {
                *gj += coef * f64::from(*xj);
            }
            gb += coef;
        }
        scale += 2.0 * c * row.iter().map(|v| f64::from(*v).abs()).sum::<f64>();
    }
    (g.iter().map(|v| v * v).sum::<f64>() + gb * gb).sqrt() / scale.max(1.0)
}

#[test]
fn a_zero_source_is_the_unbiased_problem() {
    let (n, d) = (300, 12);
    let (x, y) = data(n, d, 1);
    let p = Problem::new(&x, n, d, &y).with_bias(1.0);
    let pp = PrimalParams {
        eps: 1e-6,
        ..PrimalParams::default()
    };
    let plain = train_primal(&p, &params(1.0), &pp, None).unwrap();
    let zero = vec![0f32; d];
    let biased = train_primal_biased(&p, &params(1.0), &pp, (&zero, 0.0), None).unwrap();
    for (a, b) in plain.w.iter().zip(&biased.w) {
        assert!((a - b).abs() < 1e-4, "{a} vs {b}");
    }
    assert!((plain.bias - biased.bias).abs() < 1e-4);
    assert!(
        (plain.primal_objective - biased.primal_objective).abs()
            < 1e-6 * plain.primal_objective.abs().max(1.0)
    );
}

#[test]
fn the_biased_solution_is_optimal_and_its_duality_gap_closes() {
    let (n, d) = (400, 16);
    let (x, y) = data(n, d, 2);
    let p = Problem::new(&x, n, d, &y).with_bias(1.0);
    let pp = PrimalParams {
        eps: 1e-8,
        max_newton: 200,
        ..PrimalParams::default()
    };
    // A source model that is wrong in a few coordinates.
    let ws: Vec<f32> = (0..d)
        .map(|j| if j % 2 == 0 { 0.3 } else { -0.2 })
        .collect();
    for c in [0.01, 1.0, 100.0] {
        let m = train_primal_biased(&p, &params(c), &pp, (&ws, 0.5), None).unwrap();
        assert!(m.converged, "C = {c}");
        let rg = relative_gradient((&x, &y, d), c, (&m.w, m.bias), (&ws, 0.5));
        assert!(rg < 1e-6, "C = {c}: relative gradient {rg}");
        let gap = (m.primal_objective - m.dual_objective) / m.primal_objective.abs().max(1e-12);
        assert!(
            gap.abs() < 1e-4,
            "C = {c}: primal {} dual {}",
            m.primal_objective,
            m.dual_objective
        );
        // Warm-started anywhere, the same optimum.
        let start = vec![1.0f32; d];
        let m2 =
            train_primal_biased(&p, &params(c), &pp, (&ws, 0.5), Some((&start, -1.0))).unwrap();
        for (a, b) in m.w.iter().zip(&m2.w) {
            assert!((a - b).abs() < 1e-3, "C = {c}: {a} vs {b}");
        }
    }
}

#[test]
fn small_c_keeps_the_source_and_large_c_follows_the_data() {
    let (n, d) = (500, 10);
    let (x, y) = data(n, d, 3);
    let p = Problem::new(&x, n, d, &y).with_bias(1.0);
    let pp = PrimalParams {
        eps: 1e-6,
        ..PrimalParams::default()
    };
    let ws: Vec<f32> = (0..d).map(|j| if j < 4 { -0.5 } else { 0.5 }).collect();
    let dist = |w: &[f32], v: &[f32]| {
        w.iter()
            .zip(v)
            .map(|(a, b)| f64::from(a - b).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let unbiased = train_primal(&p, &params(100.0), &pp, None).unwrap();
    let small = train_primal_biased(&p, &params(1e-5), &pp, (&ws, 0.0), None).unwrap();
    let large = train_primal_biased(&p, &params(100.0), &pp, (&ws, 0.0), None).unwrap();
    assert!(
        dist(&small.w, &ws) < 0.05 * dist(&unbiased.w, &ws),
        "small C stays near the source"
    );
    assert!(
        dist(&large.w, &unbiased.w) < 0.05 * dist(&ws, &unbiased.w),
        "large C follows the data"
    );
    assert!(large.train_accuracy > 0.8, "{}", large.train_accuracy);
}

#[test]
fn a_source_of_the_wrong_size_or_not_finite_is_refused() {
    let (n, d) = (30, 5);
    let (x, y) = data(n, d, 4);
    let p = Problem::new(&x, n, d, &y).with_bias(1.0);
    let pp = PrimalParams::default();
    assert!(train_primal_biased(&p, &params(1.0), &pp, (&[0.0; 4], 0.0), None).is_err());
    let mut bad = vec![0f32; d];
    bad[2] = f32::NAN;
    let e = train_primal_biased(&p, &params(1.0), &pp, (&bad, 0.0), None).unwrap_err();
    assert!(e.to_string().contains("source model weights[2]"), "{e}");
    assert!(train_primal_biased(&p, &params(1.0), &pp, (&[0.0; 5], f32::INFINITY), None).is_err());
}
