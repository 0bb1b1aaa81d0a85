//! Scratch probe (not kept): warm-start pass counts on synthetic data.
use placed_trainer::synth::AcfLike;
use placed_trainer::*;
fn main() {
    let args: Vec<usize> = std::env::args().skip(1).map(|a| a.parse().unwrap()).collect();
    let (np, nn, d) = (args[0], args[1], args[2]);
    let c = 100.0;
    let mut spec = AcfLike::new(np, nn, d);
    let a = spec.generate();
    spec.sample_seed = 99;
    spec.n_pos = 0; spec.n_neg = nn / 5; spec.hard_fraction = 0.5;
    let extra = spec.generate();
    let mut a2 = a.clone(); a2.extend(&extra);
    let mut specb = AcfLike::new(np, nn, d); specb.sample_seed = 7;
    let b = specb.generate();
    for loss in [Loss::SquaredHinge, Loss::Hinge] {
        let run = |ds: &placed_trainer::synth::Dataset, warm: WarmStart, label: &str| {
            let p = ds.problem().with_bias(1.0);
            let (pp, nneg) = p.class_counts();
            let mut prm = SvmParams::new(loss, c).balanced(pp, nneg).unwrap().with_eps(1e-4);
            prm.max_iter = 1_000_000;
            let t = std::time::Instant::now();
            let m = train(&p, &prm, warm).unwrap();
            println!("{loss:?} {label}: passes {} conv {} primal {:.4} dual {:.4} acc {:.4} sv {} scale {:.4} {:.2}s", m.passes, m.converged, m.primal_objective, m.dual_objective, m.train_accuracy, m.support_vectors, m.warm_scale, t.elapsed().as_secs_f64());
            m
        };
        let ma = run(&a, WarmStart::Cold, "A cold");
        run(&a2, WarmStart::Cold, "A+neg cold");
        let mut al = ma.alpha.clone(); al.resize(a2.n, 0.0);
        run(&a2, WarmStart::Alpha(&al), "A+neg warm alpha");
        run(&a2, WarmStart::Weights { w: &ma.w, bias: ma.bias }, "A+neg warm w");
        run(&b, WarmStart::Cold, "B cold");
        run(&b, WarmStart::Weights { w: &ma.w, bias: ma.bias }, "B warm w(A)");
    }
}
