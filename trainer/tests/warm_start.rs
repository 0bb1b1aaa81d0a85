//! Warm starts reach the cold solve's optimum in fewer passes: from the previous round's dual
//! variables after new hard negatives are added (hard negative mining), and from the weights of
//! a nearby problem (a neighbouring place's model).

use placed_trainer::synth::{AcfLike, Dataset};
use placed_trainer::{Loss, SvmModel, SvmParams, WarmStart, train};

const C: f64 = 100.0;
const EPS: f64 = 1e-3;

fn base() -> AcfLike {
    let mut spec = AcfLike::new(200, 1200, 160);
    spec.separation = 0.3;
    spec
}

fn solve(ds: &Dataset, loss: Loss, warm: WarmStart, label: &str) -> SvmModel {
    let p = ds.problem().with_bias(1.0);
    let (n_pos, n_neg) = p.class_counts();
    let mut params = SvmParams::new(loss, C)
        .balanced(n_pos, n_neg)
        .unwrap()
        .with_eps(EPS);
    params.max_iter = 1_000_000;
    let m = train(&p, &params, warm).unwrap();
    println!(
        "{loss:?} {label}: passes {} converged {} primal {:.4} dual {:.4} acc {:.4} scale {:.4?}",
        m.passes, m.converged, m.primal_objective, m.dual_objective, m.train_accuracy, m.warm_scale
    );
    assert!(m.converged, "{loss:?} {label}: not converged");
    m
}

fn same_optimum(a: &SvmModel, b: &SvmModel, what: &str) {
    let rel = (a.dual_objective - b.dual_objective).abs() / a.dual_objective;
    assert!(
        rel < 1e-5,
        "{what}: dual objectives {} vs {}",
        a.dual_objective,
        b.dual_objective
    );
    let rel = (a.primal_objective - b.primal_objective).abs() / a.primal_objective;
    assert!(
        rel < 1e-3,
        "{what}: primal objectives {} vs {}",
        a.primal_objective,
        b.primal_objective
    );
}

/// Round 1 on the base set, then 10% more negatives, all hard.
fn hnm_sets() -> (Dataset, Dataset) {
    let spec = base();
    let first = spec.generate();
    let mut mined = spec.clone();
    mined.sample_seed = 99;
    mined.n_pos = 0;
    mined.n_neg = spec.n_neg / 10;
    mined.hard_fraction = 1.0;
    let mut second = first.clone();
    second.extend(&mined.generate());
    (first, second)
}

fn hnm(loss: Loss) {
    let (first, second) = hnm_sets();
    let round1 = solve(&first, loss, WarmStart::Cold, "round 1");
    let cold = solve(&second, loss, WarmStart::Cold, "round 2 cold");
    let mut alpha = round1.alpha.clone();
    alpha.resize(second.n, 0.0);
    let warm = solve(
        &second,
        loss,
        WarmStart::Alpha(&alpha),
        "round 2 warm (alpha)",
    );
    same_optimum(&cold, &warm, "hnm");
    assert!(
        warm.passes < cold.passes,
        "{loss:?}: warm {} passes, cold {}",
        warm.passes,
        cold.passes
    );
}

#[test]
fn hard_negative_round_squared_hinge() {
    hnm(Loss::SquaredHinge);
}

#[test]
fn hard_negative_round_hinge() {
    hnm(Loss::Hinge);
}

/// A neighbouring place: the same windows seen from a slightly different pose, every feature
/// jittered by up to 0.3% (its optimal weights lie about 1% from place A's).
fn nearby_sets() -> (Dataset, Dataset) {
    let a = base().generate();
    let mut b = a.clone();
    let mut r = placed_trainer::rng::SplitMix64::new(5);
    for v in b.x.iter_mut() {
        *v *= 0.997 + 0.006 * r.next_f32();
    }
    (a, b)
}

fn nearby(loss: Loss) -> (SvmModel, SvmModel, SvmModel) {
    let (a, b) = nearby_sets();
    let ma = solve(&a, loss, WarmStart::Cold, "place A");
    let cold = solve(&b, loss, WarmStart::Cold, "place B cold");
    let from_w = solve(
        &b,
        loss,
        WarmStart::Weights {
            w: &ma.w,
            bias: ma.bias,
        },
        "place B warm (w of A)",
    );
    let from_alpha = solve(
        &b,
        loss,
        WarmStart::Alpha(&ma.alpha),
        "place B warm (alpha of A)",
    );
    same_optimum(&cold, &from_w, "nearby, from w");
    same_optimum(&cold, &from_alpha, "nearby, from alpha");
    (cold, from_w, from_alpha)
}

#[test]
fn nearby_place_squared_hinge() {
    let (cold, from_w, from_alpha) = nearby(Loss::SquaredHinge);
    assert!(
        from_w.passes < cold.passes,
        "from w: {} passes, cold {}",
        from_w.passes,
        cold.passes
    );
    assert!(
        from_alpha.passes < cold.passes,
        "from alpha: {} passes, cold {}",
        from_alpha.passes,
        cold.passes
    );
}

#[test]
fn nearby_place_hinge() {
    let (cold, from_w, from_alpha) = nearby(Loss::Hinge);
    assert!(
        from_alpha.passes < cold.passes,
        "from alpha: {} passes, cold {}",
        from_alpha.passes,
        cold.passes
    );
    // Hinge loss: the KKT conditions leave the free support vectors' duals undetermined, and
    // with C = 100 the weights-to-dual map amplifies any error in them (see the svm module doc),
    // so the derived start is scaled towards 0 and behaves like a cold one. Reported, not
    // asserted.
    println!(
        "hinge from weights: {} passes, cold {}",
        from_w.passes, cold.passes
    );
}

/// From the weights of the very same problem's optimum, the squared-hinge start reproduces the
/// solution: a handful of passes.
#[test]
fn restart_from_own_optimum() {
    let a = base().generate();
    let cold = solve(&a, Loss::SquaredHinge, WarmStart::Cold, "cold");
    let again = solve(
        &a,
        Loss::SquaredHinge,
        WarmStart::Weights {
            w: &cold.w,
            bias: cold.bias,
        },
        "from own w",
    );
    same_optimum(&cold, &again, "restart");
    assert!(
        again.passes * 5 < cold.passes,
        "warm {} passes, cold {}",
        again.passes,
        cold.passes
    );
    let again = solve(
        &a,
        Loss::SquaredHinge,
        WarmStart::Alpha(&cold.alpha),
        "from own alpha",
    );
    assert!(
        again.passes * 5 < cold.passes,
        "warm {} passes, cold {}",
        again.passes,
        cold.passes
    );
}
