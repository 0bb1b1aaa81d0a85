//! Scratch probe (not kept): how near must w0 be?
use placed_trainer::synth::AcfLike;
use placed_trainer::*;
fn main() {
    let mut spec = AcfLike::new(200, 1200, 160); spec.separation = 0.3;
    let a = spec.generate();
    for loss in [Loss::SquaredHinge, Loss::Hinge] {
        let solve = |ds: &placed_trainer::synth::Dataset, warm: WarmStart| {
            let p = ds.problem().with_bias(1.0);
            let (np, nn) = p.class_counts();
            let mut prm = SvmParams::new(loss, 100.0).balanced(np, nn).unwrap().with_eps(1e-3);
            prm.max_iter = 1_000_000;
            train(&p, &prm, warm).unwrap()
        };
        let ma = solve(&a, WarmStart::Cold);
        for &(jit, every) in &[(0.0f32, 0usize), (0.001, 0), (0.003, 0), (0.01, 0), (0.0, 200), (0.0, 50)] {
            let mut b = a.clone();
            let mut r = placed_trainer::rng::SplitMix64::new(5);
            if jit > 0.0 { for v in b.x.iter_mut() { *v *= 1.0 - jit + 2.0 * jit * r.next_f32(); } }
            if every > 0 { let mut f = spec.clone(); f.sample_seed = 7; let f = f.generate(); let d = b.d; for i in (0..b.n).step_by(every) { b.x[i*d..(i+1)*d].copy_from_slice(&f.x[i*d..(i+1)*d]); } }
            let c = solve(&b, WarmStart::Cold);
            let w = solve(&b, WarmStart::Weights { w: &ma.w, bias: ma.bias });
            let mut al = ma.alpha.clone();
            let wa = solve(&b, WarmStart::Alpha(&al));
            al.clear();
            let dw: f64 = ma.w.iter().zip(&c.w).map(|(x, y)| ((x - y) as f64).powi(2)).sum::<f64>().sqrt() / c.w.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
            println!("{loss:?} jitter {jit} replace 1/{every}: |wA-wB|/|wB| {dw:.4}: cold {} warm-w {} (scale {:.3?}) warm-alpha(A) {}", c.passes, w.passes, w.warm_scale, wa.passes);
        }
    }
}
