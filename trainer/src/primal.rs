//! A primal Newton solver for the L2-regularised squared-hinge SVM (LIBLINEAR's `-s 2`).
//!
//! At the paper's C = 100 the dual coordinate descent of [`crate::svm`] needs tens of thousands
//! of passes on overlapping classes (LIBLINEAR 2.50 itself falls back to a primal Newton method
//! when its dual solver reaches its pass cap). This solver minimises
//! `f(w) = 0.5 |w|^2 + sum_i C_i max(0, 1 - y_i w.x_i)^2` (with the bias feature as one more
//! coordinate, regularised) by Newton steps: the generalised Hessian
//! `H = I + 2 sum_{i in I} C_i x_i x_i^T` over the samples inside the margin `I`, each step solved
//! approximately by conjugate gradients (one pass over `I` per iteration) and followed by a
//! backtracking line search that costs one pass over the data (the margins along the step are
//! computed once, then every trial step is O(n)). It stops when the gradient norm falls to
//! `eps * min(n+, n-) / n` times its norm at `w = 0` (LIBLINEAR's primal rule, which keeps that
//! reference also when warm-started: relative to a good start's gradient the rule would only
//! get stricter, and a warm-started solve would cost more passes than a cold one), and starts
//! from any given weights: the warm start place models need from their neighbour.
//!
//! [`train_primal_biased`] adapts a source model instead: it minimises `0.5 |w - w_s|^2 + sum_i
//! C_i max(0, 1 - y_i w.x_i)^2` (the biased regulariser of adaptive SVMs, Yang et al. 2007),
//! which is the same problem in `v = w - w_s` with every margin offset by the source model's
//! score `w_s.x_i`: the solver runs unchanged on `v` with those offsets. At small C the result
//! stays near the source model; at large C the data decide.
//!
//! Dense `f32` features, `f64` weights; memory `O(n + d)` beyond the data.

use crate::kernels::Kernels;
use crate::svm::{Loss, Problem, SvmError, SvmModel, SvmParams};

/// Solver settings.
#[derive(Clone, Copy, Debug)]
pub struct PrimalParams {
    /// Relative gradient tolerance (LIBLINEAR's `-s 2` default: 0.01).
    pub eps: f64,
    /// Most Newton iterations.
    pub max_newton: usize,
    /// Most conjugate-gradient iterations per Newton step.
    pub max_cg: usize,
}

impl Default for PrimalParams {
    fn default() -> Self {
        PrimalParams {
            eps: 0.01,
            max_newton: 100,
            max_cg: 250,
        }
    }
}

struct Ctx<'a> {
    p: &'a Problem<'a>,
    k: Kernels,
    c: [f64; 2],
    b: f64,
}

impl Ctx<'_> {
    fn cost(&self, y: i8) -> f64 {
        self.c[usize::from(y > 0)]
    }
    /// `x_i . v` for the first `d` coordinates plus the bias coordinate.
    fn dot(&self, i: usize, v32: &[f32], vb: f64) -> f64 {
        self.k.dot(self.p.row(i), v32) + self.b * vb
    }
    fn objective(&self, w: &[f64], wb: f64, f: &[f64]) -> f64 {
        let mut o = 0.5 * (w.iter().map(|v| v * v).sum::<f64>() + wb * wb);
        for (i, &fi) in f.iter().enumerate() {
            let m = 1.0 - y(self.p.y[i]) * fi;
            if m > 0.0 {
                o += self.cost(self.p.y[i]) * m * m;
            }
        }
        o
    }
}

fn y(v: i8) -> f64 {
    if v > 0 { 1.0 } else { -1.0 }
}

fn to32(v: &[f64], out: &mut [f32]) {
    for (o, x) in out.iter_mut().zip(v) {
        *o = *x as f32;
    }
}

/// Trains the squared-hinge SVM in the primal. `params` supplies C, the class weights and the
/// kernels (its loss must be [`Loss::SquaredHinge`]); `warm` optionally gives starting weights
/// and bias (the additive term, as in [`SvmModel::bias`]).
pub fn train_primal(
    problem: &Problem,
    params: &SvmParams,
    pp: &PrimalParams,
    warm: Option<(&[f32], f32)>,
) -> Result<SvmModel, SvmError> {
    solve(problem, params, pp, warm, None)
}

/// Adapts the source model `prior` (weights, bias as in [`SvmModel::bias`]): minimises `0.5 |w -
/// w_s|^2 + sum_i C_i max(0, 1 - y_i (w.x_i + b))^2` (the bias coordinate regularised toward the
/// source's too). `warm` optionally gives starting weights and bias (default: the source model
/// itself). The returned model is `w` itself (not the difference); its `primal_objective` and
/// `dual_objective` are the biased problem's.
pub fn train_primal_biased(
    problem: &Problem,
    params: &SvmParams,
    pp: &PrimalParams,
    prior: (&[f32], f32),
    warm: Option<(&[f32], f32)>,
) -> Result<SvmModel, SvmError> {
    solve(problem, params, pp, warm, Some(prior))
}

fn solve(
    problem: &Problem,
    params: &SvmParams,
    pp: &PrimalParams,
    warm: Option<(&[f32], f32)>,
    prior: Option<(&[f32], f32)>,
) -> Result<SvmModel, SvmError> {
    let (np, nn) = problem.validate()?;
    params.validate()?;
    if params.loss != Loss::SquaredHinge {
        return Err(SvmError::UnsupportedLoss("hinge"));
    }
    if !(pp.eps.is_finite() && pp.eps > 0.0) {
        return Err(SvmError::InvalidEps(pp.eps));
    }
    let (n, d) = (problem.n, problem.d);
    let ctx = Ctx {
        p: problem,
        k: params.kernels.or_portable(),
        c: [params.c_neg(), params.c_pos()],
        b: problem.bias.map_or(0.0, f64::from),
    };
    // The solver's variable is `w` itself, or with a prior the difference `v = w - w_s`.
    let (prior_w, prior_b) = match prior {
        Some((pw, pb)) => {
            if pw.len() != d {
                return Err(SvmError::Length {
                    what: "source model weights",
                    expected: d,
                    got: pw.len(),
                });
            }
            if let Some(index) = pw.iter().position(|v| !v.is_finite()) {
                return Err(SvmError::NonFinite {
                    what: "source model weights",
                    index,
                    value: pw[index],
                });
            }
            if !pb.is_finite() {
                return Err(SvmError::NonFinite {
                    what: "source model bias",
                    index: 0,
                    value: pb,
                });
            }
            let wb = if ctx.b != 0.0 {
                f64::from(pb) / ctx.b
            } else {
                0.0
            };
            (pw.iter().map(|&v| f64::from(v)).collect::<Vec<f64>>(), wb)
        }
        None => (vec![0f64; d], 0.0),
    };
    let mut w = vec![0f64; d];
    let mut wb = 0f64;
    if let Some((w0, b0)) = warm {
        if w0.len() != d {
            return Err(SvmError::Length {
                what: "warm-start weights",
                expected: d,
                got: w0.len(),
            });
        }
        for ((a, &v), s) in w.iter_mut().zip(w0).zip(&prior_w) {
            *a = f64::from(v) - s;
        }
        if ctx.b != 0.0 {
            wb = f64::from(b0) / ctx.b - prior_b;
        }
    }
    let mut w32 = vec![0f32; d];
    // The source model's score of every sample: the margins' offsets (none without a prior).
    let offset: Vec<f64> = if prior.is_some() {
        to32(&prior_w, &mut w32);
        (0..n).map(|i| ctx.dot(i, &w32, prior_b)).collect()
    } else {
        Vec::new()
    };
    to32(&w, &mut w32);
    // margins f_i = w.x_i + wb*B (+ the source's score)
    let mut f: Vec<f64> = (0..n)
        .map(|i| ctx.dot(i, &w32, wb) + offset.get(i).copied().unwrap_or(0.0))
        .collect();
    if let Some(row) = f.iter().position(|v| !v.is_finite()) {
        return Err(SvmError::FeatureOverflow { row });
    }
    let mut passes = 1usize;
    let (mut g, mut s, mut r, mut pv, mut hp) = (
        vec![0f64; d],
        vec![0f64; d],
        vec![0f64; d],
        vec![0f64; d],
        vec![0f64; d],
    );
    let (mut g32, mut p32) = (vec![0f32; d], vec![0f32; d]);
    let mut active: Vec<usize> = Vec::with_capacity(n);
    let mut u = vec![0f64; n];
    let tol_scale = pp.eps * (np.min(nn).max(1) as f64) / n as f64;
    // The stopping rule's reference is the gradient at w = 0, whatever the start (as
    // LIBLINEAR's newton.cpp computes it): relative to the gradient at a warm start, a good
    // start would only make the rule stricter. At w = 0 every margin is 0, so every sample is
    // inside the margin and g(0) = -2 sum_i C_i y_i x_i (bias coordinate included).
    let g0_norm = {
        let mut g0 = vec![0f64; d];
        let mut g0b = 0f64;
        for i in 0..n {
            let coef = -2.0 * ctx.cost(problem.y[i]) * y(problem.y[i]);
            ctx.k.axpy(coef, problem.row(i), &mut g0, &mut g32);
            g0b += coef * ctx.b;
        }
        passes += 1;
        (g0.iter().map(|v| v * v).sum::<f64>() + g0b * g0b).sqrt()
    };
    let mut converged = false;
    for _newton in 0..pp.max_newton {
        // gradient
        active.clear();
        active.extend((0..n).filter(|&i| y(problem.y[i]) * f[i] < 1.0));
        g.copy_from_slice(&w);
        let mut gb = wb;
        for &i in &active {
            let coef = 2.0 * ctx.cost(problem.y[i]) * (f[i] - y(problem.y[i]));
            ctx.k.axpy(coef, problem.row(i), &mut g, &mut g32);
            gb += coef * ctx.b;
        }
        passes += 1;
        let gnorm = (g.iter().map(|v| v * v).sum::<f64>() + gb * gb).sqrt();
        if gnorm <= tol_scale * g0_norm || gnorm == 0.0 {
            converged = true;
            break;
        }
        // CG on H s = -g
        s.fill(0.0);
        let mut sb = 0.0;
        for (ri, gi) in r.iter_mut().zip(&g) {
            *ri = -gi;
        }
        let mut rb = -gb;
        pv.copy_from_slice(&r);
        let mut pb = rb;
        let mut rr = r.iter().map(|v| v * v).sum::<f64>() + rb * rb;
        let cg_tol = 0.1 * gnorm;
        for _ in 0..pp.max_cg {
            if rr.sqrt() <= cg_tol {
                break;
            }
            // hp = H p
            to32(&pv, &mut p32);
            hp.copy_from_slice(&pv);
            let mut hb = pb;
            for &i in &active {
                let xp = ctx.dot(i, &p32, pb);
                let coef = 2.0 * ctx.cost(problem.y[i]) * xp;
                ctx.k.axpy(coef, problem.row(i), &mut hp, &mut g32);
                hb += coef * ctx.b;
            }
            passes += 1;
            let php = pv.iter().zip(&hp).map(|(a, b)| a * b).sum::<f64>() + pb * hb;
            if php <= 0.0 || !php.is_finite() {
                break;
            }
            let alpha = rr / php;
            for j in 0..d {
                s[j] += alpha * pv[j];
                r[j] -= alpha * hp[j];
            }
            sb += alpha * pb;
            rb -= alpha * hb;
            let rr_new = r.iter().map(|v| v * v).sum::<f64>() + rb * rb;
            let beta = rr_new / rr;
            rr = rr_new;
            for j in 0..d {
                pv[j] = r[j] + beta * pv[j];
            }
            pb = rb + beta * pb;
        }
        // line search along s: margins of the step, then O(n) trials
        to32(&s, &mut p32);
        for (i, ui) in u.iter_mut().enumerate() {
            *ui = ctx.dot(i, &p32, sb);
        }
        passes += 1;
        let f_now = ctx.objective(&w, wb, &f);
        let gs = g.iter().zip(&s).map(|(a, b)| a * b).sum::<f64>() + gb * sb;
        if gs >= 0.0 {
            break; // not a descent direction: numerically at the optimum
        }
        let (ww, ws, ss) = (
            w.iter().map(|v| v * v).sum::<f64>() + wb * wb,
            w.iter().zip(&s).map(|(a, b)| a * b).sum::<f64>() + wb * sb,
            s.iter().map(|v| v * v).sum::<f64>() + sb * sb,
        );
        let mut t = 1.0;
        let mut ok = false;
        for _ in 0..40 {
            let mut o = 0.5 * (ww + 2.0 * t * ws + t * t * ss);
            for i in 0..n {
                let m = 1.0 - y(problem.y[i]) * (f[i] + t * u[i]);
                if m > 0.0 {
                    o += ctx.cost(problem.y[i]) * m * m;
                }
            }
            if o <= f_now + 0.01 * t * gs {
                ok = true;
                break;
            }
            t *= 0.5;
        }
        if !ok {
            break;
        }
        for j in 0..d {
            w[j] += t * s[j];
        }
        wb += t * sb;
        for (fi, ui) in f.iter_mut().zip(&u) {
            *fi += t * ui;
        }
    }
    // Back from the difference to the weights (no-op without a prior).
    let v_sq = w.iter().map(|v| v * v).sum::<f64>() + wb * wb;
    for (a, s) in w.iter_mut().zip(&prior_w) {
        *a += s;
    }
    wb += prior_b;
    to32(&w, &mut w32);
    // Exact margins for the reported objective and accuracy.
    let f: Vec<f64> = (0..n)
        .map(|i| crate::kernels::dot_f64(problem.row(i), &w) + wb * ctx.b)
        .collect();
    passes += 1;
    let objective = ctx.objective(&w, wb, &f)
        - 0.5 * (w.iter().map(|v| v * v).sum::<f64>() + wb * wb)
        + 0.5 * v_sq;
    let correct = (0..n)
        .filter(|&i| (f[i] > 0.0) == (problem.y[i] > 0))
        .count();
    let alpha: Vec<f32> = (0..n)
        .map(|i| (2.0 * ctx.cost(problem.y[i]) * (1.0 - y(problem.y[i]) * f[i]).max(0.0)) as f32)
        .collect();
    let sum_a: f64 = alpha.iter().map(|&a| f64::from(a)).sum();
    let quad: f64 = (0..n)
        .map(|i| f64::from(alpha[i]).powi(2) / (4.0 * ctx.cost(problem.y[i])))
        .sum();
    // With a prior the dual is sum_i a_i (1 - y_i o_i) - |v|^2 / 2 - quad (o_i the source's
    // score): the source's margins are what the data need not supply.
    let offset_term: f64 = offset
        .iter()
        .zip(&alpha)
        .zip(problem.y)
        .map(|((o, a), &yi)| f64::from(*a) * y(yi) * o)
        .sum();
    let dual = sum_a - offset_term - 0.5 * v_sq - quad;
    Ok(SvmModel {
        w: w32,
        bias: (wb * ctx.b) as f32,
        support_vectors: alpha.iter().filter(|&&a| a > 0.0).count(),
        alpha,
        passes,
        converged,
        primal_objective: objective,
        dual_objective: dual,
        train_accuracy: correct as f64 / n as f64,
        warm_scale: [1.0, 1.0],
    })
}
