//! Criterion benches of the detector engine.
//!
//! Run: `cargo bench -p placed-detector --bench engine` (add `-- score` to pick a group).
//!
//! Groups (one function each, listed in `criterion_group!` at the bottom; add new stages such as
//! the channel computation or the pyramid as further `bench_*` functions there):
//! - `score_map`: the standard 16 x 32 x 10 model on the padded top scale of a 640 x 480 frame
//!   (166 x 128 cells), for every CPU level this machine supports. Throughput is reported in
//!   flops (criterion's "elem/s" is flop/s), and a summary of kernel GFLOP/s against the FMA
//!   peak measured by `placed_detector::score::peak` is printed to stderr before and after the
//!   group.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use placed_detector::cpu::CpuLevel;
use placed_detector::features::FeatureMap;
use placed_detector::score::peak::measure_fma_peak;
use placed_detector::score::{PackedModel, output_size, score_map, scorer_flops};

/// The standard model: a 64 x 128 pixel window at shrink 4, ten ACF channels.
const CELLS_W: usize = 16;
const CELLS_H: usize = 32;
const CHANNELS: usize = 10;

/// Map sizes (width, height) in cells: the padded 640 x 480 top scale (166 wide, 128 high) first,
/// then the ends of the range the scorer is tuned for (160 x 120 and 400 x 300 cells).
const MAP_SIZES: [(usize, usize); 3] = [(166, 128), (160, 120), (400, 300)];

/// Deterministic pseudo-random values in `[lo, hi)` (xorshift).
fn fill(values: &mut [f32], mut seed: u32, lo: f32, hi: f32) {
    for v in values {
        seed ^= seed << 13;
        seed ^= seed >> 17;
        seed ^= seed << 5;
        *v = lo + (hi - lo) * (seed >> 8) as f32 / (1u32 << 24) as f32;
    }
}

fn standard_model() -> PackedModel {
    let mut w = vec![0.0f32; CELLS_W * CELLS_H * CHANNELS];
    fill(&mut w, 0x1234_5678, -0.05, 0.05);
    PackedModel::pack(CELLS_W, CELLS_H, CHANNELS, &w, -0.5).expect("valid model")
}

fn feature_map(width: usize, height: usize) -> FeatureMap {
    let mut map = FeatureMap::zeros(width, height, CHANNELS);
    fill(map.as_mut_slice(), 0x9E37_79B9, 0.0, 1.0);
    map
}

/// Times single `score_map` calls for at least 0.3 s and returns (best, median) flop/s. The best
/// call is the kernel's undisturbed speed on a machine shared with other work.
fn measure_gflops(
    level: CpuLevel,
    map: &FeatureMap,
    model: &PackedModel,
    out: &mut [f32],
) -> (f64, f64) {
    let view = map.view();
    let (ow, oh) = output_size(&view, model).expect("map larger than the window");
    let flops = scorer_flops(ow, oh, model);
    score_map(level, &view, model, out).expect("valid job");
    let mut times = Vec::new();
    let start = Instant::now();
    while times.len() < 5 || start.elapsed() < Duration::from_millis(300) {
        let t = Instant::now();
        score_map(level, black_box(&view), model, out).expect("valid job");
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    (
        flops / times[0] * 1e-9,
        flops / times[times.len() / 2] * 1e-9,
    )
}

/// Prints kernel GFLOP/s for every supported level and map size against the FMA peak.
fn report_vs_peak(when: &str, model: &PackedModel) {
    eprintln!("score_map vs FMA peak ({when}; 16x32x10 model, one core; best and median call):");
    for level in CpuLevel::supported() {
        let peak = measure_fma_peak(level, 0.5);
        eprintln!(
            "  {level:>8} FMA peak {:7.2} GFLOP/s ({} lanes x {} accumulators, best of {} batches)",
            peak.gflops(),
            peak.lanes,
            peak.accumulators,
            peak.batches
        );
        for &(w, h) in &MAP_SIZES {
            let map = feature_map(w, h);
            let (ow, oh) = output_size(&map.view(), model).expect("map larger than the window");
            let mut out = vec![0.0f32; ow * oh];
            let (best, median) = measure_gflops(level, &map, model, &mut out);
            eprintln!(
                "  {level:>8} {w:>3}x{h:<3} cells ({ow}x{oh} windows): kernel {best:7.2} GFLOP/s \
                 ({:5.1}% of peak), median {median:7.2} GFLOP/s ({:5.1}%)",
                100.0 * best / peak.gflops(),
                100.0 * median / peak.gflops()
            );
        }
    }
}

fn bench_score(c: &mut Criterion) {
    let model = standard_model();
    report_vs_peak("before", &model);
    let (w, h) = MAP_SIZES[0];
    let map = feature_map(w, h);
    let view = map.view();
    let (ow, oh) = output_size(&view, &model).expect("map larger than the window");
    let mut out = vec![0.0f32; ow * oh];
    let mut group = c.benchmark_group("score_map");
    group.throughput(Throughput::Elements(scorer_flops(ow, oh, &model) as u64));
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(4));
    for level in CpuLevel::supported() {
        group.bench_with_input(
            BenchmarkId::new(level.to_string(), format!("{w}x{h}")),
            &level,
            |b, &level| {
                b.iter(|| score_map(level, black_box(&view), &model, &mut out).expect("valid job"))
            },
        );
    }
    group.finish();
    report_vs_peak("after", &model);
}

criterion_group!(benches, bench_score);
criterion_main!(benches);
