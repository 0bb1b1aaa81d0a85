//! GIST global image descriptors (Oliva & Torralba 2001), as computed by the LEAR / Torralba
//! reference code (`LMgist.m`, `prefilt`, `createGabor`, `gistGabor`; Douze et al. 2009), for
//! appearance-based place definitions and localisation.
//!
//! # What [`gist`] computes, step by step
//! 1. **Grey**: Rec. 601 luma `0.299 R + 0.587 G + 0.114 B` (MATLAB's `rgb2gray` weights).
//! 2. **Resize and crop** (`imresizecrop`): scaled so that the *shorter* side is
//!    [`GistParams::image_size`] (128), then the centre `128 x 128` square is cut out. The
//!    resampling is separable linear interpolation with the kernel widened by the reduction
//!    factor when shrinking (MATLAB `imresize(..., 'bilinear')` with its default antialiasing).
//! 3. **Range**: shifted and scaled to `[0, 255]` (`img - min`, `255 * img / max`), as `LMgist`.
//! 4. **Prefilter** (`prefilt`, `fc = 4`): `log(img + 1)`, symmetric padding by 5 pixels, then
//!    whitening `out = img - lowpass(img)` and local contrast normalisation
//!    `out / (0.2 + sqrt(|lowpass(out^2)|))`, where `lowpass` multiplies the 2-D DFT by
//!    `exp(-(fx^2 + fy^2) / s1^2)`, `s1 = fc / sqrt(ln 2)` (integer frequencies `fx, fy` in
//!    `[-n/2, n/2)`), and the padding is cropped off again.
//! 5. **Gabor bank** (`createGabor`, `orientationsPerScale = [8 8 8 8]`): the prefiltered image
//!    is padded symmetrically by [`GistParams::boundary_extension`] (32) to `n = 192`, and for
//!    scale `s` and orientation `j` of `o` the transfer function
//!    `exp(-3.5 (fr / (n f_s) - 1)^2 - 2 pi (16 o^2 / 32^2) theta^2)`, `f_s = 0.3 / 1.85^s`,
//!    `theta` the frequency angle minus `pi j / o` wrapped to `(-pi, pi]`, is applied in the
//!    frequency domain; the magnitude `|ifft2(...)|` of the (one-sided, hence complex) response
//!    is cropped back to `128 x 128`.
//! 6. **Pooling** (`downN`): the magnitude is averaged over a `4 x 4` grid of `32 x 32` blocks.
//!
//! The descriptor is filter-major (scale-major, then orientation), and within a filter the 16
//! block means are in MATLAB's column-major order (`bx * 4 + by`), as LEAR's: `4 * 8 * 16 = 512`
//! floats for the defaults.
//!
//! # Simplifications relative to LEAR
//! - One grey channel only (LEAR's colour GIST concatenates three channel descriptors, 960-d for
//!   its own defaults); luma rather than `LMgist`'s channel mean.
//! - The DFTs are this module's own mixed-radix FFT in `f64` (sizes 138 and 192 are not powers of
//!   two; radix 2, 3 and a direct DFT for any remaining prime factor), so values agree with
//!   MATLAB's `fft2` to rounding, not bit for bit; the descriptor is returned as `f32`.
//! - The antialiased resize is close to, but not bit-identical with, MATLAB's `imresize`.
//!
//! Everything is deterministic: no threads inside one descriptor, fixed summation order.

use placed_detector::image::RgbImage;

/// Parameters of the GIST descriptor; [`Default`] is LEAR's.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GistParams {
    /// Side of the square the image is resized and cropped to (LEAR: 128).
    pub image_size: usize,
    /// Number of orientations at each scale, finest scale first (LEAR: `[8, 8, 8, 8]`).
    pub orientations_per_scale: Vec<usize>,
    /// The response magnitudes are averaged over a `number_blocks x number_blocks` grid (LEAR: 4).
    pub number_blocks: usize,
    /// Cut-off of the prefilter's Gaussian, in cycles per image (LEAR: 4).
    pub fc_prefilt: f64,
    /// Symmetric padding before the Gabor filtering, in pixels (LEAR: 32).
    pub boundary_extension: usize,
}

impl Default for GistParams {
    fn default() -> Self {
        GistParams {
            image_size: 128,
            orientations_per_scale: vec![8, 8, 8, 8],
            number_blocks: 4,
            fc_prefilt: 4.0,
            boundary_extension: 32,
        }
    }
}

impl GistParams {
    /// Length of the descriptor: `sum(orientations_per_scale) * number_blocks^2` (512 by default).
    pub fn descriptor_len(&self) -> usize {
        self.orientations_per_scale.iter().sum::<usize>() * self.number_blocks * self.number_blocks
    }
}

/// A single-channel `f32` image, row-major, `width * height` values.
#[derive(Clone, Debug, PartialEq)]
pub struct GreyImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Values, row after row (luma in `[0, 255]` for [`GreyImage::from_rgb`]).
    pub data: Vec<f32>,
}

impl GreyImage {
    /// Rec. 601 luma `0.299 R + 0.587 G + 0.114 B`, in `[0, 255]`.
    pub fn from_rgb(img: &RgbImage) -> GreyImage {
        let data = img
            .data
            .chunks_exact(3)
            .map(|p| 0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32)
            .collect();
        GreyImage {
            width: img.width,
            height: img.height,
            data,
        }
    }

    /// Resized to `width x height` (aspect ratio not kept) by separable linear interpolation,
    /// the kernel widened by the reduction factor when shrinking (antialiased, as MATLAB's
    /// `imresize(..., 'bilinear')`). Pixel centres are aligned (`x_src = (x + 0.5) / s - 0.5`),
    /// borders replicated.
    ///
    /// # Panics
    /// If either size, or this image's, is zero.
    pub fn resize(&self, width: usize, height: usize) -> GreyImage {
        assert!(width > 0 && height > 0 && self.width > 0 && self.height > 0);
        let wx = resample_weights(self.width, width);
        let wy = resample_weights(self.height, height);
        // Horizontal pass: self.height x width.
        let mut tmp = vec![0f32; self.height * width];
        for y in 0..self.height {
            let row = &self.data[y * self.width..(y + 1) * self.width];
            for (x, (start, ws)) in wx.iter().enumerate() {
                tmp[y * width + x] = ws
                    .iter()
                    .enumerate()
                    .map(|(k, &w)| w * row[start + k])
                    .sum();
            }
        }
        // Vertical pass.
        let mut data = vec![0f32; height * width];
        for (y, (start, ws)) in wy.iter().enumerate() {
            let out = &mut data[y * width..(y + 1) * width];
            for (k, &w) in ws.iter().enumerate() {
                let src = &tmp[(start + k) * width..(start + k + 1) * width];
                for (o, &s) in out.iter_mut().zip(src) {
                    *o += w * s;
                }
            }
        }
        GreyImage {
            width,
            height,
            data,
        }
    }

    /// LEAR's `imresizecrop`: scaled so that the shorter side is `size`, then the centre
    /// `size x size` square.
    pub fn resize_crop(&self, size: usize) -> GreyImage {
        let s = (size as f64 / self.width as f64).max(size as f64 / self.height as f64);
        let w = ((self.width as f64 * s).round() as usize).max(size);
        let h = ((self.height as f64 * s).round() as usize).max(size);
        let r = self.resize(w, h);
        let (x0, y0) = ((w - size) / 2, (h - size) / 2);
        let mut data = Vec::with_capacity(size * size);
        for y in 0..size {
            let start = (y0 + y) * w + x0;
            data.extend_from_slice(&r.data[start..start + size]);
        }
        GreyImage {
            width: size,
            height: size,
            data,
        }
    }
}

/// For each output sample, the first source index and normalised weights (borders replicated by
/// folding clamped taps into the edge samples).
fn resample_weights(src: usize, dst: usize) -> Vec<(usize, Vec<f32>)> {
    let scale = dst as f64 / src as f64;
    let support = if scale < 1.0 { 1.0 / scale } else { 1.0 };
    (0..dst)
        .map(|x| {
            let c = (x as f64 + 0.5) / scale - 0.5;
            let lo = (c - support).floor() as isize;
            let hi = (c + support).ceil() as isize;
            let first = lo.clamp(0, src as isize - 1) as usize;
            let last = hi.clamp(0, src as isize - 1) as usize;
            let mut ws = vec![0f64; last - first + 1];
            for j in lo..=hi {
                let w = 1.0 - ((j as f64 - c).abs() / support);
                if w > 0.0 {
                    let idx = j.clamp(0, src as isize - 1) as usize;
                    ws[idx - first] += w;
                }
            }
            let total: f64 = ws.iter().sum();
            (first, ws.iter().map(|w| (w / total) as f32).collect())
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// FFT: recursive mixed-radix Cooley-Tukey (decimation in time) over f64 complex numbers.

#[derive(Clone, Copy, Debug, Default)]
struct C64 {
    re: f64,
    im: f64,
}

impl C64 {
    #[inline]
    fn mul(self, o: C64) -> C64 {
        C64 {
            re: self.re * o.re - self.im * o.im,
            im: self.re * o.im + self.im * o.re,
        }
    }
    #[inline]
    fn add(self, o: C64) -> C64 {
        C64 {
            re: self.re + o.re,
            im: self.im + o.im,
        }
    }
    #[inline]
    fn conj(self) -> C64 {
        C64 {
            re: self.re,
            im: -self.im,
        }
    }
    #[inline]
    fn norm(self) -> f64 {
        self.re.hypot(self.im)
    }
}

/// A 1-D forward DFT of one size, `X_k = sum_j x_j exp(-2 pi i j k / n)`.
#[derive(Clone, Debug)]
struct Fft {
    n: usize,
    factors: Vec<usize>,
    twiddles: Vec<C64>,
}

impl Fft {
    fn new(n: usize) -> Fft {
        let mut factors = Vec::new();
        let mut m = n;
        for p in [4usize, 2, 3] {
            while m.is_multiple_of(p) {
                factors.push(p);
                m /= p;
            }
        }
        let mut p = 5;
        while m > 1 {
            while m.is_multiple_of(p) {
                factors.push(p);
                m /= p;
            }
            p += 2;
        }
        let twiddles = (0..n)
            .map(|k| {
                let a = -2.0 * std::f64::consts::PI * k as f64 / n as f64;
                C64 {
                    re: a.cos(),
                    im: a.sin(),
                }
            })
            .collect();
        Fft {
            n,
            factors,
            twiddles,
        }
    }

    /// Forward transform of `x` (length `n`) into `out`.
    fn forward(&self, x: &[C64], out: &mut [C64]) {
        debug_assert!(x.len() == self.n && out.len() == self.n);
        self.rec(x, 1, out, self.n, &self.factors, 1);
    }

    fn rec(&self, x: &[C64], xs: usize, out: &mut [C64], n: usize, factors: &[usize], ts: usize) {
        if n == 1 {
            out[0] = x[0];
            return;
        }
        let p = factors[0];
        let m = n / p;
        for r in 0..p {
            self.rec(
                &x[r * xs..],
                xs * p,
                &mut out[r * m..(r + 1) * m],
                m,
                &factors[1..],
                ts * p,
            );
        }
        // Butterflies: X[k + q m] = sum_r W_n^{r (k + q m)} Y_r[k].
        let tw = |e: usize| self.twiddles[(e % n) * ts];
        let mut y = [C64::default(); 64];
        let mut big = Vec::new();
        let ybuf: &mut [C64] = if p <= 64 {
            &mut y[..p]
        } else {
            big.resize(p, C64::default());
            &mut big
        };
        for k in 0..m {
            for r in 0..p {
                // r * k < p * m = n: no reduction needed.
                ybuf[r] = out[r * m + k].mul(self.twiddles[r * k * ts]);
            }
            match p {
                2 => {
                    let (a, b) = (ybuf[0], ybuf[1]);
                    out[k] = a.add(b);
                    out[k + m] = C64 {
                        re: a.re - b.re,
                        im: a.im - b.im,
                    };
                }
                4 => {
                    let (a, b, c, d) = (ybuf[0], ybuf[1], ybuf[2], ybuf[3]);
                    let (s0, d0) = (
                        a.add(c),
                        C64 {
                            re: a.re - c.re,
                            im: a.im - c.im,
                        },
                    );
                    let (s1, d1) = (
                        b.add(d),
                        C64 {
                            re: b.re - d.re,
                            im: b.im - d.im,
                        },
                    );
                    // -i * d1
                    let md1 = C64 {
                        re: d1.im,
                        im: -d1.re,
                    };
                    out[k] = s0.add(s1);
                    out[k + m] = d0.add(md1);
                    out[k + 2 * m] = C64 {
                        re: s0.re - s1.re,
                        im: s0.im - s1.im,
                    };
                    out[k + 3 * m] = C64 {
                        re: d0.re - md1.re,
                        im: d0.im - md1.im,
                    };
                }
                _ => {
                    for q in 0..p {
                        let mut acc = C64::default();
                        for (r, &v) in ybuf.iter().enumerate() {
                            acc = acc.add(v.mul(tw(r * q * m)));
                        }
                        out[k + q * m] = acc;
                    }
                }
            }
        }
    }
}

/// In-place 2-D DFT of a row-major `h x w` array (forward, or inverse with the `1 / (h w)`).
fn fft2(data: &mut [C64], w: usize, h: usize, fw: &Fft, fh: &Fft, inverse: bool) {
    let conj_all = |d: &mut [C64]| d.iter_mut().for_each(|v| *v = v.conj());
    if inverse {
        conj_all(data);
    }
    let mut buf = vec![C64::default(); w.max(h)];
    let mut col = vec![C64::default(); h];
    for row in data.chunks_exact_mut(w) {
        fw.forward(row, &mut buf[..w]);
        row.copy_from_slice(&buf[..w]);
    }
    for x in 0..w {
        for y in 0..h {
            col[y] = data[y * w + x];
        }
        fh.forward(&col, &mut buf[..h]);
        for y in 0..h {
            data[y * w + x] = buf[y];
        }
    }
    if inverse {
        let s = 1.0 / (w * h) as f64;
        data.iter_mut().for_each(|v| {
            *v = C64 {
                re: v.re * s,
                im: -v.im * s,
            }
        });
    }
}

/// Inverse 2-D DFT of a square `n x n` array, exact only on `rows` (the other rows are left
/// column-transformed only): columns first, then just the rows the caller keeps.
fn ifft2_rows(
    data: &mut [C64],
    n: usize,
    rows: std::ops::Range<usize>,
    f: &Fft,
    col: &mut [C64],
    tmp: &mut [C64],
) {
    // ifft(X) = conj(fft(conj(X))) / n, per axis.
    for x in 0..n {
        for y in 0..n {
            col[y] = data[y * n + x].conj();
        }
        f.forward(col, tmp);
        for y in rows.clone() {
            data[y * n + x] = tmp[y];
        }
    }
    let s = 1.0 / (n * n) as f64;
    for y in rows {
        let row = &mut data[y * n..(y + 1) * n];
        // The column pass left fft(conj(.)); the row pass continues with it unconjugated.
        f.forward(row, tmp);
        for (r, t) in row.iter_mut().zip(tmp.iter()) {
            *r = C64 {
                re: t.re * s,
                im: -t.im * s,
            };
        }
    }
}

/// Integer frequency of DFT bin `k` of `n` (fftshift of `-n/2 .. n/2-1`).
fn freq(k: usize, n: usize) -> f64 {
    if k < n.div_ceil(2) {
        k as f64
    } else {
        k as f64 - n as f64
    }
}

/// Symmetric (MATLAB `'symmetric'`, edge repeated) padding of a square `n x n` by `pad`.
fn pad_symmetric(src: &[f64], n: usize, pad: usize) -> Vec<f64> {
    let m = n + 2 * pad;
    let idx = |i: isize| -> usize {
        let n = n as isize;
        let mut i = i;
        loop {
            if i < 0 {
                i = -i - 1;
            } else if i >= n {
                i = 2 * n - i - 1;
            } else {
                return i as usize;
            }
        }
    };
    let mut out = vec![0f64; m * m];
    for y in 0..m {
        let sy = idx(y as isize - pad as isize);
        for x in 0..m {
            out[y * m + x] = src[sy * n + idx(x as isize - pad as isize)];
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------

/// A GIST extractor with its filters and FFT plans precomputed: build once, describe many images
/// (it is `Sync`; share it across threads).
#[derive(Clone, Debug)]
pub struct Gist {
    params: GistParams,
    /// Prefilter Gaussian, `(size + 10)^2`, DFT order.
    prefilt_gauss: Vec<f64>,
    prefilt_fft: Fft,
    /// Gabor transfer functions, one `n x n` array each, DFT order.
    gabors: Vec<Vec<f64>>,
    gabor_fft: Fft,
}

/// Prefilter padding (LEAR's `w = 5`).
const PREFILT_PAD: usize = 5;

impl Gist {
    /// Precomputes the prefilter and the Gabor bank for `params`.
    ///
    /// # Panics
    /// If `image_size` or `number_blocks` is zero, `number_blocks > image_size`, or a scale has
    /// no orientations.
    pub fn new(params: &GistParams) -> Gist {
        let size = params.image_size;
        assert!(size > 0 && params.number_blocks > 0 && params.number_blocks <= size);
        assert!(params.orientations_per_scale.iter().all(|&o| o > 0));
        // Prefilter: n = size + 2 * 5, rounded up to even (LEAR pads 'post' to even).
        let np = size + 2 * PREFILT_PAD;
        let np = np + np % 2;
        let s1 = params.fc_prefilt / std::f64::consts::LN_2.sqrt();
        let mut prefilt_gauss = vec![0f64; np * np];
        for ky in 0..np {
            for kx in 0..np {
                let (fx, fy) = (freq(kx, np), freq(ky, np));
                prefilt_gauss[ky * np + kx] = (-(fx * fx + fy * fy) / (s1 * s1)).exp();
            }
        }
        // Gabor bank.
        let n = size + 2 * params.boundary_extension;
        let mut gabors = Vec::new();
        for (s, &o) in params.orientations_per_scale.iter().enumerate() {
            for j in 0..o {
                let p1 = 0.35;
                let p2 = 0.3 / 1.85f64.powi(s as i32);
                let p3 = 16.0 * (o * o) as f64 / (32.0 * 32.0);
                let p4 = std::f64::consts::PI / o as f64 * j as f64;
                let mut g = vec![0f64; n * n];
                for ky in 0..n {
                    for kx in 0..n {
                        let (fx, fy) = (freq(kx, n), freq(ky, n));
                        let fr = (fx * fx + fy * fy).sqrt();
                        let t = fy.atan2(fx);
                        let mut tr = t + p4;
                        if tr < -std::f64::consts::PI {
                            tr += 2.0 * std::f64::consts::PI;
                        } else if tr > std::f64::consts::PI {
                            tr -= 2.0 * std::f64::consts::PI;
                        }
                        let a = fr / n as f64 / p2 - 1.0;
                        g[ky * n + kx] =
                            (-10.0 * p1 * a * a - 2.0 * p3 * std::f64::consts::PI * tr * tr).exp();
                    }
                }
                gabors.push(g);
            }
        }
        Gist {
            params: params.clone(),
            prefilt_gauss,
            prefilt_fft: Fft::new(np),
            gabors,
            gabor_fft: Fft::new(n),
        }
    }

    /// The parameters this extractor was built with.
    pub fn params(&self) -> &GistParams {
        &self.params
    }

    /// The GIST descriptor of an RGB image (see the [module docs](self)).
    ///
    /// # Panics
    /// If the image has zero size.
    pub fn describe(&self, img: &RgbImage) -> Vec<f32> {
        self.describe_grey(&GreyImage::from_rgb(img))
    }

    /// The GIST descriptor of a grey image (any size; resized and cropped first).
    ///
    /// # Panics
    /// If the image has zero size.
    pub fn describe_grey(&self, img: &GreyImage) -> Vec<f32> {
        let size = self.params.image_size;
        let small = img.resize_crop(size);
        // Range to [0, 255].
        let mn = small.data.iter().cloned().fold(f32::INFINITY, f32::min) as f64;
        let mx = small
            .data
            .iter()
            .map(|&v| v as f64 - mn)
            .fold(0.0, f64::max);
        let scale = if mx > 0.0 { 255.0 / mx } else { 0.0 };
        let img: Vec<f64> = small
            .data
            .iter()
            .map(|&v| (v as f64 - mn) * scale)
            .collect();
        let pre = self.prefilter(&img);
        self.gabor_pool(&pre)
    }

    /// LEAR's `prefilt`: log, whitening, local contrast normalisation; `size x size` in and out.
    fn prefilter(&self, img: &[f64]) -> Vec<f64> {
        let size = self.params.image_size;
        let np = self.prefilt_fft.n;
        let logimg: Vec<f64> = img.iter().map(|v| (v + 1.0).ln()).collect();
        let sn = size + 2 * PREFILT_PAD;
        let padded = pad_symmetric(&logimg, size, PREFILT_PAD);
        // Pad 'post' symmetrically to the even size np (only when sn is odd).
        let mut x = vec![C64::default(); np * np];
        for y in 0..np {
            let sy = if y < sn { y } else { 2 * sn - y - 1 };
            for xx in 0..np {
                let sx = if xx < sn { xx } else { 2 * sn - xx - 1 };
                x[y * np + xx].re = padded[sy * sn + sx];
            }
        }
        let lowpass = |data: &mut [C64]| {
            fft2(data, np, np, &self.prefilt_fft, &self.prefilt_fft, false);
            for (v, &g) in data.iter_mut().zip(&self.prefilt_gauss) {
                v.re *= g;
                v.im *= g;
            }
            fft2(data, np, np, &self.prefilt_fft, &self.prefilt_fft, true);
        };
        let orig: Vec<f64> = x.iter().map(|v| v.re).collect();
        lowpass(&mut x);
        let out: Vec<f64> = orig.iter().zip(&x).map(|(o, l)| o - l.re).collect();
        let mut sq: Vec<C64> = out.iter().map(|v| C64 { re: v * v, im: 0.0 }).collect();
        lowpass(&mut sq);
        let mut res = Vec::with_capacity(size * size);
        for y in PREFILT_PAD..PREFILT_PAD + size {
            for xx in PREFILT_PAD..PREFILT_PAD + size {
                let i = y * np + xx;
                let localstd = sq[i].norm().sqrt();
                res.push(out[i] / (0.2 + localstd));
            }
        }
        res
    }

    /// LEAR's `gistGabor`: pad, filter in the frequency domain, magnitude, block means.
    fn gabor_pool(&self, pre: &[f64]) -> Vec<f32> {
        let size = self.params.image_size;
        let be = self.params.boundary_extension;
        let n = self.gabor_fft.n;
        let w = self.params.number_blocks;
        let padded = pad_symmetric(pre, size, be);
        let mut spec: Vec<C64> = padded.iter().map(|&re| C64 { re, im: 0.0 }).collect();
        fft2(&mut spec, n, n, &self.gabor_fft, &self.gabor_fft, false);
        // Block edges: fix(linspace(0, size, w + 1)).
        let edges: Vec<usize> = (0..=w).map(|b| b * size / w).collect();
        let mut desc = Vec::with_capacity(self.params.descriptor_len());
        let mut buf = vec![C64::default(); n * n];
        let (mut col, mut tmp) = (vec![C64::default(); n], vec![C64::default(); n]);
        for g in &self.gabors {
            for ((b, s), &gv) in buf.iter_mut().zip(&spec).zip(g) {
                *b = C64 {
                    re: s.re * gv,
                    im: s.im * gv,
                };
            }
            ifft2_rows(
                &mut buf,
                n,
                be..be + size,
                &self.gabor_fft,
                &mut col,
                &mut tmp,
            );
            for bx in 0..w {
                for by in 0..w {
                    let mut acc = 0f64;
                    for y in edges[by]..edges[by + 1] {
                        let row = &buf[(y + be) * n + be..(y + be) * n + be + size];
                        for v in &row[edges[bx]..edges[bx + 1]] {
                            acc += v.norm();
                        }
                    }
                    let count = (edges[by + 1] - edges[by]) * (edges[bx + 1] - edges[bx]);
                    desc.push((acc / count as f64) as f32);
                }
            }
        }
        desc
    }
}

/// The GIST descriptor of `img` with parameters `p` ([`GistParams::descriptor_len`] floats, 512
/// by default). Builds the filter bank on every call; to describe many images, build a [`Gist`]
/// once and call [`Gist::describe`].
///
/// # Panics
/// If the image has zero size or the parameters are degenerate (see [`Gist::new`]).
pub fn gist(img: &RgbImage, p: &GistParams) -> Vec<f32> {
    Gist::new(p).describe(img)
}

/// The `l2` distance between two GIST descriptors (accumulated in `f64`).
///
/// # Panics
/// If the lengths differ.
pub fn gist_distance(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len(), "GIST descriptors of different lengths");
    a.iter()
        .zip(b)
        .map(|(&x, &y)| {
            let d = x as f64 - y as f64;
            d * d
        })
        .sum::<f64>()
        .sqrt() as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fft_matches_direct_dft() {
        for n in [1usize, 2, 3, 4, 6, 8, 12, 23, 138, 192] {
            let x: Vec<C64> = (0..n)
                .map(|j| C64 {
                    re: (j as f64 * 0.7).sin(),
                    im: (j as f64 * 0.3).cos(),
                })
                .collect();
            let mut out = vec![C64::default(); n];
            Fft::new(n).forward(&x, &mut out);
            for (k, o) in out.iter().enumerate() {
                let mut acc = C64::default();
                for (j, v) in x.iter().enumerate() {
                    let a = -2.0 * std::f64::consts::PI * ((j * k) % n) as f64 / n as f64;
                    acc = acc.add(v.mul(C64 {
                        re: a.cos(),
                        im: a.sin(),
                    }));
                }
                assert!(
                    (acc.re - o.re).abs() < 1e-9 && (acc.im - o.im).abs() < 1e-9,
                    "n={n}"
                );
            }
        }
    }

    #[test]
    fn cropped_inverse_matches_full_inverse() {
        let n = 12;
        let f = Fft::new(n);
        let x: Vec<C64> = (0..n * n)
            .map(|j| C64 {
                re: (j as f64 * 0.37).sin(),
                im: (j as f64 * 0.11).cos(),
            })
            .collect();
        let mut full = x.clone();
        fft2(&mut full, n, n, &f, &f, true);
        let mut part = x.clone();
        let (mut col, mut tmp) = (vec![C64::default(); n], vec![C64::default(); n]);
        ifft2_rows(&mut part, n, 3..9, &f, &mut col, &mut tmp);
        for i in 3 * n..9 * n {
            assert!((full[i].re - part[i].re).abs() < 1e-12);
            assert!((full[i].im - part[i].im).abs() < 1e-12);
        }
        // And fft2 forward then inverse is the identity.
        let mut rt = x.clone();
        fft2(&mut rt, n, n, &f, &f, false);
        fft2(&mut rt, n, n, &f, &f, true);
        assert!(
            rt.iter()
                .zip(&x)
                .all(|(a, b)| (a.re - b.re).abs() < 1e-12 && (a.im - b.im).abs() < 1e-12)
        );
    }

    #[test]
    fn resize_preserves_constant() {
        let g = GreyImage {
            width: 7,
            height: 5,
            data: vec![3.0; 35],
        };
        for (w, h) in [(3, 2), (14, 10), (1, 1)] {
            assert!(g.resize(w, h).data.iter().all(|&v| (v - 3.0).abs() < 1e-5));
        }
    }
}
