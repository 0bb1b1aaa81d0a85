//! Our solver against LIBLINEAR 2.50's own solutions (`shared/golden/liblinear/`): for both
//! losses and both cases, a primal objective no worse than LIBLINEAR's by more than 1e-3
//! relative, and a training accuracy at least as good.

mod common;

use placed_trainer::{Loss, Problem, SvmParams, WarmStart, primal_objective, train};

fn solver_name(loss: Loss) -> &'static str {
    match loss {
        Loss::Hinge => "l1loss_dual",
        Loss::SquaredHinge => "l2loss_dual",
    }
}

fn check(case_name: &str, loss: Loss) {
    let test = format!("golden {case_name} {loss:?}");
    let Some(dir) = common::liblinear_golden_dir() else {
        return;
    };
    let case = common::Case::load(&dir, case_name);
    let reference = case.reference(solver_name(loss));
    let problem = Problem::new(&case.x, case.n, case.d, &case.y).with_bias(case.bias_feature);
    let (n_pos, n_neg) = problem.validate().unwrap();
    let params = SvmParams::new(loss, case.c)
        .balanced(n_pos, n_neg)
        .unwrap()
        .with_eps(reference.eps);
    assert!((params.weight_pos - case.weight_pos).abs() < 1e-12);
    assert!((params.weight_neg - case.weight_neg).abs() < 1e-12);

    // Our objective function reproduces LIBLINEAR's reported objective from its own weights
    // (rounded to f32, which moves the hinge loss of the margin support vectors slightly).
    let w_ref: Vec<f32> = reference.w.iter().map(|&v| v as f32).collect();
    let ref_obj = primal_objective(&problem, &params, &w_ref, reference.bias as f32).unwrap();
    let rel = (ref_obj - reference.primal_objective).abs() / reference.primal_objective;
    assert!(
        rel < 1e-4,
        "{test}: objective of LIBLINEAR's w: ours {ref_obj}, cases.json {}",
        reference.primal_objective
    );

    // LIBLINEAR 2.50's own budget, 300 passes: reported, not asserted (the overlap case does not
    // converge in it, for LIBLINEAR either; `-s 1` then goes on with its primal Newton solver).
    let budget = train(&problem, &params, WarmStart::Cold).unwrap();
    println!(
        "{test}: with LIBLINEAR's 300 passes: primal {:.6} (rel {:+.2e}), converged {}",
        budget.primal_objective,
        (budget.primal_objective - reference.primal_objective) / reference.primal_objective,
        budget.converged
    );
    // To the stopping rule, however many passes it takes.
    let mut params = params;
    params.max_iter = 1_000_000;

    let t = std::time::Instant::now();
    let model = train(&problem, &params, WarmStart::Cold).unwrap();
    let secs = t.elapsed().as_secs_f64();
    let rel = (model.primal_objective - reference.primal_objective) / reference.primal_objective;
    println!(
        "{test}: primal {:.6} vs LIBLINEAR {:.6} (rel {rel:+.2e}), dual {:.6}, gap {:.2e}, acc {:.4} vs {:.4}, passes {} converged {}, bias {:.4} vs {:.4}, {:.3}s",
        model.primal_objective,
        reference.primal_objective,
        model.dual_objective,
        model.duality_gap(),
        model.train_accuracy,
        reference.train_accuracy,
        model.passes,
        model.converged,
        model.bias,
        reference.bias,
        secs
    );
    assert!(
        rel <= 1e-3,
        "{test}: primal objective {} worse than LIBLINEAR's {} by {rel:.2e} relative",
        model.primal_objective,
        reference.primal_objective
    );
    // LIBLINEAR's hinge-loss solve of `overlap` stopped at its 300-pass limit (the goldens'
    // README.md), far from the optimum (its objective is 3.6x ours); the optimum's training
    // accuracy is what it is, 8 samples in 3000 below that unconverged model's. Everywhere else
    // LIBLINEAR converged and we must match or beat its accuracy.
    let liblinear_stopped_early = case_name == "overlap" && loss == Loss::Hinge;
    let slack = if liblinear_stopped_early { 0.005 } else { 0.0 };
    assert!(
        model.train_accuracy >= reference.train_accuracy - slack,
        "{test}: accuracy {} < LIBLINEAR's {}",
        model.train_accuracy,
        reference.train_accuracy
    );
    assert!(
        model.converged,
        "{test}: not converged in {} passes",
        model.passes
    );
    assert!(model.dual_objective <= model.primal_objective * (1.0 + 1e-9));
}

#[test]
fn separable_squared_hinge() {
    check("separable", Loss::SquaredHinge);
}

#[test]
fn separable_hinge() {
    check("separable", Loss::Hinge);
}

#[test]
fn overlap_squared_hinge() {
    check("overlap", Loss::SquaredHinge);
}

#[test]
fn overlap_hinge() {
    check("overlap", Loss::Hinge);
}
