//! The engine's image input: 8-bit RGB, interleaved, and decoding image files into it.
//!
//! Decoding is the only I/O the engine does. Grey images are replicated into three channels,
//! 16-bit images are scaled to 8 bits (`v >> 8`), alpha is dropped; truncated or corrupt files,
//! unknown formats and images of zero size are errors, never panics.

use std::path::Path;

/// Errors from decoding or validating an image.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// The file could not be read or decoded.
    // Shown in the message, not chained, so a `{:#}` report does not print it twice.
    #[error("cannot decode image {path}: {err}")]
    Decode {
        /// The file.
        path: String,
        /// The decoder's error.
        err: ::image::ImageError,
    },
    /// The image has zero width or height.
    #[error("image has zero size ({width}x{height})")]
    Empty {
        /// Width.
        width: usize,
        /// Height.
        height: usize,
    },
    /// A raw buffer's length does not match its declared shape.
    #[error(
        "RGB buffer of {len} bytes does not hold {width}x{height} pixels with row stride {stride}"
    )]
    BadBuffer {
        /// Bytes given.
        len: usize,
        /// Width.
        width: usize,
        /// Height.
        height: usize,
        /// Bytes per row.
        stride: usize,
    },
}

/// An owned 8-bit RGB image, rows packed (`stride = 3 * width`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RgbImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `height * width * 3` bytes, R G B per pixel, row after row.
    pub data: Vec<u8>,
}

impl RgbImage {
    /// Wraps a packed RGB buffer, checking its length.
    pub fn from_raw(width: usize, height: usize, data: Vec<u8>) -> Result<RgbImage, ImageError> {
        RgbView::new(&data, width, height, width * 3)?;
        Ok(RgbImage {
            width,
            height,
            data,
        })
    }

    /// A borrowed view.
    pub fn view(&self) -> RgbView<'_> {
        RgbView {
            data: &self.data,
            width: self.width,
            height: self.height,
            stride: self.width * 3,
        }
    }

    /// Decodes a PNG or JPEG file (any bit depth, grey or colour, with or without alpha).
    pub fn open(path: &Path) -> Result<RgbImage, ImageError> {
        let err = |err| ImageError::Decode {
            path: path.display().to_string(),
            err,
        };
        let reader = ::image::ImageReader::open(path)
            .map_err(|e| err(::image::ImageError::IoError(e)))?
            .with_guessed_format()
            .map_err(|e| err(::image::ImageError::IoError(e)))?;
        let img = reader.decode().map_err(err)?;
        Self::from_dynamic(img)
    }

    /// Decodes an in-memory PNG or JPEG.
    pub fn decode(bytes: &[u8]) -> Result<RgbImage, ImageError> {
        let img = ::image::load_from_memory(bytes).map_err(|err| ImageError::Decode {
            path: "<memory>".into(),
            err,
        })?;
        Self::from_dynamic(img)
    }

    fn from_dynamic(img: ::image::DynamicImage) -> Result<RgbImage, ImageError> {
        let (width, height) = (img.width() as usize, img.height() as usize);
        if width == 0 || height == 0 {
            return Err(ImageError::Empty { width, height });
        }
        // `into_rgb8` scales 16-bit samples by 1/257 (rounded), replicates grey, drops alpha.
        let data = img.into_rgb8().into_raw();
        Ok(RgbImage {
            width,
            height,
            data,
        })
    }
}

/// A borrowed 8-bit interleaved RGB image with an arbitrary row stride (bytes).
#[derive(Clone, Copy, Debug)]
pub struct RgbView<'a> {
    /// The bytes.
    pub data: &'a [u8],
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Bytes between row starts (at least `3 * width`).
    pub stride: usize,
}

impl<'a> RgbView<'a> {
    /// Checks the shape against the buffer.
    pub fn new(
        data: &'a [u8],
        width: usize,
        height: usize,
        stride: usize,
    ) -> Result<RgbView<'a>, ImageError> {
        if width == 0 || height == 0 {
            return Err(ImageError::Empty { width, height });
        }
        let bad = || ImageError::BadBuffer {
            len: data.len(),
            width,
            height,
            stride,
        };
        let row = width.checked_mul(3).ok_or_else(bad)?;
        if stride < row {
            return Err(bad());
        }
        let need = (height - 1)
            .checked_mul(stride)
            .and_then(|v| v.checked_add(row))
            .ok_or_else(bad)?;
        if data.len() < need {
            return Err(bad());
        }
        Ok(RgbView {
            data,
            width,
            height,
            stride,
        })
    }

    /// Row `y` (exactly `3 * width` bytes).
    #[inline]
    pub fn row(&self, y: usize) -> &'a [u8] {
        let s = y * self.stride;
        &self.data[s..s + 3 * self.width]
    }
}
