//! The AVX2 kernel for full depth-2 models: eight neighbouring windows of one row
//! (consecutive `c`) per tree step.
//!
//! With a window step of one cell (`stride == shrink`, the toolbox's detectors), the eight
//! windows' cells for one feature are eight consecutive floats of a map row, so each tree
//! step is three unaligned loads (the root's feature and both candidates for the second
//! node), a compare, a blend picking each lane's second feature and threshold, a compare, and
//! an in-lane permute of the tree's four leaf values. A lane whose running sum has dropped to
//! the cascade threshold stops adding (its sum is frozen by a blend), exactly where the scalar
//! loop breaks; the block ends when every lane has stopped or the trees run out. The sums are
//! the same `f32` additions in the same order as the scalar loop, so the scores are
//! bit-identical. Columns left over at the right of a row (fewer than eight) go through the
//! scalar loop.

use std::arch::x86_64::{
    _CMP_GT_OQ, _CMP_LT_OQ, _CMP_NLE_UQ, _mm_loadu_ps, _mm256_add_epi32, _mm256_add_ps,
    _mm256_and_ps, _mm256_blendv_ps, _mm256_castps_si256, _mm256_castsi256_ps, _mm256_cmp_ps,
    _mm256_loadu_ps, _mm256_movemask_ps, _mm256_permutevar_ps, _mm256_set_m128, _mm256_set1_epi32,
    _mm256_set1_ps, _mm256_setzero_ps, _mm256_storeu_ps,
};

use super::{BoostedWindow, WindowGrid, depth2_window};
use crate::features::FeatureView;

/// Lanes per block.
const L: usize = 8;

/// Scores every window of `grid` on `view` row by row (see [`super::score_level`]),
/// appending those that pass in row-major order (`r` outer, `c` inner). `step` is the window
/// step in cells; only a step of one uses vectors (a wider step goes through the scalar
/// loop).
///
/// # Safety
/// The CPU must support AVX2. `off`, `thr` (3 per tree) and `leaf` (4 per tree) must be a
/// full depth-2 layout of `view`'s stride and plane, with every offset below `span`, and for
/// every window `(r, c)` of `grid` the base `r * step * view.stride + c * step` plus `span`
/// must be within `view.data`.
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn depth2_level(
    off: &[u32],
    thr: &[f32],
    leaf: &[f32],
    casc_thr: f32,
    span: usize,
    view: &FeatureView<'_>,
    grid: WindowGrid,
    step: usize,
    out: &mut Vec<BoostedWindow>,
) {
    let n_trees = off.len() / 3;
    let data = view.data;
    let full_blocks = if step == 1 { grid.cols / L } else { 0 };
    let mut h_lanes = [0f32; L];
    for r in 0..grid.rows {
        let row = r * step * view.stride;
        for b in 0..full_blocks {
            let c0 = b * L;
            // SAFETY: AVX2 is enabled for this function. Lane i is window (r, c0 + i) of the
            // grid, whose base is row + c0 + i; every load reads lanes' elements base + o with
            // o an offset below `span`, in bounds by the caller's contract. `off`, `thr` and
            // `leaf` hold 3, 3 and 4 entries per tree.
            unsafe {
                let p = data.as_ptr().add(row + c0);
                let casc = _mm256_set1_ps(casc_thr);
                let three = _mm256_set1_epi32(3);
                let mut h = _mm256_setzero_ps();
                let mut active = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
                for t in 0..n_trees {
                    let (o, th) = (off.as_ptr().add(3 * t), thr.as_ptr().add(3 * t));
                    let f0 = _mm256_loadu_ps(p.add(*o as usize));
                    let left0 = _mm256_cmp_ps::<_CMP_LT_OQ>(f0, _mm256_set1_ps(*th));
                    let fa = _mm256_loadu_ps(p.add(*o.add(1) as usize));
                    let fb = _mm256_loadu_ps(p.add(*o.add(2) as usize));
                    let f1 = _mm256_blendv_ps(fb, fa, left0);
                    let t1 = _mm256_blendv_ps(
                        _mm256_set1_ps(*th.add(2)),
                        _mm256_set1_ps(*th.add(1)),
                        left0,
                    );
                    let left1 = _mm256_cmp_ps::<_CMP_LT_OQ>(f1, t1);
                    // Leaf 2a + b with a, b = 1 for the second child: 3 - 2 [left0] - [left1],
                    // the masks being -1 where true.
                    let l0i = _mm256_castps_si256(left0);
                    let idx = _mm256_add_epi32(
                        _mm256_add_epi32(three, _mm256_add_epi32(l0i, l0i)),
                        _mm256_castps_si256(left1),
                    );
                    let l4 = _mm_loadu_ps(leaf.as_ptr().add(4 * t));
                    let hv = _mm256_permutevar_ps(_mm256_set_m128(l4, l4), idx);
                    let sum = _mm256_add_ps(h, hv);
                    h = _mm256_blendv_ps(h, sum, active);
                    // Still going iff !(sum <= casc_thr), as the scalar loop's break.
                    active = _mm256_and_ps(active, _mm256_cmp_ps::<_CMP_NLE_UQ>(sum, casc));
                    if _mm256_movemask_ps(active) == 0 {
                        break;
                    }
                }
                let pass = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(h, casc));
                if pass != 0 {
                    _mm256_storeu_ps(h_lanes.as_mut_ptr(), h);
                    for (i, &s) in h_lanes.iter().enumerate() {
                        if pass & (1 << i) != 0 {
                            out.push(BoostedWindow {
                                r: r as u32,
                                c: (c0 + i) as u32,
                                score: s,
                            });
                        }
                    }
                }
            }
        }
        for c in full_blocks * L..grid.cols {
            let base = row + c * step;
            let s = depth2_window(off, thr, leaf, &data[base..base + span], casc_thr);
            if s > casc_thr {
                out.push(BoostedWindow {
                    r: r as u32,
                    c: c as u32,
                    score: s,
                });
            }
        }
    }
}
