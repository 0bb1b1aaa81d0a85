//! `placectl`: the command-line tool of `placed`. Parsing, dispatch and reporting only; the work
//! lives in the library crates.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod cmd;

/// placed: place-dependent pedestrian detection for robots on fixed routes.
#[derive(Parser, Debug)]
#[command(name = "placectl", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Detect people in images with a model; writes frame,x,y,w,h,score CSV.
    Detect(cmd::detect::DetectArgs),
    /// Evaluate detections against ground truth (Dollar's protocol): JSON on stdout.
    Eval(placed_eval::cli::EvalArgs),
    /// Inspect and verify a model bank.
    Bank(cmd::bank::BankArgs),
    /// Inspect a model file; import a detector trained with Dollar's toolbox.
    Model(cmd::model::ModelArgs),
    /// The whole pipeline on built-in synthetic data: train, detect, evaluate, serve.
    Demo(cmd::demo::DemoArgs),
    /// Route datasets: `dataset synth` (the built-in synthetic route), `dataset info`.
    Dataset(cmd::dataset::DatasetArgs),
    /// The N nearest frames of the mapping lap to given frames, by time, GIST or MI.
    Places(cmd::places::PlacesArgs),
    /// The paper's experiments: generic vs place models, Tables I and II, plots.
    Experiment(Box<cmd::experiment::ExperimentArgs>),
    /// Train models: `train generic` (hard negative mining).
    Train(cmd::train::TrainArgs),
    /// Benchmarks that print ratios against a baseline run in the same process.
    Bench(cmd::bench::BenchArgs),
    /// Camera driver and localiser: publish a recorded lap to the daemon.
    Replay(cmd::replay::ReplayArgs),
    /// A client of the daemon: print, save (CSV) or draw (PNG) the boxes it publishes.
    Watch(cmd::watch::WatchArgs),
    /// The daemon under a long load, clients restarted: memory and frames checked.
    Soak(cmd::soak::SoakArgs),
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Detect(a) => cmd::detect::run(&a),
        Command::Eval(a) => placed_eval::cli::run_and_print(&a),
        Command::Model(a) => cmd::model::run(&a),
        Command::Bank(a) => cmd::bank::run(&a),
        Command::Bench(a) => cmd::bench::run(&a),
        Command::Train(a) => cmd::train::run(&a),
        Command::Dataset(a) => cmd::dataset::run(&a),
        Command::Demo(a) => cmd::demo::run(&a),
        Command::Places(a) => cmd::places::run(&a),
        Command::Replay(a) => cmd::replay::run(&a),
        Command::Watch(a) => cmd::watch::run(&a),
        Command::Soak(a) => cmd::soak::run(&a),
        Command::Experiment(a) => cmd::experiment::run(&a),
    }
}

fn main() -> ExitCode {
    // Like other Unix tools, end quietly when the reader of our output goes away (`| head`)
    // instead of panicking in `println!`.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    placed_client::quiet_transport_logs();
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            }) {
                return ExitCode::SUCCESS;
            }
            eprintln!("placectl: error: {e:#}");
            ExitCode::from(2)
        }
    }
}
