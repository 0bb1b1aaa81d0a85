//! Deterministic synthetic frames for benchmarks and tests: textured ground and sky, vertical
//! structures and a few person-like figures, with no file from outside the repository.

use placed_detector::image::RgbImage;

/// A tiny deterministic PRNG (SplitMix64).
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// Seeded generator.
    pub fn new(seed: u64) -> Rng {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `[0, 1)`.
    pub fn f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    /// Uniform in `[a, b)`.
    pub fn range(&mut self, a: f32, b: f32) -> f32 {
        a + (b - a) * self.f32()
    }
}

fn fill_rect(img: &mut RgbImage, x0: f32, y0: f32, x1: f32, y1: f32, c: [u8; 3]) {
    let (w, h) = (img.width as i64, img.height as i64);
    let (xa, xb) = (
        (x0.round() as i64).clamp(0, w),
        (x1.round() as i64).clamp(0, w),
    );
    let (ya, yb) = (
        (y0.round() as i64).clamp(0, h),
        (y1.round() as i64).clamp(0, h),
    );
    for y in ya..yb {
        for x in xa..xb {
            let i = 3 * (y as usize * img.width + x as usize);
            img.data[i..i + 3].copy_from_slice(&c);
        }
    }
}

fn fill_ellipse(img: &mut RgbImage, cx: f32, cy: f32, rx: f32, ry: f32, c: [u8; 3]) {
    let (w, h) = (img.width as i64, img.height as i64);
    for y in ((cy - ry).floor() as i64).max(0)..((cy + ry).ceil() as i64).min(h) {
        for x in ((cx - rx).floor() as i64).max(0)..((cx + rx).ceil() as i64).min(w) {
            let (dx, dy) = ((x as f32 + 0.5 - cx) / rx, (y as f32 + 0.5 - cy) / ry);
            if dx * dx + dy * dy <= 1.0 {
                let i = 3 * (y as usize * img.width + x as usize);
                img.data[i..i + 3].copy_from_slice(&c);
            }
        }
    }
}

/// Draws a simple standing figure whose feet are at `(cx, foot)` and which is `height` tall.
pub fn draw_person(img: &mut RgbImage, cx: f32, foot: f32, height: f32, rng: &mut Rng) {
    let top = foot - height;
    let head = height * 0.13;
    let skin = [
        (170.0 + rng.range(-30.0, 40.0)) as u8,
        (130.0 + rng.range(-30.0, 30.0)) as u8,
        (105.0 + rng.range(-30.0, 30.0)) as u8,
    ];
    let shirt = [
        (rng.f32() * 255.0) as u8,
        (rng.f32() * 255.0) as u8,
        (rng.f32() * 255.0) as u8,
    ];
    let legs = [
        (rng.f32() * 120.0) as u8,
        (rng.f32() * 120.0) as u8,
        (rng.f32() * 160.0) as u8,
    ];
    let bw = height * 0.26;
    fill_ellipse(img, cx, top + head * 0.55, head * 0.42, head * 0.55, skin);
    fill_rect(
        img,
        cx - bw / 2.0,
        top + head,
        cx + bw / 2.0,
        top + height * 0.55,
        shirt,
    );
    fill_rect(
        img,
        cx - bw / 2.0 - height * 0.06,
        top + head * 1.1,
        cx - bw / 2.0,
        top + height * 0.5,
        shirt,
    );
    fill_rect(
        img,
        cx + bw / 2.0,
        top + head * 1.1,
        cx + bw / 2.0 + height * 0.06,
        top + height * 0.5,
        shirt,
    );
    let stride = rng.range(-0.08, 0.08) * height;
    fill_rect(
        img,
        cx - bw / 2.0 + stride.min(0.0),
        top + height * 0.55,
        cx - height * 0.015,
        foot,
        legs,
    );
    fill_rect(
        img,
        cx + height * 0.015,
        top + height * 0.55,
        cx + bw / 2.0 + stride.max(0.0),
        foot,
        legs,
    );
}

/// A `width x height` street-like frame with `n_people` figures; returns the frame and the
/// figures' boxes `(x, y, w, h)` (the toolbox's person box: 0.41 of the height wide).
pub fn frame(width: usize, height: usize, seed: u64, n_people: usize) -> (RgbImage, Vec<[f32; 4]>) {
    let mut rng = Rng::new(seed);
    let mut img = RgbImage {
        width,
        height,
        data: vec![0; width * height * 3],
    };
    let horizon = height as f32 * rng.range(0.35, 0.5);
    let (sky, ground) = ([150u8, 180, 215], [110u8, 105, 95]);
    for y in 0..height {
        let base = if (y as f32) < horizon { sky } else { ground };
        for x in 0..width {
            let i = 3 * (y * width + x);
            let n = ((rng.next_u64() & 31) as i16) - 16;
            for (px, &b) in img.data[i..i + 3].iter_mut().zip(&base) {
                *px = (b as i16 + n).clamp(0, 255) as u8;
            }
        }
    }
    // Buildings, poles and bollards: the vertical structures a generic detector confuses.
    for _ in 0..6 {
        let x = rng.range(0.0, width as f32);
        let bw = rng.range(40.0, 160.0);
        let top = horizon - rng.range(30.0, horizon.max(31.0));
        let c = [
            (rng.range(60.0, 200.0)) as u8,
            (rng.range(60.0, 180.0)) as u8,
            (rng.range(60.0, 170.0)) as u8,
        ];
        fill_rect(&mut img, x, top, x + bw, horizon, c);
        for k in 0..4 {
            let wy = top + 10.0 + k as f32 * 25.0;
            fill_rect(&mut img, x + 8.0, wy, x + bw * 0.4, wy + 12.0, [40, 50, 70]);
        }
    }
    for _ in 0..5 {
        let x = rng.range(0.0, width as f32);
        let ph = rng.range(60.0, height as f32 * 0.6);
        let foot = rng.range(horizon + 10.0, height as f32);
        fill_rect(
            &mut img,
            x,
            foot - ph,
            x + rng.range(4.0, 12.0),
            foot,
            [70, 70, 75],
        );
    }
    let mut boxes = Vec::new();
    for _ in 0..n_people {
        let foot = rng.range(horizon + 20.0, height as f32 - 2.0);
        let ph = (foot - horizon) * rng.range(0.7, 1.1) + 40.0;
        let cx = rng.range(ph * 0.3, width as f32 - ph * 0.3);
        draw_person(&mut img, cx, foot, ph, &mut rng);
        boxes.push([cx - 0.205 * ph, foot - ph, 0.41 * ph, ph]);
    }
    (img, boxes)
}

#[cfg(test)]
mod tests {
    #[test]
    fn deterministic() {
        let (a, ba) = super::frame(160, 120, 7, 2);
        let (b, bb) = super::frame(160, 120, 7, 2);
        assert_eq!(a, b);
        assert_eq!(ba, bb);
        let (c, _) = super::frame(160, 120, 8, 2);
        assert_ne!(a, c);
    }
}
