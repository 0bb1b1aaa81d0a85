//! The L2-regularised linear SVM, trained by dual coordinate descent (Hsieh, Chang, Lin, Keerthi
//! and Sundararajan, ICML 2008), as LIBLINEAR 2.50's `solve_l2r_l1l2_svc` does it for `-s 3`
//! (hinge loss, "L1-loss") and `-s 1` (squared hinge loss, "L2-loss").
//!
//! # The problem
//! With the bias feature `B` appended to every row (LIBLINEAR's `-B`), `x_i <- [x_i, B]`, and
//! `w <- [w, w_b]`, the primal is
//!
//! ```text
//!   min_w  0.5 |w|^2 + sum_i C_i loss(y_i w.x_i)
//!   C_i = C * weight_pos (y_i = +1), C * weight_neg (y_i = -1)
//!   loss(m) = max(0, 1 - m)          (Loss::Hinge)
//!   loss(m) = max(0, 1 - m)^2        (Loss::SquaredHinge)
//! ```
//!
//! so the bias is regularised like any weight. Its dual is
//!
//! ```text
//!   min_a  0.5 a' (Q + D) a - sum_i a_i   s.t. 0 <= a_i <= U_i,   Q_ij = y_i y_j x_i.x_j,
//!   hinge:          D_ii = 0,          U_i = C_i
//!   squared hinge:  D_ii = 1 / (2 C_i), U_i = infinity
//! ```
//!
//! with `w = sum_i a_i y_i x_i`. The solver keeps `w` and updates one `a_i` at a time in closed
//! form: `G = y_i w.x_i - 1 + D_ii a_i`, `a_i <- clip(a_i - G / (|x_i|^2 + D_ii), 0, U_i)`,
//! `w <- w + (a_i_new - a_i_old) y_i x_i`.
//!
//! # What is LIBLINEAR's, exactly
//! - a fresh random permutation of the active variables every pass (ours from a seeded
//!   [`SplitMix64`], so a run is reproducible, where LIBLINEAR calls `rand()`);
//! - shrinking: a variable at a bound whose gradient points outward by more than the previous
//!   pass's extreme projected gradient (`G > PGmax_old` at 0, `G < PGmin_old` at `U_i`) leaves
//!   the active set;
//! - the stopping rule: a pass whose projected gradients satisfy `PGmax - PGmin <= eps` and
//!   `|PGmax|, |PGmin| <= eps` ends the solve if every variable was active, and otherwise makes
//!   every variable active again and resets `PGmax_old = inf`, `PGmin_old = -inf`; between passes
//!   a non-positive `PGmax_old` becomes `inf` and a non-negative `PGmin_old` becomes `-inf`;
//! - a variable is updated only when `|PG| > 1e-12`;
//! - at most 300 passes for both losses (`dual_solver_max_iter` in 2.50's `train_one`), the
//!   default of [`SvmParams::max_iter`]. When `-s 1` reaches it, LIBLINEAR goes on with its
//!   primal Newton solver (`-s 2`); we do not: the model comes back with `converged == false`,
//!   and a caller who wants more passes sets `max_iter`.
//!
//! One guard LIBLINEAR lacks: a pass in which every variable had been shrunk away counts as
//! satisfying the stopping rule (LIBLINEAR would spin to `max_iter`), so the variables are
//! reactivated and checked.
//!
//! # Precision
//! Features are `f32` and are never copied or widened: memory is `n * d * 4` bytes for the
//! caller's matrix plus `O(n + d)` for the solver (`a`, `|x_i|^2`, the permutation, `w` twice).
//! `w` is kept in `f64` (the master, which receives every update without drift) and mirrored in
//! `f32` (which the dot products read, 8 lanes per AVX2 register); the dual variables are `f64`.
//! Dot products accumulate `f32` products in blocks and sum the blocks in `f64`
//! ([`crate::kernels`]). Objectives and margins reported in the model are computed once more in
//! `f64` from the returned `f32` weights, so they describe exactly the model the caller gets.
//!
//! # Warm starts
//! Because the bias is a regularised weight, the dual has no equality constraint
//! (`sum_i a_i y_i = 0` appears only with an unregularised bias): its feasible set is the box
//! `0 <= a_i <= U_i`. Any `a` in the box is therefore a valid start, and coordinate descent
//! converges to the same optimum from it; only the number of passes changes. The one invariant
//! the updates need is `w = sum_i a_i y_i x_i`, so `w` is always rebuilt from the starting `a`,
//! never taken as given. [`WarmStart::Alpha`] clips the given values into the box (hard negative
//! mining: the previous round's `a` for the samples kept, 0 for new ones). [`WarmStart::Weights`]
//! derives `a` from a weight vector `w0` (a neighbouring place's model) by the KKT conditions at
//! the margins `m_i = y_i w0.x_i`:
//! - squared hinge: `a_i = 2 C_i max(0, 1 - m_i)`, exact at the optimum (`a_i = 2 C_i xi_i`), so
//!   the optimal `w` of this problem reproduces itself;
//! - hinge: `a_i = U_i` inside the margin, 0 outside it, and in between for the samples whose
//!   margin lies within [`HINGE_MARGIN_BAND`] of 1 (`a_i = U_i (1 + band - m_i) / (2 band)`,
//!   clipped): the KKT conditions leave `a_i` free in `[0, U_i]` exactly at `m_i = 1`, and a
//!   band around it puts those support vectors half-way rather than at a bound.
//!
//! Either start is then scaled per class: the positives' `a_i` by `t_pos >= 0` and the
//! negatives' by `t_neg >= 0`, the pair that maximises the dual (a 2x2 concave quadratic,
//! capped so the scaled `a` stays in the box). The scaled start has a dual objective at least
//! that of the unscaled one and of the cold start `a = 0`, so a poor start cannot put the solver
//! further from the optimum, in the dual, than no start at all. Two factors rather than one
//! because the largest error of a derived start is the class balance `sum_i a_i y_i`, which is
//! the bias weight itself and, with non-negative features, the component of `w` along the mean
//! feature vector.
//!
//! # What warm starts buy, measured (C = 100, class-balanced, `tests/warm_start.rs`)
//! With `C_i` in the hundreds the duals are large and `w = sum_i a_i y_i x_i` is a sum with
//! massive cancellation: a relative error `e` in the `a_i` gives an error in `w` many times
//! `e |w|`.
//! - From dual variables: hard negative mining (10% new hard negatives, 0 for them) saves
//!   14% (squared hinge) and 19% (hinge) of the passes in the test, and on a set twice as large
//!   8% and none: the long tail of the descent, not the start, dominates. The same samples
//!   with features jittered by 0.3% (a neighbouring place whose samples correspond one to one)
//!   save 50-80%.
//! - From weights, squared hinge: works when `w0` is within about 1-3% of the new optimum
//!   (0.3% jitter: about a third of the cold passes); beyond that the derived start is scaled
//!   towards 0 and costs what a cold start does; from the problem's own optimum it needs 1%.
//! - From weights, hinge: no gain: the free support vectors' duals are undetermined by `w0`,
//!   and their error is amplified as above. Prefer [`WarmStart::Alpha`] whenever the samples of
//!   the two problems correspond.
//!
//! Dual coordinate descent itself is slow at this `C`: the `overlap` golden (3,000 x 320) needs
//! about 33,000 passes (squared hinge) and 84,000 (hinge) to reach `eps = 1e-4`. LIBLINEAR
//! meets the same wall at its 300-pass limit; for `-s 1` its way out is its primal Newton
//! solver, which is also where a warm start from weights is natural (LIBLINEAR accepts initial
//! weights only for its primal solvers).

use crate::kernels::{Kernels, dot_f64};
use crate::rng::SplitMix64;
use thiserror::Error;

/// Half-width of the band of margins around 1 in which a hinge-loss warm start from weights
/// gives a sample an intermediate dual value (see the module doc).
pub const HINGE_MARGIN_BAND: f64 = 0.1;

/// Which loss the SVM minimises (which LIBLINEAR dual solver it is).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Loss {
    /// `max(0, 1 - m)`: LIBLINEAR `-s 3`, "L2-regularised L1-loss SVC (dual)".
    Hinge,
    /// `max(0, 1 - m)^2`: LIBLINEAR `-s 1` (its default), "L2-regularised L2-loss SVC (dual)".
    SquaredHinge,
}

impl Loss {
    /// LIBLINEAR's `-s` number for this dual solver.
    pub fn liblinear_solver(self) -> u32 {
        match self {
            Loss::Hinge => 3,
            Loss::SquaredHinge => 1,
        }
    }

    /// The loss of one sample at margin `m = y w.x`.
    #[inline]
    pub fn of_margin(self, m: f64) -> f64 {
        let xi = (1.0 - m).max(0.0);
        match self {
            Loss::Hinge => xi,
            Loss::SquaredHinge => xi * xi,
        }
    }
}

/// Why a problem, its parameters or a warm start were refused.
#[derive(Clone, Debug, PartialEq, Error)]
pub enum SvmError {
    /// `n * d` does not fit in `usize`.
    #[error("n * d = {n} * {d} overflows the address space")]
    SizeOverflow {
        /// Samples.
        n: usize,
        /// Features per sample.
        d: usize,
    },
    /// `x.len() != n * d`.
    #[error("x has {got} values, but n * d = {n} * {d} needs {expected} (row-major, n rows of d)")]
    XShape {
        /// Samples.
        n: usize,
        /// Features per sample.
        d: usize,
        /// `n * d`.
        expected: usize,
        /// `x.len()`.
        got: usize,
    },
    /// `y.len() != n`.
    #[error("y has {got} labels, but there are n = {n} samples")]
    YShape {
        /// Samples.
        n: usize,
        /// `y.len()`.
        got: usize,
    },
    /// A label other than +1 or -1.
    #[error("label y[{index}] = {value}: labels must be +1 or -1")]
    InvalidLabel {
        /// The sample.
        index: usize,
        /// Its label.
        value: i8,
    },
    /// One class has no sample (also for `n == 0`).
    #[error("no sample has label {label:+} among the {n}: training needs both classes")]
    MissingClass {
        /// The absent label, +1 or -1.
        label: i8,
        /// Samples in the problem.
        n: usize,
    },
    /// A feature is NaN or infinite.
    #[error("feature x[{row}][{col}] = {value} is not finite")]
    NonFiniteFeature {
        /// The sample.
        row: usize,
        /// The feature.
        col: usize,
        /// Its value.
        value: f32,
    },
    /// A row's squared norm (or its dot product with the weights) overflows although every
    /// value is finite.
    #[error("row {row}: its features are too large (|x|^2 or w.x overflows); scale them")]
    FeatureOverflow {
        /// The sample.
        row: usize,
    },
    /// The bias feature value `B` is not a finite positive number.
    #[error("bias feature B = {0}: must be finite and > 0 (use no bias feature instead of 0)")]
    InvalidBias(f32),
    /// `C <= 0` or not finite.
    #[error("C = {0}: must be finite and > 0")]
    InvalidC(f64),
    /// A class weight `<= 0` or not finite.
    #[error("weight of class {label:+} = {value}: must be finite and > 0")]
    InvalidClassWeight {
        /// The class, +1 or -1.
        label: i8,
        /// The weight.
        value: f64,
    },
    /// `C * weight` overflows.
    #[error("C * weight of class {label:+} = {value} is not finite")]
    InvalidClassC {
        /// The class, +1 or -1.
        label: i8,
        /// `C * weight`.
        value: f64,
    },
    /// The solver does not handle this loss (the primal Newton solver is for the squared hinge).
    #[error("this solver does not support the {0} loss")]
    UnsupportedLoss(&'static str),
    /// The stopping tolerance is `<= 0` or not finite.
    #[error("eps = {0}: must be finite and > 0")]
    InvalidEps(f64),
    /// `max_iter == 0`.
    #[error("max_iter = 0: at least one pass is needed")]
    InvalidMaxIter,
    /// A warm-start or evaluated vector of the wrong length.
    #[error("{what} has {got} values, expected {expected}")]
    Length {
        /// Which vector (`"warm-start alpha"`, `"weights"`).
        what: &'static str,
        /// The length it needs.
        expected: usize,
        /// Its length.
        got: usize,
    },
    /// A warm-start or evaluated vector holds a NaN or an infinity.
    #[error("{what}[{index}] = {value} is not finite")]
    NonFinite {
        /// Which vector (`"warm-start alpha"`, `"weights"`, `"bias"`).
        what: &'static str,
        /// The position.
        index: usize,
        /// The value.
        value: f32,
    },
}

/// A binary training set: `n` dense rows of `d` `f32` features, borrowed, and labels `+1`/`-1`.
#[derive(Clone, Copy, Debug)]
pub struct Problem<'a> {
    /// `n * d` features, row-major (sample after sample).
    pub x: &'a [f32],
    /// Number of samples.
    pub n: usize,
    /// Features per sample (without the bias feature).
    pub d: usize,
    /// `n` labels, each `+1` or `-1`.
    pub y: &'a [i8],
    /// The bias feature's value `B`, appended to every row and regularised like any weight
    /// (LIBLINEAR's `-B`); `None` for a model without bias.
    pub bias: Option<f32>,
}

impl<'a> Problem<'a> {
    /// A problem without bias feature (checked when used, see [`Problem::validate`]).
    pub fn new(x: &'a [f32], n: usize, d: usize, y: &'a [i8]) -> Problem<'a> {
        Problem {
            x,
            n,
            d,
            y,
            bias: None,
        }
    }

    /// The same problem with the bias feature `b` (LIBLINEAR's `-B b`; the goldens use 1).
    pub fn with_bias(self, b: f32) -> Problem<'a> {
        Problem {
            bias: Some(b),
            ..self
        }
    }

    /// Sample `i`'s features. Panics if `i >= n` or the shape is wrong; validate first.
    #[inline]
    pub fn row(&self, i: usize) -> &'a [f32] {
        &self.x[i * self.d..(i + 1) * self.d]
    }

    /// The number of `+1` and of `-1` labels (other values are counted in neither).
    pub fn class_counts(&self) -> (usize, usize) {
        let pos = self.y.iter().filter(|&&v| v == 1).count();
        let neg = self.y.iter().filter(|&&v| v == -1).count();
        (pos, neg)
    }

    /// Checks shapes, labels, both classes and the bias value, without reading the features;
    /// returns the class counts `(n_pos, n_neg)`.
    pub fn validate_shape(&self) -> Result<(usize, usize), SvmError> {
        let (n, d) = (self.n, self.d);
        let expected = n.checked_mul(d).ok_or(SvmError::SizeOverflow { n, d })?;
        if self.x.len() != expected {
            return Err(SvmError::XShape {
                n,
                d,
                expected,
                got: self.x.len(),
            });
        }
        if self.y.len() != n {
            return Err(SvmError::YShape {
                n,
                got: self.y.len(),
            });
        }
        if let Some((index, &value)) = self.y.iter().enumerate().find(|&(_, &v)| v != 1 && v != -1)
        {
            return Err(SvmError::InvalidLabel { index, value });
        }
        if let Some(b) = self.bias
            && !(b.is_finite() && b > 0.0)
        {
            return Err(SvmError::InvalidBias(b));
        }
        let (pos, neg) = self.class_counts();
        if pos == 0 {
            return Err(SvmError::MissingClass { label: 1, n });
        }
        if neg == 0 {
            return Err(SvmError::MissingClass { label: -1, n });
        }
        Ok((pos, neg))
    }

    /// [`Problem::validate_shape`], and every feature finite (one pass over `x`).
    pub fn validate(&self) -> Result<(usize, usize), SvmError> {
        let counts = self.validate_shape()?;
        if let Some(k) = self.x.iter().position(|v| !v.is_finite()) {
            return Err(SvmError::NonFiniteFeature {
                row: k / self.d,
                col: k % self.d,
                value: self.x[k],
            });
        }
        Ok(counts)
    }

    /// The error for a row whose norm or margin came out non-finite.
    fn row_error(&self, row: usize) -> SvmError {
        match self.row(row).iter().position(|v| !v.is_finite()) {
            Some(col) => SvmError::NonFiniteFeature {
                row,
                col,
                value: self.row(row)[col],
            },
            None => SvmError::FeatureOverflow { row },
        }
    }

    fn b(&self) -> f64 {
        self.bias.map_or(0.0, f64::from)
    }
}

/// The class-balanced weights LIBLINEAR users pass as `-w1 n/(2 n_pos) -w-1 n/(2 n_neg)`:
/// `(weight_pos, weight_neg)`, each class carrying half the total cost.
pub fn balanced_class_weights(n_pos: usize, n_neg: usize) -> Result<(f64, f64), SvmError> {
    let n = n_pos + n_neg;
    if n_pos == 0 {
        return Err(SvmError::MissingClass { label: 1, n });
    }
    if n_neg == 0 {
        return Err(SvmError::MissingClass { label: -1, n });
    }
    let n = n as f64;
    Ok((n / (2.0 * n_pos as f64), n / (2.0 * n_neg as f64)))
}

/// The solver's parameters. [`SvmParams::default`] is LIBLINEAR's `-s 1 -c 1 -e 0.1`.
#[derive(Clone, Debug, PartialEq)]
pub struct SvmParams {
    /// The loss (which dual solver).
    pub loss: Loss,
    /// The cost `C` (LIBLINEAR's `-c`); the paper uses 100.
    pub c: f64,
    /// Multiplies `C` for the `+1` samples (LIBLINEAR's `-w1`).
    pub weight_pos: f64,
    /// Multiplies `C` for the `-1` samples (LIBLINEAR's `-w-1`).
    pub weight_neg: f64,
    /// Stopping tolerance on the projected gradient (LIBLINEAR's `-e`, default 0.1; the
    /// goldens use 1e-4).
    pub eps: f64,
    /// Most passes over the (active) samples; LIBLINEAR 2.50 stops both dual solvers at 300.
    pub max_iter: usize,
    /// Shrink variables stuck at a bound (LIBLINEAR always does); `false` visits every
    /// variable every pass.
    pub shrinking: bool,
    /// Seed of the permutation generator: equal seeds, equal runs.
    pub seed: u64,
    /// Inner-loop implementation; an unsupported choice falls back to the portable one.
    pub kernels: Kernels,
}

impl Default for SvmParams {
    fn default() -> SvmParams {
        SvmParams {
            loss: Loss::SquaredHinge,
            c: 1.0,
            weight_pos: 1.0,
            weight_neg: 1.0,
            eps: 0.1,
            max_iter: 300,
            shrinking: true,
            seed: 1,
            kernels: Kernels::detect(),
        }
    }
}

impl SvmParams {
    /// LIBLINEAR's defaults with the given loss and `C`.
    pub fn new(loss: Loss, c: f64) -> SvmParams {
        SvmParams {
            loss,
            c,
            ..SvmParams::default()
        }
    }

    /// The same parameters with the class-balanced weights of [`balanced_class_weights`].
    pub fn balanced(self, n_pos: usize, n_neg: usize) -> Result<SvmParams, SvmError> {
        let (weight_pos, weight_neg) = balanced_class_weights(n_pos, n_neg)?;
        Ok(SvmParams {
            weight_pos,
            weight_neg,
            ..self
        })
    }

    /// The same parameters with another tolerance.
    pub fn with_eps(self, eps: f64) -> SvmParams {
        SvmParams { eps, ..self }
    }

    /// `C * weight_pos`.
    pub fn c_pos(&self) -> f64 {
        self.c * self.weight_pos
    }

    /// `C * weight_neg`.
    pub fn c_neg(&self) -> f64 {
        self.c * self.weight_neg
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), SvmError> {
        if !(self.c.is_finite() && self.c > 0.0) {
            return Err(SvmError::InvalidC(self.c));
        }
        for (label, value) in [(1i8, self.weight_pos), (-1, self.weight_neg)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(SvmError::InvalidClassWeight { label, value });
            }
        }
        for (label, value) in [(1i8, self.c_pos()), (-1, self.c_neg())] {
            if !(value.is_finite() && value > 0.0) {
                return Err(SvmError::InvalidClassC { label, value });
            }
        }
        if !(self.eps.is_finite() && self.eps > 0.0) {
            return Err(SvmError::InvalidEps(self.eps));
        }
        if self.max_iter == 0 {
            return Err(SvmError::InvalidMaxIter);
        }
        Ok(())
    }

    /// `C_i` for class index 0 (`-1`) and 1 (`+1`).
    fn costs(&self) -> [f64; 2] {
        [self.c_neg(), self.c_pos()]
    }

    /// `(D_ii, U_i)` for class index 0 (`-1`) and 1 (`+1`).
    fn diag_upper(&self) -> ([f64; 2], [f64; 2]) {
        let c = self.costs();
        match self.loss {
            Loss::Hinge => ([0.0; 2], c),
            Loss::SquaredHinge => ([0.5 / c[0], 0.5 / c[1]], [f64::INFINITY; 2]),
        }
    }
}

/// Where the dual variables start.
#[derive(Clone, Copy, Debug, Default)]
pub enum WarmStart<'a> {
    /// All zero (LIBLINEAR's only start).
    #[default]
    Cold,
    /// Given dual variables, one per sample, clipped into `[0, U_i]` (NaN and infinities are
    /// refused): e.g. the previous hard-negative-mining round's [`SvmModel::alpha`] for the
    /// samples kept and 0 for the new ones.
    Alpha(&'a [f32]),
    /// Dual variables derived from a model's weights by the KKT conditions (see the module
    /// doc), e.g. a neighbouring place's model. `bias` is the additive term, as in
    /// [`SvmModel::bias`]; it is ignored when the problem has no bias feature.
    Weights {
        /// `d` weights.
        w: &'a [f32],
        /// The additive bias term.
        bias: f32,
    },
}

/// A trained model and how the solve went.
#[derive(Clone, Debug, PartialEq)]
pub struct SvmModel {
    /// `d` weights: the decision value of `x` is `w.x + bias`.
    pub w: Vec<f32>,
    /// The additive term: the bias feature's weight times `B` (0 without bias feature).
    pub bias: f32,
    /// The dual variables, one per sample (`> 0` for support vectors).
    pub alpha: Vec<f32>,
    /// Passes over the active set (LIBLINEAR's `#iter`).
    pub passes: usize,
    /// Whether the stopping rule was met (otherwise `max_iter` passes ran).
    pub converged: bool,
    /// `0.5 (|w|^2 + w_b^2) + sum_i C_i loss_i` at the returned weights.
    pub primal_objective: f64,
    /// `sum_i a_i - 0.5 (|w|^2 + w_b^2) - 0.5 sum_i D_ii a_i^2` (the dual maximised; at most
    /// the primal objective, equal at the optimum).
    pub dual_objective: f64,
    /// Fraction of training samples with `sign(w.x + bias) == y` (a decision value of 0 counts
    /// as `-1`, as in LIBLINEAR's `predict`).
    pub train_accuracy: f64,
    /// Samples with `a_i > 0`.
    pub support_vectors: usize,
    /// The factors `(t_pos, t_neg)` the warm start's positive and negative dual variables were
    /// scaled by (see the module doc); `(1, 1)` for a cold start.
    pub warm_scale: [f64; 2],
}

impl SvmModel {
    /// The decision value `w.x + bias` of one row of `d` features (no allocation).
    pub fn decision(&self, x: &[f32]) -> f32 {
        (Kernels::detect().dot(x, &self.w) + f64::from(self.bias)) as f32
    }

    /// `primal_objective - dual_objective`, non-negative up to rounding, 0 at the optimum.
    pub fn duality_gap(&self) -> f64 {
        self.primal_objective - self.dual_objective
    }
}

#[inline]
fn class(y: i8) -> usize {
    usize::from(y > 0)
}

#[inline]
fn sign(y: i8) -> f64 {
    if y > 0 { 1.0 } else { -1.0 }
}

fn check_finite(what: &'static str, v: &[f32]) -> Result<(), SvmError> {
    match v.iter().position(|a| !a.is_finite()) {
        Some(index) => Err(SvmError::NonFinite {
            what,
            index,
            value: v[index],
        }),
        None => Ok(()),
    }
}

/// Primal objective and training accuracy of the decision function `w.x + bias_term`, with
/// `w_b = bias_term / B` regularised when the problem has a bias feature.
fn evaluate(
    problem: &Problem,
    params: &SvmParams,
    w: &[f64],
    bias_term: f64,
) -> Result<(f64, f64), SvmError> {
    let costs = params.costs();
    let wb = problem.bias.map_or(0.0, |b| bias_term / f64::from(b));
    let mut objective = 0.5 * (w.iter().map(|v| v * v).sum::<f64>() + wb * wb);
    let mut correct = 0usize;
    for i in 0..problem.n {
        let f = dot_f64(problem.row(i), w) + bias_term;
        if !f.is_finite() {
            return Err(problem.row_error(i));
        }
        let y = problem.y[i];
        objective += costs[class(y)] * params.loss.of_margin(sign(y) * f);
        if (f > 0.0) == (y > 0) {
            correct += 1;
        }
    }
    Ok((objective, correct as f64 / problem.n as f64))
}

fn check_weights(problem: &Problem, w: &[f32], bias: f32) -> Result<(), SvmError> {
    if w.len() != problem.d {
        return Err(SvmError::Length {
            what: "weights",
            expected: problem.d,
            got: w.len(),
        });
    }
    check_finite("weights", w)?;
    check_finite("bias", &[bias])
}

/// The primal objective `0.5 (|w|^2 + w_b^2) + sum_i C_i loss(y_i (w.x_i + bias))` of any
/// weights, with `w_b = bias / B`; `C_i`, the loss and nothing else taken from `params`.
/// Without bias feature, `bias` is an unregularised offset (0 for a model trained here).
pub fn primal_objective(
    problem: &Problem,
    params: &SvmParams,
    w: &[f32],
    bias: f32,
) -> Result<f64, SvmError> {
    problem.validate_shape()?;
    params.validate()?;
    check_weights(problem, w, bias)?;
    let w64: Vec<f64> = w.iter().map(|&v| f64::from(v)).collect();
    Ok(evaluate(problem, params, &w64, f64::from(bias))?.0)
}

/// The fraction of samples with `sign(w.x_i + bias) == y_i` (0 counts as `-1`).
pub fn accuracy(problem: &Problem, w: &[f32], bias: f32) -> Result<f64, SvmError> {
    problem.validate_shape()?;
    check_weights(problem, w, bias)?;
    let w64: Vec<f64> = w.iter().map(|&v| f64::from(v)).collect();
    Ok(evaluate(problem, &SvmParams::default(), &w64, f64::from(bias))?.1)
}

/// Trains the SVM on `problem` (see the module doc for the problem, the algorithm and the warm
/// starts). Validates everything first: no input makes it panic.
pub fn train(problem: &Problem, params: &SvmParams, warm: WarmStart) -> Result<SvmModel, SvmError> {
    problem.validate_shape()?;
    params.validate()?;
    let (n, d) = (problem.n, problem.d);
    let b = problem.b();
    let k = params.kernels.or_portable();
    let (diag, upper) = params.diag_upper();
    let y = problem.y;

    // |x_i|^2 + B^2 + D_ii. A non-finite norm is a non-finite feature; a norm beyond f32's
    // range (which the f32 lanes of the dot products could not hold) is refused as well.
    let mut qd = Vec::with_capacity(n);
    for (i, &yi) in y.iter().enumerate() {
        let s = k.sumsq(problem.row(i));
        if s.is_nan() || s > f64::from(f32::MAX) {
            return Err(problem.row_error(i));
        }
        qd.push(s + b * b + diag[class(yi)]);
    }

    // The starting dual point, clipped into the box.
    let mut alpha = vec![0f64; n];
    match warm {
        WarmStart::Cold => {}
        WarmStart::Alpha(a) => {
            if a.len() != n {
                return Err(SvmError::Length {
                    what: "warm-start alpha",
                    expected: n,
                    got: a.len(),
                });
            }
            check_finite("warm-start alpha", a)?;
            for i in 0..n {
                let u = upper[class(y[i])];
                let v = f64::from(a[i]).clamp(0.0, u);
                // f32 round trips of U_i land within an ulp of it: snap them onto the bound.
                alpha[i] = if u.is_finite() && v >= u * (1.0 - 1e-6) {
                    u
                } else {
                    v
                };
            }
        }
        WarmStart::Weights { w, bias } => {
            check_weights(problem, w, bias)?;
            let w0: Vec<f64> = w.iter().map(|&v| f64::from(v)).collect();
            let bias_term = if problem.bias.is_some() {
                f64::from(bias)
            } else {
                0.0
            };
            let costs = params.costs();
            for i in 0..n {
                let f = dot_f64(problem.row(i), &w0) + bias_term;
                if !f.is_finite() {
                    return Err(problem.row_error(i));
                }
                let m = sign(y[i]) * f;
                let c = costs[class(y[i])];
                alpha[i] = match params.loss {
                    Loss::SquaredHinge => 2.0 * c * (1.0 - m).max(0.0),
                    Loss::Hinge => {
                        let band = HINGE_MARGIN_BAND;
                        (c * (1.0 + band - m) / (2.0 * band)).clamp(0.0, c)
                    }
                };
            }
        }
    }

    // w = sum_i a_i y_i x_i, the invariant every update relies on, built with the start's
    // per-class scaling.
    let mut w64 = vec![0f64; d];
    let mut w32 = vec![0f32; d];
    let mut wb = 0f64;
    let warm_scale = if matches!(warm, WarmStart::Cold) {
        [1.0, 1.0]
    } else {
        scale_start(
            problem, k, &mut alpha, &mut w64, &mut w32, &mut wb, &diag, &upper,
        )
    };

    let mut index: Vec<u32> = (0..n as u32).collect();
    let mut active = n;
    let mut rng = SplitMix64::new(params.seed);
    let (mut pgmax_old, mut pgmin_old) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut passes = 0;
    let mut converged = false;
    while passes < params.max_iter {
        let (mut pgmax_new, mut pgmin_new) = (f64::NEG_INFINITY, f64::INFINITY);
        rng.shuffle_prefix(&mut index, active);
        let mut s = 0;
        while s < active {
            let i = index[s] as usize;
            let (yi, ci) = (sign(y[i]), class(y[i]));
            let row = problem.row(i);
            let a = alpha[i];
            let g = yi * (k.dot(row, &w32) + wb * b) - 1.0 + a * diag[ci];
            let u = upper[ci];
            let mut pg = 0.0;
            if a == 0.0 {
                if g > pgmax_old {
                    active -= 1;
                    index.swap(s, active);
                    continue;
                }
                if g < 0.0 {
                    pg = g;
                }
            } else if a == u {
                if g < pgmin_old {
                    active -= 1;
                    index.swap(s, active);
                    continue;
                }
                if g > 0.0 {
                    pg = g;
                }
            } else {
                pg = g;
            }
            pgmax_new = pgmax_new.max(pg);
            pgmin_new = pgmin_new.min(pg);
            if pg.abs() > 1e-12 {
                let new = (a - g / qd[i]).max(0.0).min(u);
                alpha[i] = new;
                let delta = (new - a) * yi;
                k.axpy(delta, row, &mut w64, &mut w32);
                wb += delta * b;
            }
            s += 1;
        }
        passes += 1;
        if active == 0 {
            // Everything shrunk: nothing violates, so check every variable again.
            pgmax_new = 0.0;
            pgmin_new = 0.0;
        }
        let eps = params.eps;
        if pgmax_new - pgmin_new <= eps && pgmax_new.abs() <= eps && pgmin_new.abs() <= eps {
            if active == n {
                converged = true;
                break;
            }
            active = n;
            pgmax_old = f64::INFINITY;
            pgmin_old = f64::NEG_INFINITY;
            continue;
        }
        if params.shrinking {
            pgmax_old = if pgmax_new <= 0.0 {
                f64::INFINITY
            } else {
                pgmax_new
            };
            pgmin_old = if pgmin_new >= 0.0 {
                f64::NEG_INFINITY
            } else {
                pgmin_new
            };
        }
    }

    let sq = w64.iter().map(|v| v * v).sum::<f64>() + wb * wb;
    let dual_objective = alpha
        .iter()
        .zip(y)
        .map(|(a, &yi)| a - 0.5 * diag[class(yi)] * a * a)
        .sum::<f64>()
        - 0.5 * sq;
    let w: Vec<f32> = w64.iter().map(|&v| v as f32).collect();
    let bias = (wb * b) as f32;
    let wr: Vec<f64> = w.iter().map(|&v| f64::from(v)).collect();
    let (primal_objective, train_accuracy) = evaluate(problem, params, &wr, f64::from(bias))?;
    Ok(SvmModel {
        w,
        bias,
        support_vectors: alpha.iter().filter(|&&a| a > 0.0).count(),
        alpha: alpha.iter().map(|&a| a as f32).collect(),
        passes,
        converged,
        primal_objective,
        dual_objective,
        train_accuracy,
        warm_scale,
    })
}

/// Scales the warm start's positive and negative dual variables by the `(t_pos, t_neg) >= 0`
/// that maximise the dual, capped to the box; rebuilds `w` accordingly; returns the factors.
///
/// With `w_+ = sum_{y_i = +1} a_i x_i` and `w_- = sum_{y_i = -1} a_i x_i` (bias feature
/// included), `w = t_pos w_+ - t_neg w_-`, and the dual is the concave quadratic
/// `t.l - 0.5 t' H t` with `l = (sum_+ a_i, sum_- a_i)`, `H = [[|w_+|^2 + q_+, -w_+.w_-],
/// [-w_+.w_-, |w_-|^2 + q_-]]`, `q = sum D_ii a_i^2` per class. Its maximum over the box is the
/// unconstrained one if feasible, else on an edge: a handful of candidates, all checked.
#[allow(clippy::too_many_arguments)]
fn scale_start(
    problem: &Problem,
    k: Kernels,
    alpha: &mut [f64],
    w64: &mut [f64],
    w32: &mut [f32],
    wb: &mut f64,
    diag: &[f64; 2],
    upper: &[f64; 2],
) -> [f64; 2] {
    let (y, d, b) = (problem.y, problem.d, problem.b());
    // Per-class sums: index 0 is the negatives, 1 the positives.
    let mut part = [vec![0f64; d], vec![0f64; d]];
    let mut part32 = vec![0f32; d];
    let mut part_b = [0f64; 2];
    let mut lin = [0f64; 2];
    let mut q = [0f64; 2];
    let mut cap = [f64::INFINITY; 2];
    for i in 0..problem.n {
        let a = alpha[i];
        if a > 0.0 {
            let c = class(y[i]);
            k.axpy(a, problem.row(i), &mut part[c], &mut part32);
            part_b[c] += a * b;
            lin[c] += a;
            q[c] += diag[c] * a * a;
            cap[c] = cap[c].min(upper[c] / a);
        }
    }
    let sq = |u: &[f64], ub: f64| u.iter().map(|v| v * v).sum::<f64>() + ub * ub;
    let h11 = sq(&part[1], part_b[1]) + q[1];
    let h00 = sq(&part[0], part_b[0]) + q[0];
    let h01 = -(part[0]
        .iter()
        .zip(&part[1])
        .map(|(u, v)| u * v)
        .sum::<f64>()
        + part_b[0] * part_b[1]);
    // t = (t_neg, t_pos); dual(t) = l.t - 0.5 t'Ht.
    let dual = |t: [f64; 2]| {
        lin[0] * t[0] + lin[1] * t[1]
            - 0.5 * (h00 * t[0] * t[0] + 2.0 * h01 * t[0] * t[1] + h11 * t[1] * t[1])
    };
    // Best t_j in [0, cap_j] with the other fixed.
    let line = |j: usize, other: f64| {
        let (hjj, l) = if j == 0 {
            (h00, lin[0] - h01 * other)
        } else {
            (h11, lin[1] - h01 * other)
        };
        if hjj > 0.0 {
            (l / hjj).clamp(0.0, cap[j])
        } else if l > 0.0 {
            cap[j]
        } else {
            0.0
        }
    };
    let mut candidates = vec![[1.0, 1.0], [0.0, 0.0]];
    let det = h00 * h11 - h01 * h01;
    if det > 0.0 {
        let t0 = (lin[0] * h11 - lin[1] * h01) / det;
        let t1 = (lin[1] * h00 - lin[0] * h01) / det;
        if (0.0..=cap[0]).contains(&t0) && (0.0..=cap[1]).contains(&t1) {
            candidates.push([t0, t1]);
        }
    }
    for edge in [0.0, cap[0]] {
        if edge.is_finite() {
            candidates.push([edge, line(1, edge)]);
        }
    }
    for edge in [0.0, cap[1]] {
        if edge.is_finite() {
            candidates.push([line(0, edge), edge]);
        }
    }
    let mut best = [1.0, 1.0];
    let mut best_val = dual(best);
    for t in candidates {
        let v = dual(t);
        if v.is_finite() && v > best_val {
            best = t;
            best_val = v;
        }
    }
    for (a, &yi) in alpha.iter_mut().zip(y) {
        let c = class(yi);
        let u = upper[c];
        *a = (*a * best[c]).min(u);
        // At the cap, the variables that reach it must sit exactly on the bound.
        if u.is_finite() && *a >= u * (1.0 - 1e-12) {
            *a = u;
        }
    }
    for j in 0..d {
        w64[j] = best[1] * part[1][j] - best[0] * part[0][j];
        w32[j] = w64[j] as f32;
    }
    *wb = best[1] * part_b[1] - best[0] * part_b[0];
    [best[1], best[0]]
}
