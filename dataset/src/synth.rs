//! A deterministic synthetic route: two laps of a closed loop whose background changes from
//! place to place, with pedestrians at known boxes.
//!
//! # Design
//!
//! * **Route**: a stadium-shaped loop (two straights, two half circles) of length
//!   `frames_per_lap x spacing_m`, driven counter-clockwise. Lap 1 samples it every `spacing_m`
//!   on the centre line; lap 2 is shifted `lap2_longitudinal_m` along it and `lap2_lateral_m`
//!   (varying by +-30 % along the loop) sideways, with small yaw jitter, so a lap-2 frame's
//!   nearest lap-1 pose is about 0.4 m away (as in Hawke et al. 2017).
//! * **World (2.5-D)**: every structure is a vertical extrusion of a 2-D shape on the ground:
//!   wall pieces (facades with windows and doorways, shopfronts, see-through fences, hedges,
//!   a skyline behind) and discs (lamp poles, bollards, columns, trees). The loop is cut, on
//!   each side independently, into segments of 12-30 m, each one *place* of a kind (facade,
//!   shopfront, colonnade, park, fence; `place_kinds` restricts the draw to a subset);
//!   structures are laid out in route coordinates (arclength, lateral offset), so both laps
//!   see the same things at the same positions.
//!   With `textures`, facades blend in texels from real images (sorted by file name).
//! * **Camera**: pinhole, `hfov_deg` wide, `camera_height_m` above the ground, level. Each
//!   column casts a ray against the structures near the pose (all hits sorted by depth); each
//!   pixel shows the nearest structure covering its height, else ground (paving, floor-cast from
//!   the pose) or sky, with distance haze. A depth buffer is kept for the people.
//! * **People**: each lap has its own people (different seeds) along the loop within 3 m of the
//!   centre line, walking along it or standing, each with height 1.5-1.95 m, shirt, trouser,
//!   skin and hair colours, leg stride and arm angle animated over time. A person is drawn (with
//!   the depth test) and labelled only when the box (toolbox convention: full height, width
//!   0.41 x height, centred) is inside the image, its height is within `person_height_px` and no
//!   wall stands in front of it: no unlabelled person is ever drawn, unless `unlabelled` > 0
//!   asks for annotation gaps (that fraction of the drawn boxes, per frame and person, left out
//!   of the ground truth). `track` is `lap x 10000 + person`, so ids differ between laps.
//! * **Decoys**: person-shaped statues (one stone or bronze colour) and shop-window mannequins
//!   (clothed, plaster skin, no hair), still, in groups of 1-4 at fixed places 2.2-3.2 m from
//!   the centre line, the same in both laps (`decoys_per_100m`). They are drawn like people but
//!   are not people, so they get no box: the place-specific, person-like clutter that fools a
//!   generic detector and that a model fitted to the place learns as background. With
//!   `decoy_cutouts`, that fraction of the groups are life-size cut-outs of people, coloured
//!   from the people's palettes and posed as standing people: nothing in one image tells them
//!   from a person, only the place they stand at. With `decoy_props`, that fraction are
//!   *props*: person-like figures that are not people (head, body and base of a shape and
//!   colours drawn once per group), each group unlike any other: clutter a generic model
//!   trained elsewhere has never seen, and that a place model sees only a few kinds of.
//!   `decoys.csv` (written beside `gt.csv`, in its format, `track` = the decoy's number, and a
//!   `kind` column: statue, mannequin, cutout or prop) holds
//!   their boxes in view, so `placectl eval --gt decoys.csv` counts the detections on decoys.
//! * **Lighting**: lap 2 gets a global gain, offset and colour tint.
//!
//! Frames are rendered in parallel (rayon, one task per frame) and written as PNG.

use crate::error::{Error, Result, io};
use crate::route::{Route, RouteFrame, replace_dir, tmp_sibling};
use crate::{GtBox, Pose};
use image::RgbImage;
use rayon::prelude::*;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

/// The generator's parameters. `Default` is the documented configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthConfig {
    /// Seed; the same seed gives identical files.
    pub seed: u64,
    /// Frames per lap (two laps are generated).
    pub frames_per_lap: usize,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Distance between consecutive frames along the route, metres.
    pub spacing_m: f64,
    /// Robot speed, m/s (sets the timestamps and the people's motion between frames).
    pub speed_mps: f64,
    /// Horizontal field of view, degrees.
    pub hfov_deg: f64,
    /// Camera height above the ground, metres.
    pub camera_height_m: f64,
    /// People are drawn (and labelled) only with box height in this range, pixels.
    pub person_height_px: (f64, f64),
    /// People per 100 m of route, per lap.
    pub people_per_100m: f64,
    /// Mean lateral offset of lap 2 from lap 1, metres.
    pub lap2_lateral_m: f64,
    /// Longitudinal offset of lap 2's samples, metres.
    pub lap2_longitudinal_m: f64,
    /// Optional directory of images (png/jpg) blended into facades.
    pub textures: Option<PathBuf>,
    /// Person-shaped *decoys* per 100 m of route: statues (one stone or bronze colour) and
    /// shop-window mannequins (clothed, plaster skin, no hair), standing still in groups of
    /// 1-4 at fixed places, the same in both laps, drawn but never labelled (they are not
    /// people). They are the place-specific, person-like clutter that fools a generic model and
    /// that a place model can learn as background. 0 draws none (and leaves every other pixel
    /// as without them).
    pub decoys_per_100m: f64,
    /// Fraction of decoy groups that are life-size *cut-outs* of people (printed cardboard
    /// figures, posters on stands): shirt, trousers, skin and hair from the people's own
    /// palettes, in a standing person's pose, so that no single image tells one from a
    /// standing person; only where it stands (the same place in both laps) does. 0 (the
    /// default) draws only statues and mannequins, with the random stream of earlier versions.
    pub decoy_cutouts: f64,
    /// Fraction of the other decoy groups (not cut-outs) that are statues; the rest are
    /// mannequins. 0.5 (the default) is the draw of earlier versions; 1 gives statues only
    /// (person-shaped but one colour), 0 mannequins only (clothed, told from a person only by
    /// plaster skin and hair).
    pub decoy_statues: f64,
    /// Fraction of decoy groups (other than cut-outs) that are *props*: person-like figures
    /// that are not people (a sign on a stand, a dressed dummy, a bin with a lid), head, body
    /// and base in shapes and colours drawn once per group, so each group along the route
    /// looks like nothing else on it. A generic model trained on a world without them has never
    /// seen one; a place model sees only its own few designs. 0 (the default) draws none, with
    /// the random stream of earlier versions.
    pub decoy_props: f64,
    /// Probability that a drawn person's box is left out of the ground truth in a frame, as
    /// an annotator who skips people now and then: the person is drawn as always, but that
    /// frame's box is missing (not an ignore box), so detecting it counts as a false positive
    /// and mining may take it as a negative. Drawn per (frame, person) from a hash, not from
    /// the world's random streams: 0 (the default) labels every drawn person and leaves every
    /// pixel and box as without it.
    pub unlabelled: f64,
    /// The kinds of place the loop is cut into, each segment drawing one of them uniformly
    /// (duplicates refused). All five (the default, in [`SceneKind::ALL`]'s order) keep the
    /// random stream of earlier versions; a subset gives a route, or a training world, made of
    /// those kinds only: a generic model trained among shopfronts and facades has never seen
    /// a park or a colonnade (a domain gap, as between INRIA's streets and a robot's route).
    pub place_kinds: Vec<SceneKind>,
}

/// One segment of the loop's side, built as one kind of place ([`Synth::segments`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// +1 for the left side of the route (inside the loop), -1 for the right.
    pub side: i8,
    /// Where it starts along the loop, metres of arclength.
    pub s0: f64,
    /// Where it ends.
    pub s1: f64,
    /// What it is.
    pub kind: SceneKind,
}

/// A kind of scene: what a segment of 12-30 m on one side of the loop is built as, which makes
/// the segment one *place* of the route. (Not a place definition of the trainer, which says
/// how map frames are grouped into places by time, GIST or mutual information.)
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SceneKind {
    /// A facade with windows and doors, lamp poles in front.
    Facade,
    /// Shopfronts with doorways, bollards at the kerb.
    Shopfront,
    /// Columns in front of a recessed facade.
    Colonnade,
    /// A hedge, trees and bollards.
    Park,
    /// A see-through fence of bars with lamp poles, a facade behind.
    Fence,
}

impl SceneKind {
    /// Every kind, in the order the generator has always drawn them.
    pub const ALL: [SceneKind; 5] = [
        SceneKind::Facade,
        SceneKind::Shopfront,
        SceneKind::Colonnade,
        SceneKind::Park,
        SceneKind::Fence,
    ];

    /// The kind's name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            SceneKind::Facade => "facade",
            SceneKind::Shopfront => "shopfront",
            SceneKind::Colonnade => "colonnade",
            SceneKind::Park => "park",
            SceneKind::Fence => "fence",
        }
    }

    /// Parses a comma-separated list of kind names (`all` = every kind), refusing unknown
    /// names, duplicates and an empty list.
    pub fn parse_list(s: &str) -> Result<Vec<SceneKind>> {
        let known = || {
            SceneKind::ALL
                .iter()
                .map(|k| k.name())
                .collect::<Vec<_>>()
                .join(", ")
        };
        if s.trim() == "all" {
            return Ok(SceneKind::ALL.to_vec());
        }
        let mut v = Vec::new();
        for part in s.split(',') {
            let part = part.trim();
            let k = SceneKind::ALL
                .into_iter()
                .find(|k| k.name() == part)
                .ok_or_else(|| {
                    Error::Config(format!(
                        "unknown kind of place {part:?} (known: {}, or all)",
                        known()
                    ))
                })?;
            if v.contains(&k) {
                return Err(Error::Config(format!("kind of place {part:?} given twice")));
            }
            v.push(k);
        }
        Ok(v)
    }

    /// The names of `kinds`, comma-separated (what [`SceneKind::parse_list`] reads back).
    pub fn list_name(kinds: &[SceneKind]) -> String {
        kinds.iter().map(|k| k.name()).collect::<Vec<_>>().join(",")
    }
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            seed: 1,
            frames_per_lap: 300,
            width: 640,
            height: 480,
            spacing_m: 0.5,
            speed_mps: 1.2,
            hfov_deg: 60.0,
            camera_height_m: 1.3,
            person_height_px: (50.0, 150.0),
            people_per_100m: 40.0,
            lap2_lateral_m: 0.35,
            lap2_longitudinal_m: 0.2,
            textures: None,
            decoys_per_100m: 60.0,
            decoy_cutouts: 0.0,
            decoy_statues: 0.5,
            decoy_props: 0.0,
            unlabelled: 0.0,
            place_kinds: SceneKind::ALL.to_vec(),
        }
    }
}

/// A tiny deterministic PRNG (SplitMix64).
#[derive(Clone, Debug)]
struct Rng(u64);

impl Rng {
    fn new(seed: u64, stream: u64) -> Rng {
        let mut r = Rng(seed ^ stream.wrapping_mul(0xD6E8_FEB8_6659_FD93));
        r.next();
        r
    }
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn f(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.f()
    }
    fn below(&mut self, n: usize) -> usize {
        (self.f() * n as f64) as usize % n.max(1)
    }
}

/// Hash noise in [0, 1) of an integer lattice point.
fn hash2(i: i64, j: i64, salt: u64) -> f64 {
    let mut z = (i as u64)
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add((j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F))
        ^ salt.wrapping_mul(0x1656_67B1_9E37_79F9);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

type V2 = [f64; 2];
type Rgb = [f64; 3];

fn sub(a: V2, b: V2) -> V2 {
    [a[0] - b[0], a[1] - b[1]]
}
fn dot(a: V2, b: V2) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}
fn cross(a: V2, b: V2) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// The stadium loop: straights of length `a` along x, half circles of radius `r`.
#[derive(Clone, Debug)]
struct Loop {
    len: f64,
    a: f64,
    r: f64,
}

impl Loop {
    fn new(len: f64) -> Loop {
        let r = len / (4.0 * PI);
        Loop {
            len,
            a: len / 4.0,
            r,
        }
    }
    /// Centre-line point and heading at arclength `s` (wrapped).
    fn at(&self, s: f64) -> (V2, f64) {
        let s = s.rem_euclid(self.len);
        let (a, r) = (self.a, self.r);
        let arc = PI * r;
        if s < a {
            ([s, 0.0], 0.0)
        } else if s < a + arc {
            let th = (s - a) / r;
            ([a + r * th.sin(), r * (1.0 - th.cos())], th)
        } else if s < 2.0 * a + arc {
            ([a - (s - a - arc), 2.0 * r], PI)
        } else {
            let th = (s - 2.0 * a - arc) / r;
            ([-r * th.sin(), r * (1.0 + th.cos())], PI + th)
        }
    }
    /// The point at arclength `s`, `o` metres to the left of the centre line.
    fn point(&self, s: f64, o: f64) -> V2 {
        let (p, h) = self.at(s);
        [p[0] - o * h.sin(), p[1] + o * h.cos()]
    }
    /// The largest usable offset to the left (inside the loop).
    fn max_left(&self) -> f64 {
        0.8 * self.r
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum WallKind {
    /// Building facade: windows on upper floors, doors on the ground floor.
    Facade,
    /// Shopfront: large windows and many doorways.
    Shop,
    /// See-through fence of vertical bars.
    Fence,
    /// Low hedge.
    Hedge,
    /// Distant skyline of varying height.
    Skyline,
}

#[derive(Clone, Debug)]
struct Wall {
    a: V2,
    b: V2,
    /// Texture coordinate (metres along the facade) at `a`.
    u0: f64,
    kind: WallKind,
    height: f64,
    color: Rgb,
    /// Window cell width and floor height.
    cell: (f64, f64),
    /// Doors every `door_every` cells.
    door_every: i64,
    texture: Option<usize>,
    salt: u64,
    shade: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum DiscKind {
    Pole,
    Bollard,
    Column,
    Tree,
}

#[derive(Clone, Debug)]
struct Disc {
    c: V2,
    kind: DiscKind,
    r: f64,
    h: f64,
    color: Rgb,
    salt: u64,
}

#[derive(Clone, Debug)]
struct Person {
    s0: f64,
    lateral: f64,
    /// Signed speed along the route, m/s (0 = standing).
    v: f64,
    height_m: f64,
    shirt: Rgb,
    trousers: Rgb,
    skin: Rgb,
    hair: Rgb,
    stride: f64,
    arms: f64,
    phase: f64,
    /// A prop decoy's design (drawn instead of the person figure).
    prop: Option<Prop>,
}

/// A prop: a person-like figure that is not a person (a sign on a stand, a dressed dummy, a
/// bin with a lid, a coat stand), head, body and base in shapes and colours drawn once per
/// group, so every group of props along the route has its own look. In units of the figure's
/// height, as [`person_color`].
#[derive(Clone, Debug, PartialEq)]
struct Prop {
    head_r: f64,
    head_y: f64,
    head_square: bool,
    body_top: f64,
    body_bottom: f64,
    body_half: f64,
    taper: f64,
    base_half: f64,
    two_legs: bool,
    head_col: Rgb,
    body_col: Rgb,
    base_col: Rgb,
}

impl Prop {
    fn random(rng: &mut Rng) -> Prop {
        let mut col = || {
            [
                rng.range(20.0, 235.0),
                rng.range(20.0, 235.0),
                rng.range(20.0, 235.0),
            ]
        };
        let (head_col, body_col, base_col) = (col(), col(), col());
        let head_r = rng.range(0.035, 0.1);
        let head_y = rng.range(0.01, 0.04) + head_r;
        Prop {
            head_r,
            head_y,
            head_square: rng.f() < 0.5,
            body_top: head_y + head_r + rng.range(0.0, 0.06),
            body_bottom: rng.range(0.42, 0.75),
            body_half: rng.range(0.05, 0.16),
            taper: rng.range(-0.05, 0.05),
            base_half: rng.range(0.015, 0.07),
            two_legs: rng.f() < 0.5,
            head_col,
            body_col,
            base_col,
        }
    }
}

#[derive(Clone, Debug)]
struct Light {
    gain: f64,
    offset: f64,
    tint: Rgb,
}

/// One frame of the synthetic route.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthFrame {
    /// Frame number (1-based, lap 1 first).
    pub frame: u32,
    /// Lap (1 or 2).
    pub lap: u32,
    /// Time in seconds.
    pub t: f64,
    /// Camera pose.
    pub pose: Pose,
    /// Time since the start of the lap (drives the people).
    t_lap: f64,
}

struct Texture {
    w: u32,
    h: u32,
    px: Vec<[u8; 3]>,
}

/// A generated route: world, poses and people; renders any frame on demand.
pub struct Synth {
    cfg: SynthConfig,
    lp: Loop,
    walls: Vec<Wall>,
    discs: Vec<Disc>,
    people: [Vec<Person>; 2],
    decoys: Vec<Person>,
    segments: Vec<Segment>,
    light: [Light; 2],
    frames: Vec<SynthFrame>,
    textures: Vec<Texture>,
    focal: f64,
}

const PALETTE_WALL: [Rgb; 8] = [
    [182.0, 160.0, 140.0],
    [150.0, 90.0, 70.0],
    [200.0, 195.0, 180.0],
    [120.0, 125.0, 135.0],
    [210.0, 180.0, 120.0],
    [95.0, 80.0, 75.0],
    [170.0, 175.0, 160.0],
    [230.0, 225.0, 215.0],
];
/// A mannequin's skin and hair.
const PLASTER: Rgb = [236.0, 232.0, 225.0];
const SHIRTS: [Rgb; 10] = [
    [200.0, 30.0, 30.0],
    [30.0, 60.0, 160.0],
    [240.0, 240.0, 235.0],
    [25.0, 25.0, 28.0],
    [60.0, 140.0, 60.0],
    [230.0, 190.0, 40.0],
    [120.0, 120.0, 125.0],
    [150.0, 60.0, 140.0],
    [90.0, 60.0, 40.0],
    [240.0, 120.0, 40.0],
];
const TROUSERS: [Rgb; 5] = [
    [30.0, 35.0, 60.0],
    [20.0, 20.0, 22.0],
    [90.0, 90.0, 95.0],
    [160.0, 140.0, 100.0],
    [60.0, 80.0, 130.0],
];
const SKIN: [Rgb; 4] = [
    [235.0, 200.0, 170.0],
    [200.0, 150.0, 110.0],
    [140.0, 95.0, 65.0],
    [90.0, 60.0, 45.0],
];
const HAIR: [Rgb; 4] = [
    [25.0, 20.0, 18.0],
    [90.0, 60.0, 30.0],
    [200.0, 170.0, 100.0],
    [140.0, 140.0, 140.0],
];

fn jitter(rng: &mut Rng, c: Rgb, amt: f64) -> Rgb {
    [
        (c[0] + rng.range(-amt, amt)).clamp(0.0, 255.0),
        (c[1] + rng.range(-amt, amt)).clamp(0.0, 255.0),
        (c[2] + rng.range(-amt, amt)).clamp(0.0, 255.0),
    ]
}

fn pick(rng: &mut Rng, pal: &[Rgb], amt: f64) -> Rgb {
    let c = pal[rng.below(pal.len())];
    jitter(rng, c, amt)
}

fn load_textures(dir: &Path) -> Result<Vec<Texture>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io(dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg"))
        })
        .collect();
    files.sort();
    let mut out = Vec::new();
    for p in files {
        let img = image::open(&p)
            .map_err(|source| Error::Image {
                path: p.clone(),
                source,
            })?
            .to_rgb8();
        let k = (256.0 / img.width().max(img.height()) as f64).min(1.0);
        let (w, h) = (
            ((img.width() as f64 * k) as u32).max(1),
            ((img.height() as f64 * k) as u32).max(1),
        );
        let img = image::imageops::resize(&img, w, h, image::imageops::FilterType::Triangle);
        out.push(Texture {
            w,
            h,
            px: img.pixels().map(|p| p.0).collect(),
        });
    }
    if out.is_empty() {
        return Err(Error::Invalid {
            path: dir.to_path_buf(),
            msg: "no png/jpg textures".into(),
        });
    }
    Ok(out)
}

impl Synth {
    /// Builds the world, poses and people for `cfg` (loads textures when configured).
    pub fn new(cfg: &SynthConfig) -> Result<Synth> {
        let bad = |m: &str| Err(Error::Config(m.into()));
        if cfg.frames_per_lap < 20 {
            return bad("frames_per_lap must be >= 20");
        }
        if cfg.width < 64 || cfg.height < 64 || cfg.width > 8192 || cfg.height > 8192 {
            return bad("width and height must be in 64..=8192");
        }
        if !(cfg.spacing_m > 0.0 && cfg.speed_mps > 0.0 && cfg.camera_height_m > 0.0) {
            return bad("spacing, speed and camera height must be positive");
        }
        if !(cfg.hfov_deg > 10.0 && cfg.hfov_deg < 150.0) {
            return bad("hfov_deg must be in (10, 150)");
        }
        let (hmin, hmax) = cfg.person_height_px;
        if !(hmin > 0.0 && hmin < hmax) {
            return bad("person_height_px must be (min, max) with 0 < min < max");
        }
        if !(cfg.decoys_per_100m >= 0.0 && cfg.decoys_per_100m.is_finite()) {
            return bad("decoys_per_100m must be >= 0");
        }
        if !(0.0..=1.0).contains(&cfg.decoy_cutouts) {
            return bad("decoy_cutouts must be in [0, 1]");
        }
        if !(0.0..=1.0).contains(&cfg.decoy_props) {
            return bad("decoy_props must be in [0, 1]");
        }
        if !(0.0..=1.0).contains(&cfg.decoy_statues) {
            return bad("decoy_statues must be in [0, 1]");
        }
        if !(0.0..=1.0).contains(&cfg.unlabelled) {
            return bad("unlabelled must be in [0, 1]");
        }
        if cfg.place_kinds.is_empty() {
            return bad("place_kinds must name at least one kind of place");
        }
        for (i, k) in cfg.place_kinds.iter().enumerate() {
            if cfg.place_kinds[..i].contains(k) {
                return bad("place_kinds must not repeat a kind");
            }
        }
        if !(cfg.people_per_100m >= 0.0
            && cfg.lap2_lateral_m.is_finite()
            && cfg.lap2_longitudinal_m.is_finite())
        {
            return bad("people_per_100m must be >= 0 and lap-2 offsets finite");
        }
        let textures = match &cfg.textures {
            Some(d) => load_textures(d)?,
            None => Vec::new(),
        };
        let lp = Loop::new(cfg.frames_per_lap as f64 * cfg.spacing_m);
        let focal = cfg.width as f64 / 2.0 / (cfg.hfov_deg.to_radians() / 2.0).tan();
        let mut s = Synth {
            cfg: cfg.clone(),
            lp,
            walls: Vec::new(),
            discs: Vec::new(),
            people: [Vec::new(), Vec::new()],
            decoys: Vec::new(),
            segments: Vec::new(),
            light: [
                Light {
                    gain: 1.0,
                    offset: 0.0,
                    tint: [1.0; 3],
                },
                Light {
                    gain: 1.0,
                    offset: 0.0,
                    tint: [1.0; 3],
                },
            ],
            frames: Vec::new(),
            textures,
            focal,
        };
        s.build_world();
        s.build_poses();
        s.build_people();
        s.build_decoys();
        Ok(s)
    }

    /// The configuration.
    pub fn config(&self) -> &SynthConfig {
        &self.cfg
    }

    /// Every frame, lap 1 then lap 2.
    pub fn frames(&self) -> &[SynthFrame] {
        &self.frames
    }

    /// The segments each side of the loop is cut into, with their kind of place, left side
    /// first, in route order.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// Length of the loop in metres.
    pub fn loop_length_m(&self) -> f64 {
        self.lp.len
    }

    fn build_world(&mut self) {
        let mut rng = Rng::new(self.cfg.seed, 1);
        let lp = self.lp.clone();
        let ml = lp.max_left();
        let nt = self.textures.len();
        let kinds = self.cfg.place_kinds.clone();
        // Skylines behind everything on both sides.
        for (side, off, hb) in [(1.0, ml, 9.0), (-1.0, 28.0, 14.0)] {
            let c = PALETTE_WALL[rng.below(PALETTE_WALL.len())];
            self.add_wall_chain(
                0.0,
                lp.len,
                side * off,
                WallKind::Skyline,
                hb,
                jitter(&mut rng, c, 15.0),
                (2.0, 3.0),
                0,
                None,
                &mut rng,
            );
        }
        for side in [1.0f64, -1.0] {
            let mut s0 = 0.0;
            while s0 < lp.len - 1.0 {
                let mut len = rng.range(12.0, 30.0);
                if lp.len - (s0 + len) < 8.0 {
                    len = lp.len - s0;
                }
                let s1 = s0 + len;
                // One draw whatever the list: all five in order is the old `below(5)`.
                let kind = kinds[rng.below(kinds.len())];
                self.segments.push(Segment {
                    side: side as i8,
                    s0,
                    s1,
                    kind,
                });
                let clampo = |o: f64| if side > 0.0 { o.min(ml - 0.6) } else { o };
                let color = pick(&mut rng, &PALETTE_WALL, 20.0);
                let tex = if nt > 0 && rng.f() < 0.8 {
                    Some(rng.below(nt))
                } else {
                    None
                };
                let cell = (rng.range(2.2, 4.0), rng.range(2.9, 3.6));
                match kind {
                    SceneKind::Facade => {
                        // Facade with windows and doors, lamp poles in front.
                        let o = clampo(rng.range(5.0, 7.0));
                        let h = rng.range(7.0, 16.0);
                        let de = 2 + rng.below(4) as i64;
                        self.add_wall_chain(
                            s0,
                            s1,
                            side * o,
                            WallKind::Facade,
                            h,
                            color,
                            cell,
                            de,
                            tex,
                            &mut rng,
                        );
                        let step = rng.range(7.0, 12.0);
                        let mut s = s0 + rng.range(1.0, step);
                        while s < s1 {
                            self.add_disc(&lp, s, side * clampo(o - 1.2), DiscKind::Pole, &mut rng);
                            s += step;
                        }
                    }
                    SceneKind::Shopfront => {
                        // Shopfronts with doorways, bollards at the kerb.
                        let o = clampo(rng.range(4.5, 6.0));
                        let h = rng.range(4.0, 9.0);
                        self.add_wall_chain(
                            s0,
                            s1,
                            side * o,
                            WallKind::Shop,
                            h,
                            color,
                            cell,
                            1,
                            tex,
                            &mut rng,
                        );
                        let step = rng.range(1.8, 3.5);
                        let mut s = s0 + 0.5;
                        while s < s1 {
                            self.add_disc(&lp, s, side * clampo(3.8), DiscKind::Bollard, &mut rng);
                            s += step;
                        }
                    }
                    SceneKind::Colonnade => {
                        // Colonnade: columns in front of a recessed facade.
                        let o = clampo(rng.range(4.5, 5.5));
                        let h = rng.range(6.0, 12.0);
                        self.add_wall_chain(
                            s0,
                            s1,
                            side * clampo(o + 2.5),
                            WallKind::Facade,
                            h,
                            color,
                            cell,
                            2,
                            tex,
                            &mut rng,
                        );
                        let step = rng.range(2.5, 4.0);
                        let mut s = s0 + 1.0;
                        while s < s1 {
                            self.add_disc(&lp, s, side * o, DiscKind::Column, &mut rng);
                            s += step;
                        }
                    }
                    SceneKind::Park => {
                        // Park: hedge, trees, bollards.
                        let o = clampo(rng.range(5.0, 6.5));
                        let green = jitter(&mut rng, [60.0, 110.0, 50.0], 20.0);
                        self.add_wall_chain(
                            s0,
                            s1,
                            side * o,
                            WallKind::Hedge,
                            rng.range(0.8, 1.4),
                            green,
                            cell,
                            0,
                            None,
                            &mut rng,
                        );
                        let step = rng.range(5.0, 9.0);
                        let mut s = s0 + rng.range(1.0, step);
                        while s < s1 {
                            let to = clampo(o + rng.range(1.0, 3.0));
                            self.add_disc(&lp, s, side * to, DiscKind::Tree, &mut rng);
                            s += step * rng.range(0.7, 1.3);
                        }
                        let mut s = s0 + 0.7;
                        while s < s1 {
                            self.add_disc(&lp, s, side * clampo(4.0), DiscKind::Bollard, &mut rng);
                            s += 3.0;
                        }
                    }
                    SceneKind::Fence => {
                        // Fence of bars with lamp poles; a facade behind.
                        let o = clampo(rng.range(4.5, 5.5));
                        let dark = jitter(&mut rng, [40.0, 42.0, 45.0], 15.0);
                        self.add_wall_chain(
                            s0,
                            s1,
                            side * o,
                            WallKind::Fence,
                            rng.range(1.2, 2.2),
                            dark,
                            (rng.range(0.12, 0.3), 1.0),
                            0,
                            None,
                            &mut rng,
                        );
                        self.add_wall_chain(
                            s0,
                            s1,
                            side * clampo(o + 4.0),
                            WallKind::Facade,
                            rng.range(6.0, 14.0),
                            color,
                            cell,
                            3,
                            tex,
                            &mut rng,
                        );
                        let mut s = s0 + 2.0;
                        while s < s1 {
                            self.add_disc(&lp, s, side * clampo(o - 0.8), DiscKind::Pole, &mut rng);
                            s += 8.0;
                        }
                    }
                }
                s0 = s1;
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn add_wall_chain(
        &mut self,
        s0: f64,
        s1: f64,
        o: f64,
        kind: WallKind,
        height: f64,
        color: Rgb,
        cell: (f64, f64),
        door_every: i64,
        texture: Option<usize>,
        rng: &mut Rng,
    ) {
        let n = ((s1 - s0) / 2.0).ceil().max(1.0) as usize;
        let salt = rng.next();
        let mut u = 0.0;
        let light: V2 = [0.6, 0.8];
        for k in 0..n {
            let a = self.lp.point(s0 + (s1 - s0) * k as f64 / n as f64, o);
            let b = self.lp.point(s0 + (s1 - s0) * (k + 1) as f64 / n as f64, o);
            let e = sub(b, a);
            let len = dot(e, e).sqrt();
            let nrm = [-e[1] / len, e[0] / len];
            self.walls.push(Wall {
                a,
                b,
                u0: u,
                kind,
                height,
                color,
                cell,
                door_every,
                texture,
                salt,
                shade: 0.72 + 0.28 * dot(nrm, light).abs(),
            });
            u += len;
        }
    }

    fn add_disc(&mut self, lp: &Loop, s: f64, o: f64, kind: DiscKind, rng: &mut Rng) {
        let (r, h, color) = match kind {
            DiscKind::Pole => (
                rng.range(0.06, 0.11),
                rng.range(3.5, 5.5),
                jitter(rng, [70.0, 72.0, 75.0], 20.0),
            ),
            DiscKind::Bollard => (
                rng.range(0.09, 0.15),
                rng.range(0.8, 1.1),
                jitter(rng, [60.0, 60.0, 62.0], 25.0),
            ),
            DiscKind::Column => (
                rng.range(0.2, 0.32),
                rng.range(3.5, 5.0),
                jitter(rng, [205.0, 200.0, 188.0], 15.0),
            ),
            DiscKind::Tree => (
                rng.range(1.3, 2.2),
                rng.range(4.0, 6.5),
                jitter(rng, [55.0, 105.0, 45.0], 20.0),
            ),
        };
        self.discs.push(Disc {
            c: lp.point(s, o),
            kind,
            r,
            h,
            color,
            salt: rng.next(),
        });
    }

    fn build_poses(&mut self) {
        let mut rng = Rng::new(self.cfg.seed, 2);
        let n = self.cfg.frames_per_lap;
        let lap_time = self.lp.len / self.cfg.speed_mps;
        for lap in 0..2u32 {
            for i in 0..n {
                let base = i as f64 * self.cfg.spacing_m;
                let (s, lat, yaw_noise) = if lap == 0 {
                    (base, rng.range(-0.03, 0.03), rng.range(-0.01, 0.01))
                } else {
                    let s = base + self.cfg.lap2_longitudinal_m;
                    let wob = 1.0 + 0.3 * (2.0 * PI * 3.0 * s / self.lp.len).sin();
                    (s, -self.cfg.lap2_lateral_m * wob, rng.range(-0.03, 0.03))
                };
                let (_, h) = self.lp.at(s);
                let p = self.lp.point(s, lat);
                let t_lap = base / self.cfg.speed_mps;
                let yaw = (h + yaw_noise + PI).rem_euclid(2.0 * PI) - PI;
                self.frames.push(SynthFrame {
                    frame: lap * n as u32 + i as u32 + 1,
                    lap: lap + 1,
                    t: lap as f64 * (lap_time + 60.0) + t_lap,
                    pose: Pose {
                        x: p[0],
                        y: p[1],
                        yaw,
                    },
                    t_lap,
                });
            }
        }
        let mut lr = Rng::new(self.cfg.seed, 3);
        let brighter = lr.f() < 0.5;
        self.light[1] = Light {
            gain: if brighter {
                lr.range(1.1, 1.25)
            } else {
                lr.range(0.7, 0.85)
            },
            offset: lr.range(-12.0, 12.0),
            tint: [
                lr.range(0.9, 1.1),
                lr.range(0.95, 1.05),
                lr.range(0.88, 1.12),
            ],
        };
    }

    fn build_people(&mut self) {
        let ml = self.lp.max_left();
        for lap in 0..2 {
            let mut rng = Rng::new(self.cfg.seed, 100 + lap as u64);
            let n = (self.cfg.people_per_100m * self.lp.len / 100.0).round() as usize;
            let mut v = Vec::with_capacity(n);
            for _ in 0..n {
                let standing = rng.f() < 0.2;
                let dir = if rng.f() < 0.5 { 1.0 } else { -1.0 };
                v.push(Person {
                    s0: rng.range(0.0, self.lp.len),
                    lateral: rng.range(-3.2, 3.2f64.min(ml - 1.5)),
                    v: if standing {
                        0.0
                    } else {
                        dir * rng.range(0.7, 1.6)
                    },
                    height_m: rng.range(1.5, 1.95),
                    shirt: pick(&mut rng, &SHIRTS, 25.0),
                    trousers: pick(&mut rng, &TROUSERS, 15.0),
                    skin: pick(&mut rng, &SKIN, 10.0),
                    hair: pick(&mut rng, &HAIR, 10.0),
                    stride: if standing {
                        rng.range(0.02, 0.08)
                    } else {
                        rng.range(0.15, 0.26)
                    },
                    arms: rng.range(0.03, 0.2),
                    phase: rng.range(0.0, 2.0 * PI),
                    prop: None,
                });
            }
            self.people[lap] = v;
        }
    }

    /// Statues and mannequins: still, person-shaped, unlabelled, shared by both laps (their
    /// own random stream, so the rest of the world does not depend on them).
    fn build_decoys(&mut self) {
        const STONE: [Rgb; 4] = [
            [150.0, 148.0, 140.0],
            [120.0, 95.0, 60.0],
            [200.0, 198.0, 190.0],
            [80.0, 85.0, 80.0],
        ];
        let ml = self.lp.max_left();
        let mut rng = Rng::new(self.cfg.seed, 300);
        let n = (self.cfg.decoys_per_100m * self.lp.len / 100.0).round() as usize;
        let mut v = Vec::with_capacity(n);
        while v.len() < n {
            let s0 = rng.range(0.0, self.lp.len);
            let side = if rng.f() < 0.5 { 1.0 } else { -1.0 };
            let lateral = side * rng.range(2.2, 3.2f64.min(ml - 1.5).max(2.3));
            // No extra draw without cut-outs: the default keeps the older stream.
            let cutout = self.cfg.decoy_cutouts > 0.0 && rng.f() < self.cfg.decoy_cutouts;
            // Likewise without props; a group of props shares one design.
            let design = (!cutout && self.cfg.decoy_props > 0.0 && rng.f() < self.cfg.decoy_props)
                .then(|| Prop::random(&mut rng));
            let statue = !cutout && design.is_none() && rng.f() < self.cfg.decoy_statues;
            let group = 1 + rng.below(4);
            let gap = rng.range(0.6, 1.2);
            for k in 0..group.min(n - v.len()) {
                let (shirt, trousers, skin, hair) = if let Some(d) = &design {
                    (d.body_col, d.base_col, d.head_col, d.head_col)
                } else if cutout {
                    (
                        pick(&mut rng, &SHIRTS, 25.0),
                        pick(&mut rng, &TROUSERS, 15.0),
                        pick(&mut rng, &SKIN, 10.0),
                        pick(&mut rng, &HAIR, 10.0),
                    )
                } else if statue {
                    let c = pick(&mut rng, &STONE, 12.0);
                    (c, c, c, c)
                } else {
                    (
                        pick(&mut rng, &SHIRTS, 25.0),
                        pick(&mut rng, &TROUSERS, 15.0),
                        PLASTER,
                        PLASTER,
                    )
                };
                v.push(Person {
                    s0: s0 + k as f64 * gap,
                    lateral: lateral + rng.range(-0.15, 0.15),
                    v: 0.0,
                    height_m: rng.range(1.55, 1.95),
                    shirt,
                    trousers,
                    skin,
                    hair,
                    stride: rng.range(0.0, 0.12),
                    arms: rng.range(0.03, 0.25),
                    phase: 0.0,
                    prop: design.clone(),
                });
            }
        }
        self.decoys = v;
    }

    /// Renders frame `i` (index into [`Synth::frames`]): the image and its ground-truth boxes.
    pub fn render(&self, i: usize) -> (RgbImage, Vec<GtBox>) {
        let (img, boxes, _) = self.render_with_decoys(i);
        (img, boxes)
    }

    /// [`Synth::render`], and the boxes of the decoys in view (in the people's box convention,
    /// `track` = the decoy's number from 1; not people, so never in the ground truth): what
    /// `decoys.csv` holds, to tell a false positive on a decoy from one on other background.
    pub fn render_with_decoys(&self, i: usize) -> (RgbImage, Vec<GtBox>, Vec<GtBox>) {
        let fr = &self.frames[i];
        let (w, h) = (self.cfg.width as usize, self.cfg.height as usize);
        let f = self.focal;
        let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0);
        let hc = self.cfg.camera_height_m;
        let cam: V2 = [fr.pose.x, fr.pose.y];
        let fw: V2 = [fr.pose.yaw.cos(), fr.pose.yaw.sin()];
        let rt: V2 = [fr.pose.yaw.sin(), -fr.pose.yaw.cos()];
        let far = 80.0;
        let reach = far + 5.0;
        let half_tan = cx / f + 0.1;
        // Cull: near enough and not behind.
        let in_view = |p: V2, pad: f64| {
            let d = sub(p, cam);
            let z = dot(d, fw);
            let x = dot(d, rt);
            z > -pad && z < reach && x.abs() < z.max(0.0) * half_tan + pad
        };
        let walls: Vec<&Wall> = self
            .walls
            .iter()
            .filter(|wl| {
                let m = [(wl.a[0] + wl.b[0]) / 2.0, (wl.a[1] + wl.b[1]) / 2.0];
                in_view(m, 3.0)
            })
            .collect();
        let discs: Vec<&Disc> = self
            .discs
            .iter()
            .filter(|d| in_view(d.c, d.r + 1.0))
            .collect();
        let mut rgb = vec![[0f64; 3]; w * h];
        let mut zbuf = vec![f32::INFINITY; w * h];
        let mut wall_z = vec![f64::INFINITY; w];
        #[derive(Clone, Copy)]
        enum Hit<'a> {
            W(&'a Wall, f64),
            D(&'a Disc, f64),
        }
        let mut hits: Vec<(f64, Hit)> = Vec::with_capacity(64);
        let sky_top: Rgb = [110.0, 150.0, 205.0];
        let sky_bot: Rgb = [200.0, 210.0, 220.0];
        let haze: Rgb = [190.0, 198.0, 208.0];
        for col in 0..w {
            let k = (col as f64 + 0.5 - cx) / f;
            let d: V2 = [fw[0] + k * rt[0], fw[1] + k * rt[1]];
            let dd = dot(d, d);
            hits.clear();
            for wl in &walls {
                let e = sub(wl.b, wl.a);
                let den = cross(d, e);
                if den.abs() < 1e-12 {
                    continue;
                }
                let ac = sub(wl.a, cam);
                let t = cross(ac, e) / den;
                let u = cross(ac, d) / den;
                if (0.0..=1.0).contains(&u) && t > 0.2 && t < far {
                    hits.push((t, Hit::W(wl, wl.u0 + u * dot(e, e).sqrt())));
                    if wl.kind != WallKind::Fence && t < wall_z[col] {
                        wall_z[col] = t;
                    }
                }
            }
            for dc in &discs {
                let oc = sub(dc.c, cam);
                let t0 = dot(oc, d) / dd;
                if t0 < 0.3 || t0 > far {
                    continue;
                }
                let q = [oc[0] - t0 * d[0], oc[1] - t0 * d[1]];
                let b = cross(d, oc).signum() * dot(q, q).sqrt();
                if b.abs() < dc.r {
                    let front = (dc.r * dc.r - b * b).max(0.0).sqrt() / dd.sqrt();
                    let z = if dc.kind == DiscKind::Tree {
                        t0
                    } else {
                        t0 - front
                    };
                    hits.push((z.max(0.2), Hit::D(dc, b)));
                }
            }
            hits.sort_by(|a, b| a.0.total_cmp(&b.0));
            for row in 0..h {
                let yk = (row as f64 + 0.5 - cy) / f;
                let mut out: Option<(Rgb, f64)> = None;
                for &(z, hit) in &hits {
                    let y_world = hc - yk * z;
                    if y_world < 0.0 {
                        continue;
                    }
                    let c = match hit {
                        Hit::W(wl, u) => self.wall_color(wl, u, y_world),
                        Hit::D(dc, b) => disc_color(dc, b, y_world),
                    };
                    if let Some(c) = c {
                        out = Some((c, z));
                        break;
                    }
                }
                let (c, z) = match out {
                    Some(v) => v,
                    None if yk > 1e-6 => {
                        let z = hc / yk;
                        let g = [cam[0] + z * d[0], cam[1] + z * d[1]];
                        (ground_color(g), z)
                    }
                    None => {
                        let a = (-yk * f / cy).clamp(0.0, 1.0);
                        (
                            [
                                sky_bot[0] + (sky_top[0] - sky_bot[0]) * a,
                                sky_bot[1] + (sky_top[1] - sky_bot[1]) * a,
                                sky_bot[2] + (sky_top[2] - sky_bot[2]) * a,
                            ],
                            f64::INFINITY,
                        )
                    }
                };
                let fog = if z.is_finite() {
                    1.0 - (-z / 90.0).exp()
                } else {
                    0.0
                };
                let px = &mut rgb[row * w + col];
                for ch in 0..3 {
                    px[ch] = c[ch] * (1.0 - fog) + haze[ch] * fog;
                }
                zbuf[row * w + col] = z as f32;
            }
        }
        let (boxes, decoys) = self.draw_people(fr, &mut rgb, &zbuf, &wall_z);
        let lt = &self.light[(fr.lap - 1) as usize];
        let mut img = RgbImage::new(w as u32, h as u32);
        for (p, c) in img.pixels_mut().zip(&rgb) {
            for ((o, v), t) in p.0.iter_mut().zip(c).zip(lt.tint) {
                *o = (v * lt.gain * t + lt.offset).round().clamp(0.0, 255.0) as u8;
            }
        }
        (img, boxes, decoys)
    }

    /// What decoy `i` is: a statue is one colour, a mannequin has plaster skin and hair, a
    /// cut-out has a person's colours.
    fn decoy_kind(&self, i: usize) -> &'static str {
        let p = &self.decoys[i];
        if p.prop.is_some() {
            "prop"
        } else if p.shirt == p.skin && p.skin == p.hair {
            "statue"
        } else if p.skin == PLASTER && p.hair == PLASTER {
            "mannequin"
        } else {
            "cutout"
        }
    }

    fn wall_color(&self, wl: &Wall, u: f64, y: f64) -> Option<Rgb> {
        let n = |a: f64, b: f64, sc: f64| {
            hash2((a * sc).floor() as i64, (b * sc).floor() as i64, wl.salt)
        };
        let (cw, ch) = wl.cell;
        let top = match wl.kind {
            WallKind::Skyline => {
                wl.height * (0.6 + 0.9 * hash2((u / 14.0).floor() as i64, 0, wl.salt))
            }
            _ => wl.height,
        };
        if y > top {
            return None;
        }
        let base = wl.color;
        let mut c = match wl.kind {
            WallKind::Hedge => {
                let v = 0.7 + 0.5 * n(u, y, 10.0);
                [base[0] * v, base[1] * v, base[2] * v]
            }
            WallKind::Fence => {
                let fu = (u / cw).fract();
                let rail = y > top - 0.08 || (y > 0.1 && y < 0.18);
                if fu > 0.3 && !rail {
                    return None;
                }
                base
            }
            WallKind::Skyline => {
                let (fu, fv) = ((u / 2.0).fract(), (y / 3.0).fract());
                if fu > 0.3 && fu < 0.75 && fv > 0.35 && fv < 0.8 {
                    [base[0] * 0.55, base[1] * 0.58, base[2] * 0.65]
                } else {
                    base
                }
            }
            WallKind::Facade | WallKind::Shop => {
                let ci = (u / cw).floor() as i64;
                let (fu, fv) = ((u / cw).fract(), (y / ch).fract());
                let floor = (y / ch).floor() as i64;
                let brick = 0.9 + 0.2 * n(u, y, 6.0);
                let mut c = [base[0] * brick, base[1] * brick, base[2] * brick];
                if y < 0.35 {
                    c = [base[0] * 0.6, base[1] * 0.6, base[2] * 0.6];
                } else if floor == 0 {
                    let door = wl.door_every > 0 && ci.rem_euclid(wl.door_every) == 0;
                    if door && fu > 0.3 && fu < 0.7 && y < 2.2 {
                        let dv = 0.12 + 0.1 * hash2(ci, 7, wl.salt);
                        c = [
                            base[0] * dv + 15.0,
                            base[1] * dv + 12.0,
                            base[2] * dv + 10.0,
                        ];
                        if !(0.33..=0.67).contains(&fu) || y > 2.12 {
                            c = [base[0] * 0.4, base[1] * 0.4, base[2] * 0.4];
                        }
                    } else if wl.kind == WallKind::Shop
                        && fu > 0.08
                        && fu < 0.92
                        && y > 0.6
                        && y < 2.6
                    {
                        let g = 40.0 + 50.0 * hash2(ci, 3, wl.salt);
                        c = [g * 0.9, g, g * 1.15];
                        if (fu - 0.5).abs() < 0.02 {
                            c = [200.0, 200.0, 200.0];
                        }
                    }
                } else if fu > 0.25 && fu < 0.75 && fv > 0.3 && fv < 0.82 && y < top - 0.6 {
                    let lit = hash2(ci, floor, wl.salt);
                    let g = 35.0 + 55.0 * lit;
                    c = [g * 0.85, g * 0.95, g * 1.2];
                    if (fu - 0.5).abs() < 0.025 || (fv - 0.56).abs() < 0.02 {
                        c = [220.0, 220.0, 215.0];
                    }
                } else if fv < 0.05 {
                    c = [base[0] * 0.8, base[1] * 0.8, base[2] * 0.8];
                }
                c
            }
        };
        if let Some(ti) = wl.texture
            && matches!(wl.kind, WallKind::Facade | WallKind::Shop)
        {
            let t = &self.textures[ti];
            let tx = ((u * 40.0) as i64).rem_euclid(t.w as i64) as usize;
            let ty = (((top - y) * 40.0) as i64).rem_euclid(t.h as i64) as usize;
            let p = t.px[ty * t.w as usize + tx];
            for ch in 0..3 {
                c[ch] = 0.55 * c[ch] + 0.45 * p[ch] as f64;
            }
        }
        Some([c[0] * wl.shade, c[1] * wl.shade, c[2] * wl.shade])
    }

    fn draw_people(
        &self,
        fr: &SynthFrame,
        rgb: &mut [Rgb],
        zbuf: &[f32],
        wall_z: &[f64],
    ) -> (Vec<GtBox>, Vec<GtBox>) {
        let (w, h) = (self.cfg.width as i64, self.cfg.height as i64);
        let f = self.focal;
        let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0);
        let hc = self.cfg.camera_height_m;
        let cam: V2 = [fr.pose.x, fr.pose.y];
        let fw: V2 = [fr.pose.yaw.cos(), fr.pose.yaw.sin()];
        let rt: V2 = [fr.pose.yaw.sin(), -fr.pose.yaw.cos()];
        let (hmin, hmax) = self.cfg.person_height_px;
        let mut vis: Vec<(f64, &Person, f64, f64, f64, u32)> = Vec::new();
        let mut decoy_boxes = Vec::new();
        // Decoys (id 0: drawn, never labelled): still, seen by both laps, clipped by the image
        // and hidden per pixel by whatever stands in front.
        for (di, p) in self.decoys.iter().enumerate() {
            let pos = self.lp.point(p.s0, p.lateral);
            let d = sub(pos, cam);
            let z = dot(d, fw);
            if z < 1.0 {
                continue;
            }
            let ph = f * p.height_m / z;
            let xc = cx + f * dot(d, rt) / z;
            let top = cy - f * (p.height_m - hc) / z;
            if ph < 8.0 || xc + ph < 0.0 || xc - ph > w as f64 {
                continue;
            }
            vis.push((z, p, xc, top, ph, 0));
            // Its box (the people's convention), when it is in the image and not behind a
            // wall at its centre: where a detector's box on a decoy is to be found.
            let c = (xc as i64).clamp(0, w - 1) as usize;
            if xc >= 0.0 && xc < w as f64 && top < h as f64 && top + ph > 0.0 && wall_z[c] >= z {
                decoy_boxes.push(figure_box(fr.frame, xc, top, ph, di as u32 + 1));
            }
        }
        for (pi, p) in self.people[(fr.lap - 1) as usize].iter().enumerate() {
            let s = p.s0 + p.v * fr.t_lap;
            let pos = self.lp.point(s, p.lateral);
            let d = sub(pos, cam);
            let z = dot(d, fw);
            if z < 1.0 {
                continue;
            }
            let ph = f * p.height_m / z;
            if ph < hmin || ph > hmax {
                continue;
            }
            let xc = cx + f * dot(d, rt) / z;
            let top = cy - f * (p.height_m - hc) / z;
            let bw = 0.41 * ph;
            let x0 = xc - bw / 2.0;
            if x0 < 0.0 || x0 + bw > w as f64 || top < 0.0 || top + ph > h as f64 {
                continue;
            }
            // Not behind a wall at its centre or either edge.
            let blocked = [x0 + 1.0, xc, x0 + bw - 1.0].iter().any(|&x| {
                let c = (x as i64).clamp(0, w - 1) as usize;
                wall_z[c] < z
            });
            if blocked {
                continue;
            }
            vis.push((z, p, xc, top, ph, fr.lap * 10_000 + pi as u32 + 1));
        }
        // Far to near, so nearer people overdraw farther ones.
        vis.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut boxes = Vec::with_capacity(vis.len());
        for &(z, p, xc, top, ph, id) in &vis {
            let sw = if id == 0 {
                1.0
            } else {
                (2.0 * PI * 1.8 * fr.t_lap + p.phase).sin()
            };
            let leg = p.stride * sw.abs().max(if p.v == 0.0 { 1.0 } else { 0.0 });
            let arm = p.arms * (0.5 + 0.5 * sw.abs());
            let bw = 0.41 * ph;
            let (x0, x1) = (
                (xc - bw / 2.0 - 2.0) as i64,
                (xc + bw / 2.0 + 2.0) as i64 + 1,
            );
            let (y0, y1) = (top as i64, (top + ph) as i64 + 1);
            for yy in y0.max(0)..y1.min(h) {
                let b = (yy as f64 + 0.5 - top) / ph;
                for xx in x0.max(0)..x1.min(w) {
                    let i = (yy * w + xx) as usize;
                    if (zbuf[i] as f64) < z {
                        continue;
                    }
                    let a = (xx as f64 + 0.5 - xc) / ph;
                    let c = match &p.prop {
                        Some(pr) => prop_color(pr, a, b),
                        None => person_color(p, a, b, leg, arm),
                    };
                    if let Some(c) = c {
                        let shade = 1.05 - 0.25 * b;
                        rgb[i] = [c[0] * shade, c[1] * shade, c[2] * shade];
                    }
                }
            }
            if id == 0 {
                continue; // a decoy: not a person, no box
            }
            if self.cfg.unlabelled > 0.0
                && Rng::new(
                    self.cfg.seed ^ (u64::from(fr.frame) << 20),
                    400 + u64::from(id),
                )
                .f() < self.cfg.unlabelled
            {
                continue; // drawn, but the annotator skipped it in this frame
            }
            boxes.push(figure_box(fr.frame, xc, top, ph, id));
        }
        (boxes, decoy_boxes)
    }

    /// Renders every frame (in parallel) into `out` as the plain layout, atomically, and returns
    /// the route as [`Route::open`] reads it back.
    pub fn write(&self, out: &Path) -> Result<Route> {
        let tmp = tmp_sibling(out, "tmp");
        let _ = std::fs::remove_dir_all(&tmp);
        let fdir = tmp.join("frames");
        std::fs::create_dir_all(&fdir).map_err(io(&fdir))?;
        let r = (|| {
            let (boxes, decoys): (Vec<Vec<GtBox>>, Vec<Vec<GtBox>>) = (0..self.frames.len())
                .into_par_iter()
                .map(|i| {
                    let (img, b, d) = self.render_with_decoys(i);
                    let p = fdir.join(format!("{:06}.png", self.frames[i].frame));
                    write_png(&p, &img)?;
                    Ok((b, d))
                })
                .collect::<Result<Vec<_>>>()?
                .into_iter()
                .unzip();
            // The ground truth's format with a `kind` column; `track` is the decoy's number.
            let decoys: Vec<GtBox> = decoys.into_iter().flatten().collect();
            let mut d = Vec::new();
            placed_eval::write_gt_with(&mut d, &decoys, true, &["kind"], |i| {
                let t = decoys[i].track.unwrap_or(0);
                vec![self.decoy_kind(t as usize - 1).to_string()]
            })
            .expect("writing to memory");
            let dp = tmp.join("decoys.csv");
            std::fs::write(&dp, d).map_err(io(&dp))?;
            let route = Route {
                frames: self
                    .frames
                    .iter()
                    .map(|f| RouteFrame {
                        frame: f.frame,
                        lap: f.lap,
                        t: f.t,
                        pose: Some(f.pose),
                        path: fdir.join(format!("{:06}.png", f.frame)),
                    })
                    .collect(),
                gt: self
                    .frames
                    .iter()
                    .zip(boxes)
                    .filter(|(_, b)| !b.is_empty())
                    .map(|(f, b)| (f.frame, b))
                    .collect(),
            };
            route.write_csvs(&tmp)
        })();
        if let Err(e) = r {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
        replace_dir(&tmp, out)?;
        Route::open(out, None)
    }
}

fn write_png(p: &Path, img: &RgbImage) -> Result<()> {
    use image::ImageEncoder;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let file = std::fs::File::create(p).map_err(io(p))?;
    let mut w = std::io::BufWriter::new(file);
    PngEncoder::new_with_quality(&mut w, CompressionType::Fast, FilterType::Sub)
        .write_image(
            img.as_raw(),
            img.width(),
            img.height(),
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|source| Error::Image {
            path: p.to_path_buf(),
            source,
        })?;
    use std::io::Write;
    w.flush().map_err(io(p))
}

fn disc_color(dc: &Disc, b: f64, y: f64) -> Option<Rgb> {
    let rr = (b / dc.r).clamp(-1.0, 1.0);
    let round = 0.65 + 0.35 * (1.0 - rr * rr).sqrt() + 0.1 * rr;
    let c = dc.color;
    match dc.kind {
        DiscKind::Pole | DiscKind::Column | DiscKind::Bollard => {
            if y > dc.h {
                return None;
            }
            let mut c = c;
            if dc.kind == DiscKind::Bollard && y > dc.h - 0.12 {
                c = [220.0, 190.0, 40.0];
            }
            if dc.kind == DiscKind::Column && (y < 0.3 || y > dc.h - 0.3) {
                c = [c[0] * 0.85, c[1] * 0.85, c[2] * 0.85];
            }
            Some([c[0] * round, c[1] * round, c[2] * round])
        }
        DiscKind::Tree => {
            let trunk_r = 0.09 * dc.r;
            let crown_c = dc.h - dc.r * 0.9;
            let ry = dc.r * 0.9;
            if b.abs() < trunk_r && y < crown_c {
                let tr = (b / trunk_r).clamp(-1.0, 1.0);
                let s = 0.6 + 0.4 * (1.0 - tr * tr).sqrt();
                return Some([95.0 * s, 70.0 * s, 50.0 * s]);
            }
            let dy = (y - crown_c) / ry;
            if dy.abs() >= 1.0 {
                return None;
            }
            let rad = dc.r * (1.0 - dy * dy).sqrt();
            if b.abs() >= rad {
                return None;
            }
            let leaf = hash2((b * 8.0).floor() as i64, (y * 8.0).floor() as i64, dc.salt);
            if leaf < 0.08 {
                return None;
            }
            let v = (0.55 + 0.6 * leaf) * (0.8 + 0.2 * (1.0 - dy));
            Some([c[0] * v, c[1] * v, c[2] * v])
        }
    }
}

fn ground_color(g: V2) -> Rgb {
    let (tu, tv) = (g[0] / 0.8, g[1] / 0.8);
    let (fu, fv) = (tu - tu.floor(), tv - tv.floor());
    if fu < 0.04 || fv < 0.04 {
        return [95.0, 95.0, 98.0];
    }
    let n = hash2(tu.floor() as i64, tv.floor() as i64, 99);
    let v = 120.0 + 35.0 * n;
    [v, v * 0.98, v * 0.95]
}

fn pdist(p: V2, a: V2) -> f64 {
    let d = sub(p, a);
    dot(d, d).sqrt()
}

fn seg_dist(p: V2, a: V2, b: V2) -> f64 {
    let e = sub(b, a);
    let t = (dot(sub(p, a), e) / dot(e, e)).clamp(0.0, 1.0);
    let q = [a[0] + t * e[0] - p[0], a[1] + t * e[1] - p[1]];
    dot(q, q).sqrt()
}

/// The box of a figure of height `ph` px whose top is `top` and axis `xc` (the toolbox's
/// convention: 0.41 of the height wide, centred) in frame `frame`, rounded to hundredths of a
/// pixel.
fn figure_box(frame: u32, xc: f64, top: f64, ph: f64, track: u32) -> GtBox {
    let r2 = |v: f64| (v * 100.0).round() / 100.0;
    let bw = 0.41 * ph;
    GtBox {
        frame: frame.into(),
        x: r2(xc - bw / 2.0),
        y: r2(top),
        w: r2(bw),
        h: r2(ph),
        ignore: false,
        track: Some(track),
    }
}

/// A prop's colour at (a, b) (as [`person_color`]); None outside the figure.
fn prop_color(pr: &Prop, a: f64, b: f64) -> Option<Rgb> {
    let (da, db) = (a.abs(), (b - pr.head_y).abs());
    let in_head = if pr.head_square {
        da < pr.head_r && db < pr.head_r
    } else {
        da * da + db * db < pr.head_r * pr.head_r
    };
    if in_head {
        return Some(pr.head_col);
    }
    // A neck joins the head to the body.
    if b > pr.head_y && b < pr.body_top + 0.01 && da < 0.022 {
        return Some(pr.base_col);
    }
    if (pr.body_top..=pr.body_bottom).contains(&b) {
        let t = (b - pr.body_top) / (pr.body_bottom - pr.body_top);
        if da < pr.body_half + pr.taper * t {
            return Some(pr.body_col);
        }
    }
    if b > pr.body_bottom && b <= 1.0 {
        let on = if pr.two_legs {
            (da - 0.05).abs() < pr.base_half.min(0.045)
        } else {
            da < pr.base_half
        };
        if on {
            return Some(pr.base_col);
        }
    }
    None
}

/// The person's colour at (a, b): a horizontal from the centre and b down from the top of the
/// head, both in units of the person's height; None outside the figure.
fn person_color(p: &Person, a: f64, b: f64, leg: f64, arm: f64) -> Option<Rgb> {
    let q = [a, b];
    // Head and hair.
    let hd = [0.0, 0.065];
    let dh = pdist(q, hd);
    if dh < 0.062 {
        return Some(if b < 0.045 || (dh > 0.05 && b < 0.08) {
            p.hair
        } else {
            p.skin
        });
    }
    // Legs from the hips, swinging by `leg` radians.
    let hip_y = 0.52;
    let len = 0.46;
    for (hx, ang) in [(-0.045, -leg), (0.045, leg)] {
        let hip = [hx, hip_y];
        let foot = [hx + len * ang.sin(), hip_y + len * ang.cos()];
        let d = seg_dist(q, hip, foot);
        if d < 0.042 {
            return Some(if b > 0.96 {
                [30.0, 28.0, 26.0]
            } else {
                p.trousers
            });
        }
    }
    // Torso: shoulders to hips, tapering.
    if (0.125..=0.56).contains(&b) {
        let t = (b - 0.125) / 0.435;
        let half = 0.105 - 0.025 * t;
        if a.abs() < half {
            return Some(if b > 0.5 {
                [p.trousers[0], p.trousers[1], p.trousers[2]]
            } else {
                p.shirt
            });
        }
    }
    // Neck.
    if (0.11..0.14).contains(&b) && a.abs() < 0.025 {
        return Some(p.skin);
    }
    // Arms hanging from the shoulders, angled out by `arm` radians.
    for (sx, sgn) in [(-0.095, -1.0), (0.095, 1.0)] {
        let sh = [sx, 0.16];
        let hand = [sx + sgn * 0.34 * arm.sin(), 0.16 + 0.34 * arm.cos()];
        let d = seg_dist(q, sh, hand);
        if d < 0.03 {
            let along = pdist(q, sh);
            return Some(if along > 0.3 {
                p.skin
            } else {
                let k = 0.85;
                [p.shirt[0] * k, p.shirt[1] * k, p.shirt[2] * k]
            });
        }
    }
    None
}

/// Generates the route for `cfg` and writes it to `out` (see [`Synth::write`]).
pub fn generate(cfg: &SynthConfig, out: &Path) -> Result<Route> {
    Synth::new(cfg)?.write(out)
}
