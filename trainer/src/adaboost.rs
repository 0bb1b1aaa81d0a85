//! AdaBoost over binary trees, as Dollar's toolbox trains its detectors (`adaBoostTrain.m`,
//! applied by `adaBoostApply.m`), bit for bit.
//!
//! Each round trains a tree ([`crate::tree::binary_tree_train`]) on the current sample
//! weights (uniform `f64` in the first round). Discrete AdaBoost replaces the tree's outputs
//! by their signs (`+1` if positive, else `-1`) and scales them by `alpha = clamp(0.5 * ln((1
//! - err) / err), -5, 5)`; real AdaBoost keeps the outputs (`alpha = 1`). The training scores
//! `H` add each sample's leaf output, and the weights become `exp(H0) / N0 / 2` for negatives,
//! `exp(-H1) / N1 / 2` for positives; the loss is their sum. As in the toolbox (where the
//! tree error is `single`), alpha, the scores, the weights and the loss are `f32`. Every round
//! runs (the toolbox's early stops need `verbose`).
//!
//! Training applies each tree to the original samples (for `f32` data, the real values
//! against the stored thresholds, not the bins), as `adaBoostTrain` does.

use crate::tree::{
    DataType, QuantizedData, Samples, TreeError, TreeParams, Weights, binary_tree_train,
};

/// Boosting parameters (`adaBoostTrain`'s options).
#[derive(Clone, Debug, PartialEq)]
pub struct AdaBoostParams {
    /// `pTree`: every tree's parameters. With `frac_ftrs < 1`, round `i` samples features
    /// with seed `tree.seed + i`.
    pub tree: TreeParams,
    /// `nWeak`: rounds (trees).
    pub n_weak: usize,
    /// `discrete`: discrete AdaBoost (signs scaled by alpha) rather than real AdaBoost.
    pub discrete: bool,
}

impl Default for AdaBoostParams {
    /// The toolbox's defaults: 128 discrete rounds of default trees.
    fn default() -> Self {
        AdaBoostParams {
            tree: TreeParams::default(),
            n_weak: 128,
            discrete: true,
        }
    }
}

/// A boosted model in the toolbox's layout: `nodes` rows per tree, node `k` of tree `t` at
/// `k + nodes * t` (rows past a tree's last node are zeros).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AdaBoostModel {
    /// Rows per tree: the largest tree's node count.
    pub nodes: usize,
    /// Trees.
    pub n_trees: usize,
    /// 0-based feature of each split.
    pub fids: Vec<u32>,
    /// Thresholds in the data's units (bins for `u8` data): first child iff `x < thr`.
    pub thrs: Vec<f32>,
    /// 1-based row of the first child within the tree; 0 at leaves.
    pub child: Vec<u32>,
    /// Node outputs (alpha already applied).
    pub hs: Vec<f32>,
    /// Training weight reaching each node.
    pub weights: Vec<f32>,
    /// Node depths.
    pub depth: Vec<u32>,
    /// Each round's tree error.
    pub errs: Vec<f32>,
    /// Each round's loss after the update.
    pub losses: Vec<f32>,
    /// `d` if every leaf of every column (padding rows included, as the toolbox checks) is
    /// at depth `d`, else 0.
    pub tree_depth: u32,
    /// The training data's type.
    pub data_type: DataType,
}

/// A trained model and its scores on the training samples.
#[derive(Clone, Debug, PartialEq)]
pub struct AdaBoostTrained {
    /// The model.
    pub model: AdaBoostModel,
    /// Scores of the negatives.
    pub h0: Vec<f32>,
    /// Scores of the positives.
    pub h1: Vec<f32>,
}

impl AdaBoostModel {
    /// The leaf of tree `t` sample `i` of `x` reaches (node index within the tree).
    #[inline]
    fn leaf(&self, t: usize, x: &Samples<'_>, i: usize) -> usize {
        let tb = t * self.nodes;
        let mut k = 0;
        while self.child[tb + k] != 0 {
            let c = self.child[tb + k] as usize;
            k = if x.get(i, self.fids[tb + k] as usize) < self.thrs[tb + k] {
                c - 1
            } else {
                c
            };
        }
        k
    }

    /// `adaBoostApply`: every sample's score, the sum in `f32` and tree order of the leaf
    /// outputs. Errors when `x` has fewer features than the model reads.
    pub fn apply(&self, x: &Samples<'_>) -> Result<Vec<f32>, TreeError> {
        let need = (0..self.fids.len())
            .filter(|&i| self.child[i] != 0)
            .map(|i| self.fids[i] as usize + 1)
            .max()
            .unwrap_or(0);
        if x.features < need || x.n.checked_mul(x.features).is_none() {
            return Err(TreeError::Invalid(format!(
                "samples have {} features, the model reads {need}",
                x.features
            )));
        }
        Ok((0..x.n)
            .map(|i| {
                (0..self.n_trees).fold(0f32, |h, t| {
                    h + self.hs[t * self.nodes + self.leaf(t, x, i)]
                })
            })
            .collect())
    }
}

/// MATLAB's `max(lo, min(hi, x))` (a NaN gives `hi`).
fn clamp_matlab(x: f32, lo: f32, hi: f32) -> f32 {
    let m = if x.is_nan() || x > hi { hi } else { x };
    m.max(lo)
}

/// `adaBoostTrain(X0, X1, pBoost)`: negatives `x0`, positives `x1` (same type and features).
pub fn ada_boost_train(
    x0: &Samples<'_>,
    x1: &Samples<'_>,
    p: &AdaBoostParams,
) -> Result<AdaBoostTrained, TreeError> {
    let data = QuantizedData::new(x0, x1, p.tree.n_bins)?;
    let (n0, n1) = (x0.n, x1.n);
    let (mut h0, mut h1) = (vec![0f32; n0], vec![0f32; n1]);
    let (mut w0, mut w1) = (vec![0f32; n0], vec![0f32; n1]);
    let mut trees = Vec::with_capacity(p.n_weak);
    let mut errs = Vec::with_capacity(p.n_weak);
    let mut losses = Vec::with_capacity(p.n_weak);
    for round in 0..p.n_weak {
        let weights = if round == 0 {
            Weights::Uniform
        } else {
            Weights::F32(&w0, &w1)
        };
        let tp = TreeParams {
            seed: p.tree.seed.wrapping_add(round as u64),
            ..p.tree.clone()
        };
        let trained = binary_tree_train(&data, weights, &tp)?;
        let mut tree = trained.tree;
        let err = trained.err;
        if p.discrete {
            for h in &mut tree.hs {
                *h = if *h > 0.0 { 1.0 } else { -1.0 };
            }
        }
        let alpha = if p.discrete {
            clamp_matlab(0.5 * ((1.0 - err) / err).ln(), -5.0, 5.0)
        } else {
            1.0
        };
        // H = H + h * alpha with h the unscaled leaf output.
        for (i, h) in h0.iter_mut().enumerate() {
            *h += tree.hs[tree.leaf(x0, i)] * alpha;
        }
        for (i, h) in h1.iter_mut().enumerate() {
            *h += tree.hs[tree.leaf(x1, i)] * alpha;
        }
        for h in &mut tree.hs {
            *h *= alpha;
        }
        for (w, &h) in w0.iter_mut().zip(&h0) {
            *w = h.exp() / n0 as f32 / 2.0;
        }
        for (w, &h) in w1.iter_mut().zip(&h1) {
            *w = (-h).exp() / n1 as f32 / 2.0;
        }
        let loss = w0.iter().fold(0f32, |a, &x| a + x) + w1.iter().fold(0f32, |a, &x| a + x);
        trees.push(tree);
        errs.push(err);
        losses.push(loss);
    }
    let nodes = trees.iter().map(|t| t.fids.len()).max().unwrap_or(0);
    let n = nodes * trees.len();
    let mut m = AdaBoostModel {
        nodes,
        n_trees: trees.len(),
        fids: vec![0; n],
        thrs: vec![0.0; n],
        child: vec![0; n],
        hs: vec![0.0; n],
        weights: vec![0.0; n],
        depth: vec![0; n],
        errs,
        losses,
        tree_depth: 0,
        data_type: data.data_type,
    };
    for (t, tree) in trees.iter().enumerate() {
        let (a, b) = (t * nodes, t * nodes + tree.fids.len());
        m.fids[a..b].copy_from_slice(&tree.fids);
        m.thrs[a..b].copy_from_slice(&tree.thrs);
        m.child[a..b].copy_from_slice(&tree.child);
        m.hs[a..b].copy_from_slice(&tree.hs);
        m.weights[a..b].copy_from_slice(&tree.weights);
        m.depth[a..b].copy_from_slice(&tree.depth);
    }
    let max_depth = m.depth.iter().copied().max().unwrap_or(0);
    let uniform = m
        .depth
        .iter()
        .zip(&m.child)
        .all(|(&d, &c)| c != 0 || d == max_depth);
    m.tree_depth = if uniform { max_depth } else { 0 };
    Ok(AdaBoostTrained { model: m, h0, h1 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    #[test]
    fn boosting_separates_a_noisy_problem_and_apply_matches_training_scores() {
        let (n, f) = (200, 12);
        let mut r = SplitMix64::new(5);
        let mut draw = |shift: f32| -> Vec<f32> {
            (0..n * f)
                .map(|i| r.next_f32() * 2.0 + if i / n < 4 { shift } else { 0.0 })
                .collect()
        };
        let (a, b) = (draw(0.0), draw(0.6));
        let (x0, x1) = (Samples::f32(&a, n, f), Samples::f32(&b, n, f));
        let p = AdaBoostParams {
            tree: TreeParams {
                max_depth: 2,
                ..TreeParams::default()
            },
            n_weak: 16,
            discrete: true,
        };
        let t = ada_boost_train(&x0, &x1, &p).unwrap();
        assert_eq!(t.model.n_trees, 16);
        assert!(t.model.losses.windows(2).all(|w| w[1] <= w[0] * 1.0001));
        assert_eq!(t.model.apply(&x0).unwrap(), t.h0);
        assert_eq!(t.model.apply(&x1).unwrap(), t.h1);
        let fp = t.h0.iter().filter(|&&h| h > 0.0).count();
        let fn_ = t.h1.iter().filter(|&&h| h < 0.0).count();
        assert!(fp + fn_ < n / 4, "fp {fp} fn {fn_}");
        // Real AdaBoost keeps the outputs.
        let real = ada_boost_train(
            &x0,
            &x1,
            &AdaBoostParams {
                discrete: false,
                ..p
            },
        )
        .unwrap();
        assert_eq!(real.model.apply(&x1).unwrap(), real.h1);
        assert!(
            real.model
                .hs
                .iter()
                .any(|&h| h.abs() != real.model.hs[0].abs())
        );
        assert!(t.model.apply(&Samples::f32(&a[..n], n, 1)).is_err());
    }
}
