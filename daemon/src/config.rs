//! The daemon's TOML configuration. Unknown keys are errors (a typo must not silently fall back
//! to a default on a robot); every value is range-checked by [`Config::validate`].
//! `deploy/placed.toml` is the documented example.

use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The whole configuration.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Where the services live.
    #[serde(default)]
    pub service: ServiceConfig,
    /// The model bank.
    pub bank: BankConfig,
    /// How frames are scored.
    #[serde(default)]
    pub detector: DetectorSection,
    /// The LRU of hot place models and prefetching.
    #[serde(default)]
    pub models: ModelsConfig,
    /// Localisation handling.
    #[serde(default)]
    pub localisation: LocalisationConfig,
    /// Threads, waiting, pinning, priority.
    #[serde(default)]
    pub runtime: RuntimeConfig,
    /// The stats service.
    #[serde(default)]
    pub stats: StatsConfig,
}

/// `[service]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServiceConfig {
    /// Root of the service names.
    pub namespace: String,
    /// The camera this daemon serves: services are `<namespace>/<camera>/{frames,...}`.
    pub camera: String,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        ServiceConfig {
            namespace: "placed".into(),
            camera: "cam0".into(),
        }
    }
}

/// `[bank]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BankConfig {
    /// The bank file (mapped read-only). Relative paths are relative to the config file.
    pub path: PathBuf,
    /// Check every block's checksum at start (otherwise each is checked when first loaded).
    #[serde(default)]
    pub verify_on_start: bool,
    /// `map` (default): map the file read-only, pages read on demand. `copy`: read it into
    /// memory at start (immune to the file being truncated in place; costs its size in RAM).
    #[serde(default)]
    pub load: BankLoad,
}

/// How the bank file is brought into memory.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum BankLoad {
    /// Read-only shared mapping.
    #[default]
    Map,
    /// A private copy in memory.
    Copy,
}

/// `[detector]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorSection {
    /// Keep windows scoring above this before NMS.
    pub threshold: f32,
    /// NMS overlap (intersection over the smaller box).
    pub nms_overlap: f32,
    /// Smallest person to find, pixels.
    pub min_height: f64,
    /// Most windows kept per frame before NMS.
    pub max_candidates: usize,
    /// Scorer instruction set: `auto`, `scalar`, `avx2`, `neon`.
    pub cpu: String,
    /// Screen windows with the 8-bit scorer and score exactly those within this margin of the
    /// threshold (absent: score every window exactly). See docs/engine.md, "Stages".
    pub quant_margin: Option<f32>,
    /// Largest frame accepted (buffers are sized for it at start); larger frames are refused.
    pub max_width: u32,
    /// Largest frame height accepted.
    pub max_height: u32,
}

impl Default for DetectorSection {
    fn default() -> Self {
        DetectorSection {
            threshold: -1.0,
            nms_overlap: 0.65,
            min_height: 50.0,
            max_candidates: 20_000,
            cpu: "auto".into(),
            quant_margin: None,
            max_width: 1280,
            max_height: 720,
        }
    }
}

/// `[models]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelsConfig {
    /// Most place models kept hot (plus the fallback, always hot).
    pub lru_models: usize,
    /// Most bytes of packed weights kept hot; the LRU holds `min(lru_models, lru_bytes / model)`.
    pub lru_bytes: u64,
    /// Places ahead of the robot (along the map's sequence) loaded before they are needed.
    pub prefetch_ahead: usize,
}

impl Default for ModelsConfig {
    fn default() -> Self {
        ModelsConfig {
            lru_models: 64,
            lru_bytes: 64 << 20,
            prefetch_ahead: 8,
        }
    }
}

/// `[localisation]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocalisationConfig {
    /// A pose farther than this (metres) from every map frame is an unknown place.
    pub max_pose_distance_m: f64,
    /// Events waiting for a frame captured at or after their time; when full, the oldest is
    /// applied at once.
    pub queue: usize,
}

impl Default for LocalisationConfig {
    fn default() -> Self {
        LocalisationConfig {
            max_pose_distance_m: 5.0,
            queue: 64,
        }
    }
}

/// How the worker waits for work.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum WaitMode {
    /// Sleep in an iceoryx2 WaitSet (epoll) on frames, localisation, the stats timer and signals.
    Event,
    /// Spin on the subscribers: lowest latency, burns the whole core (use an isolated core).
    Poll,
}

/// `[runtime]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RuntimeConfig {
    /// `event` (default) or `poll`.
    pub wait: WaitMode,
    /// Pin the worker thread to this core.
    pub worker_core: Option<usize>,
    /// Run the worker under SCHED_FIFO at this priority (1..=99); needs CAP_SYS_NICE or an
    /// rtprio limit (the systemd unit grants it).
    pub sched_fifo_priority: Option<i32>,
    /// mlockall(MCL_CURRENT | MCL_FUTURE) after start so no page of the hot path is swapped out.
    pub lock_memory: bool,
}

impl Default for RuntimeConfig {
    fn default() -> Self {
        RuntimeConfig {
            wait: WaitMode::Event,
            worker_core: None,
            sched_fifo_priority: None,
            lock_memory: false,
        }
    }
}

/// `[stats]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StatsConfig {
    /// Publish the counters this often, milliseconds.
    pub interval_ms: u64,
}

impl Default for StatsConfig {
    fn default() -> Self {
        StatsConfig { interval_ms: 1000 }
    }
}

/// A configuration that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: {err}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        err: std::io::Error,
    },
    /// Not valid TOML for this schema (unknown key, wrong type, missing field).
    #[error("{path}: {err}")]
    Parse {
        /// The file.
        path: String,
        /// The parser's message (names the key and line).
        err: String,
    },
    /// A value out of range.
    #[error("{path}: {key}: {why}")]
    Value {
        /// The file.
        path: String,
        /// The key.
        key: &'static str,
        /// What is wrong.
        why: String,
    },
}

impl Config {
    /// Settings that work but are unsafe or unwise, for `placed --check-config` to report.
    pub fn warnings(&self, config_path: &Path) -> Vec<String> {
        use std::os::unix::fs::MetadataExt;
        let mut w = Vec::new();
        if self.runtime.wait == WaitMode::Poll && self.runtime.worker_core.is_none() {
            w.push("runtime.wait = \"poll\" without runtime.worker_core: the spinning worker competes with everything on every core".into());
        }
        if self.runtime.sched_fifo_priority.is_some() && self.runtime.worker_core.is_none() {
            w.push("runtime.sched_fifo_priority without runtime.worker_core: a real-time thread may run on any core".into());
        }
        if self.runtime.sched_fifo_priority.is_some() && self.runtime.wait == WaitMode::Poll {
            w.push("SCHED_FIFO with wait = \"poll\": a spinning real-time thread is throttled by the kernel (stalls of tens of ms) and starves its core".into());
        }
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } == 0 {
            w.push("running as root: run placed as an unprivileged user (deploy/systemd/placed.service)".into());
        }
        for (what, p) in [("config", config_path), ("bank", self.bank.path.as_path())] {
            if let Ok(m) = std::fs::metadata(p)
                && m.mode() & 0o002 != 0
            {
                w.push(format!("{what} {} is writable by every user", p.display()));
            }
        }
        if self.models.prefetch_ahead == 0 {
            w.push("models.prefetch_ahead = 0: every new place is loaded on the hot path".into());
        }
        w
    }

    /// Reads, parses and validates `path`; a relative bank path becomes relative to the file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|err| ConfigError::Io {
            path: path.display().to_string(),
            err,
        })?;
        let mut c = Config::parse(&text, &path.display().to_string())?;
        if c.bank.path.is_relative()
            && let Some(dir) = path.parent()
        {
            c.bank.path = dir.join(&c.bank.path);
        }
        Ok(c)
    }

    /// Parses and validates TOML text (`origin` names it in errors).
    pub fn parse(text: &str, origin: &str) -> Result<Config, ConfigError> {
        let c: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: origin.to_string(),
            err: e.to_string(),
        })?;
        c.validate(origin)?;
        Ok(c)
    }

    /// Range checks.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let bad = |key: &'static str, why: String| {
            Err(ConfigError::Value {
                path: origin.to_string(),
                key,
                why,
            })
        };
        if let Err(e) =
            placed_client::ServiceNames::new(&self.service.namespace, &self.service.camera)
        {
            return bad("service", e.to_string());
        }
        let d = &self.detector;
        if !d.threshold.is_finite() {
            return bad("detector.threshold", "must be finite".into());
        }
        if !(d.nms_overlap > 0.0 && d.nms_overlap <= 1.0) {
            return bad("detector.nms_overlap", "must be in (0, 1]".into());
        }
        if !(d.min_height.is_finite() && d.min_height >= 8.0) {
            return bad("detector.min_height", "must be at least 8 pixels".into());
        }
        if let Some(m) = d.quant_margin
            && !(m.is_finite() && (0.0..=10.0).contains(&m))
        {
            return bad(
                "detector.quant_margin",
                "must be in 0..=10 (score units; absent for exact scoring)".into(),
            );
        }
        if d.max_candidates < 2 || d.max_candidates > 10_000_000 {
            return bad("detector.max_candidates", "must be in 2..=10000000".into());
        }
        if !matches!(d.cpu.as_str(), "auto" | "scalar" | "avx2" | "neon") {
            return bad(
                "detector.cpu",
                format!("{:?}: use auto, scalar, avx2 or neon", d.cpu),
            );
        }
        if d.max_width == 0 || d.max_height == 0 || d.max_width > 8192 || d.max_height > 8192 {
            return bad(
                "detector.max_width/max_height",
                "must be in 1..=8192".into(),
            );
        }
        let m = &self.models;
        if m.lru_models == 0 || m.lru_models > 100_000 {
            return bad("models.lru_models", "must be in 1..=100000".into());
        }
        if m.prefetch_ahead >= m.lru_models {
            return bad(
                "models.prefetch_ahead",
                format!(
                    "{} must be below models.lru_models ({}), or prefetching evicts what it loads",
                    m.prefetch_ahead, m.lru_models
                ),
            );
        }
        let l = &self.localisation;
        if !(l.max_pose_distance_m.is_finite() && l.max_pose_distance_m > 0.0) {
            return bad(
                "localisation.max_pose_distance_m",
                "must be positive".into(),
            );
        }
        if l.queue == 0 || l.queue > 4096 {
            return bad("localisation.queue", "must be in 1..=4096".into());
        }
        if let Some(p) = self.runtime.sched_fifo_priority
            && !(1..=99).contains(&p)
        {
            return bad("runtime.sched_fifo_priority", format!("{p} not in 1..=99"));
        }
        if self.stats.interval_ms == 0 {
            return bad("stats.interval_ms", "must be positive".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimal_config_takes_defaults() {
        let c = Config::parse("[bank]\npath = \"a.bank\"\n", "t").unwrap();
        assert_eq!(c.service.namespace, "placed");
        assert_eq!(c.runtime.wait, WaitMode::Event);
        assert_eq!(c.models.lru_models, 64);
    }

    #[test]
    fn the_documented_example_is_valid_and_spells_out_the_defaults() {
        let text = include_str!("../../deploy/placed.toml");
        let c = Config::parse(text, "deploy/placed.toml").unwrap();
        let d = DetectorSection::default();
        assert_eq!(c.detector.threshold, d.threshold);
        assert_eq!(c.detector.nms_overlap, d.nms_overlap);
        assert_eq!(c.detector.min_height, d.min_height);
        assert_eq!(c.detector.max_candidates, d.max_candidates);
        assert_eq!(c.models.lru_models, ModelsConfig::default().lru_models);
        assert_eq!(c.models.lru_bytes, ModelsConfig::default().lru_bytes);
        assert_eq!(
            c.models.prefetch_ahead,
            ModelsConfig::default().prefetch_ahead
        );
        assert_eq!(c.localisation.queue, LocalisationConfig::default().queue);
        assert_eq!(c.stats.interval_ms, StatsConfig::default().interval_ms);
        assert_eq!(c.runtime.wait, WaitMode::Event);
    }

    #[test]
    fn typos_and_bad_values_are_errors_naming_the_key() {
        let e = Config::parse("[bank]\npath = \"a\"\n[models]\nlru_model = 3\n", "t")
            .unwrap_err()
            .to_string();
        assert!(e.contains("lru_model"), "{e}");
        let e = Config::parse("[bank]\npath = \"a\"\n[runtime]\nwait = \"spin\"\n", "t")
            .unwrap_err()
            .to_string();
        assert!(e.contains("spin") || e.contains("wait"), "{e}");
        let e = Config::parse(
            "[bank]\npath = \"a\"\n[models]\nlru_models = 4\nprefetch_ahead = 4\n",
            "t",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("prefetch_ahead"), "{e}");
        let e = Config::parse("[bank]\npath = \"a\"\n[detector]\ncpu = \"sse\"\n", "t")
            .unwrap_err()
            .to_string();
        assert!(e.contains("detector.cpu"), "{e}");
        let e = Config::parse("[bank]\npath = \"a\"\n[detector]\nquant_margin = -1\n", "t")
            .unwrap_err()
            .to_string();
        assert!(e.contains("detector.quant_margin"), "{e}");
        let c = Config::parse(
            "[bank]\npath = \"a\"\n[detector]\nquant_margin = 1.0\n",
            "t",
        )
        .unwrap();
        assert_eq!(c.detector.quant_margin, Some(1.0));
        assert!(Config::parse("[service]\ncamera = \"a\"\n", "t").is_err()); // no [bank]
        let e = Config::parse("[bank]\npath = \"a\"\n[service]\ncamera = \"a b\"\n", "t")
            .unwrap_err()
            .to_string();
        assert!(e.contains("service"), "{e}");
    }
}
