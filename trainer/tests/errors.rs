//! Bad input is refused with a clear error, never a panic.

use placed_trainer::svm::SvmError;
use placed_trainer::{
    Loss, Problem, SvmParams, WarmStart, balanced_class_weights, primal_objective, train,
};

fn data() -> (Vec<f32>, Vec<i8>) {
    let x = vec![1.0, 0.0, 0.9, 0.1, 0.0, 1.0, 0.1, 0.8];
    let y = vec![1, 1, -1, -1];
    (x, y)
}

fn params() -> SvmParams {
    SvmParams::new(Loss::Hinge, 1.0)
}

fn err(p: &Problem, prm: &SvmParams, warm: WarmStart) -> SvmError {
    let e = train(p, prm, warm).expect_err("should be refused");
    let msg = e.to_string();
    assert!(!msg.is_empty());
    println!("{msg}");
    e
}

#[test]
fn good_input_trains() {
    let (x, y) = data();
    let p = Problem::new(&x, 4, 2, &y).with_bias(1.0);
    let m = train(&p, &params(), WarmStart::Cold).unwrap();
    assert_eq!(m.train_accuracy, 1.0);
    assert_eq!(m.w.len(), 2);
    assert_eq!(m.alpha.len(), 4);
    assert!(m.converged);
    for (i, &label) in y.iter().enumerate() {
        assert_eq!(m.decision(p.row(i)) > 0.0, label > 0);
    }
}

#[test]
fn shape_mismatches() {
    let (x, y) = data();
    let e = err(&Problem::new(&x[..7], 4, 2, &y), &params(), WarmStart::Cold);
    assert_eq!(
        e,
        SvmError::XShape {
            n: 4,
            d: 2,
            expected: 8,
            got: 7
        }
    );
    assert!(e.to_string().contains("needs 8"));
    let e = err(&Problem::new(&x, 4, 2, &y[..3]), &params(), WarmStart::Cold);
    assert_eq!(e, SvmError::YShape { n: 4, got: 3 });
    let e = err(
        &Problem::new(&x, usize::MAX, 2, &y),
        &params(),
        WarmStart::Cold,
    );
    assert!(matches!(e, SvmError::SizeOverflow { .. }));
    let p = Problem::new(&x, 4, 2, &y);
    let e = err(&p, &params(), WarmStart::Alpha(&[0.0; 3]));
    assert_eq!(
        e,
        SvmError::Length {
            what: "warm-start alpha",
            expected: 4,
            got: 3
        }
    );
    let e = err(
        &p,
        &params(),
        WarmStart::Weights {
            w: &[0.0; 3],
            bias: 0.0,
        },
    );
    assert_eq!(
        e,
        SvmError::Length {
            what: "weights",
            expected: 2,
            got: 3
        }
    );
    let e = primal_objective(&p, &params(), &[0.0], 0.0).unwrap_err();
    assert_eq!(
        e,
        SvmError::Length {
            what: "weights",
            expected: 2,
            got: 1
        }
    );
}

#[test]
fn bad_labels_and_missing_classes() {
    let (x, _) = data();
    let e = err(
        &Problem::new(&x, 4, 2, &[1, 0, -1, -1]),
        &params(),
        WarmStart::Cold,
    );
    assert_eq!(e, SvmError::InvalidLabel { index: 1, value: 0 });
    assert!(e.to_string().contains("+1 or -1"));
    let e = err(
        &Problem::new(&x, 4, 2, &[1, 1, 1, 1]),
        &params(),
        WarmStart::Cold,
    );
    assert_eq!(e, SvmError::MissingClass { label: -1, n: 4 });
    assert!(e.to_string().contains("label -1"));
    let e = err(
        &Problem::new(&x, 4, 2, &[-1, -1, -1, -1]),
        &params(),
        WarmStart::Cold,
    );
    assert_eq!(e, SvmError::MissingClass { label: 1, n: 4 });
    let e = err(&Problem::new(&[], 0, 2, &[]), &params(), WarmStart::Cold);
    assert_eq!(e, SvmError::MissingClass { label: 1, n: 0 });
    assert!(balanced_class_weights(0, 3).is_err());
    assert!(params().balanced(3, 0).is_err());
}

#[test]
fn non_finite_features() {
    let (mut x, y) = data();
    x[5] = f32::NAN;
    let e = err(&Problem::new(&x, 4, 2, &y), &params(), WarmStart::Cold);
    assert!(
        matches!(e, SvmError::NonFiniteFeature { row: 2, col: 1, .. }),
        "{e:?}"
    );
    x[5] = f32::INFINITY;
    let e = err(&Problem::new(&x, 4, 2, &y), &params(), WarmStart::Cold);
    assert!(
        matches!(e, SvmError::NonFiniteFeature { row: 2, col: 1, .. }),
        "{e:?}"
    );
    assert!(Problem::new(&x, 4, 2, &y).validate().is_err());
    assert!(primal_objective(&Problem::new(&x, 4, 2, &y), &params(), &[1.0, 1.0], 0.0).is_err());
    x[5] = 1e30;
    let e = err(&Problem::new(&x, 4, 2, &y), &params(), WarmStart::Cold);
    assert_eq!(e, SvmError::FeatureOverflow { row: 2 });
}

#[test]
fn bad_parameters() {
    let (x, y) = data();
    let p = Problem::new(&x, 4, 2, &y);
    for c in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let e = err(&p, &SvmParams { c, ..params() }, WarmStart::Cold);
        assert!(matches!(e, SvmError::InvalidC(_)), "{e:?}");
        assert!(e.to_string().contains("C ="));
    }
    let e = err(
        &p,
        &SvmParams {
            weight_pos: 0.0,
            ..params()
        },
        WarmStart::Cold,
    );
    assert!(matches!(e, SvmError::InvalidClassWeight { label: 1, .. }));
    let e = err(
        &p,
        &SvmParams {
            weight_neg: f64::NAN,
            ..params()
        },
        WarmStart::Cold,
    );
    assert!(matches!(e, SvmError::InvalidClassWeight { label: -1, .. }));
    let e = err(
        &p,
        &SvmParams {
            c: 1e300,
            weight_pos: 1e300,
            ..params()
        },
        WarmStart::Cold,
    );
    assert!(matches!(e, SvmError::InvalidClassC { label: 1, .. }));
    let e = err(
        &p,
        &SvmParams {
            eps: 0.0,
            ..params()
        },
        WarmStart::Cold,
    );
    assert!(matches!(e, SvmError::InvalidEps(_)));
    let e = err(
        &p,
        &SvmParams {
            max_iter: 0,
            ..params()
        },
        WarmStart::Cold,
    );
    assert_eq!(e, SvmError::InvalidMaxIter);
    for b in [0.0, -1.0, f32::NAN] {
        let e = err(&p.with_bias(b), &params(), WarmStart::Cold);
        assert!(matches!(e, SvmError::InvalidBias(_)), "{e:?}");
    }
}

#[test]
fn bad_warm_starts() {
    let (x, y) = data();
    let p = Problem::new(&x, 4, 2, &y).with_bias(1.0);
    let e = err(&p, &params(), WarmStart::Alpha(&[0.0, f32::NAN, 0.0, 0.0]));
    assert!(matches!(
        e,
        SvmError::NonFinite {
            what: "warm-start alpha",
            index: 1,
            ..
        }
    ));
    let e = err(
        &p,
        &params(),
        WarmStart::Weights {
            w: &[f32::INFINITY, 0.0],
            bias: 0.0,
        },
    );
    assert!(matches!(
        e,
        SvmError::NonFinite {
            what: "weights",
            index: 0,
            ..
        }
    ));
    let e = err(
        &p,
        &params(),
        WarmStart::Weights {
            w: &[0.0, 0.0],
            bias: f32::NAN,
        },
    );
    assert!(matches!(e, SvmError::NonFinite { what: "bias", .. }));
    // Out-of-box values are clipped, not refused.
    let m = train(&p, &params(), WarmStart::Alpha(&[-5.0, 1e9, 0.5, 0.0])).unwrap();
    assert!(m.converged);
    assert!(m.alpha.iter().all(|&a| (0.0..=1.0).contains(&a)));
}
