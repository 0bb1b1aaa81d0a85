//! The primal Newton solver against LIBLINEAR's squared-hinge solutions, and its warm start.

mod common;

use placed_trainer::primal::{PrimalParams, train_primal};
use placed_trainer::{Loss, Problem, SvmParams};

fn solve(case_name: &str) -> Option<()> {
    let dir = common::liblinear_golden_dir()?;
    let case = common::Case::load(&dir, case_name);
    let reference = case.reference("l2loss_dual");
    let problem = Problem::new(&case.x, case.n, case.d, &case.y).with_bias(case.bias_feature);
    let (np, nn) = problem.validate().unwrap();
    let params = SvmParams::new(Loss::SquaredHinge, case.c)
        .balanced(np, nn)
        .unwrap();
    let pp = PrimalParams {
        eps: 1e-6,
        ..PrimalParams::default()
    };
    let m = train_primal(&problem, &params, &pp, None).unwrap();
    let rel = (m.primal_objective - reference.primal_objective) / reference.primal_objective;
    println!(
        "primal {case_name}: objective {} vs LIBLINEAR {} (rel {rel:+.2e}), {} passes, accuracy {}",
        m.primal_objective, reference.primal_objective, m.passes, m.train_accuracy
    );
    assert!(m.converged, "{case_name}: did not converge");
    assert!(
        rel <= 1e-3,
        "{case_name}: objective {} vs {}",
        m.primal_objective,
        reference.primal_objective
    );
    assert!(
        m.train_accuracy >= reference.train_accuracy - 1e-12,
        "{case_name}: accuracy {} < {}",
        m.train_accuracy,
        reference.train_accuracy
    );
    // Warm start from the solution of a nearby problem (the data with 5% of the negatives left
    // out): fewer passes than cold.
    let keep: Vec<usize> = (0..case.n)
        .filter(|&i| case.y[i] > 0 || i % 20 != 0)
        .collect();
    let x2: Vec<f32> = keep
        .iter()
        .flat_map(|&i| case.x[i * case.d..(i + 1) * case.d].iter().copied())
        .collect();
    let y2: Vec<i8> = keep.iter().map(|&i| case.y[i]).collect();
    let p2 = Problem::new(&x2, keep.len(), case.d, &y2).with_bias(case.bias_feature);
    let (np2, nn2) = p2.validate().unwrap();
    let params2 = SvmParams::new(Loss::SquaredHinge, case.c)
        .balanced(np2, nn2)
        .unwrap();
    let near = train_primal(&p2, &params2, &pp, None).unwrap();
    let warm = train_primal(&problem, &params, &pp, Some((&near.w, near.bias))).unwrap();
    println!(
        "primal {case_name}: cold {} passes, warm {} passes",
        m.passes, warm.passes
    );
    assert!(
        warm.converged && warm.passes < m.passes,
        "{case_name}: warm {} vs cold {} passes",
        warm.passes,
        m.passes
    );
    assert!(((warm.primal_objective - m.primal_objective) / m.primal_objective).abs() < 1e-3);
    Some(())
}

#[test]
fn separable_matches_liblinear() {
    solve("separable");
}

#[test]
fn overlap_matches_liblinear() {
    solve("overlap");
}

#[test]
fn hinge_loss_is_refused() {
    let x = [1.0f32, 0.0, 0.0, 1.0];
    let y = [1i8, -1];
    let p = Problem::new(&x, 2, 2, &y);
    assert!(
        train_primal(
            &p,
            &SvmParams::new(Loss::Hinge, 1.0),
            &PrimalParams::default(),
            None
        )
        .is_err()
    );
    assert!(
        train_primal(
            &p,
            &SvmParams::new(Loss::SquaredHinge, 1.0),
            &PrimalParams::default(),
            Some((&[1.0], 0.0))
        )
        .is_err()
    );
}
