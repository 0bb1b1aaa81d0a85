//! Scratch probe (not kept): convergence on the golden overlap case.
use placed_trainer::*;
use std::path::Path;
fn main() {
    let dir = Path::new("/work/shared/golden/liblinear");
    let name = std::env::args().nth(1).unwrap_or("overlap".into());
    let x: Vec<f32> = std::fs::read(dir.join(format!("{name}_X.f32"))).unwrap().chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect();
    let y: Vec<i8> = std::fs::read(dir.join(format!("{name}_y.i8"))).unwrap().into_iter().map(|v| v as i8).collect();
    let n = y.len(); let d = x.len() / n;
    let p = Problem::new(&x, n, d, &y).with_bias(1.0);
    let (np, nn) = p.class_counts();
    for loss in [Loss::Hinge, Loss::SquaredHinge] {
        for &(mi, shrink) in &[(1_000_000usize, true), (1_000_000, false)] {
            let mut prm = SvmParams::new(loss, 100.0).balanced(np, nn).unwrap().with_eps(1e-4);
            prm.max_iter = mi; prm.shrinking = shrink;
            let t = std::time::Instant::now();
            let m = train(&p, &prm, WarmStart::Cold).unwrap();
            println!("{loss:?} max_iter {mi} shrink {shrink}: primal {:.4} dual {:.4} passes {} conv {} acc {:.4} sv {} {:.2}s", m.primal_objective, m.dual_objective, m.passes, m.converged, m.train_accuracy, m.support_vectors, t.elapsed().as_secs_f64());
        }
    }
}
