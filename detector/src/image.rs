//! The engine's image input: 8-bit RGB, interleaved, and decoding image files into it.
//!
//! Decoding is the only I/O the engine does. Grey images are replicated into three channels,
//! 16-bit images are scaled to 8 bits (`v >> 8`), alpha is dropped; truncated or corrupt files,
//! unknown formats and images of zero size are errors, never panics.
//!
//! JPEG (recognised by its content, `FF D8 FF`) is decoded by `libjpeg-turbo-rs`, a pure-Rust
//! port of libjpeg-turbo, at libjpeg's defaults: the accurate integer IDCT (`JDCT_ISLOW`),
//! "fancy" (triangle-filter) chroma upsampling and libjpeg's fixed-point YCbCr to RGB. Its pixels
//! are libjpeg-turbo's to the byte: on the PETS09-S2L1 frames 398, 500 and 700 they equal
//! libjpeg-turbo 2.1.5's `djpeg -ppm` and the frames the reference toolbox decoded (Octave's
//! `imread`, GraphicsMagick on libjpeg-turbo), while the `image` crate's JPEG decoder
//! (zune-jpeg) differs on them by up to 4 in 10-14% of the samples of each channel, which moves
//! the detector's scores (`eval/tests/boosted_pets.rs`). Everything else (PNG) goes through the
//! `image` crate.

use std::io::Cursor;
use std::path::Path;

use ::image::error::{DecodingError, ImageFormatHint};
use ::image::{ImageFormat, ImageReader};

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
    ///
    /// The format is taken from the file's content, else from its extension.
    pub fn open(path: &Path) -> Result<RgbImage, ImageError> {
        let name = path.display().to_string();
        let bytes = std::fs::read(path)
            .map_err(|e| decode_error(&name, ::image::ImageError::IoError(e)))?;
        if is_jpeg(&bytes) {
            return decode_jpeg(&bytes, &name);
        }
        let mut reader = ImageReader::new(Cursor::new(bytes.as_slice()));
        if let Ok(format) = ImageFormat::from_path(path) {
            reader.set_format(format);
        }
        let reader = reader
            .with_guessed_format()
            .map_err(|e| decode_error(&name, ::image::ImageError::IoError(e)))?;
        let img = reader.decode().map_err(|e| decode_error(&name, e))?;
        Self::from_dynamic(img)
    }

    /// Decodes an in-memory PNG or JPEG (the format is taken from the content).
    pub fn decode(bytes: &[u8]) -> Result<RgbImage, ImageError> {
        const NAME: &str = "<memory>";
        if is_jpeg(bytes) {
            return decode_jpeg(bytes, NAME);
        }
        let img = ::image::load_from_memory(bytes).map_err(|e| decode_error(NAME, e))?;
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

/// The first bytes of every JPEG stream: the start-of-image marker and the next marker's `FF`
/// (what the `image` crate recognises JPEG by, too).
const JPEG_MAGIC: [u8; 3] = [0xFF, 0xD8, 0xFF];

/// The most memory a JPEG decode may plan for, as `libjpeg-turbo-rs` estimates it from the
/// header (output buffer and component planes), checked before any plane is allocated: the
/// `image` crate's default allocation limit (512 MiB), which bounds the PNG path, so a forged
/// header cannot make either path allocate gigabytes.
const JPEG_MAX_MEMORY: usize = 512 << 20;

fn is_jpeg(bytes: &[u8]) -> bool {
    bytes.starts_with(&JPEG_MAGIC)
}

fn decode_error(name: &str, err: ::image::ImageError) -> ImageError {
    ImageError::Decode {
        path: name.to_string(),
        err,
    }
}

/// A JPEG decoder's error as the `image` crate's decoding error, so that [`ImageError::Decode`]
/// stays one type for both paths.
fn jpeg_error(name: &str, err: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> ImageError {
    decode_error(
        name,
        ::image::ImageError::Decoding(DecodingError::new(
            ImageFormatHint::Exact(ImageFormat::Jpeg),
            err,
        )),
    )
}

/// Decodes a JPEG stream to packed RGB with libjpeg-turbo's arithmetic (strict: a stream cut
/// short or corrupt entropy data is an error, not a grey-padded image).
fn decode_jpeg(bytes: &[u8], name: &str) -> Result<RgbImage, ImageError> {
    use libjpeg_turbo_rs::{Decoder, PixelFormat};
    let mut decoder = Decoder::new(bytes).map_err(|e| jpeg_error(name, e))?;
    decoder.set_output_format(PixelFormat::Rgb);
    decoder.set_max_memory(JPEG_MAX_MEMORY);
    let img = decoder.decode_image().map_err(|e| jpeg_error(name, e))?;
    let (width, height) = (img.width, img.height);
    if width == 0 || height == 0 {
        return Err(ImageError::Empty { width, height });
    }
    let len = width.checked_mul(height).and_then(|n| n.checked_mul(3));
    if img.pixel_format != PixelFormat::Rgb || len != Some(img.data.len()) {
        return Err(jpeg_error(
            name,
            format!(
                "decoder returned {} bytes of {:?} for {width}x{height} RGB",
                img.data.len(),
                img.pixel_format
            ),
        ));
    }
    Ok(RgbImage {
        width,
        height,
        data: img.data,
    })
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
