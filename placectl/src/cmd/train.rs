//! `placectl train generic`: the paper's generic "SVM+ACF" model by hard negative mining, or
//! (`--kind boosted`) the toolbox's boosted detector by its `acfTrain` protocol.

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use placed_detector::image::RgbImage;
use placed_detector::params::PyramidParams;
use placed_model_bank::ModelFile;
use placed_trainer::hnm::{HnmInputs, HnmParams, NegImage, Negatives, RoundLog, train_hnm};
use placed_trainer::trainset::{
    estimate_lambdas, geometry_named, images_in, inria_scale, positive_features,
};
use std::path::{Path, PathBuf};

/// Arguments of `placectl train`.
#[derive(Args, Debug)]
pub struct TrainArgs {
    #[command(subcommand)]
    what: TrainWhat,
}

#[derive(Subcommand, Debug)]
enum TrainWhat {
    /// The generic model: INRIA-style positives, hard negatives mined from people-free images.
    Generic(GenericArgs),
    /// (Re)calibrate a trained model's early-rejection cascade on positive crops.
    Cascade(CascadeArgs),
}

/// Arguments of `placectl train cascade`.
#[derive(Args, Debug)]
pub struct CascadeArgs {
    /// The trained model.
    #[arg(long)]
    model: PathBuf,
    /// Positive crops (default: `../shared/data/inria-person/train-pos-96x160`).
    #[arg(long, value_name = "DIR")]
    positives: Option<PathBuf>,
    /// Fraction of positives kept at each stage (0 removes the cascade).
    #[arg(long, default_value_t = 0.995)]
    keep: f64,
    /// Output model file (may be the input).
    #[arg(long)]
    out: PathBuf,
}

fn cascade(a: &CascadeArgs) -> Result<()> {
    let mut m =
        ModelFile::read(&a.model).with_context(|| format!("reading {}", a.model.display()))?;
    anyhow::ensure!((0.0..=1.0).contains(&a.keep), "--keep must be in [0, 1]");
    if a.keep == 0.0 {
        m.cascade.clear();
    } else {
        let pos_dir = a
            .positives
            .clone()
            .or_else(|| shared_default("inria-person/train-pos-96x160"))
            .context(
                "no --positives given and ../shared/data/inria-person/train-pos-96x160 not found",
            )?;
        let mut pp = PyramidParams::for_model(&m.geometry);
        pp.lambdas = Some(m.lambdas);
        let scale = inria_scale(&m.geometry);
        let pos = positive_features(&images_in(&pos_dir)?, &m.geometry, &pp, scale)?;
        let d = m.weights.len();
        let (cw, ch) = (m.geometry.cells_w(), m.geometry.cells_h());
        let order = placed_trainer::cascade::default_order(m.channels, ch);
        m.cascade =
            placed_trainer::cascade::calibrate(&pos, d, cw, ch, &m.weights, m.bias, &order, a.keep);
    }
    m.meta.insert("cascade_keep".into(), a.keep.to_string());
    m.write(&a.out)?;
    eprintln!("cascade {:?} -> {}", m.cascade, a.out.display());
    Ok(())
}

/// Arguments of `placectl train generic`.
#[derive(Args, Debug)]
pub struct GenericArgs {
    /// Positive crops (default: `../shared/data/inria-person/train-pos-96x160`).
    #[arg(long, value_name = "DIR")]
    positives: Option<PathBuf>,
    /// People-free images (default: `../shared/data/negatives`).
    #[arg(long, value_name = "DIR")]
    negatives: Option<PathBuf>,
    /// Output model file.
    #[arg(long)]
    out: PathBuf,
    /// Use at most this many positives, chosen from the seed (0 = all).
    #[arg(long, value_name = "N", default_value_t = 0)]
    max_positives: usize,
    /// SVM cost (class-balanced).
    #[arg(long, default_value_t = 100.0)]
    c: f64,
    /// Most mining rounds.
    #[arg(long, default_value_t = 20)]
    rounds: usize,
    /// Random seed windows per negative image.
    #[arg(long, default_value_t = 10)]
    seed_windows: usize,
    /// Hard negatives added per image per round.
    #[arg(long, default_value_t = 25)]
    per_image: usize,
    /// Cap on the negative pool.
    #[arg(long, value_name = "N", default_value_t = 30_000)]
    max_negatives: usize,
    /// Smallest person height mined for, px (default: the model's).
    #[arg(long, value_name = "PX")]
    min_height: Option<f64>,
    /// Deterministic seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Model geometry: `inria` (64x128 window) or `caltech` (32x64).
    #[arg(long, default_value = "inria")]
    geometry: String,
    /// SVM stopping tolerance (relative gradient norm).
    #[arg(long, default_value_t = 1e-3)]
    eps: f64,
    /// Most SVM passes per retraining.
    #[arg(long, default_value_t = 1000)]
    max_passes: usize,
    /// Cascade: fraction of positives kept per stage (0 = no cascade).
    #[arg(long, value_name = "F", default_value_t = 0.995)]
    cascade_keep: f64,
    /// Model kind: `linear` (an SVM by hard negative mining, the options above) or `boosted`
    /// (depth-2 trees by the toolbox's `acfTrain` protocol: stages of 32, 128, 512 and 2,048
    /// trees with hard negatives mined between them; `--seed` applies, the SVM options do not).
    #[arg(long, default_value = "linear")]
    kind: placed_detector::model::ModelKind,
}

/// Runs the command.
pub fn run(a: &TrainArgs) -> Result<()> {
    match &a.what {
        TrainWhat::Generic(g) => generic(g),
        TrainWhat::Cascade(c) => cascade(c),
    }
}

fn shared_default(rel: &str) -> Option<PathBuf> {
    let p = Path::new("../shared/data").join(rel);
    p.is_dir().then_some(p)
}

/// The positive and negative folders (the shared data's by default) and their images, the
/// positives cut to `--max-positives` (evenly spaced, offset by the seed).
fn training_images(a: &GenericArgs) -> Result<(PathBuf, PathBuf, Vec<PathBuf>, Vec<PathBuf>)> {
    let pos_dir = a
        .positives
        .clone()
        .or_else(|| shared_default("inria-person/train-pos-96x160"))
        .context(
            "no --positives given and ../shared/data/inria-person/train-pos-96x160 not found",
        )?;
    let neg_dir = a
        .negatives
        .clone()
        .or_else(|| shared_default("negatives"))
        .context("no --negatives given and ../shared/data/negatives not found")?;
    let mut pos_paths = images_in(&pos_dir)?;
    if a.max_positives > 0 && a.max_positives < pos_paths.len() {
        let n = pos_paths.len();
        let k = a.max_positives;
        pos_paths = (0..k)
            .map(|i| pos_paths[(i * n / k + a.seed as usize) % n].clone())
            .collect();
    }
    let neg_paths = images_in(&neg_dir)?;
    Ok((pos_dir, neg_dir, pos_paths, neg_paths))
}

fn generic(a: &GenericArgs) -> Result<()> {
    if a.kind == placed_detector::model::ModelKind::Boosted {
        return boosted(a);
    }
    let (pos_dir, neg_dir, pos_paths, neg_paths) = training_images(a)?;
    let g = geometry_named(&a.geometry)?;
    // Positive crops are INRIA's (a 100 px person); a smaller model sees them downscaled.
    let pos_scale = inria_scale(&g);
    eprintln!(
        "train generic: {} positives from {}, {} negative images from {}",
        pos_paths.len(),
        pos_dir.display(),
        neg_paths.len(),
        neg_dir.display()
    );
    let negs: Vec<NegImage> = neg_paths
        .iter()
        .map(|p| {
            Ok(NegImage {
                image: RgbImage::open(p)?,
                avoid: Vec::new(),
            })
        })
        .collect::<Result<_>>()?;
    let images: Vec<RgbImage> = negs.iter().map(|n| n.image.clone()).collect();
    let lambdas = estimate_lambdas(&images, &g);
    drop(images);
    eprintln!("lambdas (estimated from the negative images): {lambdas:?}");
    let mut pp = PyramidParams::for_model(&g);
    pp.lambdas = Some(lambdas);
    let pos = positive_features(&pos_paths, &g, &pp, pos_scale)?;
    let d = g.cells_w() * g.cells_h() * 10;
    let params = HnmParams {
        c: a.c,
        max_rounds: a.rounds,
        seed_windows: a.seed_windows,
        per_image: a.per_image,
        max_negatives: a.max_negatives,
        min_height: a.min_height.unwrap_or(g.object_h),
        seed: a.seed,
        eps: a.eps,
        max_passes: a.max_passes,
        ..HnmParams::default()
    };
    let bar = indicatif::ProgressBar::new(a.rounds as u64 + 1);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} {bar:30} round {pos}/{len}, elapsed {elapsed}, eta {eta} {msg}",
        )
        .unwrap(),
    );
    bar.set_prefix("hnm");
    let log = |r: &RoundLog| {
        bar.suspend(|| eprintln!(
            "round {:2}: +{:5} negatives (-{} dropped) -> {:6}, training error {:.4}, objective {:.2}, {} passes{}, {:.1}s",
            r.round,
            r.added,
            r.dropped,
            r.negatives,
            r.train_error,
            r.objective,
            r.passes,
            if r.svm_converged { "" } else { " (pass cap)" },
            r.seconds
        ));
        bar.inc(1);
    };
    let res = train_hnm(
        &HnmInputs::new(&pos, Negatives::Images(&negs), &g, lambdas),
        &params,
        &log,
    )?;
    bar.finish_and_clear();
    let meta = [
        ("kind", "generic".to_string()),
        ("geometry", a.geometry.clone()),
        (
            "positives",
            format!("{} ({})", res.positives, pos_dir.display()),
        ),
        (
            "negative_images",
            format!("{} ({})", negs.len(), neg_dir.display()),
        ),
        ("c", a.c.to_string()),
        ("seed", a.seed.to_string()),
        ("round_log", serde_json::to_string(&res.rounds)?),
    ]
    .into_iter()
    .chain(res.meta())
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let cascade = if a.cascade_keep > 0.0 {
        let order = placed_trainer::cascade::default_order(10, g.cells_h());
        placed_trainer::cascade::calibrate(
            &pos,
            d,
            g.cells_w(),
            g.cells_h(),
            &res.w,
            res.bias,
            &order,
            a.cascade_keep,
        )
    } else {
        Vec::new()
    };
    let mf = ModelFile {
        geometry: g,
        channels: 10,
        lambdas,
        weights: res.w,
        bias: res.bias,
        cascade,
        meta,
    };
    mf.write(&a.out)?;
    eprintln!(
        "{} after {} mining rounds; {} negatives; model -> {}",
        if res.converged {
            "converged"
        } else {
            "hit the round cap"
        },
        res.rounds.len() - 1,
        res.rounds.last().map_or(0, |r| r.negatives),
        a.out.display()
    );
    Ok(())
}

/// `train generic --kind boosted`: `acfTrain`'s INRIA protocol on the positive crops (the
/// INRIA folder holds each person and its mirror image, so no flips are added) and the
/// people-free images.
fn boosted(a: &GenericArgs) -> Result<()> {
    use placed_trainer::acf_train::{
        AcfTrainEvent, AcfTrainParams, acf_train, read_images, read_negatives,
    };
    anyhow::ensure!(
        a.geometry == "inria",
        "--kind boosted trains the INRIA window (64x128); --geometry {} is for linear models",
        a.geometry
    );
    let (pos_dir, neg_dir, pos_paths, neg_paths) = training_images(a)?;
    let positives = read_images(&pos_paths)?;
    let negatives = read_negatives(&neg_paths)?;
    let params = AcfTrainParams {
        seed: a.seed,
        flip: false,
        ..AcfTrainParams::inria()
    };
    eprintln!(
        "train generic --kind boosted: {} positives from {}, {} negative images from {}, stages {:?}",
        positives.len(),
        pos_dir.display(),
        negatives.len(),
        neg_dir.display(),
        params.n_weak
    );
    let mut progress = |e: AcfTrainEvent| {
        if let AcfTrainEvent::StageStarted { stage, trees } = e {
            eprintln!("stage {stage}: {trees} trees");
        }
    };
    let trained = acf_train(&positives, &negatives, &params, &mut progress)?;
    for s in &trained.stages {
        eprintln!("{s:?}");
    }
    let meta = [
        ("kind", "generic".to_string()),
        ("trainer", "acfTrain protocol (INRIA options)".to_string()),
        (
            "positives",
            format!("{} ({})", positives.len(), pos_dir.display()),
        ),
        (
            "negative_images",
            format!("{} ({})", negatives.len(), neg_dir.display()),
        ),
        ("stages", format!("{:?}", params.n_weak)),
        ("seed", a.seed.to_string()),
        ("seconds", format!("{:.1}", trained.seconds)),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let n = trained.detector.model.n_trees();
    placed_model_bank::BoostedFile {
        detector: trained.detector,
        meta,
    }
    .write(&a.out)
    .with_context(|| format!("writing {}", a.out.display()))?;
    eprintln!("{n} trees -> {}", a.out.display());
    Ok(())
}
