//! The portable reference kernel: plain safe loops, the oracle the SIMD back ends are tested
//! against, and the fallback for levels the CPU lacks and for maps narrower than one vector.
//!
//! Each output row is first set to the bias, then every weight adds `w * F` along the row
//! (an "axpy" over the output columns). For one score that is the bias followed by the terms in
//! `c`, `dy`, `dx` order, the order the SIMD kernels use too; multiplies and adds are rounded
//! separately here (no fusing).

use super::Job;

/// Scores `job` into `out[..out_w * out_h]`.
pub(super) fn score(job: &Job<'_>, out: &mut [f32]) {
    let (view, model) = (&job.view, job.model);
    let (cw, ch) = (model.cells_w, model.cells_h);
    let packed = model.as_slice();
    let out_w = job.out_w;
    for (r, orow) in out[..out_w * job.out_h].chunks_exact_mut(out_w).enumerate() {
        orow.fill(model.bias);
        for c in 0..model.channels {
            for dy in 0..ch {
                let start = c * view.plane + (r + dy) * view.stride;
                let frow = &view.data[start..start + view.width];
                for dx in 0..cw {
                    let w = packed[model.index_of(c * ch + dy, dx)];
                    for (o, &f) in orow.iter_mut().zip(&frow[dx..dx + out_w]) {
                        *o += w * f;
                    }
                }
            }
        }
    }
}
