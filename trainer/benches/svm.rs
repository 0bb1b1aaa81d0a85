//! Training time of the SVM solver at the size of a place model's training set: 2,400 positives
//! and 10,000 negatives of 5,120 features (64x128 windows, 16x32 cells x 10 channels), C = 100,
//! class-balanced, bias feature 1, synthetic ACF-like data ([`placed_trainer::synth`]).
//!
//! ```text
//! cargo bench -p placed-trainer --bench svm                              # ours
//! cargo bench -p placed-trainer --bench svm --features liblinear-bench  # and LIBLINEAR (C++)
//! ```
//!
//! Environment: `SVM_BENCH_EPS` (comma-separated tolerances, default `0.1,0.0001`),
//! `SVM_BENCH_MAX_ITER` (default 300, LIBLINEAR 2.50's), `SVM_BENCH_SCALE` (divides the sample
//! counts, for a quick run), `SVM_BENCH_LOSS` (`l2`, `l1` or `both`, default `both`), `SVM_BENCH_SEP` (class
//! separation of the synthetic data, default 0.08: about 1.5% of the training set misclassified).
//!
//! Each solver runs in its own child process, so that each peak RSS (`VmHWM`) is its own.

use placed_trainer::synth::{AcfLike, Dataset};
use placed_trainer::{Kernels, Loss, SvmParams, WarmStart, train};
use std::process::Command;
use std::time::Instant;

const CHILD: &str = "PLACED_SVM_BENCH_CHILD";

fn env_or(key: &str, default: &str) -> String {
    std::env::var(key).unwrap_or_else(|_| default.to_string())
}

fn proc_status_kb(field: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn mib(kb: Option<u64>) -> String {
    kb.map_or("?".into(), |k| format!("{:.0} MiB", k as f64 / 1024.0))
}

fn dataset() -> Dataset {
    let scale: usize = env_or("SVM_BENCH_SCALE", "1")
        .parse()
        .expect("SVM_BENCH_SCALE");
    let mut spec = AcfLike::new(2400 / scale, 10_000 / scale, 5120);
    spec.separation = env_or("SVM_BENCH_SEP", "0.08")
        .parse()
        .expect("SVM_BENCH_SEP");
    spec.generate()
}

fn losses() -> Vec<Loss> {
    match env_or("SVM_BENCH_LOSS", "both").as_str() {
        "l1" => vec![Loss::Hinge],
        "l2" => vec![Loss::SquaredHinge],
        _ => vec![Loss::SquaredHinge, Loss::Hinge],
    }
}

fn epss() -> Vec<f64> {
    env_or("SVM_BENCH_EPS", "0.1,0.0001")
        .split(',')
        .map(|s| s.trim().parse().expect("SVM_BENCH_EPS"))
        .collect()
}

fn params(ds: &Dataset, loss: Loss, eps: f64) -> SvmParams {
    let (n_pos, n_neg) = ds.problem().class_counts();
    let mut p = SvmParams::new(loss, 100.0)
        .balanced(n_pos, n_neg)
        .unwrap()
        .with_eps(eps);
    p.max_iter = env_or("SVM_BENCH_MAX_ITER", "300")
        .parse()
        .expect("SVM_BENCH_MAX_ITER");
    p
}

fn ours(kernels: Kernels) {
    let t = Instant::now();
    let ds = dataset();
    let generated = t.elapsed().as_secs_f64();
    let data_mib = (ds.x.len() * 4) as f64 / (1 << 20) as f64;
    println!(
        "placed-trainer ({kernels:?}): {} x {} ({} pos), data {data_mib:.0} MiB, generated in {generated:.1}s, RSS before training {}",
        ds.n,
        ds.d,
        ds.problem().class_counts().0,
        mib(proc_status_kb("VmRSS:"))
    );
    let problem = ds.problem().with_bias(1.0);
    for loss in losses() {
        for eps in epss() {
            let mut p = params(&ds, loss, eps);
            p.kernels = kernels;
            let t = Instant::now();
            let m = train(&problem, &p, WarmStart::Cold).unwrap();
            let secs = t.elapsed().as_secs_f64();
            println!(
                "  {loss:?} (-s {}) eps {eps:e}: {secs:.2}s, {} passes ({:.1} ms/pass), converged {}, primal {:.4}, dual {:.4}, acc {:.4}, SVs {}, peak RSS {}",
                loss.liblinear_solver(),
                m.passes,
                1e3 * secs / m.passes as f64,
                m.converged,
                m.primal_objective,
                m.dual_objective,
                m.train_accuracy,
                m.support_vectors,
                mib(proc_status_kb("VmHWM:"))
            );
            if loss == Loss::SquaredHinge {
                // The primal Newton solver (LIBLINEAR -s 2) on the same problem.
                let pp = placed_trainer::primal::PrimalParams {
                    eps: 1e-3,
                    ..Default::default()
                };
                let t = Instant::now();
                let m = placed_trainer::primal::train_primal(&problem, &p, &pp, None).unwrap();
                let secs = t.elapsed().as_secs_f64();
                println!(
                    "  {loss:?} primal Newton (-s 2 rule) eps 1e-3: {secs:.2}s, {} passes, converged {}, primal {:.4}, acc {:.4}, peak RSS {}",
                    m.passes,
                    m.converged,
                    m.primal_objective,
                    m.train_accuracy,
                    mib(proc_status_kb("VmHWM:"))
                );
            }
        }
    }
}

#[cfg(feature = "liblinear-bench")]
fn liblinear() {
    use liblinear::util::TrainingInput;
    use liblinear::{Builder, LibLinearModel, SolverType};
    liblinear::toggle_liblinear_stdout_output(false);
    let ds = dataset();
    let problem = ds.problem().with_bias(1.0);
    println!(
        "liblinear crate (LIBLINEAR {}, C++ -O3): same data, RSS before conversion {}",
        liblinear::liblinear_version(),
        mib(proc_status_kb("VmRSS:"))
    );
    for loss in losses() {
        for eps in epss() {
            let p = params(&ds, loss, eps);
            let t = Instant::now();
            let labels: Vec<f64> = ds.y.iter().map(|&v| f64::from(v)).collect();
            let feats: Vec<Vec<(u32, f64)>> = (0..ds.n)
                .map(|i| {
                    problem
                        .row(i)
                        .iter()
                        .enumerate()
                        .map(|(j, &v)| (j as u32 + 1, f64::from(v)))
                        .collect()
                })
                .collect();
            let input = TrainingInput::from_sparse_features(labels, feats).unwrap();
            let mut b = Builder::new();
            b.problem().input_data(input).bias(1.0);
            b.parameters()
                .solver_type(match loss {
                    Loss::Hinge => SolverType::L2R_L1LOSS_SVC_DUAL,
                    Loss::SquaredHinge => SolverType::L2R_L2LOSS_SVC_DUAL,
                })
                .stopping_criterion(eps)
                .constraints_violation_cost(p.c)
                .cost_penalty_labels(vec![1, -1])
                .cost_penalty_weights(vec![p.weight_pos, p.weight_neg]);
            let conv = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let model = b.build_model().unwrap();
            let secs = t.elapsed().as_secs_f64();
            // The weights of label +1, whichever order LIBLINEAR keeps its labels in.
            let sign = if model.labels()[0] == 1 { 1.0 } else { -1.0 };
            let w: Vec<f32> = (1..=ds.d as i32)
                .map(|j| (sign * model.feature_coefficient(j, 0)) as f32)
                .collect();
            let bias = (sign * model.label_bias(0)) as f32;
            let obj = placed_trainer::primal_objective(&problem, &p, &w, bias).unwrap();
            let acc = placed_trainer::accuracy(&problem, &w, bias).unwrap();
            println!(
                "  {loss:?} (-s {}) eps {eps:e}: {secs:.2}s training (+{conv:.1}s building its sparse f64 problem), primal {obj:.4}, acc {acc:.4}, peak RSS {}",
                loss.liblinear_solver(),
                mib(proc_status_kb("VmHWM:"))
            );
        }
    }
}

fn main() {
    match std::env::var(CHILD).as_deref() {
        Ok("ours") => return ours(Kernels::detect()),
        Ok("portable") => return ours(Kernels::Portable),
        #[cfg(feature = "liblinear-bench")]
        Ok("liblinear") => return liblinear(),
        _ => {}
    }
    if std::env::args().any(|a| a == "--list") {
        return; // `cargo test --benches` asks for a listing: nothing to list.
    }
    let exe = std::env::current_exe().expect("current_exe");
    let mut children = vec!["ours"];
    if std::env::var_os("SVM_BENCH_PORTABLE").is_some() {
        children.push("portable");
    }
    if cfg!(feature = "liblinear-bench") {
        children.push("liblinear");
    } else {
        println!("(LIBLINEAR comparison: add --features liblinear-bench)");
    }
    for child in children {
        let status = Command::new(&exe)
            .env(CHILD, child)
            .status()
            .expect("spawn bench child");
        assert!(status.success(), "bench child {child} failed: {status}");
    }
}
