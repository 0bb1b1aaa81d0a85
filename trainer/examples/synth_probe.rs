//! Scratch probe (not kept): tune the synthetic generator.
use placed_trainer::synth::AcfLike;
use placed_trainer::*;
fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let (np, nn, d): (usize, usize, usize) = (a[0].parse().unwrap(), a[1].parse().unwrap(), a[2].parse().unwrap());
    let max_iter: usize = a[3].parse().unwrap();
    for sep in a[4..].iter().map(|s| s.parse::<f32>().unwrap()) {
        let mut spec = AcfLike::new(np, nn, d); spec.separation = sep;
        let ds = spec.generate();
        let p = ds.problem().with_bias(1.0);
        for loss in [Loss::SquaredHinge, Loss::Hinge] {
            let mut prm = SvmParams::new(loss, 100.0).balanced(np, nn).unwrap().with_eps(1e-4);
            prm.max_iter = max_iter;
            let t = std::time::Instant::now();
            let m = train(&p, &prm, WarmStart::Cold).unwrap();
            println!("sep {sep} {loss:?}: passes {} conv {} primal {:.4} dual {:.4} acc {:.4} sv {} {:.2}s", m.passes, m.converged, m.primal_objective, m.dual_objective, m.train_accuracy, m.support_vectors, t.elapsed().as_secs_f64());
        }
    }
}
