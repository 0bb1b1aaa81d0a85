//! Place definitions (Hawke, Bewley & Posner, IROS 2017, "What makes a place?"): the *place* of a
//! map frame is the `N` frames of the mapping lap nearest to it, by time, by the `l2` distance
//! between GIST descriptors, or by the mutual information between intensity images.
//!
//! - [`PlaceKind::Time`]: `|t_j - t_i|`.
//! - [`PlaceKind::Gist`]: [`gist_distance`] between the frames'
//!   GIST descriptors ([`crate::gist`]).
//! - [`PlaceKind::Mi`]: decreasing [`mutual_information`] between the frames' small quantised
//!   grey images ([`MiImage`]).
//!
//! A lap's descriptors are computed in parallel with [`map_frames`] or
//! [`map_frames_from_paths`]; [`nearest_frames`] then ranks the lap for one frame, and
//! [`nearest_by_gist`] localises a query descriptor against the lap.

use std::path::{Path, PathBuf};

use placed_detector::image::{ImageError, RgbImage};
use rayon::prelude::*;

use crate::gist::{Gist, GistParams, GreyImage, gist_distance};

/// How a place's frames are chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum PlaceKind {
    /// Nearest in time: `|t_j - t_i|`.
    Time,
    /// Nearest in appearance: `l2` distance between GIST descriptors.
    Gist,
    /// Most similar by mutual information of intensity images.
    Mi,
}

/// How many frames a place holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum PlaceSize {
    /// The `N` nearest frames (the whole lap if it has fewer; `N(0)` is treated as `N(1)`, a
    /// place always contains its own frame).
    N(usize),
    /// The whole lap, ranked.
    Lap,
}

impl PlaceKind {
    /// Every place definition, in the order the experiments list them.
    pub const ALL: [PlaceKind; 3] = [PlaceKind::Time, PlaceKind::Gist, PlaceKind::Mi];

    /// The definition's name on the command line and in reports: `time`, `gist` or `mi`.
    pub fn name(self) -> &'static str {
        match self {
            PlaceKind::Time => "time",
            PlaceKind::Gist => "gist",
            PlaceKind::Mi => "mi",
        }
    }
}

impl std::fmt::Display for PlaceKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for PlaceKind {
    type Err = String;

    /// Parses [`PlaceKind::name`]'s names.
    fn from_str(s: &str) -> Result<PlaceKind, String> {
        PlaceKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("unknown place definition {s:?} (time, gist, mi)"))
    }
}

impl std::fmt::Display for PlaceSize {
    /// `lap`, or the number of frames.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PlaceSize::N(n) => write!(f, "{n}"),
            PlaceSize::Lap => f.write_str("lap"),
        }
    }
}

impl std::str::FromStr for PlaceSize {
    type Err = String;

    /// Parses `lap` or a number of frames.
    fn from_str(s: &str) -> Result<PlaceSize, String> {
        match s {
            "lap" => Ok(PlaceSize::Lap),
            s => s
                .parse()
                .map(PlaceSize::N)
                .map_err(|_| format!("{s:?} is not a number or `lap`")),
        }
    }
}

/// A small grey image quantised into histogram bins, for [`mutual_information`].
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct MiImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Number of intensity bins; each value is `< bins`.
    pub bins: usize,
    /// Bin of each pixel, row after row: `floor(luma * bins / 256)`.
    pub data: Vec<u16>,
}

/// Default side of the square [`MiImage`]s are resized to.
pub const MI_SIZE: usize = 64;
/// Default number of intensity bins for mutual information.
pub const MI_BINS: usize = 32;

impl MiImage {
    /// The Rec. 601 luma of `img`, resized (antialiased, aspect ratio not kept) to
    /// `size x size` and quantised into `bins` equal bins over `[0, 256)` (absolute intensities,
    /// no per-image normalisation).
    ///
    /// # Panics
    /// If `size` or `bins` is zero, `bins > 65536`, or the image has zero size.
    pub fn new(img: &RgbImage, size: usize, bins: usize) -> MiImage {
        assert!(bins > 0 && bins <= 1 << 16, "bins must be in 1..=65536");
        let g = GreyImage::from_rgb(img).resize(size, size);
        let data = g
            .data
            .iter()
            .map(|&v| {
                ((v as f64 * bins as f64 / 256.0).floor() as isize).clamp(0, bins as isize - 1)
                    as u16
            })
            .collect();
        MiImage {
            width: size,
            height: size,
            bins,
            data,
        }
    }
}

/// Mutual information, in nats, between two quantised images of the same shape and bins:
/// `sum_ab p(a, b) ln(p(a, b) / (p(a) p(b)))` over their joint histogram (plug-in estimate, no
/// bias correction). Symmetric, `>= 0`, and `MI(a, a) = H(a)` is the largest value any image
/// can reach against `a`.
///
/// # Panics
/// If the shapes or the bin counts differ.
pub fn mutual_information_quantised(a: &MiImage, b: &MiImage) -> f64 {
    assert!(
        a.width == b.width && a.height == b.height && a.bins == b.bins,
        "MI images of different shapes or bins"
    );
    let k = a.bins;
    let mut joint = vec![0u32; k * k];
    for (&x, &y) in a.data.iter().zip(&b.data) {
        joint[x as usize * k + y as usize] += 1;
    }
    let mut pa = vec![0u32; k];
    let mut pb = vec![0u32; k];
    for x in 0..k {
        for y in 0..k {
            let c = joint[x * k + y];
            pa[x] += c;
            pb[y] += c;
        }
    }
    let n = a.data.len() as f64;
    let mut mi = 0f64;
    for x in 0..k {
        for y in 0..k {
            let c = joint[x * k + y];
            if c > 0 {
                let c = c as f64;
                mi += c / n * (c * n / (pa[x] as f64 * pb[y] as f64)).ln();
            }
        }
    }
    mi.max(0.0)
}

/// Mutual information, in nats, between the intensity images of `a` and `b`: both converted to
/// luma, resized to [`MI_SIZE`]` x `[`MI_SIZE`] and quantised into `bins` bins ([`MiImage::new`]),
/// then [`mutual_information_quantised`]. A similarity: higher is more alike.
///
/// # Panics
/// If `bins` is zero or either image has zero size.
pub fn mutual_information(a: &RgbImage, b: &RgbImage, bins: usize) -> f64 {
    mutual_information_quantised(
        &MiImage::new(a, MI_SIZE, bins),
        &MiImage::new(b, MI_SIZE, bins),
    )
}

/// One frame of a mapping lap with the descriptors places are defined by.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MapFrame {
    /// Timestamp (seconds, or any monotone unit).
    pub t: f64,
    /// GIST descriptor, needed for [`PlaceKind::Gist`].
    pub gist: Option<Vec<f32>>,
    /// Small quantised grey image, needed for [`PlaceKind::Mi`].
    pub mi_image: Option<MiImage>,
}

impl MapFrame {
    /// A frame with a timestamp only (enough for [`PlaceKind::Time`]).
    pub fn at(t: f64) -> MapFrame {
        MapFrame {
            t,
            gist: None,
            mi_image: None,
        }
    }
}

/// Which descriptors [`map_frames`] computes, and with which parameters.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DescriptorParams {
    /// GIST parameters; `None` skips GIST.
    pub gist: Option<GistParams>,
    /// Side of the [`MiImage`]; `None` skips the MI image.
    pub mi_size: Option<usize>,
    /// Intensity bins of the [`MiImage`].
    pub mi_bins: usize,
}

impl Default for DescriptorParams {
    /// Both descriptors: LEAR GIST, and `64 x 64` images with 32 bins for MI.
    fn default() -> Self {
        DescriptorParams {
            gist: Some(GistParams::default()),
            mi_size: Some(MI_SIZE),
            mi_bins: MI_BINS,
        }
    }
}

/// Errors from building or querying places.
#[derive(Debug, thiserror::Error)]
pub enum PlaceError {
    /// The frame index is outside the lap.
    #[error("frame {i} is outside the lap of {len} frames")]
    FrameOutOfRange {
        /// The index asked for.
        i: usize,
        /// Frames in the lap.
        len: usize,
    },
    /// A frame lacks the descriptor the place kind needs.
    #[error("frame {frame} has no {kind:?} descriptor")]
    MissingDescriptor {
        /// The frame.
        frame: usize,
        /// The kind asked for.
        kind: PlaceKind,
    },
    /// Timestamps and images (or paths) differ in number.
    #[error("{times} timestamps for {images} images")]
    LengthMismatch {
        /// Timestamps given.
        times: usize,
        /// Images or paths given.
        images: usize,
    },
    /// An image could not be read.
    #[error("frame {frame} ({path}): {source}")]
    Image {
        /// The frame.
        frame: usize,
        /// Its path.
        path: PathBuf,
        /// The decoding error.
        source: ImageError,
    },
}

fn describe(t: f64, img: &RgbImage, gist: Option<&Gist>, p: &DescriptorParams) -> MapFrame {
    MapFrame {
        t,
        gist: gist.map(|g| g.describe(img)),
        mi_image: p.mi_size.map(|s| MiImage::new(img, s, p.mi_bins)),
    }
}

/// Descriptors for a whole lap, frames in parallel (rayon); the result is independent of the
/// number of threads. `times[k]` is frame `k`'s timestamp.
///
/// # Panics
/// If an image has zero size, or the parameters are degenerate.
pub fn map_frames(
    times: &[f64],
    images: &[RgbImage],
    p: &DescriptorParams,
) -> Result<Vec<MapFrame>, PlaceError> {
    if times.len() != images.len() {
        return Err(PlaceError::LengthMismatch {
            times: times.len(),
            images: images.len(),
        });
    }
    let g = p.gist.as_ref().map(Gist::new);
    Ok(times
        .par_iter()
        .zip(images)
        .map(|(&t, img)| describe(t, img, g.as_ref(), p))
        .collect())
}

/// As [`map_frames`], decoding each image file (PNG or JPEG) inside the parallel loop, so at
/// most one decoded image per thread is alive at a time.
pub fn map_frames_from_paths<P: AsRef<Path> + Sync>(
    times: &[f64],
    paths: &[P],
    p: &DescriptorParams,
) -> Result<Vec<MapFrame>, PlaceError> {
    if times.len() != paths.len() {
        return Err(PlaceError::LengthMismatch {
            times: times.len(),
            images: paths.len(),
        });
    }
    let g = p.gist.as_ref().map(Gist::new);
    times
        .par_iter()
        .zip(paths)
        .enumerate()
        .map(|(frame, (&t, path))| {
            let img = RgbImage::open(path.as_ref()).map_err(|source| PlaceError::Image {
                frame,
                path: path.as_ref().to_path_buf(),
                source,
            })?;
            Ok(describe(t, &img, g.as_ref(), p))
        })
        .collect()
}

/// The indices of the frames of the lap `map` nearest to frame `i` under `kind`: frame `i`
/// first (a place always contains its own frame, even when another frame ties with it), then
/// the others by increasing distance (time, GIST) or decreasing mutual information, ties broken
/// by lower index; `n` of them, or all when `n` exceeds the lap or is [`PlaceSize::Lap`].
pub fn try_nearest_frames(
    kind: PlaceKind,
    map: &[MapFrame],
    i: usize,
    n: PlaceSize,
) -> Result<Vec<usize>, PlaceError> {
    let len = map.len();
    if i >= len {
        return Err(PlaceError::FrameOutOfRange { i, len });
    }
    let missing = |frame| PlaceError::MissingDescriptor { frame, kind };
    // Keys: smaller is nearer.
    let keys: Vec<f64> = match kind {
        PlaceKind::Time => map.iter().map(|f| (f.t - map[i].t).abs()).collect(),
        PlaceKind::Gist => {
            let q = map[i].gist.as_ref().ok_or_else(|| missing(i))?;
            map.iter()
                .enumerate()
                .map(|(j, f)| {
                    let g = f.gist.as_ref().ok_or_else(|| missing(j))?;
                    Ok(gist_distance(q, g) as f64)
                })
                .collect::<Result<_, PlaceError>>()?
        }
        PlaceKind::Mi => {
            let q = map[i].mi_image.as_ref().ok_or_else(|| missing(i))?;
            map.iter()
                .enumerate()
                .map(|(j, f)| {
                    let m = f.mi_image.as_ref().ok_or_else(|| missing(j))?;
                    Ok(-mutual_information_quantised(q, m))
                })
                .collect::<Result<_, PlaceError>>()?
        }
    };
    let mut order: Vec<usize> = (0..len).filter(|&j| j != i).collect();
    order.sort_by(|&a, &b| keys[a].total_cmp(&keys[b]).then(a.cmp(&b)));
    let count = match n {
        PlaceSize::N(k) => k.clamp(1, len),
        PlaceSize::Lap => len,
    };
    let mut out = Vec::with_capacity(count);
    out.push(i);
    out.extend(order.into_iter().take(count - 1));
    Ok(out)
}

/// [`try_nearest_frames`], panicking on its errors.
///
/// # Panics
/// If `i` is outside the lap, or a frame lacks the descriptor `kind` needs.
pub fn nearest_frames(kind: PlaceKind, map: &[MapFrame], i: usize, n: PlaceSize) -> Vec<usize> {
    try_nearest_frames(kind, map, i, n).unwrap_or_else(|e| panic!("nearest_frames: {e}"))
}

/// Appearance-based localisation: the index of the map descriptor nearest (`l2`) to `query`,
/// the lowest index on ties.
///
/// # Panics
/// If `map_gists` is empty or a descriptor's length differs from the query's.
pub fn nearest_by_gist(query: &[f32], map_gists: &[Vec<f32>]) -> usize {
    assert!(!map_gists.is_empty(), "nearest_by_gist: empty map");
    let mut best = (0usize, f32::INFINITY);
    for (j, g) in map_gists.iter().enumerate() {
        let d = gist_distance(query, g);
        if d < best.1 {
            best = (j, d);
        }
    }
    best.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_and_sizes_parse_and_print() {
        for k in PlaceKind::ALL {
            assert_eq!(k.to_string().parse::<PlaceKind>(), Ok(k));
        }
        assert_eq!("gist".parse::<PlaceKind>(), Ok(PlaceKind::Gist));
        let e = "colour".parse::<PlaceKind>().unwrap_err();
        assert!(
            e.contains("\"colour\"") && e.contains("time, gist, mi"),
            "{e}"
        );
        for n in [PlaceSize::N(1), PlaceSize::N(100), PlaceSize::Lap] {
            assert_eq!(n.to_string().parse::<PlaceSize>(), Ok(n));
        }
        assert_eq!(PlaceSize::N(10).to_string(), "10");
        assert_eq!(PlaceSize::Lap.to_string(), "lap");
        assert!(
            "ten"
                .parse::<PlaceSize>()
                .unwrap_err()
                .contains("not a number")
        );
    }
}
