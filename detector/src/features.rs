//! Planar multi-channel feature maps: the one layout every stage after colour conversion uses.
//!
//! Channel `c`, row `y`, column `x` lives at `data[c * plane + y * stride + x]`. Rows may be
//! padded (`stride >= width`) and planes may be padded (`plane >= stride * height`), so that a
//! buffer sized once for the largest frame can hold every smaller one without reallocating.

/// An owned planar feature map whose buffer only ever grows.
#[derive(Clone, Debug, Default)]
pub struct FeatureMap {
    data: Vec<f32>,
    width: usize,
    height: usize,
    channels: usize,
    stride: usize,
    plane: usize,
}

impl FeatureMap {
    /// An empty map with no storage.
    pub fn new() -> FeatureMap {
        FeatureMap::default()
    }

    /// A zero-filled map of the given shape, tightly packed.
    pub fn zeros(width: usize, height: usize, channels: usize) -> FeatureMap {
        let mut m = FeatureMap::new();
        m.reshape(width, height, channels);
        m
    }

    /// Sets the shape (tightly packed rows and planes), growing the buffer only if it is too small.
    /// Contents are unspecified afterwards (stale values from the previous shape may remain).
    pub fn reshape(&mut self, width: usize, height: usize, channels: usize) {
        let n = width * height * channels;
        if self.data.len() < n {
            self.data.resize(n, 0.0);
        }
        self.width = width;
        self.height = height;
        self.channels = channels;
        self.stride = width;
        self.plane = width * height;
    }

    /// Ensures room for a map of `width x height x channels` without changing the shape.
    pub fn reserve_for(&mut self, width: usize, height: usize, channels: usize) {
        let n = width * height * channels;
        if self.data.len() < n {
            self.data.resize(n, 0.0);
        }
    }

    /// Columns.
    pub fn width(&self) -> usize {
        self.width
    }
    /// Rows.
    pub fn height(&self) -> usize {
        self.height
    }
    /// Channels.
    pub fn channels(&self) -> usize {
        self.channels
    }
    /// Elements between the starts of two rows.
    pub fn stride(&self) -> usize {
        self.stride
    }
    /// Elements between the starts of two channel planes.
    pub fn plane_len(&self) -> usize {
        self.plane
    }
    /// Bytes of storage held (capacity, not the current shape).
    pub fn capacity_bytes(&self) -> usize {
        self.data.capacity() * std::mem::size_of::<f32>()
    }

    /// One channel plane (rows of `stride`, of which the first `width` are meaningful).
    pub fn channel(&self, c: usize) -> &[f32] {
        let s = c * self.plane;
        &self.data[s..s + self.plane]
    }

    /// One channel plane, mutably.
    pub fn channel_mut(&mut self, c: usize) -> &mut [f32] {
        let s = c * self.plane;
        &mut self.data[s..s + self.plane]
    }

    /// Element `(c, y, x)`.
    #[inline]
    pub fn get(&self, c: usize, y: usize, x: usize) -> f32 {
        self.data[c * self.plane + y * self.stride + x]
    }

    /// A borrowed view of the whole map.
    pub fn view(&self) -> FeatureView<'_> {
        FeatureView {
            data: &self.data[..self.plane * self.channels],
            width: self.width,
            height: self.height,
            channels: self.channels,
            stride: self.stride,
            plane: self.plane,
        }
    }

    /// The used part of the buffer, mutably (all planes).
    pub fn as_mut_slice(&mut self) -> &mut [f32] {
        let n = self.plane * self.channels;
        &mut self.data[..n]
    }

    /// The used part of the buffer (all planes).
    pub fn as_slice(&self) -> &[f32] {
        &self.data[..self.plane * self.channels]
    }
}

/// A borrowed planar feature map (see the module doc for the layout).
#[derive(Clone, Copy, Debug)]
pub struct FeatureView<'a> {
    /// The elements; at least `(channels - 1) * plane + (height - 1) * stride + width` long.
    pub data: &'a [f32],
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Channels.
    pub channels: usize,
    /// Elements between row starts.
    pub stride: usize,
    /// Elements between channel-plane starts.
    pub plane: usize,
}

impl FeatureView<'_> {
    /// Whether the view's fields are consistent with its slice (every element in bounds).
    pub fn is_valid(&self) -> bool {
        if self.width == 0 || self.height == 0 || self.channels == 0 {
            return true;
        }
        if self.stride < self.width || self.plane < self.stride * (self.height - 1) + self.width {
            return false;
        }
        let need = (self.channels - 1)
            .checked_mul(self.plane)
            .and_then(|a| a.checked_add((self.height - 1).checked_mul(self.stride)?))
            .and_then(|a| a.checked_add(self.width));
        matches!(need, Some(n) if n <= self.data.len())
    }

    /// Element `(c, y, x)`.
    #[inline]
    pub fn get(&self, c: usize, y: usize, x: usize) -> f32 {
        self.data[c * self.plane + y * self.stride + x]
    }
}

/// Copies the window of `cells_w x cells_h` cells whose top-left cell is `(row, col)` out of
/// `view`, in the scorer's canonical order `[channel][cell row][cell column]`, into `out`
/// (`channels * cells_h * cells_w` long). This is exactly what the scorer multiplies by the
/// weights at that position, so features for training come from the same place as detections.
/// Returns `false` (writing nothing) if the window does not fit or `out` has the wrong length.
pub fn extract_window(
    view: &FeatureView,
    row: usize,
    col: usize,
    cells_w: usize,
    cells_h: usize,
    out: &mut [f32],
) -> bool {
    if !view.is_valid()
        || row + cells_h > view.height
        || col + cells_w > view.width
        || out.len() != view.channels * cells_h * cells_w
    {
        return false;
    }
    for c in 0..view.channels {
        for dy in 0..cells_h {
            let s = c * view.plane + (row + dy) * view.stride + col;
            let o = (c * cells_h + dy) * cells_w;
            out[o..o + cells_w].copy_from_slice(&view.data[s..s + cells_w]);
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extract_window_matches_get() {
        let mut m = FeatureMap::zeros(7, 9, 2);
        for (i, v) in m.as_mut_slice().iter_mut().enumerate() {
            *v = i as f32;
        }
        let mut out = vec![0f32; 2 * 3 * 4];
        assert!(extract_window(&m.view(), 5, 2, 4, 3, &mut out));
        assert_eq!(out[0], m.get(0, 5, 2));
        assert_eq!(out[4 * 3 + 3], m.get(1, 5, 5));
        assert_eq!(out[23], m.get(1, 7, 5));
        assert!(!extract_window(&m.view(), 7, 2, 4, 3, &mut out));
        assert!(!extract_window(&m.view(), 0, 4, 4, 3, &mut out));
    }
}
