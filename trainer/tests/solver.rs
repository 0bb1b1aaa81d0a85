//! Properties of the solver beyond the goldens: determinism, kernel levels, shrinking, per-class
//! costs, objectives and the bias.

use placed_trainer::synth::AcfLike;
use placed_trainer::{
    Kernels, Loss, Problem, SvmParams, WarmStart, accuracy, balanced_class_weights,
    primal_objective, train,
};

fn params(loss: Loss, n_pos: usize, n_neg: usize) -> SvmParams {
    let mut p = SvmParams::new(loss, 100.0)
        .balanced(n_pos, n_neg)
        .unwrap()
        .with_eps(1e-3);
    p.max_iter = 1_000_000;
    p
}

#[test]
fn balanced_weights_are_liblinears() {
    let (wp, wn) = balanced_class_weights(300, 2700).unwrap();
    assert!((wp - 5.0).abs() < 1e-12);
    assert!((wn - 3000.0 / 5400.0).abs() < 1e-12);
    let p = SvmParams::new(Loss::Hinge, 100.0)
        .balanced(300, 2700)
        .unwrap();
    assert!((p.c_pos() - 500.0).abs() < 1e-9);
    assert!((p.c_neg() - 55.555_555_555).abs() < 1e-6);
}

#[test]
fn same_seed_same_model_and_kernels_agree() {
    let ds = AcfLike::new(100, 500, 100).generate();
    let p = ds.problem().with_bias(1.0);
    for loss in [Loss::SquaredHinge, Loss::Hinge] {
        let prm = params(loss, 100, 500);
        let a = train(&p, &prm, WarmStart::Cold).unwrap();
        let b = train(&p, &prm, WarmStart::Cold).unwrap();
        assert_eq!(a, b, "{loss:?}: not deterministic");
        let portable = train(
            &p,
            &SvmParams {
                kernels: Kernels::Portable,
                ..prm.clone()
            },
            WarmStart::Cold,
        )
        .unwrap();
        let simd = train(
            &p,
            &SvmParams {
                kernels: Kernels::Avx2Fma,
                ..prm.clone()
            },
            WarmStart::Cold,
        )
        .unwrap();
        let rel = (portable.dual_objective - simd.dual_objective).abs() / portable.dual_objective;
        println!(
            "{loss:?}: portable {} passes, dual {}; simd {} passes, dual {}",
            portable.passes, portable.dual_objective, simd.passes, simd.dual_objective
        );
        assert!(
            rel < 1e-5,
            "{loss:?}: kernels disagree: {} vs {}",
            portable.dual_objective,
            simd.dual_objective
        );
        let other_seed = train(
            &p,
            &SvmParams {
                seed: 77,
                ..prm.clone()
            },
            WarmStart::Cold,
        )
        .unwrap();
        let rel = (other_seed.dual_objective - a.dual_objective).abs() / a.dual_objective;
        assert!(rel < 1e-5, "{loss:?}: seeds disagree on the optimum");
    }
}

#[test]
fn shrinking_does_not_change_the_optimum() {
    let ds = AcfLike::new(100, 500, 100).generate();
    let p = ds.problem().with_bias(1.0);
    for loss in [Loss::SquaredHinge, Loss::Hinge] {
        let prm = params(loss, 100, 500);
        let a = train(&p, &prm, WarmStart::Cold).unwrap();
        let b = train(
            &p,
            &SvmParams {
                shrinking: false,
                ..prm
            },
            WarmStart::Cold,
        )
        .unwrap();
        assert!(a.converged && b.converged);
        let rel = (a.dual_objective - b.dual_objective).abs() / a.dual_objective;
        assert!(
            rel < 1e-5,
            "{loss:?}: {} vs {}",
            a.dual_objective,
            b.dual_objective
        );
    }
}

#[test]
fn reported_objectives_and_accuracy_are_consistent() {
    let ds = AcfLike::new(80, 400, 64).generate();
    let p = ds.problem().with_bias(1.0);
    for loss in [Loss::SquaredHinge, Loss::Hinge] {
        let prm = params(loss, 80, 400);
        let m = train(&p, &prm, WarmStart::Cold).unwrap();
        let obj = primal_objective(&p, &prm, &m.w, m.bias).unwrap();
        assert_eq!(obj, m.primal_objective);
        assert_eq!(accuracy(&p, &m.w, m.bias).unwrap(), m.train_accuracy);
        assert!(m.dual_objective <= m.primal_objective);
        // Squared hinge: the duality gap closes to the tolerance's order.
        if loss == Loss::SquaredHinge {
            assert!(
                m.duality_gap() < 1e-4 * m.primal_objective,
                "gap {}",
                m.duality_gap()
            );
        }
        // The optimum beats nearby weights.
        let mut w = m.w.clone();
        w[3] += 0.01;
        assert!(primal_objective(&p, &prm, &w, m.bias).unwrap() > m.primal_objective);
        // alpha within the box.
        for (a, &y) in m.alpha.iter().zip(&ds.y) {
            let c = if y > 0 { prm.c_pos() } else { prm.c_neg() };
            assert!(*a >= 0.0);
            if loss == Loss::Hinge {
                assert!(f64::from(*a) <= c * (1.0 + 1e-6));
            }
        }
    }
}

#[test]
fn class_weights_move_the_boundary() {
    let ds = AcfLike {
        separation: 0.2,
        ..AcfLike::new(100, 500, 64)
    }
    .generate();
    let p = ds.problem().with_bias(1.0);
    let plain = SvmParams {
        max_iter: 100_000,
        ..SvmParams::new(Loss::SquaredHinge, 1.0)
    };
    let heavy_pos = SvmParams {
        weight_pos: 20.0,
        ..plain.clone()
    };
    let a = train(&p, &plain, WarmStart::Cold).unwrap();
    let b = train(&p, &heavy_pos, WarmStart::Cold).unwrap();
    let positives_right =
        |m: &placed_trainer::SvmModel| (0..100).filter(|&i| m.decision(p.row(i)) > 0.0).count();
    assert!(
        positives_right(&b) > positives_right(&a),
        "{} vs {}",
        positives_right(&b),
        positives_right(&a)
    );
}

#[test]
fn without_bias_feature_the_bias_is_zero() {
    let ds = AcfLike::new(50, 200, 32).generate();
    let p: Problem = ds.problem();
    let m = train(&p, &params(Loss::SquaredHinge, 50, 200), WarmStart::Cold).unwrap();
    assert_eq!(m.bias, 0.0);
    let with = train(
        &p.with_bias(1.0),
        &params(Loss::SquaredHinge, 50, 200),
        WarmStart::Cold,
    )
    .unwrap();
    assert_ne!(with.bias, 0.0);
    // A bias feature of 10 regularises the bias less: |w_b B| can grow.
    let b10 = train(
        &p.with_bias(10.0),
        &params(Loss::SquaredHinge, 50, 200),
        WarmStart::Cold,
    )
    .unwrap();
    assert!(b10.primal_objective <= with.primal_objective * (1.0 + 1e-3));
}
