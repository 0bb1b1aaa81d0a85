//! Benchmarks that report ratios against a baseline measured in the same run: the detector
//! engine ([`detect`]) and bank building ([`bank`]).

pub mod bank;
pub mod detect;
mod hog;

pub use hog::{HogMode, HogNotice};

use serde::Serialize;
use std::time::{Duration, Instant};

/// Median and minimum of repeated timings.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Stat {
    /// Median, ms.
    pub median_ms: f64,
    /// Minimum, ms.
    pub min_ms: f64,
}

/// The median and minimum of `v` (not empty).
pub(crate) fn stat(mut v: Vec<Duration>) -> Stat {
    v.sort();
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    Stat {
        median_ms: ms(v[v.len() / 2]),
        min_ms: ms(v[0]),
    }
}

/// Runs `f` once to warm up, then times it `iters` times (at least once).
pub(crate) fn time<F: FnMut()>(iters: usize, mut f: F) -> Stat {
    f();
    stat(
        (0..iters.max(1))
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed()
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_and_minimum() {
        let ms = Duration::from_millis;
        let s = stat(vec![ms(5), ms(1), ms(3), ms(9)]);
        assert_eq!(
            s,
            Stat {
                median_ms: 5.0,
                min_ms: 1.0
            }
        );
        let mut calls = 0;
        time(3, || calls += 1);
        assert_eq!(calls, 4, "one warm-up, three timed");
        time(0, || calls += 1);
        assert_eq!(calls, 6, "at least one timed");
    }
}
