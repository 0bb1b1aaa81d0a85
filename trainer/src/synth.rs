//! Synthetic training sets shaped like ACF windows, for tests and benchmarks: non-negative,
//! heavy-tailed features with per-feature scales and a per-sample contrast, positives that carry
//! a fixed template of raised and lowered features with a varying strength, and a fraction of
//! "hard" negatives that carry it weakly, so that the classes overlap partly.
//!
//! Two sets with the same `template_seed` and different `sample_seed`s are draws of one
//! distribution: their optimal models are close, as a place's and its neighbour's are.

use crate::rng::SplitMix64;
use crate::svm::Problem;

/// What to draw.
#[derive(Clone, Debug, PartialEq)]
pub struct AcfLike {
    /// Positives (label +1), the first rows.
    pub n_pos: usize,
    /// Negatives (label -1), after the positives.
    pub n_neg: usize,
    /// Features per sample.
    pub d: usize,
    /// Seed of the distribution (feature scales and the positive template).
    pub template_seed: u64,
    /// Seed of the samples.
    pub sample_seed: u64,
    /// Template strength of the positives: larger separates the classes more.
    pub separation: f32,
    /// Fraction of negatives that carry the template weakly.
    pub hard_fraction: f32,
}

impl AcfLike {
    /// `n_pos` positives and `n_neg` negatives of `d` features, with a separation that leaves
    /// the classes partly overlapping.
    pub fn new(n_pos: usize, n_neg: usize, d: usize) -> AcfLike {
        AcfLike {
            n_pos,
            n_neg,
            d,
            template_seed: 1,
            sample_seed: 2,
            separation: 0.6,
            hard_fraction: 0.15,
        }
    }

    /// Draws the set.
    pub fn generate(&self) -> Dataset {
        let d = self.d;
        let mut t = SplitMix64::new(self.template_seed ^ 0x5EED_7E3F_1A7E_0001);
        // Per-feature mean around 0.1, as ACF channel sums of a normalised image are.
        let scale: Vec<f32> = (0..d).map(|_| 0.1 * (0.5 + t.next_f32())).collect();
        let template: Vec<f32> = (0..d)
            .map(|_| {
                let u = t.next_f32();
                if u < 0.25 {
                    1.0
                } else if u < 0.40 {
                    -0.5
                } else {
                    0.0
                }
            })
            .collect();
        // The same class distance whatever `d`: the template's effect adds up over features.
        let sep = self.separation * (320.0 / d.max(1) as f32).sqrt();
        let n = self.n_pos + self.n_neg;
        let mut r = SplitMix64::new(self.sample_seed);
        let mut x = Vec::with_capacity(n * d);
        let mut y = Vec::with_capacity(n);
        for i in 0..n {
            let pos = i < self.n_pos;
            let strength = if pos {
                sep * (0.5 + r.next_f32())
            } else if r.next_f32() < self.hard_fraction {
                sep * r.next_f32()
            } else {
                0.0
            };
            let contrast = 0.8 + 0.4 * r.next_f32();
            for j in 0..d {
                // Gamma(4) / 4 noise (mean 1, coefficient of variation 0.5): non-negative,
                // skewed, like channel sums over a cell.
                let u = (1.0 - r.next_f64())
                    * (1.0 - r.next_f64())
                    * (1.0 - r.next_f64())
                    * (1.0 - r.next_f64());
                let g = (-0.25 * u.ln()) as f32;
                let v = scale[j] * contrast * g * (1.0 + strength * template[j]).max(0.0);
                x.push(v);
            }
            y.push(if pos { 1 } else { -1 });
        }
        Dataset { x, y, n, d }
    }
}

/// An owned training set.
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    /// `n * d` features, row-major.
    pub x: Vec<f32>,
    /// `n` labels.
    pub y: Vec<i8>,
    /// Samples.
    pub n: usize,
    /// Features per sample.
    pub d: usize,
}

impl Dataset {
    /// The set as a problem without bias feature.
    pub fn problem(&self) -> Problem<'_> {
        Problem::new(&self.x, self.n, self.d, &self.y)
    }

    /// Appends the rows of `other` (same `d`).
    pub fn extend(&mut self, other: &Dataset) {
        assert_eq!(self.d, other.d, "datasets of different widths");
        self.x.extend_from_slice(&other.x);
        self.y.extend_from_slice(&other.y);
        self.n += other.n;
    }
}
