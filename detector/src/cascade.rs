//! Early rejection over partial sums: an option that trades a measured amount of accuracy for
//! speed.
//!
//! A linear score is a sum over channels, so it can be computed in stages: the channels of the
//! first stage densely at every window (the tiled SIMD kernel on a view of just those
//! channels), then each later stage only at the windows whose partial score so far cleared that
//! stage's rejection threshold. The last stage completes the full score, so every window that
//! survives gets exactly the linear model's score (up to summation order); a rejected window is
//! simply not reported. With every threshold at `-inf` the cascade reports the dense scores.
//!
//! The thresholds are a property of a trained model (calibrated on its training positives, so
//! that a chosen fraction of them survives every stage; see `placed-trainer`). Its loss in AP
//! against dense scoring is measured on data, not assumed.

use crate::cpu::CpuLevel;
use crate::features::FeatureView;
use crate::score::{PackedModel, ScoreError, output_size, score_map};

/// One stage: a contiguous range of channels and the threshold the partial score (bias plus
/// every channel up to and including this stage) must exceed for the window to go on.
#[derive(Clone, Debug, PartialEq)]
pub struct Stage {
    /// First channel of the stage.
    pub first: usize,
    /// One past the last channel.
    pub end: usize,
    /// First cell row of the window the stage covers.
    pub row0: usize,
    /// One past the last cell row (`usize::MAX`: to the window's bottom).
    pub row1: usize,
    /// Windows whose partial score is at or below this are rejected (`-inf` keeps all).
    pub reject: f32,
}

impl Stage {
    /// A stage over channels `first..end` and every cell row.
    pub fn channels(first: usize, end: usize, reject: f32) -> Stage {
        Stage {
            first,
            end,
            row0: 0,
            row1: usize::MAX,
            reject,
        }
    }
}

/// A staged linear model.
#[derive(Clone, Debug)]
pub struct Cascade {
    stages: Vec<Stage>,
    /// The first stage's weights (with the bias), packed for the dense kernel.
    first: PackedModel,
    /// Canonical weights of all channels `[c][dy][dx]`, for the sparse stages.
    weights: Vec<f32>,
    cells_w: usize,
    cells_h: usize,
    channels: usize,
}

impl Cascade {
    /// Builds a cascade over a model's canonical weights. `stages` are blocks of contiguous
    /// channels x contiguous cell rows that together cover every (channel, row) of the window
    /// exactly once, in the order they are evaluated; the last stage's threshold is the
    /// detection threshold's business, so it is ignored.
    pub fn new(
        cells_w: usize,
        cells_h: usize,
        channels: usize,
        weights: &[f32],
        bias: f32,
        stages: Vec<Stage>,
    ) -> Result<Cascade, String> {
        if stages.is_empty() {
            return Err("a cascade needs at least one stage".into());
        }
        let mut stages = stages;
        for st in &mut stages {
            st.row1 = st.row1.min(cells_h);
        }
        // The stages partition channels x rows, in any order.
        let mut covered = vec![false; channels * cells_h];
        for st in &stages {
            if st.first >= st.end || st.end > channels || st.row0 >= st.row1 {
                return Err(format!(
                    "cascade stage channels {}..{} rows {}..{} is empty or beyond {channels} channels x {cells_h} rows",
                    st.first, st.end, st.row0, st.row1
                ));
            }
            if st.reject.is_nan() {
                return Err("a cascade threshold is NaN".into());
            }
            for c in st.first..st.end {
                for r in st.row0..st.row1 {
                    let k = c * cells_h + r;
                    if covered[k] {
                        return Err("cascade stages overlap".into());
                    }
                    covered[k] = true;
                }
            }
        }
        if !covered.iter().all(|&c| c) {
            return Err("cascade stages must cover every channel and row".into());
        }
        let per = cells_w * cells_h;
        if weights.len() != per * channels {
            return Err(format!(
                "{} weights for {channels} channels of {cells_w}x{cells_h} cells",
                weights.len()
            ));
        }
        let s0 = &stages[0];
        let rows = s0.row1 - s0.row0;
        let mut w0 = Vec::with_capacity((s0.end - s0.first) * rows * cells_w);
        for c in s0.first..s0.end {
            w0.extend_from_slice(
                &weights[c * per + s0.row0 * cells_w..c * per + s0.row1 * cells_w],
            );
        }
        let first = PackedModel::pack(cells_w, rows, s0.end - s0.first, &w0, bias)
            .map_err(|e| e.to_string())?;
        Ok(Cascade {
            stages,
            first,
            weights: weights.to_vec(),
            cells_w,
            cells_h,
            channels,
        })
    }

    /// The stages.
    pub fn stages(&self) -> &[Stage] {
        &self.stages
    }

    /// Scores `view`, appending `(col, row, score)` for every window that survives all stages
    /// with a full score above `threshold`. `partial` is a dense buffer for the first stage
    /// (grown once to the largest map). Allocation-free once `partial` and `out` have room.
    pub fn score(
        &self,
        level: CpuLevel,
        view: &FeatureView,
        threshold: f32,
        partial: &mut Vec<f32>,
        out: &mut Vec<(u32, u32, f32)>,
    ) -> Result<(), ScoreError> {
        if view.channels != self.channels {
            return Err(ScoreError::ChannelMismatch {
                map: view.channels,
                model: self.channels,
            });
        }
        if !view.is_valid() {
            // Let the dense kernel's validation name the problem.
            return score_map(level, view, &self.first, &mut []).map(|_| ());
        }
        if view.width < self.cells_w || view.height < self.cells_h {
            return Ok(());
        }
        // The full score map's size; the first stage's map (fewer rows) is at least as tall.
        let (ow, oh) = (
            view.width - self.cells_w + 1,
            view.height - self.cells_h + 1,
        );
        let s0 = &self.stages[0];
        let sub = FeatureView {
            data: &view.data[s0.first * view.plane + s0.row0 * view.stride..],
            channels: s0.end - s0.first,
            height: view.height - s0.row0,
            ..*view
        };
        let Some((sw, sh)) = output_size(&sub, &self.first) else {
            return Ok(());
        };
        debug_assert!(sw == ow && sh >= oh);
        if partial.len() < sw * sh {
            partial.resize(sw * sh, 0.0);
        }
        score_map(level, &sub, &self.first, &mut partial[..sw * sh])?;
        let last = self.stages.len() - 1;
        let reject0 = if last == 0 { threshold } else { s0.reject };
        let per = self.cells_w * self.cells_h;
        for r in 0..oh {
            for c in 0..ow {
                let mut s = partial[r * sw + c];
                if s <= reject0 {
                    continue;
                }
                let mut alive = true;
                for (k, st) in self.stages.iter().enumerate().skip(1) {
                    for ch in st.first..st.end {
                        let wplane = &self.weights[ch * per..(ch + 1) * per];
                        for dy in st.row0..st.row1 {
                            let f = &view.data[ch * view.plane + (r + dy) * view.stride + c..]
                                [..self.cells_w];
                            let w = &wplane[dy * self.cells_w..(dy + 1) * self.cells_w];
                            s += dot(w, f);
                        }
                    }
                    let bar = if k == last { threshold } else { st.reject };
                    if s <= bar {
                        alive = false;
                        break;
                    }
                }
                if alive {
                    out.push((c as u32, r as u32, s));
                }
            }
        }
        Ok(())
    }
}

#[inline]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    // Eight independent partial sums so the compiler keeps them in one vector register.
    let mut acc = [0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..8 {
            acc[i] += x[i] * y[i];
        }
    }
    let mut s = acc.iter().sum::<f32>();
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::FeatureMap;

    fn setup() -> (FeatureMap, Vec<f32>, PackedModel) {
        let (cw, ch, nc) = (5, 7, 4);
        let mut m = FeatureMap::zeros(23, 19, nc);
        for (i, v) in m.as_mut_slice().iter_mut().enumerate() {
            *v = ((i * 7919) % 97) as f32 / 97.0;
        }
        let w: Vec<f32> = (0..cw * ch * nc)
            .map(|i| ((i * 31) % 17) as f32 / 17.0 - 0.5)
            .collect();
        let p = PackedModel::pack(cw, ch, nc, &w, 0.25).unwrap();
        (m, w, p)
    }

    #[test]
    fn with_no_rejection_equals_dense_scores() {
        let (m, w, p) = setup();
        let v = m.view();
        let (ow, oh) = output_size(&v, &p).unwrap();
        let mut dense = vec![0f32; ow * oh];
        score_map(CpuLevel::Scalar, &v, &p, &mut dense).unwrap();
        let stages = vec![
            Stage::channels(0, 1, f32::NEG_INFINITY),
            Stage::channels(1, 3, f32::NEG_INFINITY),
            Stage::channels(3, 4, 0.0),
        ];
        let cas = Cascade::new(5, 7, 4, &w, 0.25, stages).unwrap();
        for level in CpuLevel::supported() {
            let (mut partial, mut out) = (Vec::new(), Vec::new());
            cas.score(level, &v, f32::NEG_INFINITY, &mut partial, &mut out)
                .unwrap();
            assert_eq!(out.len(), ow * oh);
            for &(c, r, s) in &out {
                let d = dense[r as usize * ow + c as usize];
                assert!(
                    (s - d).abs() <= 1e-4 * (1.0 + d.abs()),
                    "{level}: ({c},{r}) cascade {s} dense {d}"
                );
            }
        }
    }

    #[test]
    fn row_blocks_equal_dense_scores() {
        let (m, w, p) = setup();
        let v = m.view();
        let (ow, oh) = output_size(&v, &p).unwrap();
        let mut dense = vec![0f32; ow * oh];
        score_map(CpuLevel::Scalar, &v, &p, &mut dense).unwrap();
        let inf = f32::NEG_INFINITY;
        let stages = vec![
            Stage {
                first: 0,
                end: 4,
                row0: 2,
                row1: 5,
                reject: inf,
            },
            Stage {
                first: 0,
                end: 2,
                row0: 0,
                row1: 2,
                reject: inf,
            },
            Stage {
                first: 2,
                end: 4,
                row0: 0,
                row1: 2,
                reject: inf,
            },
            Stage {
                first: 0,
                end: 4,
                row0: 5,
                row1: usize::MAX,
                reject: 0.0,
            },
        ];
        let cas = Cascade::new(5, 7, 4, &w, 0.25, stages).unwrap();
        let (mut partial, mut out) = (Vec::new(), Vec::new());
        cas.score(CpuLevel::detect(), &v, inf, &mut partial, &mut out)
            .unwrap();
        assert_eq!(out.len(), ow * oh);
        for &(c, r, s) in &out {
            let d = dense[r as usize * ow + c as usize];
            assert!(
                (s - d).abs() <= 1e-4 * (1.0 + d.abs()),
                "({c},{r}) cascade {s} dense {d}"
            );
        }
        let gap = vec![
            Stage {
                first: 0,
                end: 4,
                row0: 0,
                row1: 3,
                reject: inf,
            },
            Stage {
                first: 0,
                end: 4,
                row0: 4,
                row1: 7,
                reject: inf,
            },
        ];
        assert!(Cascade::new(5, 7, 4, &w, 0.25, gap).is_err());
    }

    #[test]
    fn rejection_only_removes_windows() {
        let (m, w, _) = setup();
        let v = m.view();
        let all = Cascade::new(5, 7, 4, &w, 0.25, vec![Stage::channels(0, 4, 0.0)]).unwrap();
        let (mut p, mut a, mut b) = (Vec::new(), Vec::new(), Vec::new());
        all.score(CpuLevel::Scalar, &v, f32::NEG_INFINITY, &mut p, &mut a)
            .unwrap();
        // Reject at the median partial score after two channels.
        let half = Cascade::new(
            5,
            7,
            4,
            &w,
            0.25,
            vec![Stage::channels(0, 2, 0.0), Stage::channels(2, 4, 0.0)],
        )
        .unwrap();
        let mut partial = p.clone();
        half.score(
            CpuLevel::Scalar,
            &v,
            f32::NEG_INFINITY,
            &mut partial,
            &mut Vec::new(),
        )
        .unwrap();
        let n = a.len();
        let mut sorted = partial[..n].to_vec();
        sorted.sort_by(f32::total_cmp);
        let median = sorted[n / 2];
        let some = Cascade::new(
            5,
            7,
            4,
            &w,
            0.25,
            vec![Stage::channels(0, 2, median), Stage::channels(2, 4, 0.0)],
        )
        .unwrap();
        some.score(CpuLevel::Scalar, &v, 0.0, &mut p, &mut b)
            .unwrap();
        assert!(b.len() < a.len() && !b.is_empty());
        for x in &b {
            assert!(
                a.iter()
                    .any(|y| y.0 == x.0 && y.1 == x.1 && (y.2 - x.2).abs() < 1e-4)
            );
        }
        assert!(Cascade::new(5, 7, 4, &w, 0.25, vec![Stage::channels(1, 4, 0.0)]).is_err());
        assert!(
            Cascade::new(
                5,
                7,
                4,
                &w,
                0.25,
                vec![Stage::channels(0, 2, 0.0), Stage::channels(3, 4, 0.0)]
            )
            .is_err()
        );
    }
}
