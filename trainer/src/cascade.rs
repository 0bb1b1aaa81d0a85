//! Calibrating a linear model's early-rejection cascade (`placed_detector::cascade`).
//!
//! Stages are blocks of channels x cell rows of the window. A stage's threshold is set on the
//! training positives: the partial score (bias plus the
//! channels of this and the earlier stages) below which only `1 - keep` of them fall. So a
//! positive window survives every stage with probability at least `1 - stages * (1 - keep)`,
//! while most negative windows, which score low on the first channels too, are rejected after
//! the first, cheap stage. What that costs in AP is measured on test data, not assumed here.

/// The default evaluation order for a window of `cells_h` rows over `channels` channels: every
/// channel over the central half of the rows first (half the work; the torso, where a person
/// differs most from background), then the top and bottom quarters.
pub fn default_order(channels: usize, cells_h: usize) -> Vec<Block> {
    let (a, b) = (cells_h / 4, cells_h - cells_h / 4);
    vec![
        ((0, channels), (a, b)),
        ((0, channels), (0, a)),
        ((0, channels), (b, cells_h)),
    ]
}

/// A stage's block: `(first channel, end channel), (first row, end row)`.
pub type Block = ((usize, usize), (usize, usize));

/// Thresholds for `order` (blocks of contiguous channels x contiguous cell rows partitioning the
/// window) from the positives `pos` (`n x d`, canonical `[channel][cell row][cell column]`, with
/// `cells_w` columns and `cells_h` rows), keeping the fraction `keep` of them at each stage.
/// Returns `(first, end, row0, row1, reject)` per stage; the last stage's threshold is `-inf`
/// (the detection threshold decides there).
#[allow(clippy::too_many_arguments)]
pub fn calibrate(
    pos: &[f32],
    d: usize,
    cells_w: usize,
    cells_h: usize,
    w: &[f32],
    bias: f32,
    order: &[Block],
    keep: f64,
) -> Vec<(u32, u32, u32, u32, f32)> {
    let n = pos.len() / d.max(1);
    let per = cells_w * cells_h;
    let mut partial = vec![bias as f64; n];
    let mut out = Vec::with_capacity(order.len());
    for (k, &((c0, c1), (r0, r1))) in order.iter().enumerate() {
        for (i, x) in pos.chunks_exact(d).enumerate() {
            for c in c0..c1 {
                let r = c * per + r0 * cells_w..c * per + r1 * cells_w;
                partial[i] += x[r.clone()]
                    .iter()
                    .zip(&w[r])
                    .map(|(p, q)| (*p as f64) * (*q as f64))
                    .sum::<f64>();
            }
        }
        let reject = if k + 1 == order.len() || n == 0 {
            f32::NEG_INFINITY
        } else {
            let mut s = partial.clone();
            s.sort_by(f64::total_cmp);
            let q = ((1.0 - keep).clamp(0.0, 1.0) * n as f64).floor() as usize;
            let v = s[q.min(n - 1)];
            // Strictly below the kept positive with the lowest partial score.
            (v - 1e-4 * (1.0 + v.abs())) as f32
        };
        out.push((c0 as u32, c1 as u32, r0 as u32, r1 as u32, reject));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_the_requested_fraction() {
        // 1 cell, 2 channels; partial after channel 0 is x0 * 1.
        let pos: Vec<f32> = (0..200).flat_map(|i| [i as f32, 0.0]).collect();
        let st = calibrate(
            &pos,
            2,
            1,
            1,
            &[1.0, 1.0],
            0.0,
            &[((0, 1), (0, 1)), ((1, 2), (0, 1))],
            0.95,
        );
        assert_eq!(st.len(), 2);
        let kept = (0..200).filter(|&i| i as f32 > st[0].4).count();
        assert!((190..=191).contains(&kept), "{kept}");
        assert_eq!(st[1].4, f32::NEG_INFINITY);
    }
}
