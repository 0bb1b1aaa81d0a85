//! Latency statistics: HdrHistograms of nanoseconds, their summaries in microseconds, the
//! classic `.hgrm` percentile file, the spectrum plotted, and the daemon's stages of a result.

use hdrhistogram::Histogram;
use placed_client::{Detections, flags};
use serde::Serialize;

/// A histogram of nanoseconds from 1 ns to 60 s, 3 significant digits.
pub(crate) fn hist() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("histogram bounds")
}

/// Percentile summary in microseconds (Apex.AI performance_test's statistics, plus
/// percentiles); of an empty histogram, the count only.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct LatencyStats {
    /// Samples.
    pub count: u64,
    /// The distribution, when there are samples.
    #[serde(flatten)]
    pub summary: Option<Summary>,
}

/// The distribution of a non-empty histogram, microseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Summary {
    /// Mean.
    pub mean_us: f64,
    /// Standard deviation.
    pub stdev_us: f64,
    /// Minimum.
    pub min_us: f64,
    /// Median.
    pub p50_us: f64,
    /// 90th percentile.
    pub p90_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// 99.9th percentile.
    pub p999_us: f64,
    /// Maximum.
    pub max_us: f64,
}

impl LatencyStats {
    /// The summary of a histogram of nanoseconds.
    pub fn of(h: &Histogram<u64>) -> LatencyStats {
        if h.is_empty() {
            return LatencyStats::default();
        }
        let us = |v: u64| v as f64 / 1e3;
        LatencyStats {
            count: h.len(),
            summary: Some(Summary {
                mean_us: h.mean() / 1e3,
                stdev_us: h.stdev() / 1e3,
                min_us: us(h.min()),
                p50_us: us(h.value_at_quantile(0.5)),
                p90_us: us(h.value_at_quantile(0.9)),
                p99_us: us(h.value_at_quantile(0.99)),
                p999_us: us(h.value_at_quantile(0.999)),
                max_us: us(h.max()),
            }),
        }
    }

    /// One value of the summary, `missing` without samples (or a NaN as JSON has it: none).
    pub fn get(&self, f: fn(&Summary) -> f64, missing: f64) -> f64 {
        self.summary
            .map(|s| f(&s))
            .filter(|v| v.is_finite())
            .unwrap_or(missing)
    }
}

/// HdrHistogram's classic percentile distribution (`.hgrm`), values in microseconds.
pub fn hgrm(h: &Histogram<u64>) -> String {
    let mut s = format!(
        "{:>12} {:>14} {:>10} {:>14}\n\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    );
    for v in h.iter_quantiles(5) {
        let q = v.quantile_iterated_to();
        let inv = if q < 1.0 {
            1.0 / (1.0 - q)
        } else {
            f64::INFINITY
        };
        s.push_str(&format!(
            "{:>12.3} {:>14.12} {:>10} {:>14.2}\n",
            v.value_iterated_to() as f64 / 1e3,
            q,
            v.count_since_last_iteration(),
            inv
        ));
    }
    s.push_str(&format!(
        "#[Mean    = {:>12.3}, StdDeviation   = {:>12.3}]\n#[Max     = {:>12.3}, Total count    = {:>12}]\n",
        h.mean() / 1e3,
        h.stdev() / 1e3,
        h.max() as f64 / 1e3,
        h.len()
    ));
    s
}

/// The spectrum points `(1/(1-q), value_us)` for a plot.
pub fn spectrum(h: &Histogram<u64>) -> Vec<(f64, f64)> {
    h.iter_quantiles(5)
        .filter(|v| v.quantile_iterated_to() < 1.0)
        .map(|v| {
            (
                1.0 / (1.0 - v.quantile_iterated_to()),
                v.value_iterated_to() as f64 / 1e3,
            )
        })
        .collect()
}

/// p99 of the first and second half of a time series `(t, value)` (for the noise check); 0
/// for an empty half.
pub fn halves_p99(series: &[(f64, f64)]) -> (f64, f64) {
    let q = |v: &[(f64, f64)]| {
        let mut x: Vec<f64> = v.iter().map(|p| p.1).collect();
        x.sort_by(f64::total_cmp);
        if x.is_empty() {
            0.0
        } else {
            x[((x.len() as f64 * 0.99) as usize).min(x.len() - 1)]
        }
    };
    let m = series.len() / 2;
    (q(&series[..m]), q(&series[m..]))
}

/// The daemon's stages of each result one client received, and its overhead.
pub(crate) struct Stages {
    pub queue: Histogram<u64>,
    pub lookup_hit: Histogram<u64>,
    pub lookup_miss: Histogram<u64>,
    pub pyramid: Histogram<u64>,
    pub score: Histogram<u64>,
    pub nms: Histogram<u64>,
    pub publish: Histogram<u64>,
    pub compute: Histogram<u64>,
    pub overhead: Histogram<u64>,
    pub misses: u64,
}

impl Stages {
    pub fn new() -> Stages {
        Stages {
            queue: hist(),
            lookup_hit: hist(),
            lookup_miss: hist(),
            pyramid: hist(),
            score: hist(),
            nms: hist(),
            publish: hist(),
            compute: hist(),
            overhead: hist(),
            misses: 0,
        }
    }

    /// Records result `d`, received `e2e` ns after its frame's capture.
    pub fn record(&mut self, d: &Detections, e2e: u64) {
        let r = |h: &mut Histogram<u64>, v: u64| h.saturating_record(v.max(1));
        let compute = d.pyramid_ns as u64 + d.score_ns as u64 + d.nms_ns as u64;
        r(
            &mut self.queue,
            d.received_ns.saturating_sub(d.frame_timestamp_ns),
        );
        if d.flags & flags::MISS != 0 {
            self.misses += 1;
            r(&mut self.lookup_miss, d.lookup_ns as u64);
        } else {
            r(&mut self.lookup_hit, d.lookup_ns as u64);
        }
        r(&mut self.pyramid, d.pyramid_ns as u64);
        r(&mut self.score, d.score_ns as u64);
        r(&mut self.nms, d.nms_ns as u64);
        r(
            &mut self.publish,
            d.published_ns
                .saturating_sub(d.received_ns)
                .saturating_sub(compute + d.lookup_ns as u64),
        );
        r(&mut self.compute, compute);
        r(&mut self.overhead, e2e.saturating_sub(compute));
    }

    /// The summaries, as the report has them.
    pub fn report(&self) -> StageStats {
        StageStats {
            queue: LatencyStats::of(&self.queue),
            lookup_hit: LatencyStats::of(&self.lookup_hit),
            lookup_miss: LatencyStats::of(&self.lookup_miss),
            pyramid: LatencyStats::of(&self.pyramid),
            score: LatencyStats::of(&self.score),
            nms: LatencyStats::of(&self.nms),
            publish: LatencyStats::of(&self.publish),
            compute: LatencyStats::of(&self.compute),
            overhead: LatencyStats::of(&self.overhead),
        }
    }
}

/// The daemon's stages as the first client saw them in its results.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StageStats {
    /// Capture to taken by the daemon.
    pub queue: LatencyStats,
    /// Model lookup served by the LRU.
    pub lookup_hit: LatencyStats,
    /// Model lookup loaded on the hot path.
    pub lookup_miss: LatencyStats,
    /// Channels and pyramid.
    pub pyramid: LatencyStats,
    /// Sliding-window scoring.
    pub score: LatencyStats,
    /// Non-maximum suppression.
    pub nms: LatencyStats,
    /// The daemon's time besides lookup and compute (writing and publishing the result).
    pub publish: LatencyStats,
    /// Pyramid + scoring + NMS.
    pub compute: LatencyStats,
    /// End to end minus compute.
    pub overhead: LatencyStats,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn of(values_ns: &[u64]) -> Histogram<u64> {
        let mut h = hist();
        for &v in values_ns {
            h.record(v).unwrap();
        }
        h
    }

    #[test]
    fn summary_in_microseconds_and_count_only_when_empty() {
        let e = LatencyStats::of(&hist());
        assert_eq!(e, LatencyStats::default());
        assert_eq!(
            serde_json::to_value(e).unwrap(),
            serde_json::json!({"count": 0})
        );
        assert!(e.get(|s| s.p99_us, f64::NAN).is_nan());
        assert_eq!(e.get(|s| s.p99_us, 0.0), 0.0);

        let values: Vec<u64> = (1..=1000).map(|k| k * 1000).collect();
        let s = LatencyStats::of(&of(&values));
        assert_eq!(s.count, 1000);
        let m = s.summary.unwrap();
        assert_eq!(m.min_us, 1.0);
        assert!((m.max_us - 1000.0).abs() <= 1.0, "{m:?}");
        assert!((m.p50_us - 500.0).abs() <= 0.5, "{m:?}");
        assert!((m.p99_us - 990.0).abs() <= 1.0, "{m:?}");
        assert!((m.mean_us - 500.5).abs() <= 0.5, "{m:?}");
        let v = serde_json::to_value(s).unwrap();
        let keys: Vec<&str> = v.as_object().unwrap().keys().map(|k| k.as_str()).collect();
        assert_eq!(
            keys,
            [
                "count", "max_us", "mean_us", "min_us", "p50_us", "p90_us", "p999_us", "p99_us",
                "stdev_us"
            ]
        );
        assert_eq!(v["count"], 1000);
    }

    #[test]
    fn halves_p99_splits_the_series_in_time() {
        assert_eq!(halves_p99(&[]), (0.0, 0.0));
        assert_eq!(halves_p99(&[(0.0, 5.0)]), (0.0, 5.0));
        // First half 1..=100 us, second 101..=200: p99 is the 99th of each.
        let s: Vec<(f64, f64)> = (1..=200).map(|k| (k as f64, k as f64)).collect();
        assert_eq!(halves_p99(&s), (100.0, 200.0));
        let s: Vec<(f64, f64)> = (0..1000).map(|k| (k as f64, (k % 100) as f64)).collect();
        assert_eq!(halves_p99(&s), (99.0, 99.0));
    }

    #[test]
    fn hgrm_and_spectrum_describe_the_histogram() {
        let h = of(&[1000, 2000, 3000, 1_000_000]);
        let text = hgrm(&h);
        assert!(text.starts_with("       Value     Percentile TotalCount 1/(1-Percentile)\n\n"));
        assert!(text.contains("Total count    =            4]"), "{text}");
        let last = text.lines().rev().nth(2).unwrap();
        assert!(last.contains("1.000000000000"), "{last}");
        let sp = spectrum(&h);
        assert!(!sp.is_empty() && sp.iter().all(|p| p.0 >= 1.0 && p.0.is_finite()));
        assert!(sp.windows(2).all(|w| w[0].1 <= w[1].1));
    }

    #[test]
    fn stages_split_a_result() {
        let d = Detections {
            frame_timestamp_ns: 1_000,
            received_ns: 11_000,
            published_ns: 111_000,
            lookup_ns: 5_000,
            pyramid_ns: 40_000,
            score_ns: 30_000,
            nms_ns: 5_000,
            flags: flags::MISS,
            ..Detections::default()
        };
        let mut st = Stages::new();
        st.record(&d, 150_000);
        let r = st.report();
        // The histograms keep 3 significant digits.
        let p50 = |s: &LatencyStats, us: f64| {
            let v = s.get(|s| s.p50_us, f64::NAN);
            assert!((v - us).abs() <= us * 1e-3, "{v} us, expected {us}");
        };
        assert_eq!(st.misses, 1);
        assert_eq!((r.lookup_miss.count, r.lookup_hit.count), (1, 0));
        p50(&r.queue, 10.0);
        p50(&r.lookup_miss, 5.0);
        p50(&r.compute, 75.0);
        // Received to published is 100 us: 5 lookup, 75 compute, 20 publishing.
        p50(&r.publish, 20.0);
        p50(&r.overhead, 75.0);
    }
}
