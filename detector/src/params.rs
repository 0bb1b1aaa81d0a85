//! Every engine parameter, named as in Dollar's toolbox (`chnsCompute.m`, `chnsPyramid.m`,
//! `acfTrain.m`), with the defaults that reproduce it.

/// Parameters of the ten ACF channels (`chnsCompute` defaults).
#[derive(Clone, Debug, PartialEq)]
pub struct ChnsParams {
    /// `shrink`: side of the square cell that every channel is aggregated over, in pixels.
    pub shrink: usize,
    /// `pColor.smooth`: radius of the triangle filter applied to LUV before anything else.
    pub color_smooth: f32,
    /// `pGradMag.normRad`: radius of the triangle filter that estimates local gradient energy.
    pub norm_rad: usize,
    /// `pGradMag.normConst`: constant added to that energy before dividing by it.
    pub norm_const: f32,
    /// `pGradHist.nOrients`: orientation bins over `[0, pi)`.
    pub n_orients: usize,
}

impl Default for ChnsParams {
    fn default() -> Self {
        ChnsParams {
            shrink: 4,
            color_smooth: 1.0,
            norm_rad: 5,
            norm_const: 0.005,
            n_orients: 6,
        }
    }
}

impl ChnsParams {
    /// Channels produced: 3 colour, 1 magnitude, `n_orients` histograms.
    pub fn n_channels(&self) -> usize {
        4 + self.n_orients
    }
}

/// Parameters of the fast feature pyramid (`chnsPyramid` as `acfTrain` sets it up).
#[derive(Clone, Debug, PartialEq)]
pub struct PyramidParams {
    /// Channel parameters used at every real scale.
    pub chns: ChnsParams,
    /// `nPerOct`: scales per octave.
    pub n_per_oct: usize,
    /// `nOctUp`: octaves above the original resolution (upsampling, for small people).
    pub n_oct_up: usize,
    /// `nApprox`: approximated scales between two real ones.
    pub n_approx: usize,
    /// `lambdas`: power-law exponents for colour, magnitude and histograms; `None` estimates them
    /// from the image as the toolbox does when `pPyramid.lambdas` is empty (trained models store
    /// fixed values).
    pub lambdas: Option<[f32; 3]>,
    /// `pad`: padding added around each scale, in pixels `[top/bottom, left/right]` (multiples
    /// of `shrink`); colour is replicated, gradients padded with zero.
    pub pad: [usize; 2],
    /// `minDs`: the smallest image size `[height, width]` a scale may have.
    pub min_ds: [usize; 2],
    /// `smooth`: radius of the triangle filter applied to every channel of every scale.
    pub smooth: f32,
}

impl Default for PyramidParams {
    fn default() -> Self {
        PyramidParams::for_model(&ModelGeometry::inria())
    }
}

impl PyramidParams {
    /// The pyramid `acfTrain` builds for a model: `minDs = modelDs`,
    /// `pad = ceil((modelDsPad - modelDs) / shrink / 2) * shrink`.
    pub fn for_model(g: &ModelGeometry) -> PyramidParams {
        let chns = ChnsParams {
            shrink: g.shrink,
            ..ChnsParams::default()
        };
        let s = g.shrink as f64;
        let pad_h = ((g.window_h - g.object_h) / s / 2.0).ceil() as usize * g.shrink;
        let pad_w = ((g.window_w - g.object_w) / s / 2.0).ceil() as usize * g.shrink;
        PyramidParams {
            chns,
            n_per_oct: 8,
            n_oct_up: 0,
            n_approx: 7,
            lambdas: None,
            pad: [pad_h, pad_w],
            min_ds: [g.object_h.ceil() as usize, g.object_w.ceil() as usize],
            smooth: 1.0,
        }
    }
}

/// The geometry of a sliding-window model: its window and the object box inside it.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelGeometry {
    /// `modelDsPad(2)`: window width in pixels (a multiple of `shrink`).
    pub window_w: f64,
    /// `modelDsPad(1)`: window height in pixels (a multiple of `shrink`).
    pub window_h: f64,
    /// `modelDs(2)`: width of the object box reported for a detection.
    pub object_w: f64,
    /// `modelDs(1)`: height of the object box.
    pub object_h: f64,
    /// Cell size in pixels.
    pub shrink: usize,
    /// `stride`: step between windows in pixels (the toolbox uses one cell).
    pub stride: usize,
}

impl ModelGeometry {
    /// The toolbox's INRIA model: a 64x128 window around a 41x100 person.
    pub fn inria() -> ModelGeometry {
        ModelGeometry {
            window_w: 64.0,
            window_h: 128.0,
            object_w: 41.0,
            object_h: 100.0,
            shrink: 4,
            stride: 4,
        }
    }
    /// The toolbox's Caltech model: a 32x64 window around a 20.5x50 person.
    pub fn caltech() -> ModelGeometry {
        ModelGeometry {
            window_w: 32.0,
            window_h: 64.0,
            object_w: 20.5,
            object_h: 50.0,
            shrink: 4,
            stride: 4,
        }
    }
    /// Window width in cells.
    pub fn cells_w(&self) -> usize {
        (self.window_w as usize) / self.shrink
    }
    /// Window height in cells.
    pub fn cells_h(&self) -> usize {
        (self.window_h as usize) / self.shrink
    }
    /// Checks that the geometry is usable: positive, window a multiple of `shrink`, object
    /// inside the window.
    pub fn validate(&self) -> Result<(), String> {
        let ok_num = |v: f64| v.is_finite() && v > 0.0;
        if self.shrink == 0 || self.stride == 0 {
            return Err("shrink and stride must be positive".into());
        }
        if !(ok_num(self.window_w)
            && ok_num(self.window_h)
            && ok_num(self.object_w)
            && ok_num(self.object_h))
        {
            return Err("window and object sizes must be positive and finite".into());
        }
        let s = self.shrink as f64;
        if self.window_w % s != 0.0 || self.window_h % s != 0.0 {
            return Err(format!(
                "window {}x{} is not a multiple of shrink {}",
                self.window_w, self.window_h, self.shrink
            ));
        }
        if self.object_w > self.window_w || self.object_h > self.window_h {
            return Err("the object box must fit inside the window".into());
        }
        if !self.stride.is_multiple_of(self.shrink) {
            return Err("stride must be a multiple of shrink".into());
        }
        Ok(())
    }
}
