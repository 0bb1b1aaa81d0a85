//! Weighted binary decision trees over quantised features, as Dollar's toolbox trains them
//! (`binaryTreeTrain.m` with its mex `binaryTreeTrain1.cpp`), bit for bit.
//!
//! # What it computes
//! Two classes of samples (negatives `x0`, positives `x1`), column-major: feature `f` of
//! sample `n` at `n + N * f`. Features are quantised to `u8` bins once ([`QuantizedData`]):
//! `u8` data is used as is; `f32` data is mapped per feature with `x_min = min - 0.01`,
//! `x_step = (max + 0.01 - x_min) / (n_bins - 1)` and `bin = round((x - x_min) * (1 /
//! x_step))` (half away from zero, saturating), all in `f32`. Nodes are split breadth first:
//! a node of weight `w` with positive fraction `prior` is a leaf when `prior < 1e-3`, `prior >
//! 1 - 1e-3`, its depth is `max_depth` or `w < min_weight`; otherwise every candidate feature's
//! best threshold is the bin minimising the weighted error of a stump (cumulative weighted
//! histograms in `f32`), and the feature with the lowest error (the first on ties) splits the
//! node at `x < bin + 0.5` unless one side would be empty. A node's output is `clamp(0.5 *
//! ln(prior / (1 - prior)), -4, 4)`; the tree's error is the sum over leaves of `min(prior, 1
//! - prior) * w`.
//!
//! The arithmetic follows the toolbox's types exactly: node sums, priors and outputs in the
//! weights' own precision ([`Weights::Uniform`] is the toolbox's default `ones(N, 1) / N` in
//! `f64`; boosting passes `f32`), the stump search in `f32`, stored values rounded to `f32`.
//! Thresholds are stored in the data's units: `x_min + x_step * (bin + 0.5)` in `f32` for
//! float data, `bin + 1` (`bin + 0.5` rounded half up as `uint8` stores it, at most 255) for
//! `u8` data.
//!
//! `frac_ftrs < 1` draws `floor(F * frac_ftrs)` candidate features per node from a seeded
//! generator ([`crate::rng::SplitMix64`]): deterministic, but not MATLAB's `randperm`. The
//! per-feature search runs on rayon's pool; each feature is independent, so the result does
//! not depend on the thread count.

use crate::rng::SplitMix64;
use rayon::prelude::*;
use std::ops::{Add, Div, Mul, Sub};

/// Errors from tree training.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TreeError {
    /// Inconsistent sizes or parameters.
    #[error("tree training: {0}")]
    Invalid(String),
}

fn invalid<T>(s: impl Into<String>) -> Result<T, TreeError> {
    Err(TreeError::Invalid(s.into()))
}

/// Feature values of one class.
#[derive(Clone, Copy, Debug)]
pub enum Values<'a> {
    /// Already quantised (used as bins directly).
    U8(&'a [u8]),
    /// Real values (quantised per feature over both classes).
    F32(&'a [f32]),
}

/// `n` samples of `features` features, column-major (sample fastest).
#[derive(Clone, Copy, Debug)]
pub struct Samples<'a> {
    /// Samples.
    pub n: usize,
    /// Features per sample.
    pub features: usize,
    /// `n * features` values; feature `f` of sample `i` at `i + n * f`.
    pub values: Values<'a>,
}

impl<'a> Samples<'a> {
    /// `u8` samples.
    pub fn u8(values: &'a [u8], n: usize, features: usize) -> Samples<'a> {
        Samples {
            n,
            features,
            values: Values::U8(values),
        }
    }
    /// `f32` samples.
    pub fn f32(values: &'a [f32], n: usize, features: usize) -> Samples<'a> {
        Samples {
            n,
            features,
            values: Values::F32(values),
        }
    }
    fn len(&self) -> usize {
        match self.values {
            Values::U8(v) => v.len(),
            Values::F32(v) => v.len(),
        }
    }
    /// Feature `f` of sample `i` as `f32` (exact for `u8`).
    #[inline]
    pub fn get(&self, i: usize, f: usize) -> f32 {
        match self.values {
            Values::U8(v) => f32::from(v[i + self.n * f]),
            Values::F32(v) => v[i + self.n * f],
        }
    }
    fn check(&self, what: &str) -> Result<(), TreeError> {
        if self.n.checked_mul(self.features) != Some(self.len()) {
            return invalid(format!(
                "{what}: {} values for {} samples x {} features",
                self.len(),
                self.n,
                self.features
            ));
        }
        if let Values::F32(v) = self.values
            && let Some(i) = v.iter().position(|x| !x.is_finite())
        {
            return invalid(format!("{what}: value {i} is {}", v[i]));
        }
        Ok(())
    }
}

/// Which type the data had before quantisation (sets how thresholds are stored).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DataType {
    /// `u8` data: thresholds are bins.
    U8,
    /// `f32` data: thresholds in the data's units.
    #[default]
    F32,
}

/// Both classes quantised to bins (the `data` struct `binaryTreeTrain` returns and boosting
/// passes back in).
#[derive(Clone, Debug, PartialEq)]
pub struct QuantizedData {
    /// Negatives.
    pub n0: usize,
    /// Positives.
    pub n1: usize,
    /// Features.
    pub features: usize,
    /// Negatives' bins, column-major (`i + n0 * f`).
    pub x0: Vec<u8>,
    /// Positives' bins, column-major (`i + n1 * f`).
    pub x1: Vec<u8>,
    /// Per feature: the value of bin 0 (0 for `u8` data).
    pub x_min: Vec<f32>,
    /// Per feature: the width of a bin (1 for `u8` data).
    pub x_step: Vec<f32>,
    /// The data's original type.
    pub data_type: DataType,
}

impl QuantizedData {
    /// Quantises both classes (see the module doc). Both must have the same type and number
    /// of features, at least one sample each, finite values; `n_bins` in `2..=256` (for `u8`
    /// data it only limits the bins searched, as in the toolbox).
    pub fn new(
        x0: &Samples<'_>,
        x1: &Samples<'_>,
        n_bins: usize,
    ) -> Result<QuantizedData, TreeError> {
        x0.check("negatives")?;
        x1.check("positives")?;
        if x0.features != x1.features || x0.features == 0 {
            return invalid(format!(
                "negatives have {} features, positives {}",
                x0.features, x1.features
            ));
        }
        if x0.n == 0 || x1.n == 0 {
            return invalid("both classes need at least one sample");
        }
        if !(2..=256).contains(&n_bins) {
            return invalid(format!("n_bins {n_bins} outside 2..=256"));
        }
        let f = x0.features;
        match (x0.values, x1.values) {
            (Values::U8(a), Values::U8(b)) => Ok(QuantizedData {
                n0: x0.n,
                n1: x1.n,
                features: f,
                x0: a.to_vec(),
                x1: b.to_vec(),
                x_min: vec![0.0; f],
                x_step: vec![1.0; f],
                data_type: DataType::U8,
            }),
            (Values::F32(a), Values::F32(b)) => {
                let (n0, n1) = (x0.n, x1.n);
                let mut x_min = Vec::with_capacity(f);
                let mut x_step = Vec::with_capacity(f);
                for j in 0..f {
                    let (c0, c1) = (&a[j * n0..(j + 1) * n0], &b[j * n1..(j + 1) * n1]);
                    let lo = c0.iter().chain(c1).copied().fold(f32::INFINITY, f32::min);
                    let hi = c0
                        .iter()
                        .chain(c1)
                        .copied()
                        .fold(f32::NEG_INFINITY, f32::max);
                    let (lo, hi) = (lo - 0.01f32, hi + 0.01f32);
                    x_min.push(lo);
                    x_step.push((hi - lo) / (n_bins - 1) as f32);
                }
                let quantize = |v: &[f32], n: usize| -> Vec<u8> {
                    let mut q = vec![0u8; v.len()];
                    for j in 0..f {
                        let inv = 1.0f32 / x_step[j];
                        for (o, &x) in q[j * n..(j + 1) * n].iter_mut().zip(&v[j * n..(j + 1) * n])
                        {
                            // `uint8()`: round half away from zero, saturate (`as` saturates).
                            *o = ((x - x_min[j]) * inv).round() as u8;
                        }
                    }
                    q
                };
                Ok(QuantizedData {
                    n0,
                    n1,
                    features: f,
                    x0: quantize(a, n0),
                    x1: quantize(b, n1),
                    x_min,
                    x_step,
                    data_type: DataType::F32,
                })
            }
            _ => invalid("negatives and positives must have the same type"),
        }
    }

    /// The stored threshold of a split at `x < bin + 0.5` of feature `f`.
    pub fn threshold(&self, f: usize, bin: u8) -> f32 {
        let t = f32::from(bin) + 0.5;
        match self.data_type {
            // uint8(0 + 1 * (bin + 0.5)): rounds half up, saturates at 255.
            DataType::U8 => (f32::from(bin) + 1.0).min(255.0),
            DataType::F32 => self.x_min[f] + self.x_step[f] * t,
        }
    }
}

/// Tree training parameters (`pTree`).
#[derive(Clone, Debug, PartialEq)]
pub struct TreeParams {
    /// `nBins`: bins of the quantisation, at most 256.
    pub n_bins: usize,
    /// `maxDepth`: nodes at this depth are leaves.
    pub max_depth: usize,
    /// `minWeight`: nodes lighter than this are leaves.
    pub min_weight: f64,
    /// `fracFtrs`: fraction of the features tried at each node (1 = all, in order).
    pub frac_ftrs: f64,
    /// Seed of the feature sampling when `frac_ftrs < 1`.
    pub seed: u64,
}

impl Default for TreeParams {
    /// The toolbox's defaults: 256 bins, depth 1, minimum weight 0.01, all features.
    fn default() -> Self {
        TreeParams {
            n_bins: 256,
            max_depth: 1,
            min_weight: 0.01,
            frac_ftrs: 1.0,
            seed: 0,
        }
    }
}

/// Sample weights of the two classes.
#[derive(Clone, Copy, Debug)]
pub enum Weights<'a> {
    /// `ones(N0, 1) / N0` and `ones(N1, 1) / N1` in `f64` (the toolbox's default).
    Uniform,
    /// `f64` weights.
    F64(&'a [f64], &'a [f64]),
    /// `f32` weights (what boosting passes).
    F32(&'a [f32], &'a [f32]),
}

/// A trained tree in the toolbox's layout: node `k` (breadth-first; the root is 0).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Tree {
    /// 0-based feature of each split (0 at leaves).
    pub fids: Vec<u32>,
    /// Thresholds in the data's units: first child iff `x < thr` (0 at leaves).
    pub thrs: Vec<f32>,
    /// 1-based row of the first child (the second is the next row); 0 at leaves.
    pub child: Vec<u32>,
    /// Output of each node.
    pub hs: Vec<f32>,
    /// Training weight reaching each node.
    pub weights: Vec<f32>,
    /// Depth of each node (the root is 0).
    pub depth: Vec<u32>,
}

impl Tree {
    /// The leaf (node index) sample `i` of `x` reaches (`forestInds`).
    #[inline]
    pub fn leaf(&self, x: &Samples<'_>, i: usize) -> usize {
        let mut k = 0;
        while self.child[k] != 0 {
            let c = self.child[k] as usize;
            k = if x.get(i, self.fids[k] as usize) < self.thrs[k] {
                c - 1
            } else {
                c
            };
        }
        k
    }

    /// `binaryTreeApply`: the output of the leaf every sample of `x` reaches.
    pub fn apply(&self, x: &Samples<'_>) -> Vec<f32> {
        (0..x.n).map(|i| self.hs[self.leaf(x, i)]).collect()
    }
}

/// Per-feature best stumps (`binaryTreeTrain1`'s output).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StumpSearch {
    /// The features searched, in order.
    pub fids: Vec<u32>,
    /// Each feature's lowest weighted error.
    pub errs: Vec<f32>,
    /// Each feature's best bin (the split is `bin < thr + 0.5`).
    pub bins: Vec<u8>,
}

/// A trained tree with its error and the root's stump search.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainedTree {
    /// The tree.
    pub tree: Tree,
    /// Weighted training error (sum over leaves of `min(prior, 1 - prior) * weight`).
    pub err: f32,
    /// The root's per-feature search (`None` when the root is a leaf).
    pub root_split: Option<StumpSearch>,
}

/// The weight types the toolbox trains with.
trait Real:
    Copy
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Send
    + Sync
{
    const ZERO: Self;
    const ONE: Self;
    fn c(x: f64) -> Self;
    fn ln(self) -> Self;
    fn f32(self) -> f32;
    fn f64(self) -> f64;
    fn is_nan(self) -> bool;
}

impl Real for f32 {
    const ZERO: f32 = 0.0;
    const ONE: f32 = 1.0;
    fn c(x: f64) -> f32 {
        x as f32
    }
    fn ln(self) -> f32 {
        f32::ln(self)
    }
    fn f32(self) -> f32 {
        self
    }
    fn f64(self) -> f64 {
        f64::from(self)
    }
    fn is_nan(self) -> bool {
        f32::is_nan(self)
    }
}

impl Real for f64 {
    const ZERO: f64 = 0.0;
    const ONE: f64 = 1.0;
    fn c(x: f64) -> f64 {
        x
    }
    fn ln(self) -> f64 {
        f64::ln(self)
    }
    fn f32(self) -> f32 {
        self as f32
    }
    fn f64(self) -> f64 {
        self
    }
    fn is_nan(self) -> bool {
        f64::is_nan(self)
    }
}

/// MATLAB's `max(lo, min(hi, x))`: NaN is ignored by `min`, so it gives `hi`.
fn clamp_matlab<T: Real>(x: T, lo: T, hi: T) -> T {
    let m = if x.is_nan() || hi < x { hi } else { x };
    if lo > m { lo } else { m }
}

/// `binaryTreeTrain(data, pTree)` with the given weights: the tree, its error and the root's
/// stump search. `data` is quantised once ([`QuantizedData::new`]) and reused.
pub fn binary_tree_train(
    data: &QuantizedData,
    weights: Weights<'_>,
    p: &TreeParams,
) -> Result<TrainedTree, TreeError> {
    if !(2..=256).contains(&p.n_bins) {
        return invalid(format!("n_bins {} outside 2..=256", p.n_bins));
    }
    if p.frac_ftrs.is_nan() || p.frac_ftrs <= 0.0 || p.min_weight.is_nan() {
        return invalid(format!(
            "frac_ftrs {} must be positive (1 or more: every feature), min_weight {} a number",
            p.frac_ftrs, p.min_weight
        ));
    }
    if data.x0.len() != data.n0 * data.features || data.x1.len() != data.n1 * data.features {
        return invalid("quantised data does not match its sizes");
    }
    match weights {
        Weights::Uniform => {
            let w0 = vec![1.0 / data.n0 as f64; data.n0];
            let w1 = vec![1.0 / data.n1 as f64; data.n1];
            train(data, &w0, &w1, p)
        }
        Weights::F64(w0, w1) => train(data, w0, w1, p),
        Weights::F32(w0, w1) => train(data, w0, w1, p),
    }
}

/// One node waiting to be trained: the samples reaching it (ascending) and its depth.
struct Pending {
    idx0: Vec<u32>,
    idx1: Vec<u32>,
    depth: u32,
}

// The leaf test keeps the toolbox's two comparisons: a NaN prior (a node of weight 0) fails
// both, where a range test would call it out of range.
#[allow(clippy::manual_range_contains)]
fn train<W: Real>(
    data: &QuantizedData,
    wts0: &[W],
    wts1: &[W],
    p: &TreeParams,
) -> Result<TrainedTree, TreeError> {
    let (n0, n1, nf) = (data.n0, data.n1, data.features);
    if wts0.len() != n0 || wts1.len() != n1 {
        return invalid(format!(
            "{} and {} weights for {n0} and {n1} samples",
            wts0.len(),
            wts1.len()
        ));
    }
    if let Some(w) = wts0
        .iter()
        .chain(wts1)
        .find(|w| !(w.f64() >= 0.0 && w.f64().is_finite()))
    {
        return invalid(format!("weight {} is negative or not finite", w.f64()));
    }
    if u32::try_from(n0.max(n1)).is_err() {
        return invalid("too many samples");
    }
    // w = sum(wts0) + sum(wts1); normalise if it is not 1 (to 1e-3).
    let sum = |w: &[W]| w.iter().fold(W::ZERO, |a, &x| a + x);
    let total = sum(wts0) + sum(wts1);
    let (wts0, wts1): (Vec<W>, Vec<W>) = if (total - W::ONE).f64().abs() > 1e-3 {
        (
            wts0.iter().map(|&x| x / total).collect(),
            wts1.iter().map(|&x| x / total).collect(),
        )
    } else {
        (wts0.to_vec(), wts1.to_vec())
    };
    let n_cand = if p.frac_ftrs < 1.0 {
        (nf as f64 * p.frac_ftrs).floor() as usize
    } else {
        nf
    };
    if n_cand == 0 {
        return invalid(format!(
            "frac_ftrs {} of {nf} features leaves none to try",
            p.frac_ftrs
        ));
    }
    let mut rng = SplitMix64::new(p.seed);
    let mut perm: Vec<u32> = (0..nf as u32).collect();

    let mut tree = Tree::default();
    let mut errs: Vec<f32> = Vec::new();
    let mut root_split = None;
    let mut queue: Vec<Pending> = vec![Pending {
        idx0: (0..n0 as u32).collect(),
        idx1: (0..n1 as u32).collect(),
        depth: 0,
    }];
    let mut sw0 = vec![0f32; n0];
    let mut sw1 = vec![0f32; n1];
    let mut k = 0;
    while k < queue.len() {
        let node = std::mem::replace(
            &mut queue[k],
            Pending {
                idx0: Vec::new(),
                idx1: Vec::new(),
                depth: 0,
            },
        );
        // Sums over every sample in order: samples outside the node weigh exactly 0 in the
        // toolbox, and adding 0 changes no sum, so summing the node's samples is the same.
        let w0 = node.idx0.iter().fold(W::ZERO, |a, &i| a + wts0[i as usize]);
        let w1 = node.idx1.iter().fold(W::ZERO, |a, &i| a + wts1[i as usize]);
        let w = w0 + w1;
        let prior = w1 / w;
        let one_minus = W::ONE - prior;
        tree.weights.push(w.f32());
        errs.push(if one_minus < prior { one_minus } else { prior }.f32());
        let half = W::c(0.5);
        tree.hs
            .push(clamp_matlab(half * (prior / one_minus).ln(), W::c(-4.0), W::c(4.0)).f32());
        tree.fids.push(0);
        tree.thrs.push(0.0);
        tree.child.push(0);
        tree.depth.push(node.depth);
        let pr = prior.f64();
        if pr < 1e-3
            || pr > 1.0 - 1e-3
            || node.depth as usize >= p.max_depth
            || w.f64() < p.min_weight
        {
            k += 1;
            continue;
        }
        // Candidate features.
        let fids: Vec<u32> = if n_cand < nf {
            rng.shuffle_prefix(&mut perm, n_cand);
            perm[..n_cand].to_vec()
        } else {
            perm.clone()
        };
        // single(wts / w) for the node's samples (the others are 0 and never read).
        for &i in &node.idx0 {
            sw0[i as usize] = (wts0[i as usize] / w).f32();
        }
        for &i in &node.idx1 {
            sw1[i as usize] = (wts1[i as usize] / w).f32();
        }
        let search = stump_search(
            data,
            &node.idx0,
            &node.idx1,
            &sw0,
            &sw1,
            p.n_bins,
            prior.f32(),
            fids,
        );
        // [~, fid] = min(errsSt): the first minimum, NaN ignored.
        let mut best = 0;
        for (j, &e) in search.errs.iter().enumerate() {
            if e < search.errs[best] || search.errs[best].is_nan() {
                best = j;
            }
        }
        let fid = search.fids[best] as usize;
        let bin = search.bins[best];
        let thr = f32::from(bin) + 0.5;
        if k == 0 {
            root_split = Some(search);
        }
        let (c0, c1) = (
            &data.x0[fid * n0..(fid + 1) * n0],
            &data.x1[fid * n1..(fid + 1) * n1],
        );
        let split = |idx: &[u32], col: &[u8]| -> (Vec<u32>, Vec<u32>) {
            idx.iter().partition(|&&i| f32::from(col[i as usize]) < thr)
        };
        let (l0, r0) = split(&node.idx0, c0);
        let (l1, r1) = split(&node.idx1, c1);
        if (!l0.is_empty() || !l1.is_empty()) && (!r0.is_empty() || !r1.is_empty()) {
            tree.child[k] = (queue.len() + 1) as u32;
            tree.fids[k] = fid as u32;
            tree.thrs[k] = data.threshold(fid, bin);
            let depth = node.depth + 1;
            queue.push(Pending {
                idx0: l0,
                idx1: l1,
                depth,
            });
            queue.push(Pending {
                idx0: r0,
                idx1: r1,
                depth,
            });
        }
        k += 1;
    }
    // err = sum(errs .* weights .* (child == 0)) in f32, in node order.
    let err = errs
        .iter()
        .zip(&tree.weights)
        .zip(&tree.child)
        .fold(0f32, |a, ((&e, &w), &c)| {
            a + e * w * f32::from(u8::from(c == 0))
        });
    Ok(TrainedTree {
        tree,
        err,
        root_split,
    })
}

/// `binaryTreeTrain1`: for each feature in `fids`, the bin with the lowest weighted stump
/// error over the samples `idx0`/`idx1` (weights `w0`/`w1` indexed by sample, already divided
/// by the node's weight) given the node's `prior`.
#[allow(clippy::too_many_arguments)]
fn stump_search(
    data: &QuantizedData,
    idx0: &[u32],
    idx1: &[u32],
    w0: &[f32],
    w1: &[f32],
    n_bins: usize,
    prior: f32,
    fids: Vec<u32>,
) -> StumpSearch {
    let (n0, n1) = (data.n0, data.n1);
    let one = |&f: &u32| -> (f32, u8) {
        let f = f as usize;
        let cdf0 = cdf(&data.x0[f * n0..(f + 1) * n0], idx0, w0, n_bins);
        let cdf1 = cdf(&data.x1[f * n1..(f + 1) * n1], idx1, w1, n_bins);
        let (mut e0, mut e1) = if prior < 0.5 {
            (prior, 1.0 - prior)
        } else {
            (1.0 - prior, prior)
        };
        let mut thr = 0;
        for i in 0..n_bins {
            let e = prior - cdf1[i] + cdf0[i];
            if e < e0 {
                e0 = e;
                e1 = 1.0 - e;
                thr = i;
            } else if e > e1 {
                e0 = 1.0 - e;
                e1 = e;
                thr = i;
            }
        }
        (e0, thr as u8)
    };
    // Independent per feature: the same result on any number of threads.
    let work = fids.len() * (idx0.len() + idx1.len() + n_bins);
    let res: Vec<(f32, u8)> = if work >= 1 << 16 {
        fids.par_iter().with_min_len(4).map(one).collect()
    } else {
        fids.iter().map(one).collect()
    };
    let (errs, bins) = res.into_iter().unzip();
    StumpSearch { fids, errs, bins }
}

/// Weighted cumulative histogram of one feature over the samples `idx`, in `f32` and sample
/// order as `constructCdf` accumulates it (bins at or above `n_bins` are not counted).
#[inline]
fn cdf(col: &[u8], idx: &[u32], w: &[f32], n_bins: usize) -> [f32; 256] {
    let mut cdf = [0f32; 256];
    for &i in idx {
        cdf[col[i as usize] as usize] += w[i as usize];
    }
    cdf[n_bins..].fill(0.0);
    for i in 1..n_bins {
        cdf[i] += cdf[i - 1];
    }
    cdf
}

/// `binaryTreeTrain1` itself on whole columns: for each feature in `fids`, the lowest stump
/// error and its bin given per-sample weights `w0`, `w1` (summing with the other class to 1)
/// and the `prior` (the positives' share).
pub fn best_stumps(
    data: &QuantizedData,
    w0: &[f32],
    w1: &[f32],
    n_bins: usize,
    prior: f32,
    fids: &[u32],
) -> Result<StumpSearch, TreeError> {
    if w0.len() != data.n0 || w1.len() != data.n1 {
        return invalid("weights do not match the samples");
    }
    if !(2..=256).contains(&n_bins) {
        return invalid(format!("n_bins {n_bins} outside 2..=256"));
    }
    if let Some(&f) = fids.iter().find(|&&f| f as usize >= data.features) {
        return invalid(format!("feature {f} of {}", data.features));
    }
    let idx0: Vec<u32> = (0..data.n0 as u32).collect();
    let idx1: Vec<u32> = (0..data.n1 as u32).collect();
    Ok(stump_search(
        data,
        &idx0,
        &idx1,
        w0,
        w1,
        n_bins,
        prior,
        fids.to_vec(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toy(n: usize, f: usize, seed: u64, shift: f32) -> Vec<f32> {
        let mut r = SplitMix64::new(seed);
        (0..n * f)
            .map(|i| r.next_f32() * 4.0 + if i / n < 3 { shift } else { 0.0 })
            .collect()
    }

    #[test]
    fn separable_feature_gives_a_pure_split() {
        // Feature 1 separates the classes; the others are noise.
        let (n, f) = (50, 4);
        let mut a = toy(n, f, 1, 0.0);
        let mut b = toy(n, f, 2, 0.0);
        for i in 0..n {
            a[i + n] = -1.0 - i as f32 * 0.01;
            b[i + n] = 1.0 + i as f32 * 0.01;
        }
        let data =
            QuantizedData::new(&Samples::f32(&a, n, f), &Samples::f32(&b, n, f), 256).unwrap();
        let t = binary_tree_train(&data, Weights::Uniform, &TreeParams::default()).unwrap();
        assert_eq!(t.tree.fids[0], 1);
        assert_eq!(t.tree.child, vec![2, 0, 0]);
        assert_eq!(t.err, 0.0);
        assert_eq!(t.tree.hs[1], -4.0);
        assert_eq!(t.tree.hs[2], 4.0);
        let thr = t.tree.thrs[0];
        assert!(thr > -1.0 && thr < 1.0, "{thr}");
        let (x0, x1) = (Samples::f32(&a, n, f), Samples::f32(&b, n, f));
        assert!(t.tree.apply(&x0).iter().all(|&h| h == -4.0));
        assert!(t.tree.apply(&x1).iter().all(|&h| h == 4.0));
    }

    #[test]
    fn sampled_features_are_deterministic_and_thread_independent() {
        let (n, f) = (300, 64);
        let a = toy(n, f, 3, 0.0);
        let b = toy(n, f, 4, 0.5);
        let data =
            QuantizedData::new(&Samples::f32(&a, n, f), &Samples::f32(&b, n, f), 256).unwrap();
        let p = TreeParams {
            max_depth: 3,
            frac_ftrs: 0.25,
            seed: 9,
            ..TreeParams::default()
        };
        let t1 = binary_tree_train(&data, Weights::Uniform, &p).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let t2 = pool.install(|| binary_tree_train(&data, Weights::Uniform, &p).unwrap());
        assert_eq!(t1, t2);
        assert_eq!(t1.root_split.as_ref().unwrap().fids.len(), 16);
        assert!(t1.tree.depth.iter().all(|&d| d <= 3));
    }

    #[test]
    fn u8_thresholds_round_half_up() {
        let (n, f) = (4, 1);
        let a = [10u8, 11, 12, 255];
        let b = [255u8, 255, 255, 255];
        let data = QuantizedData::new(&Samples::u8(&a, n, f), &Samples::u8(&b, n, f), 256).unwrap();
        assert_eq!(data.threshold(0, 152), 153.0);
        assert_eq!(data.threshold(0, 255), 255.0);
        let t = binary_tree_train(&data, Weights::Uniform, &TreeParams::default()).unwrap();
        assert_eq!(t.tree.thrs[0], 13.0);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let a = [1.0f32, 2.0, f32::NAN, 4.0];
        let b = [1.0f32, 2.0, 3.0, 4.0];
        let s = |v| Samples::f32(v, 2, 2);
        assert!(QuantizedData::new(&s(&a), &s(&b), 256).is_err());
        assert!(QuantizedData::new(&s(&b), &Samples::f32(&b, 3, 2), 256).is_err());
        assert!(QuantizedData::new(&s(&b), &s(&b), 300).is_err());
        let u = [1u8, 2, 3, 4];
        assert!(QuantizedData::new(&s(&b), &Samples::u8(&u, 2, 2), 256).is_err());
        let data = QuantizedData::new(&s(&b), &s(&b), 256).unwrap();
        let p = TreeParams::default();
        assert!(binary_tree_train(&data, Weights::F32(&[1.0], &[1.0, 1.0]), &p).is_err());
        assert!(binary_tree_train(&data, Weights::F32(&[-1.0, 1.0], &[1.0, 1.0]), &p).is_err());
        let few = TreeParams {
            frac_ftrs: 0.1,
            ..TreeParams::default()
        };
        assert!(binary_tree_train(&data, Weights::Uniform, &few).is_err());
        assert!(best_stumps(&data, &[0.25; 2], &[0.25; 2], 256, 0.5, &[2]).is_err());
    }
}
