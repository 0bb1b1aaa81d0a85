//! Training sets: positive features cropped from images with the INRIA framing (optionally
//! jittered), negative images with their people to avoid, the pyramid lambdas estimated from
//! images, and the model geometries by name.
//!
//! Positives are windows of the model's geometry cut from INRIA-style crops (a 96x160 crop
//! around a 64x128 window, scaled for a smaller model) or from annotated frames, with their
//! mirror images; negatives are whole images ([`NegImage`]) that hard negative mining
//! ([`crate::hnm`]) draws windows from, away from every annotated person.

use crate::hnm::NegImage;
use anyhow::{Context, Result, bail};
use placed_dataset::{Route, RouteFrame};
use placed_detector::chns::ChnsWorkspace;
use placed_detector::detect::crop_features;
use placed_detector::features::FeatureMap;
use placed_detector::image::RgbImage;
use placed_detector::params::{ModelGeometry, PyramidParams};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// Boxes `[x, y, w, h]` to crop, per image index.
pub type Crops = Vec<(usize, Vec<[f64; 4]>)>;

/// Smallest person (box height, pixels) cropped as a positive from an annotated frame.
pub const MIN_POSITIVE_HEIGHT: f64 = 60.0;

/// The PNG and JPEG images of a directory, sorted by name; an error when there is none.
pub fn images_in(dir: &Path) -> Result<Vec<PathBuf>> {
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

/// The scale INRIA's crops (a 100 px person) are resized by for a model of geometry `g`.
pub fn inria_scale(g: &ModelGeometry) -> f64 {
    g.object_h / ModelGeometry::inria().object_h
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

/// The model geometry of a name: `inria` (64x128 window) or `caltech` (32x64).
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

/// A route's frame as a negative image: every annotated box (people and ignore regions) is
/// avoided.
pub fn neg_image(route: &Route, f: &RouteFrame) -> Result<NegImage> {
    let image = RgbImage::open(&f.path)?;
    let avoid = route
        .boxes(f.frame)
        .iter()
        .map(|b| [b.x as f32, b.y as f32, b.w as f32, b.h as f32])
        .collect();
    Ok(NegImage { image, avoid })
}

/// The people to crop from frames read with [`neg_image`]: per image, its avoided boxes at
/// least [`MIN_POSITIVE_HEIGHT`] tall (images without one are left out).
pub fn crops_of(images: &[NegImage]) -> Crops {
    images
        .iter()
        .enumerate()
        .map(|(k, n)| {
            (
                k,
                n.avoid
                    .iter()
                    .filter(|b| f64::from(b[3]) >= MIN_POSITIVE_HEIGHT)
                    .map(|b| [b[0] as f64, b[1] as f64, b[2] as f64, b[3] as f64])
                    .collect::<Vec<_>>(),
            )
        })
        .filter(|(_, b)| !b.is_empty())
        .collect()
}

/// The people of a route's frames (boxes at least [`MIN_POSITIVE_HEIGHT`] tall, not ignore
/// regions), per frame index in `route.frames`.
pub fn route_crops(route: &Route) -> Crops {
    route
        .frames
        .iter()
        .enumerate()
        .map(|(k, f)| {
            (
                k,
                route
                    .boxes(f.frame)
                    .iter()
                    .filter(|b| !b.ignore && b.h >= MIN_POSITIVE_HEIGHT)
                    .map(|b| [b.x, b.y, b.w, b.h])
                    .collect::<Vec<_>>(),
            )
        })
        .filter(|(_, b)| !b.is_empty())
        .collect()
}

/// The people of every frame of the route at `dir` ([`route_crops`]), as positive features in
/// the INRIA framing with their mirror images.
pub fn route_positives(dir: &Path, g: &ModelGeometry, pp: &PyramidParams) -> Result<Vec<f32>> {
    let route = Route::open(dir, None)?;
    let images: Vec<NegImage> = route
        .frames
        .par_iter()
        .map(|f| neg_image(&route, f))
        .collect::<Result<_>>()?;
    let crops = route_crops(&route);
    anyhow::ensure!(!crops.is_empty(), "no person of 60 px or more in any frame");
    positive_features_jittered(&images, &crops, g, pp, 0, 0)
}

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
                let mut rng = crate::rng::SplitMix64::new(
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geometries_by_name() {
        assert_eq!(geometry_named("caltech").unwrap(), ModelGeometry::caltech());
        assert_eq!(geometry_named("inria").unwrap(), ModelGeometry::inria());
        assert!(geometry_named("coco").is_err());
        assert_eq!(inria_scale(&ModelGeometry::inria()), 1.0);
    }

    #[test]
    fn crops_keep_tall_people_only() {
        let image = RgbImage::from_raw(4, 4, vec![0; 48]).unwrap();
        let images = vec![
            NegImage {
                image: image.clone(),
                avoid: vec![[1.0, 2.0, 30.0, 80.0], [0.0, 0.0, 10.0, 20.0]],
            },
            NegImage {
                image,
                avoid: vec![[0.0, 0.0, 10.0, 59.0]],
            },
        ];
        assert_eq!(crops_of(&images), vec![(0, vec![[1.0, 2.0, 30.0, 80.0]])]);
    }

    #[test]
    fn jitter_adds_copies_deterministically() {
        let (w, h) = (160usize, 200usize);
        let data: Vec<u8> = (0..w * h * 3).map(|i| ((i * 37) % 251) as u8).collect();
        let images = vec![NegImage {
            image: RgbImage::from_raw(w, h, data).unwrap(),
            avoid: Vec::new(),
        }];
        let g = ModelGeometry::caltech();
        let mut p = PyramidParams::for_model(&g);
        p.lambdas = Some([0.0, 0.11, 0.11]);
        let crops = vec![(0, vec![[60.0, 40.0, 33.0, 80.0]])];
        let d = g.cells_w() * g.cells_h() * 10;
        let plain = positive_features_of(&images, &crops, &g, &p).unwrap();
        assert_eq!(plain.len(), 2 * d, "the crop and its mirror image");
        let j = positive_features_jittered(&images, &crops, &g, &p, 2, 5).unwrap();
        assert_eq!(j.len(), 6 * d);
        assert_eq!(&j[..2 * d], &plain[..]);
        assert_eq!(
            j,
            positive_features_jittered(&images, &crops, &g, &p, 2, 5).unwrap()
        );
    }
}
