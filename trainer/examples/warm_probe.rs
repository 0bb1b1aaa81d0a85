//! Scratch probe (not kept): warm-start pass counts on synthetic data.
use placed_trainer::synth::{AcfLike, Dataset};
use placed_trainer::*;
fn main() {
    let args: Vec<usize> = std::env::args().skip(1).map(|a| a.parse().unwrap()).collect();
    let (np, nn, d) = (args[0], args[1], args[2]);
    let c = 100.0;
    let mut spec = AcfLike::new(np, nn, d); spec.separation = 0.3;
    let a = spec.generate();
    // HNM: 10% new negatives, all hard.
    let mut s2 = spec.clone(); s2.sample_seed = 99; s2.n_pos = 0; s2.n_neg = nn / 10; s2.hard_fraction = 1.0;
    let mut a2 = a.clone(); a2.extend(&s2.generate());
    // Nearby: replace 10% of positives and negatives by fresh draws.
    let mut s3 = spec.clone(); s3.sample_seed = 7;
    let fresh = s3.generate();
    let mut b = a.clone();
    for i in 0..b.n { if i % 10 == 3 { b.x[i*d..(i+1)*d].copy_from_slice(&fresh.x[i*d..(i+1)*d]); } }
    for loss in [Loss::SquaredHinge, Loss::Hinge] {
        let run = |ds: &Dataset, warm: WarmStart, label: &str| {
            let p = ds.problem().with_bias(1.0);
            let (pp, nneg) = p.class_counts();
            let mut prm = SvmParams::new(loss, c).balanced(pp, nneg).unwrap().with_eps(std::env::var("EPS").ok().and_then(|v| v.parse().ok()).unwrap_or(1e-4));
            prm.max_iter = 1_000_000;
            let t = std::time::Instant::now();
            let m = train(&p, &prm, warm).unwrap();
            println!("{loss:?} {label}: passes {} conv {} primal {:.4} dual {:.4} acc {:.4} sv {} scale {:.4?} {:.2}s", m.passes, m.converged, m.primal_objective, m.dual_objective, m.train_accuracy, m.support_vectors, m.warm_scale, t.elapsed().as_secs_f64());
            m
        };
        let ma = run(&a, WarmStart::Cold, "A cold");
        run(&a2, WarmStart::Cold, "HNM cold");
        let mut al = ma.alpha.clone(); al.resize(a2.n, 0.0);
        run(&a2, WarmStart::Alpha(&al), "HNM warm alpha");
        run(&a2, WarmStart::Weights { w: &ma.w, bias: ma.bias }, "HNM warm w");
        run(&b, WarmStart::Cold, "B cold");
        run(&b, WarmStart::Weights { w: &ma.w, bias: ma.bias }, "B warm w(A)");
    }
}
