//! Hard negative mining on small constructed cases: a separable place converges, an
//! inseparable one reaches the round cap and says so.

use placed_detector::chns::ChnsWorkspace;
use placed_detector::detect::crop_features;
use placed_detector::features::FeatureMap;
use placed_detector::image::RgbImage;
use placed_detector::params::{ModelGeometry, PyramidParams};
use placed_trainer::hnm::{HnmInputs, HnmParams, NegImage, Negatives, train_hnm};

/// A dark image with bright upright bars (person-like blobs) whose centres are at `bars`.
fn scene(w: usize, h: usize, bars: &[(usize, usize)], bar_h: usize, seed: u64) -> RgbImage {
    let mut s = seed | 1;
    let mut data = vec![0u8; w * h * 3];
    for (i, px) in data.iter_mut().enumerate() {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        *px = 40 + (s >> 59) as u8 + (i % 7) as u8;
    }
    for &(cx, cy) in bars {
        let (bw, bh) = (bar_h * 2 / 5, bar_h);
        for y in cy.saturating_sub(bh / 2)..(cy + bh / 2).min(h) {
            for x in cx.saturating_sub(bw / 2)..(cx + bw / 2).min(w) {
                let k = 3 * (y * w + x);
                data[k..k + 3].copy_from_slice(&[220, 200, 180]);
            }
        }
    }
    RgbImage::from_raw(w, h, data).unwrap()
}

fn positives(g: &ModelGeometry, p: &PyramidParams, n: usize) -> Vec<f32> {
    let d = g.cells_w() * g.cells_h() * 10;
    let (mut ws, mut tmp) = (ChnsWorkspace::new(), FeatureMap::new());
    let mut out = vec![0f32; n * d];
    for i in 0..n {
        // a 48x80 crop around a 50 px tall bar, jittered a little
        let img = scene(
            48,
            80,
            &[(24 + i % 3 - 1, 40 + i % 5 - 2)],
            50,
            i as u64 + 1,
        );
        crop_features(
            &img.view(),
            g,
            p,
            &mut ws,
            &mut tmp,
            &mut out[i * d..(i + 1) * d],
        )
        .unwrap();
    }
    out
}

/// The caltech geometry, the pyramid lambdas and `n` positives.
fn setup(n: usize) -> (ModelGeometry, [f32; 3], Vec<f32>) {
    let g = ModelGeometry::caltech();
    let lambdas = [0.0, 0.15, 0.15];
    let mut pp = PyramidParams::for_model(&g);
    pp.lambdas = Some(lambdas);
    let pos = positives(&g, &pp, n);
    (g, lambdas, pos)
}

fn params() -> HnmParams {
    HnmParams {
        max_rounds: 4,
        seed_windows: 5,
        per_image: 10,
        max_passes: 2000,
        min_height: 50.0,
        ..HnmParams::default()
    }
}

#[test]
fn separable_place_converges() {
    let (g, lambdas, pos) = setup(40);
    let negs: Vec<NegImage> = (0..6)
        .map(|i| NegImage {
            image: scene(160, 120, &[], 50, 100 + i),
            avoid: vec![],
        })
        .collect();
    let res = train_hnm(
        &HnmInputs::new(&pos, Negatives::Images(&negs), &g, lambdas),
        &params(),
        &|_| {},
    )
    .unwrap();
    assert!(res.converged, "rounds: {:?}", res.rounds);
    assert!(res.rounds.len() <= params().max_rounds + 1);
    assert_eq!(res.rounds[0].round, 0);
    assert_eq!(res.positives, 40);
    assert_eq!(res.rounds.last().unwrap().train_error, 0.0);
    assert_eq!(res.train_errors, [0, 0], "it separates what it trained on");
    assert_eq!(res.false_positives_left, 0, "converged the paper's way");
    // Re-mining false positives changes nothing where there are none left.
    let paper = HnmParams {
        remine_false_positives: true,
        ..params()
    };
    let again = train_hnm(
        &HnmInputs::new(&pos, Negatives::Images(&negs), &g, lambdas),
        &paper,
        &|_| {},
    )
    .unwrap();
    assert_eq!((again.w, again.bias), (res.w, res.bias));
    assert!(again.converged);
}

/// A place whose only negative images are the positives' own crops, unlabelled: windows
/// identical to positives. A miner that takes each window once runs out of new ones and stops
/// with errors left (`train_errors` says so); the paper's loop takes its false positives again
/// and keeps mining after that.
#[test]
fn remining_false_positives_keeps_mining_an_inseparable_place() {
    let (g, lambdas, pos) = setup(40);
    let negs: Vec<NegImage> = (0..3)
        .map(|i| NegImage {
            image: scene(
                48,
                80,
                &[(24 + i % 3 - 1, 40 + i % 5 - 2)],
                50,
                i as u64 + 1,
            ),
            avoid: vec![],
        })
        .collect();
    let p = HnmParams {
        max_rounds: 12,
        ..params()
    };
    let once = train_hnm(
        &HnmInputs::new(&pos, Negatives::Images(&negs), &g, lambdas),
        &p,
        &|_| {},
    )
    .unwrap();
    assert!(once.converged, "{:?}", once.rounds);
    assert!(
        once.train_errors[1] > 0,
        "stopped with false positives on its own frames: {:?}",
        once.train_errors
    );
    // Its last round found them again, all taken already: a fixed point, not the paper's
    // convergence.
    assert!(
        once.false_positives_left > 0,
        "{:?}",
        once.false_positives_left
    );
    let paper = HnmParams {
        remine_false_positives: true,
        ..p.clone()
    };
    let again = train_hnm(
        &HnmInputs::new(&pos, Negatives::Images(&negs), &g, lambdas),
        &paper,
        &|_| {},
    )
    .unwrap();
    let k = once.rounds.len();
    assert!(again.rounds.len() > k, "{:?}", again.rounds);
    assert!(
        again.rounds[k].added > 0,
        "round {k} took its false positives again"
    );
    assert!(
        again.rounds.last().unwrap().negatives > once.rounds.last().unwrap().negatives,
        "copies join the pool"
    );
}

#[test]
fn a_place_full_of_the_pattern_hits_the_round_cap() {
    let (g, lambdas, pos) = setup(40);
    // The negative images are full of the very pattern the positives show, and nothing marks
    // them as people: every round finds new windows inside the margin to take.
    let negs: Vec<NegImage> = (0..6)
        .map(|i| {
            let bars: Vec<(usize, usize)> = (0..4)
                .map(|k| (20 + 37 * k + i as usize % 3, 60 + (k * 7) % 5))
                .collect();
            NegImage {
                image: scene(170, 120, &bars, 50, 200 + i),
                avoid: vec![],
            }
        })
        .collect();
    let logged = std::sync::Mutex::new(0usize);
    let res = train_hnm(
        &HnmInputs::new(&pos, Negatives::Images(&negs), &g, lambdas),
        &params(),
        &|_| *logged.lock().unwrap() += 1,
    )
    .unwrap();
    assert!(
        !res.converged,
        "a place still yielding hard negatives must not report convergence: {:?}",
        res.rounds
    );
    assert_eq!(res.rounds.len(), params().max_rounds + 1);
    // The final model (counted by one more pass) scores none of them above 0, and separates
    // what it trained on: it reached the cap taking windows inside the margin, so the paper's
    // loop, which takes only false positives, would have stopped (`MiningEnd::Converged`).
    assert_eq!((res.false_positives_left, res.train_errors), (0, [0, 0]));
    assert_eq!(*logged.lock().unwrap(), res.rounds.len());
    assert!(res.rounds.iter().skip(1).all(|r| r.added > 0));
}

#[test]
fn bad_input_is_an_error() {
    let g = ModelGeometry::caltech();
    let d = g.cells_w() * g.cells_h() * 10;
    let negs = vec![NegImage {
        image: scene(100, 100, &[], 50, 1),
        avoid: vec![],
    }];
    assert!(
        train_hnm(
            &HnmInputs::new(&[], Negatives::Images(&negs), &g, [0.0; 3]),
            &params(),
            &|_| {}
        )
        .is_err()
    );
    assert!(
        train_hnm(
            &HnmInputs::new(&vec![0.0; d], Negatives::Images(&[]), &g, [0.0; 3]),
            &params(),
            &|_| {}
        )
        .is_err()
    );
    assert!(
        train_hnm(
            &HnmInputs::new(&vec![0.0; d + 1], Negatives::Images(&negs), &g, [0.0; 3]),
            &params(),
            &|_| {}
        )
        .is_err()
    );
}

#[test]
fn mining_is_deterministic_for_a_seed() {
    let (g, lambdas, pos) = setup(30);
    let negs: Vec<NegImage> = (0..4)
        .map(|i| NegImage {
            image: scene(170, 120, &[(40 + 30 * i as usize, 60)], 50, 300 + i),
            avoid: vec![],
        })
        .collect();
    let run = |seed| {
        train_hnm(
            &HnmInputs::new(&pos, Negatives::Images(&negs), &g, lambdas),
            &HnmParams { seed, ..params() },
            &|_| {},
        )
        .unwrap()
    };
    let (a, b, c) = (run(7), run(7), run(8));
    assert_eq!(a.w, b.w);
    assert_eq!(a.bias, b.bias);
    assert_eq!(
        a.rounds.iter().map(|r| r.added).collect::<Vec<_>>(),
        b.rounds.iter().map(|r| r.added).collect::<Vec<_>>()
    );
    assert_ne!(a.w, c.w, "a different seed draws different seed windows");
}
