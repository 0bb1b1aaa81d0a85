//! Scratch probe (not kept): warm start on the golden case.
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
    for loss in [Loss::SquaredHinge, Loss::Hinge] {
        let mut prm = SvmParams::new(loss, 100.0).balanced(np, nn).unwrap().with_eps(1e-4);
        prm.max_iter = 1_000_000;
        let show = |m: &SvmModel, l: &str| println!("{loss:?} {l}: primal {:.4} dual {:.4} passes {} conv {} acc {:.4} sv {} scale {:.4?}", m.primal_objective, m.dual_objective, m.passes, m.converged, m.train_accuracy, m.support_vectors, m.warm_scale);
        let m = train(&p, &prm, WarmStart::Cold).unwrap();
        show(&m, "cold");
        let m2 = train(&p, &prm, WarmStart::Alpha(&m.alpha)).unwrap();
        show(&m2, "warm alpha same");
        let m3 = train(&p, &prm, WarmStart::Weights { w: &m.w, bias: m.bias }).unwrap();
        show(&m3, "warm w same");
        // half the negatives, then the whole
        let half = np + nn / 2;
        let ph = Problem::new(&x[..half * d], half, d, &y[..half]).with_bias(1.0);
        let mh = train(&ph, &prm, WarmStart::Cold).unwrap();
        show(&mh, "half cold");
        let mut al = mh.alpha.clone(); al.resize(n, 0.0);
        let m4 = train(&p, &prm, WarmStart::Alpha(&al)).unwrap();
        show(&m4, "full warm alpha(half)");
        let m5 = train(&p, &prm, WarmStart::Weights { w: &mh.w, bias: mh.bias }).unwrap();
        show(&m5, "full warm w(half)");
    }
}
