//! `placed --config placed.toml [--check-config]`.

use clap::Parser;
use placed_daemon::{Config, Daemon};
use std::path::PathBuf;
use std::process::ExitCode;

/// Small blocks from a bounded per-thread pool: the hot path never reaches `malloc` after
/// warm-up.
#[global_allocator]
static ALLOC: placed_daemon::pool::PoolAlloc =
    placed_daemon::pool::PoolAlloc::new(&std::alloc::System);

/// placed: place-dependent pedestrian detection daemon.
#[derive(Parser, Debug)]
#[command(name = "placed", version, about)]
struct Args {
    /// The configuration file (see deploy/placed.toml).
    #[arg(long, default_value = "/etc/placed/placed.toml")]
    config: PathBuf,
    /// Parse and check the configuration and the bank, print a summary, and exit.
    #[arg(long)]
    check_config: bool,
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("PLACED_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    placed_client::quiet_transport_logs();
    // Install iceoryx2's SIGTERM/SIGINT handlers now (they are installed on first use): a
    // signal that arrives while the bank loads or buffers warm up is then kept and ends the
    // WaitSet loop at once, instead of killing the process mid-start with the default action.
    if iceoryx2_bb_posix::signal::SignalHandler::termination_requested() {
        return ExitCode::SUCCESS;
    }
    let args = Args::parse();
    let cfg = match Config::load(&args.config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("placed: error: {e}");
            return ExitCode::from(2);
        }
    };
    if args.check_config {
        return match placed_daemon::Engine::open(&cfg) {
            Ok(e) => {
                for w in cfg.warnings(&args.config) {
                    println!("warning: {w}");
                }
                println!(
                    "{}: ok; bank {} with {} place models; LRU of {} models; wait {:?}",
                    args.config.display(),
                    cfg.bank.path.display(),
                    e.places(),
                    e.lru_capacity(),
                    cfg.runtime.wait
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("placed: error: {e}");
                ExitCode::from(2)
            }
        };
    }
    let worker = std::thread::Builder::new()
        .name("placed-worker".into())
        .spawn(move || -> Result<String, String> {
            placed_daemon::runtime::apply(&cfg.runtime)?;
            let mut d = Daemon::new(&cfg).map_err(|e| e.to_string())?;
            tracing::info!(
                services = %format!("{}/{}", cfg.service.namespace, cfg.service.camera),
                places = d.engine().places(),
                lru = d.engine().lru_capacity(),
                wait = ?cfg.runtime.wait,
                "ready"
            );
            d.run().map_err(|e| e.to_string())?;
            Ok(format!("{:?}", d.engine().counters()))
        });
    let worker = match worker {
        Ok(w) => w,
        Err(e) => {
            eprintln!("placed: error: cannot start the worker: {e}");
            return ExitCode::from(2);
        }
    };
    match worker.join() {
        Ok(Ok(summary)) => {
            tracing::info!("stopped: {summary}");
            ExitCode::SUCCESS
        }
        Ok(Err(e)) => {
            eprintln!("placed: error: {e}");
            ExitCode::from(1)
        }
        Err(_) => {
            eprintln!("placed: error: the worker panicked");
            ExitCode::from(1)
        }
    }
}
