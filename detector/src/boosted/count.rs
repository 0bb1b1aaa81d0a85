//! The soft cascade with counters: how many trees each window evaluates and how many windows
//! are still running after each tree. A scalar pass of its own, kept out of the scoring
//! kernels (which count nothing); it walks the trees exactly as the scalar kernel does, so
//! the windows it finds passing are the ones [`super::score_level`] reports (tested).

use super::{BoostedError, BoostedLayout, BoostedModel, Tables, WindowGrid};
use crate::features::FeatureView;

/// Counters of the soft cascade over the windows seen (any number of levels and frames).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct CascadeCounts {
    /// Windows scored.
    pub windows: u64,
    /// Trees evaluated, summed over the windows.
    pub trees: u64,
    /// `stopped[t]`: windows that the cascade stopped right after their `t`-th tree (1-based;
    /// `stopped[0]` stays 0). Windows that went through every tree are not in it.
    pub stopped: Vec<u64>,
    /// Windows that passed (final sum above the cascade threshold).
    pub passed: u64,
}

impl CascadeCounts {
    /// Counters for a model of `n_trees` trees, all zero.
    pub fn new(n_trees: usize) -> CascadeCounts {
        CascadeCounts {
            stopped: vec![0; n_trees + 1],
            ..CascadeCounts::default()
        }
    }

    /// Trees evaluated per window, on average (0 with no window).
    pub fn mean_trees(&self) -> f64 {
        if self.windows == 0 {
            0.0
        } else {
            self.trees as f64 / self.windows as f64
        }
    }

    /// Windows still running after `t` trees: not stopped by any of the first `t` (so
    /// `survivors(0)` is every window, and past the last tree the windows that went through
    /// all of them).
    pub fn survivors(&self, t: usize) -> u64 {
        let stopped: u64 = self.stopped.iter().take(t + 1).sum();
        self.windows - stopped
    }

    /// Adds `other`'s counts (for the same model) to these.
    pub fn add(&mut self, other: &CascadeCounts) {
        if self.stopped.len() < other.stopped.len() {
            self.stopped.resize(other.stopped.len(), 0);
        }
        for (a, b) in self.stopped.iter_mut().zip(&other.stopped) {
            *a += b;
        }
        self.windows += other.windows;
        self.trees += other.trees;
        self.passed += other.passed;
    }
}

/// Runs the soft cascade over every window position of `view` (as [`super::score_level`]
/// does, on the scalar path) and adds what it did to `counts`. Returns the level's grid.
///
/// Errors as [`super::score_level`]: a view inconsistent with its data or not of the layout's
/// stride, plane length and channels, or a layout resolved for another model.
pub fn count_level(
    model: &BoostedModel,
    layout: &BoostedLayout,
    view: &FeatureView<'_>,
    counts: &mut CascadeCounts,
) -> Result<WindowGrid, BoostedError> {
    if !view.is_valid() || !layout.fits(view) {
        return Err(BoostedError::Input(
            "feature view does not match the layout".into(),
        ));
    }
    if layout.n_trees != model.n_trees() || layout.casc_thr.to_bits() != model.casc_thr().to_bits()
    {
        return Err(BoostedError::Input(
            "layout was resolved for a different model".into(),
        ));
    }
    let grid = model.grid(view.height, view.width);
    if counts.stopped.len() < layout.n_trees + 1 {
        counts.stopped.resize(layout.n_trees + 1, 0);
    }
    let g = model.geometry();
    let casc = layout.casc_thr;
    for r in 0..grid.rows {
        for c in 0..grid.cols {
            let base = (r * g.stride / g.shrink) * view.stride + c * g.stride / g.shrink;
            let win = base
                .checked_add(layout.span)
                .and_then(|end| view.data.get(base..end))
                .ok_or_else(|| {
                    BoostedError::Input("window grid exceeds the feature view".into())
                })?;
            let (h, n, stopped) = match &layout.tables {
                Tables::Depth2 { off, thr, leaf } => depth2_counted(off, thr, leaf, win, casc),
                Tables::General {
                    nodes,
                    off,
                    thr,
                    child,
                    hs,
                } => general_counted(*nodes, off, thr, child, hs, win, casc),
            };
            counts.windows += 1;
            counts.trees += n as u64;
            if stopped {
                counts.stopped[n] += 1;
            }
            if h > casc {
                counts.passed += 1;
            }
        }
    }
    Ok(grid)
}

/// `depth2_window` counting: (sum, trees evaluated, whether the cascade stopped it).
fn depth2_counted(
    off: &[u32],
    thr: &[f32],
    leaf: &[f32],
    win: &[f32],
    casc_thr: f32,
) -> (f32, usize, bool) {
    let mut h = 0f32;
    for (n, ((o, t), l)) in off
        .chunks_exact(3)
        .zip(thr.chunks_exact(3))
        .zip(leaf.chunks_exact(4))
        .enumerate()
    {
        let a = 1 - usize::from(win[o[0] as usize] < t[0]);
        let k = 1 + a;
        let b = 1 - usize::from(win[o[k] as usize] < t[k]);
        h += l[2 * a + b];
        if h <= casc_thr {
            return (h, n + 1, true);
        }
    }
    (h, off.len() / 3, false)
}

/// `general_window` counting: (sum, trees evaluated, whether the cascade stopped it).
fn general_counted(
    nodes: usize,
    off: &[u32],
    thr: &[f32],
    child: &[u32],
    hs: &[f32],
    win: &[f32],
    casc_thr: f32,
) -> (f32, usize, bool) {
    let mut h = 0f32;
    let n_trees = off.len().checked_div(nodes).unwrap_or(0);
    for t in 0..n_trees {
        let tb = t * nodes;
        let mut k = tb;
        loop {
            let c = child[k] as usize;
            if c == 0 {
                break;
            }
            let lt = usize::from(win[off[k] as usize] < thr[k]);
            k = tb + c - lt;
        }
        h += hs[k];
        if h <= casc_thr {
            return (h, t + 1, true);
        }
    }
    (h, n_trees, false)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::boosted::{TreeArrays, score_level};
    use crate::cpu::CpuLevel;
    use crate::features::FeatureMap;
    use crate::params::ModelGeometry;

    fn lcg(s: &mut u64) -> u32 {
        *s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*s >> 33) as u32
    }

    fn geometry() -> ModelGeometry {
        ModelGeometry {
            window_w: 8.0,
            window_h: 12.0,
            object_w: 6.0,
            object_h: 10.0,
            shrink: 4,
            stride: 4,
        }
    }

    /// `n` random full depth-2 trees over 12 features; with `general`, node 2 of every tree
    /// is a leaf instead (so the model takes the general path).
    fn trees(n: usize, seed: u64, general: bool) -> TreeArrays {
        let mut s = seed;
        let nodes = 7;
        let mut t = TreeArrays {
            nodes,
            tree_depth: if general { 0 } else { 2 },
            ..Default::default()
        };
        for _ in 0..n {
            for k in 0..nodes {
                let internal = k < 2 || (k == 2 && !general);
                t.fids.push(if internal { lcg(&mut s) % 12 } else { 0 });
                t.thrs.push(if internal {
                    (lcg(&mut s) % 1000) as f32 / 1000.0
                } else {
                    0.0
                });
                t.child.push(if internal { 2 * k as u32 + 2 } else { 0 });
                t.hs.push((lcg(&mut s) % 2001) as f32 / 1000.0 - 0.95);
            }
        }
        t
    }

    fn map(w: usize, h: usize, seed: u64) -> FeatureMap {
        let mut m = FeatureMap::zeros(w, h, 2);
        let mut s = seed;
        for v in m.as_mut_slice() {
            *v = (lcg(&mut s) % 1000) as f32 / 1000.0;
        }
        m
    }

    /// The cascade written out per window: trees until the sum drops to the threshold.
    fn reference(model: &BoostedModel, m: &FeatureMap) -> (u64, Vec<u64>) {
        let t = model.trees();
        let g = model.geometry();
        let (bh, bw) = (g.cells_h(), g.cells_w());
        let grid = model.grid(m.height(), m.width());
        let mut total = 0;
        let mut stops = vec![0u64; model.n_trees() + 1];
        for r in 0..grid.rows {
            for c in 0..grid.cols {
                let mut h = 0f32;
                for tr in 0..model.n_trees() {
                    let tb = tr * t.nodes;
                    let mut k = tb;
                    while t.child[k] != 0 {
                        let f = t.fids[k] as usize;
                        let (y, x, ch) = (f % bh, (f / bh) % bw, f / (bh * bw));
                        let v = m.get(ch, r + y, c + x);
                        k = tb + t.child[k] as usize - usize::from(v < t.thrs[k]);
                    }
                    h += t.hs[k];
                    total += 1;
                    if h <= model.casc_thr() {
                        stops[tr + 1] += 1;
                        break;
                    }
                }
            }
        }
        (total, stops)
    }

    #[test]
    fn counts_follow_the_cascade_and_agree_with_the_scorer() {
        for general in [false, true] {
            for (w, h, seed) in [(7usize, 9usize, 1u64), (20, 31, 2), (2, 3, 3)] {
                let model =
                    BoostedModel::new(geometry(), 2, -1.0, [0, 0], trees(64, seed, general))
                        .unwrap();
                assert_eq!(model.is_full_depth2(), !general);
                let m = map(w, h, seed + 10);
                let layout = model.layout(m.stride(), m.plane_len()).unwrap();
                let mut counts = CascadeCounts::new(model.n_trees());
                let grid = count_level(&model, &layout, &m.view(), &mut counts).unwrap();
                let (trees, stops) = reference(&model, &m);
                assert_eq!(counts.windows as usize, grid.rows * grid.cols);
                assert_eq!(counts.trees, trees);
                assert_eq!(counts.stopped, stops);
                let mut found = Vec::new();
                score_level(CpuLevel::Scalar, &model, &layout, &m.view(), &mut found).unwrap();
                assert_eq!(counts.passed as usize, found.len());
                // Survivors decrease from every window; past the last tree they are the
                // windows that went through all trees: exactly the passing ones.
                assert_eq!(counts.survivors(0), counts.windows);
                assert_eq!(counts.survivors(model.n_trees()), counts.passed);
                assert!(
                    (1..=model.n_trees()).all(|t| counts.survivors(t) <= counts.survivors(t - 1))
                );
                if grid.rows * grid.cols > 20 {
                    assert!(counts.stopped.iter().sum::<u64>() > 0, "nothing stopped");
                    assert!(counts.mean_trees() > 1.0);
                }
            }
        }
    }

    #[test]
    fn counts_add_up_and_bad_views_are_errors() {
        let model = BoostedModel::new(geometry(), 2, -1.0, [0, 0], trees(16, 5, false)).unwrap();
        let m = map(9, 11, 4);
        let layout = model.layout(m.stride(), m.plane_len()).unwrap();
        let mut a = CascadeCounts::new(16);
        count_level(&model, &layout, &m.view(), &mut a).unwrap();
        let mut twice = a.clone();
        twice.add(&a);
        assert_eq!(twice.windows, 2 * a.windows);
        assert_eq!(twice.trees, 2 * a.trees);
        assert_eq!(twice.survivors(3), 2 * a.survivors(3));
        let other = map(10, 11, 4);
        assert!(count_level(&model, &layout, &other.view(), &mut a).is_err());
        let mut v = m.view();
        v.data = &v.data[..5];
        assert!(count_level(&model, &layout, &v, &mut a).is_err());
        let mut lowered = model.clone();
        lowered.set_casc_thr(-2.0).unwrap();
        assert!(count_level(&lowered, &layout, &m.view(), &mut a).is_err());
        assert_eq!(CascadeCounts::default().mean_trees(), 0.0);
    }
}
