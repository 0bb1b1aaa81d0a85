//! From a localisation event to a place model: a map frame id through a hash map, a pose
//! through a uniform grid over the map frames' poses (cells as large as the largest distance
//! accepted, so a query reads 3x3 cells). Built once at start; queries do not allocate.

use std::collections::HashMap;

/// Points `(x, y, block)` of one grid cell.
type Cell = Vec<(f64, f64, u32)>;

/// Nearest map frame by pose.
#[derive(Debug, Default)]
pub struct PoseIndex {
    cell: f64,
    grid: HashMap<(i64, i64), Cell>,
}

impl PoseIndex {
    /// An index over `(x, y, block)` points for queries up to `max_dist` metres.
    pub fn new(points: impl IntoIterator<Item = (f64, f64, u32)>, max_dist: f64) -> PoseIndex {
        let cell = max_dist.max(1e-3);
        let mut grid: HashMap<(i64, i64), Cell> = HashMap::new();
        for (x, y, b) in points {
            if x.is_finite() && y.is_finite() {
                grid.entry(Self::key(cell, x, y))
                    .or_default()
                    .push((x, y, b));
            }
        }
        PoseIndex { cell, grid }
    }

    fn key(cell: f64, x: f64, y: f64) -> (i64, i64) {
        ((x / cell).floor() as i64, (y / cell).floor() as i64)
    }

    /// Map frames indexed.
    pub fn len(&self) -> usize {
        self.grid.values().map(Vec::len).sum()
    }

    /// True when no frame has a pose.
    pub fn is_empty(&self) -> bool {
        self.grid.is_empty()
    }

    /// The nearest point within the index's distance: `(block, distance)`. Ties go to the
    /// smaller block (the earlier map frame), so results are deterministic.
    pub fn nearest(&self, x: f64, y: f64) -> Option<(u32, f64)> {
        if !(x.is_finite() && y.is_finite()) {
            return None;
        }
        let (kx, ky) = Self::key(self.cell, x, y);
        let mut best: Option<(u32, f64)> = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                let Some(v) = self.grid.get(&(kx + dx, ky + dy)) else {
                    continue;
                };
                for &(px, py, b) in v {
                    let d = ((px - x).powi(2) + (py - y).powi(2)).sqrt();
                    if d <= self.cell && best.is_none_or(|(bb, bd)| d < bd || (d == bd && b < bb)) {
                        best = Some((b, d));
                    }
                }
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_agrees_with_a_linear_scan() {
        let mut s = 12345u64;
        let mut r = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 200.0 - 100.0
        };
        let pts: Vec<(f64, f64, u32)> = (0..500).map(|i| (r(), r(), i + 1)).collect();
        let idx = PoseIndex::new(pts.iter().copied(), 7.5);
        assert_eq!(idx.len(), 500);
        for _ in 0..2000 {
            let (x, y) = (r() * 1.1, r() * 1.1);
            let want = pts
                .iter()
                .map(|&(px, py, b)| (b, ((px - x).powi(2) + (py - y).powi(2)).sqrt()))
                .filter(|&(_, d)| d <= 7.5)
                .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
            assert_eq!(idx.nearest(x, y), want);
        }
        assert_eq!(idx.nearest(f64::NAN, 0.0), None);
        assert_eq!(idx.nearest(1e9, 0.0), None);
    }
}
