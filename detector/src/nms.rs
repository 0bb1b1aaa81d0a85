//! Greedy non-maximum suppression (`bbNms.m` with `type = 'maxg'`, `ovrDnm = 'min'`).
//!
//! Boxes are visited by decreasing score; each box still kept suppresses every later box whose
//! intersection divided by the *smaller* of the two areas exceeds `overlap` (0.65 in the
//! toolbox's detectors). Ties in score are broken by position, so the result does not depend on
//! the order boxes arrive in. Sorting is in place and unstable-by-key, so NMS allocates nothing.

/// A detection box in image coordinates: top-left corner, size, score.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Detection {
    /// Left edge, pixels.
    pub x: f32,
    /// Top edge, pixels.
    pub y: f32,
    /// Width, pixels.
    pub w: f32,
    /// Height, pixels.
    pub h: f32,
    /// Classifier score (higher is more confident).
    pub score: f32,
    /// Where it was scored: pyramid level (0 = largest scale).
    pub level: u32,
    /// Window position in that level: cell row of the window's top edge (padded map).
    pub row: u32,
    /// Window position in that level: cell column of the window's left edge (padded map).
    pub col: u32,
}

impl Detection {
    /// Area of the box.
    pub fn area(&self) -> f32 {
        self.w * self.h
    }

    /// Intersection area with another box (0 when disjoint).
    pub fn intersection(&self, o: &Detection) -> f32 {
        let iw = (self.x + self.w).min(o.x + o.w) - self.x.max(o.x);
        if iw <= 0.0 {
            return 0.0;
        }
        let ih = (self.y + self.h).min(o.y + o.h) - self.y.max(o.y);
        if ih <= 0.0 {
            return 0.0;
        }
        iw * ih
    }
}

fn order(a: &Detection, b: &Detection) -> std::cmp::Ordering {
    b.score
        .total_cmp(&a.score)
        .then(a.h.total_cmp(&b.h))
        .then(a.y.total_cmp(&b.y))
        .then(a.x.total_cmp(&b.x))
        .then(a.w.total_cmp(&b.w))
}

/// Greedy NMS in place: `dets` ends sorted by decreasing score, suppressed boxes removed.
/// `keep` is scratch (reused; grows to the number of boxes once).
pub fn nms_maxg(dets: &mut Vec<Detection>, overlap: f32, keep: &mut Vec<bool>) {
    dets.sort_unstable_by(order);
    let n = dets.len();
    keep.clear();
    keep.resize(n, true);
    for i in 0..n {
        if !keep[i] {
            continue;
        }
        let a = dets[i];
        let area_a = a.area();
        for j in i + 1..n {
            if !keep[j] {
                continue;
            }
            let b = &dets[j];
            let inter = a.intersection(b);
            if inter <= 0.0 {
                continue;
            }
            let denom = area_a.min(b.area());
            if inter / denom > overlap {
                keep[j] = false;
            }
        }
    }
    let mut k = 0;
    dets.retain(|_| {
        let r = keep[k];
        k += 1;
        r
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn d(x: f32, y: f32, w: f32, h: f32, s: f32) -> Detection {
        Detection {
            x,
            y,
            w,
            h,
            score: s,
            ..Default::default()
        }
    }

    #[test]
    fn suppresses_by_min_area_overlap() {
        // A small box inside a big one is suppressed even though IoU is small.
        let mut v = vec![
            d(0.0, 0.0, 100.0, 200.0, 1.0),
            d(10.0, 10.0, 20.0, 40.0, 0.5),
            d(300.0, 0.0, 10.0, 10.0, 0.2),
        ];
        let mut keep = Vec::new();
        nms_maxg(&mut v, 0.65, &mut keep);
        assert_eq!(v.len(), 2);
        assert_eq!(v[0].score, 1.0);
        assert_eq!(v[1].score, 0.2);
    }

    #[test]
    fn greedy_suppressed_boxes_do_not_suppress() {
        // b overlaps a (suppressed), c overlaps b but not a: c survives (greedy 'maxg').
        let mut v = vec![
            d(0.0, 0.0, 10.0, 10.0, 3.0),
            d(3.0, 0.0, 10.0, 10.0, 2.0),
            d(6.0, 0.0, 10.0, 10.0, 1.0),
        ];
        let mut keep = Vec::new();
        nms_maxg(&mut v, 0.65, &mut keep);
        assert_eq!(
            v.iter().map(|d| d.score).collect::<Vec<_>>(),
            vec![3.0, 1.0]
        );
    }

    #[test]
    fn order_independent() {
        let base = vec![
            d(0.0, 0.0, 10.0, 10.0, 1.0),
            d(1.0, 1.0, 10.0, 10.0, 1.0),
            d(50.0, 1.0, 10.0, 10.0, 0.5),
        ];
        let mut a = base.clone();
        let mut b: Vec<_> = base.into_iter().rev().collect();
        let mut keep = Vec::new();
        nms_maxg(&mut a, 0.65, &mut keep);
        nms_maxg(&mut b, 0.65, &mut keep);
        assert_eq!(a, b);
    }
}
