//! `placectl train generic`: the paper's generic "SVM+ACF" model by hard negative mining.

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use placed_detector::chns::ChnsWorkspace;
use placed_detector::detect::crop_features;
use placed_detector::features::FeatureMap;
use placed_detector::image::RgbImage;
use placed_detector::params::{ModelGeometry, PyramidParams};
use placed_model_bank::ModelFile;
use placed_trainer::hnm::{HnmParams, NegImage, RoundLog, train_hnm};
use rayon::prelude::*;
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
        let scale = m.geometry.object_h / ModelGeometry::inria().object_h;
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

pub(crate) fn images_in(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot list {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            matches!(
                p.extension()
                    .and_then(|e| e.to_str())
                    .map(str::to_ascii_lowercase)
                    .as_deref(),
                Some("png" | "jpg" | "jpeg")
            )
        })
        .collect();
    v.sort();
    if v.is_empty() {
        bail!("{}: no PNG or JPEG images", dir.display());
    }
    Ok(v)
}

/// Features of positive crops (in parallel), in file order, each first resized by `scale`.
pub fn positive_features(
    paths: &[PathBuf],
    g: &ModelGeometry,
    p: &PyramidParams,
    scale: f64,
) -> Result<Vec<f32>> {
    let d = g.cells_w() * g.cells_h() * p.chns.n_channels();
    let rows: Vec<Result<Vec<f32>>> = paths
        .par_iter()
        .map_init(
            || (ChnsWorkspace::new(), FeatureMap::new()),
            |(ws, tmp), path| {
                let mut img = RgbImage::open(path)?;
                if (scale - 1.0).abs() > 1e-9 {
                    img = resize(&img, scale)?;
                }
                let mut f = vec![0f32; d];
                crop_features(&img.view(), g, p, ws, tmp, &mut f)
                    .with_context(|| format!("positive {}", path.display()))?;
                Ok(f)
            },
        )
        .collect();
    let mut out = Vec::with_capacity(paths.len() * d);
    for r in rows {
        out.extend(r?);
    }
    Ok(out)
}

/// Resizes an image by `scale` (triangle filter), for positives of a smaller model.
fn resize(img: &RgbImage, scale: f64) -> Result<RgbImage> {
    let buf = image::RgbImage::from_raw(img.width as u32, img.height as u32, img.data.clone())
        .context("image buffer")?;
    let (w, h) = (
        ((img.width as f64) * scale).round().max(1.0) as u32,
        ((img.height as f64) * scale).round().max(1.0) as u32,
    );
    let out = image::imageops::resize(&buf, w, h, image::imageops::FilterType::Triangle);
    Ok(RgbImage::from_raw(w as usize, h as usize, out.into_raw())?)
}

/// The geometry named on the command line.
pub fn geometry_named(name: &str) -> Result<ModelGeometry> {
    match name {
        "inria" => Ok(ModelGeometry::inria()),
        "caltech" => Ok(ModelGeometry::caltech()),
        other => bail!("unknown --geometry {other:?} (inria or caltech)"),
    }
}

/// Lambdas estimated from images as `chnsPyramid` estimates them, averaged (`acfTrain` does the
/// same with `chnsScaling` before training and stores the result in the model).
pub fn estimate_lambdas(images: &[RgbImage], g: &ModelGeometry) -> [f32; 3] {
    let mut p = PyramidParams::for_model(g);
    p.lambdas = None;
    let ls: Vec<[f32; 3]> = images
        .par_iter()
        .filter_map(|img| {
            let mut pyr = placed_detector::pyramid::Pyramid::new();
            pyr.compute(&img.view(), &p).ok()?;
            Some(pyr.lambdas())
        })
        .filter(|l| l.iter().all(|v| v.is_finite()))
        .collect();
    if ls.is_empty() {
        return [0.0, 0.1105, 0.1083];
    }
    let mut m = [0f32; 3];
    for l in &ls {
        for k in 0..3 {
            m[k] += l[k] / ls.len() as f32;
        }
    }
    // The toolbox rounds to 5 decimals.
    m.map(|v| (v * 1e5).round() / 1e5)
}

fn generic(a: &GenericArgs) -> Result<()> {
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
    let g = geometry_named(&a.geometry)?;
    // Positive crops are INRIA's (a 100 px person); a smaller model sees them downscaled.
    let pos_scale = g.object_h / ModelGeometry::inria().object_h;
    let mut pos_paths = images_in(&pos_dir)?;
    if a.max_positives > 0 && a.max_positives < pos_paths.len() {
        // deterministic subset: evenly spaced, offset by the seed
        let n = pos_paths.len();
        let k = a.max_positives;
        pos_paths = (0..k)
            .map(|i| pos_paths[(i * n / k + a.seed as usize) % n].clone())
            .collect();
    }
    let neg_paths = images_in(&neg_dir)?;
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
    let res = train_hnm(&pos, d, &negs, &g, lambdas, &params, None, &log)?;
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

/// Boxes `[x, y, w, h]` to crop, per image index.
pub type NegImageList = Vec<(usize, Vec<[f64; 4]>)>;

/// Positive features cropped from annotated images with the INRIA framing: each box is scaled
/// so that its height becomes the model's object height, inside a crop 1.5x the window's width
/// and 1.25x its height (INRIA's 96x160 around 64x128), plus its mirror image. Boxes whose crop
/// leaves the image are skipped. `crops` lists `(image index, boxes [x, y, w, h])`.
pub fn positive_features_of(
    images: &[NegImage],
    crops: &[(usize, Vec<[f64; 4]>)],
    g: &ModelGeometry,
    p: &PyramidParams,
) -> Result<Vec<f32>> {
    positive_features_jittered(images, crops, g, p, 0, 0)
}

/// [`positive_features_of`], where with `jitter` > 0 each box also gives `jitter` randomly
/// shifted (up to one cell of the model in each direction) and scaled (up to 5%) copies, each
/// with its mirror image; deterministic in `seed`. `jitter = 0` is exactly
/// [`positive_features_of`].
pub fn positive_features_jittered(
    images: &[NegImage],
    crops: &[(usize, Vec<[f64; 4]>)],
    g: &ModelGeometry,
    p: &PyramidParams,
    jitter: usize,
    seed: u64,
) -> Result<Vec<f32>> {
    let d = g.cells_w() * g.cells_h() * p.chns.n_channels();
    let (cw, ch) = (
        (g.window_w * 1.5).round() as u32,
        (g.window_h * 1.25).round() as u32,
    );
    let rows: Vec<Result<Vec<f32>>> = crops
        .par_iter()
        .map_init(
            || (ChnsWorkspace::new(), FeatureMap::new()),
            |(ws, tmp), (k, boxes)| {
                let img = &images[*k].image;
                let buf = image::RgbImage::from_raw(
                    img.width as u32,
                    img.height as u32,
                    img.data.clone(),
                )
                .context("image buffer")?;
                let mut out = Vec::new();
                let mut rng = placed_trainer::rng::SplitMix64::new(
                    seed ^ (*k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
                );
                let mut unit = || rng.below(1 << 20) as f64 / (1u64 << 19) as f64 - 1.0;
                let mut variants = Vec::new();
                for b in boxes {
                    variants.push((*b, 0.0, 0.0, 1.0));
                    for _ in 0..jitter {
                        // Shift in model pixels (up to one cell), scale up to 5%.
                        let (dx, dy) = (unit() * g.shrink as f64, unit() * g.shrink as f64);
                        let sc = 1.0 + 0.05 * unit();
                        variants.push((*b, dx, dy, sc));
                    }
                }
                for (b, dx, dy, sc) in variants {
                    let s = g.object_h / b[3] * sc;
                    let (w0, h0) = (cw as f64 / s, ch as f64 / s);
                    let (x0, y0) = (
                        b[0] + b[2] / 2.0 - w0 / 2.0 + dx / s,
                        b[1] + b[3] / 2.0 - h0 / 2.0 + dy / s,
                    );
                    if x0 < 0.0
                        || y0 < 0.0
                        || x0 + w0 > img.width as f64
                        || y0 + h0 > img.height as f64
                    {
                        continue;
                    }
                    let sub = image::imageops::crop_imm(
                        &buf,
                        x0 as u32,
                        y0 as u32,
                        w0.round().max(1.0) as u32,
                        h0.round().max(1.0) as u32,
                    )
                    .to_image();
                    let small = image::imageops::resize(
                        &sub,
                        cw,
                        ch,
                        image::imageops::FilterType::Triangle,
                    );
                    for flip in [false, true] {
                        let v = if flip {
                            image::imageops::flip_horizontal(&small)
                        } else {
                            small.clone()
                        };
                        let crop = RgbImage::from_raw(cw as usize, ch as usize, v.into_raw())?;
                        let mut f = vec![0f32; d];
                        crop_features(&crop.view(), g, p, ws, tmp, &mut f)?;
                        out.extend_from_slice(&f);
                    }
                }
                Ok(out)
            },
        )
        .collect();
    let mut all = Vec::new();
    for r in rows {
        all.extend(r?);
    }
    Ok(all)
}
