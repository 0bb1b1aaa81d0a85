//! Serialised forms of the engine's parameter types, shared by the model file and the bank.

use placed_detector::params::{ChnsParams, ModelGeometry, PyramidParams};
use serde::{Deserialize, Serialize};

/// [`PyramidParams`] as stored (postcard).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredPyramid {
    /// `pChns.shrink`.
    pub shrink: u32,
    /// `pChns.pColor.smooth`.
    pub color_smooth: f32,
    /// `pChns.pGradMag.normRad`.
    pub norm_rad: u32,
    /// `pChns.pGradMag.normConst`.
    pub norm_const: f32,
    /// `pChns.pGradHist.nOrients`.
    pub n_orients: u32,
    /// `nPerOct`.
    pub n_per_oct: u32,
    /// `nOctUp` as stored (detection sets it from the smallest person to find).
    pub n_oct_up: u32,
    /// `nApprox`.
    pub n_approx: u32,
    /// `lambdas`, or none to estimate them per frame.
    pub lambdas: Option<[f32; 3]>,
    /// `pad` `[top/bottom, left/right]`.
    pub pad: [u32; 2],
    /// `minDs` `[h, w]`.
    pub min_ds: [u32; 2],
    /// `smooth`.
    pub smooth: f32,
}

impl From<&PyramidParams> for StoredPyramid {
    fn from(p: &PyramidParams) -> StoredPyramid {
        StoredPyramid {
            shrink: p.chns.shrink as u32,
            color_smooth: p.chns.color_smooth,
            norm_rad: p.chns.norm_rad as u32,
            norm_const: p.chns.norm_const,
            n_orients: p.chns.n_orients as u32,
            n_per_oct: p.n_per_oct as u32,
            n_oct_up: p.n_oct_up as u32,
            n_approx: p.n_approx as u32,
            lambdas: p.lambdas,
            pad: [p.pad[0] as u32, p.pad[1] as u32],
            min_ds: [p.min_ds[0] as u32, p.min_ds[1] as u32],
            smooth: p.smooth,
        }
    }
}

impl StoredPyramid {
    /// The engine's type, after checking the numbers a file could have wrong: positive
    /// shrink, octave and orientation counts, finite smoothing and lambdas.
    pub fn to_params(&self) -> Result<PyramidParams, String> {
        let finite = [self.color_smooth, self.norm_const, self.smooth]
            .iter()
            .chain(self.lambdas.iter().flatten())
            .all(|v| v.is_finite() && *v >= 0.0);
        if !finite {
            return Err("pyramid options hold a negative or non-finite number".into());
        }
        if self.shrink == 0 || self.n_per_oct == 0 || self.n_orients == 0 {
            return Err(
                "pyramid shrink, scales per octave and orientations must be positive".into(),
            );
        }
        if self.n_oct_up > 4 || self.n_orients > 32 || self.n_per_oct > 64 || self.norm_rad > 64 {
            return Err(format!(
                "implausible pyramid options: {} octaves up, {} orientations, {} scales per \
                 octave, normalisation radius {}",
                self.n_oct_up, self.n_orients, self.n_per_oct, self.norm_rad
            ));
        }
        Ok(PyramidParams {
            chns: ChnsParams {
                shrink: self.shrink as usize,
                color_smooth: self.color_smooth,
                norm_rad: self.norm_rad as usize,
                norm_const: self.norm_const,
                n_orients: self.n_orients as usize,
            },
            n_per_oct: self.n_per_oct as usize,
            n_oct_up: self.n_oct_up as usize,
            n_approx: self.n_approx as usize,
            lambdas: self.lambdas,
            pad: [self.pad[0] as usize, self.pad[1] as usize],
            min_ds: [self.min_ds[0] as usize, self.min_ds[1] as usize],
            smooth: self.smooth,
        })
    }
}

/// [`ModelGeometry`] plus the channel count, as stored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredGeometry {
    /// Window width, pixels.
    pub window_w: f64,
    /// Window height, pixels.
    pub window_h: f64,
    /// Object width, pixels.
    pub object_w: f64,
    /// Object height, pixels.
    pub object_h: f64,
    /// Cell size, pixels.
    pub shrink: u32,
    /// Window stride, pixels.
    pub stride: u32,
    /// Channels per cell.
    pub channels: u32,
}

impl StoredGeometry {
    /// The stored form of `g` with `channels` channels.
    pub fn new(g: &ModelGeometry, channels: usize) -> StoredGeometry {
        StoredGeometry {
            window_w: g.window_w,
            window_h: g.window_h,
            object_w: g.object_w,
            object_h: g.object_h,
            shrink: g.shrink as u32,
            stride: g.stride as u32,
            channels: channels as u32,
        }
    }

    /// The engine's geometry.
    pub fn geometry(&self) -> ModelGeometry {
        ModelGeometry {
            window_w: self.window_w,
            window_h: self.window_h,
            object_w: self.object_w,
            object_h: self.object_h,
            shrink: self.shrink as usize,
            stride: self.stride as usize,
        }
    }
}
