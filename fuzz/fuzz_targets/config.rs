//! The daemon's TOML config: any text is parsed into a config or refused with an error.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data)
        && let Ok(cfg) = placed_daemon::Config::parse(text, "fuzz")
    {
        let _ = cfg.warnings(std::path::Path::new("fuzz.toml"));
    }
});
