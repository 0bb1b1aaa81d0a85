//! Writes into a loaned frame buffer without ever exposing uninitialised bytes.
//!
//! A frame loaned from shared memory is a `&mut [MaybeUninit<u8>]`: its bytes hold whatever the
//! segment held before and must not be read (or sent) until written. [`FrameWriter`] wraps such
//! a buffer and tracks its initialised prefix; every method appends to that prefix, so safe code
//! cannot mark a byte written without writing it. [`write_frame`] runs a fill closure on a writer
//! and then zero-fills whatever the closure left unwritten, so the whole buffer is initialised
//! whatever the closure did, and only then hands it back as `&mut [u8]`. The frame publisher
//! relies on that to mark the loan initialised.
//!
//! Cost: a closure that writes the whole frame (the normal case: one copy of the pixels, or the
//! rows of a strided capture buffer) leaves nothing to zero-fill; the bookkeeping is one length
//! check per call, not per byte.

use core::mem::MaybeUninit;

/// Why a frame could not be written; the frame is then not sent.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FrameWriteError {
    /// A write of `wanted` bytes with only `remaining` bytes of the frame left (nothing of that
    /// write was written).
    #[error("writing {wanted} bytes with {remaining} bytes of the frame left")]
    Overflow {
        /// Bytes the write would have added.
        wanted: usize,
        /// Bytes of the frame not yet written.
        remaining: usize,
    },
    /// [`FrameWriter::write_rows`] with a row longer than the source stride.
    #[error("rows of {row_bytes} bytes do not fit a source stride of {stride} bytes")]
    RowLongerThanStride {
        /// Bytes copied per row.
        row_bytes: usize,
        /// Bytes from one source row to the next.
        stride: usize,
    },
    /// [`FrameWriter::write_rows`] with a source shorter than its rows and stride need.
    #[error(
        "{rows} rows of {row_bytes} bytes at stride {stride} need {needed} source bytes, got {got}"
    )]
    ShortSource {
        /// Rows to copy.
        rows: usize,
        /// Bytes copied per row.
        row_bytes: usize,
        /// Bytes from one source row to the next.
        stride: usize,
        /// Source bytes needed (`usize::MAX` when that overflows).
        needed: usize,
        /// Source bytes given.
        got: usize,
    },
    /// The fill closure replaced the writer it was given by one over another buffer.
    #[error("the frame writer was replaced by a writer over another buffer")]
    ForeignWriter,
    /// The fill closure gave up (e.g. its decoder failed), with its reason.
    #[error("{0}")]
    Fill(String),
}

impl FrameWriteError {
    /// An error for a fill closure to return when it cannot produce the frame.
    pub fn fill(reason: impl Into<String>) -> FrameWriteError {
        FrameWriteError::Fill(reason.into())
    }
}

/// An append-only writer over an uninitialised byte buffer that knows how much of it has been
/// written.
///
/// Invariant: `written <= buf.len()` and `buf[..written]` is initialised.
pub struct FrameWriter<'a> {
    buf: &'a mut [MaybeUninit<u8>],
    written: usize,
}

impl core::fmt::Debug for FrameWriter<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("FrameWriter")
            .field("capacity", &self.buf.len())
            .field("written", &self.written)
            .finish()
    }
}

impl<'a> FrameWriter<'a> {
    /// A writer over `buf` with nothing written yet (whatever `buf` holds is treated as
    /// uninitialised).
    pub fn new(buf: &'a mut [MaybeUninit<u8>]) -> FrameWriter<'a> {
        FrameWriter { buf, written: 0 }
    }

    /// Size of the whole buffer.
    pub fn capacity(&self) -> usize {
        self.buf.len()
    }

    /// Bytes written so far (the initialised prefix).
    pub fn written(&self) -> usize {
        self.written
    }

    /// Bytes not yet written.
    pub fn remaining(&self) -> usize {
        self.buf.len() - self.written
    }

    /// True when every byte has been written.
    pub fn is_full(&self) -> bool {
        self.written == self.buf.len()
    }

    /// The bytes written so far.
    pub fn as_written(&self) -> &[u8] {
        let init = &self.buf[..self.written];
        // SAFETY: `buf[..written]` is initialised (the invariant), and `MaybeUninit<u8>` has the
        // layout of `u8`.
        unsafe { &*(init as *const [MaybeUninit<u8>] as *const [u8]) }
    }

    /// The bytes written so far, to change in place (e.g. to swap channels after a copy).
    pub fn as_written_mut(&mut self) -> &mut [u8] {
        let init = &mut self.buf[..self.written];
        // SAFETY: as in `as_written`; writing `u8`s keeps them initialised.
        unsafe { &mut *(init as *mut [MaybeUninit<u8>] as *mut [u8]) }
    }

    /// Checks that `n` more bytes fit.
    fn reserve(&self, n: usize) -> Result<(), FrameWriteError> {
        if n > self.remaining() {
            return Err(FrameWriteError::Overflow {
                wanted: n,
                remaining: self.remaining(),
            });
        }
        Ok(())
    }

    /// Copies `src` to the next `src.len()` bytes; callers have checked that they fit.
    fn copy_unchecked(&mut self, src: &[u8]) {
        debug_assert!(src.len() <= self.remaining());
        let dst = &mut self.buf[self.written..self.written + src.len()];
        // SAFETY: `dst` and `src` have the same length (the slice above panics otherwise, and
        // callers checked the capacity), `dst` is exclusively borrowed so they do not overlap,
        // and `MaybeUninit<u8>` has the layout of `u8`.
        unsafe {
            core::ptr::copy_nonoverlapping(src.as_ptr(), dst.as_mut_ptr().cast::<u8>(), src.len());
        }
        self.written += src.len();
    }

    /// Appends one byte.
    pub fn push(&mut self, byte: u8) -> Result<(), FrameWriteError> {
        self.reserve(1)?;
        self.buf[self.written].write(byte);
        self.written += 1;
        Ok(())
    }

    /// Appends a copy of `src` (one `memcpy`); nothing is written when it does not fit.
    pub fn extend_from_slice(&mut self, src: &[u8]) -> Result<(), FrameWriteError> {
        self.reserve(src.len())?;
        self.copy_unchecked(src);
        Ok(())
    }

    /// Appends `rows` rows of `row_bytes` bytes each, taken from `src` where row `i` starts at
    /// `i * stride` (a capture buffer with padded lines); the rows are written packed. Nothing is
    /// written when the arguments are inconsistent or the rows do not fit.
    pub fn write_rows(
        &mut self,
        src: &[u8],
        rows: usize,
        row_bytes: usize,
        stride: usize,
    ) -> Result<(), FrameWriteError> {
        if row_bytes > stride {
            return Err(FrameWriteError::RowLongerThanStride { row_bytes, stride });
        }
        let needed = match rows {
            0 => Some(0),
            r => (r - 1)
                .checked_mul(stride)
                .and_then(|b| b.checked_add(row_bytes)),
        };
        match needed {
            Some(needed) if needed <= src.len() => {}
            _ => {
                return Err(FrameWriteError::ShortSource {
                    rows,
                    row_bytes,
                    stride,
                    needed: needed.unwrap_or(usize::MAX),
                    got: src.len(),
                });
            }
        }
        // `rows * row_bytes <= needed <= src.len()`, so this cannot overflow.
        self.reserve(rows * row_bytes)?;
        if row_bytes == 0 {
            return Ok(());
        }
        for r in 0..rows {
            let start = r * stride;
            self.copy_unchecked(&src[start..start + row_bytes]);
        }
        Ok(())
    }

    /// Appends `n` copies of `byte` and returns them, to be overwritten in place by code that
    /// needs a `&mut [u8]` (a decoder, a `Read`); nothing is written when `n` does not fit.
    pub fn fill(&mut self, byte: u8, n: usize) -> Result<&mut [u8], FrameWriteError> {
        self.reserve(n)?;
        let start = self.written;
        let dst = &mut self.buf[start..start + n];
        // SAFETY: `dst` is valid for `n` bytes and exclusively borrowed.
        unsafe { core::ptr::write_bytes(dst.as_mut_ptr(), byte, n) };
        self.written += n;
        Ok(&mut self.as_written_mut()[start..])
    }

    /// Sets every byte not yet written to `byte` and returns those bytes (see
    /// [`FrameWriter::fill`]); afterwards the writer is full.
    pub fn fill_rest(&mut self, byte: u8) -> &mut [u8] {
        let n = self.remaining();
        match self.fill(byte, n) {
            Ok(rest) => rest,
            // Unreachable: `n` is exactly what remains. Returning an empty slice keeps this
            // free of panics.
            Err(_) => &mut [],
        }
    }

    /// The bytes not yet written, for code that writes through a raw pointer (DMA, FFI); follow
    /// with [`FrameWriter::advance`].
    pub fn spare_mut(&mut self) -> &mut [MaybeUninit<u8>] {
        &mut self.buf[self.written..]
    }

    /// Marks the next `n` bytes written.
    ///
    /// # Safety
    ///
    /// `n <= self.remaining()`, and the first `n` bytes of [`FrameWriter::spare_mut`] must have
    /// been initialised.
    pub unsafe fn advance(&mut self, n: usize) {
        debug_assert!(n <= self.remaining());
        self.written += n;
    }

    /// Zero-fills the bytes not yet written and returns the whole buffer, now initialised.
    pub fn finish(mut self) -> &'a mut [u8] {
        let _ = self.fill_rest(0);
        let buf: &'a mut [MaybeUninit<u8>] = self.buf;
        // SAFETY: after `fill_rest` the writer is full, so all of `buf` is initialised (the
        // invariant with `written == buf.len()`); `MaybeUninit<u8>` has the layout of `u8`.
        unsafe { &mut *(buf as *mut [MaybeUninit<u8>] as *mut [u8]) }
    }
}

/// Runs `fill` on a writer over `buf`, then zero-fills whatever it left unwritten, and returns
/// `buf` as initialised bytes. On `Err` (from `fill`, or [`FrameWriteError::ForeignWriter`] when
/// `fill` swapped its writer for another) `buf` may be partly uninitialised and must not be
/// used as written.
pub fn write_frame(
    buf: &mut [MaybeUninit<u8>],
    fill: impl FnOnce(&mut FrameWriter<'_>) -> Result<(), FrameWriteError>,
) -> Result<&mut [u8], FrameWriteError> {
    let (ptr, len) = (buf.as_ptr(), buf.len());
    let mut w = FrameWriter::new(buf);
    fill(&mut w)?;
    // A closure can `mem::swap` its writer with one over another (longer-lived) buffer; then `w`
    // no longer covers `buf` and finishing it would leave `buf` unwritten.
    if !core::ptr::eq(w.buf.as_ptr(), ptr) || w.buf.len() != len {
        return Err(FrameWriteError::ForeignWriter);
    }
    Ok(w.finish())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A buffer of `n` uninitialised bytes, as a loan is.
    fn uninit(n: usize) -> Vec<MaybeUninit<u8>> {
        let mut v = Vec::with_capacity(n);
        v.resize_with(n, MaybeUninit::uninit);
        v
    }

    #[test]
    fn a_closure_that_writes_nothing_yields_zeros() {
        let mut buf = uninit(37);
        let out = write_frame(&mut buf, |_| Ok(())).unwrap();
        // Reading every byte is what would be UB (and what Miri checks) if any stayed
        // uninitialised.
        assert_eq!(out, &[0u8; 37][..]);
    }

    #[test]
    fn a_partial_write_is_completed_with_zeros() {
        let mut buf = uninit(10);
        let out = write_frame(&mut buf, |w| {
            w.extend_from_slice(&[1, 2, 3])?;
            w.push(4)
        })
        .unwrap();
        assert_eq!(out, &[1, 2, 3, 4, 0, 0, 0, 0, 0, 0]);
    }

    #[test]
    fn a_full_copy_is_kept_as_is() {
        let n = if cfg!(miri) { 3 * 64 } else { 3 * 640 * 480 };
        let src: Vec<u8> = (0..n).map(|i| (i * 7 % 251) as u8).collect();
        let mut buf = uninit(n);
        let out = write_frame(&mut buf, |w| {
            w.extend_from_slice(&src)?;
            assert!(w.is_full());
            Ok(())
        })
        .unwrap();
        assert_eq!(out, &src[..]);
    }

    #[test]
    fn overflow_is_an_error_and_writes_nothing() {
        let mut buf = uninit(4);
        let mut w = FrameWriter::new(&mut buf);
        w.extend_from_slice(&[9, 9]).unwrap();
        assert_eq!(
            w.extend_from_slice(&[1, 2, 3]),
            Err(FrameWriteError::Overflow {
                wanted: 3,
                remaining: 2
            })
        );
        assert_eq!(w.written(), 2);
        assert_eq!(w.as_written(), &[9, 9]);
        assert!(w.fill(1, 3).is_err());
        w.push(7).unwrap();
        w.push(8).unwrap();
        assert!(w.push(0).is_err());
        assert_eq!(w.finish(), &[9, 9, 7, 8]);
    }

    #[test]
    fn a_fill_error_is_returned() {
        let mut buf = uninit(8);
        let e = write_frame(&mut buf, |w| {
            w.push(1)?;
            Err(FrameWriteError::fill("decoder failed"))
        })
        .unwrap_err();
        assert_eq!(e.to_string(), "decoder failed");
        let mut buf = uninit(2);
        let e = write_frame(&mut buf, |w| w.extend_from_slice(&[1, 2, 3])).unwrap_err();
        assert!(matches!(e, FrameWriteError::Overflow { .. }), "{e}");
    }

    #[test]
    fn rows_are_copied_packed_from_a_strided_source() {
        // 3 rows of 4 bytes in lines of 6 (2 bytes of padding); the last line may be short.
        let src: Vec<u8> = (0..16).collect();
        let mut buf = uninit(12);
        let out = write_frame(&mut buf, |w| w.write_rows(&src, 3, 4, 6)).unwrap();
        assert_eq!(out, &[0, 1, 2, 3, 6, 7, 8, 9, 12, 13, 14, 15]);
    }

    #[test]
    fn inconsistent_rows_are_errors_and_write_nothing() {
        let src = [0u8; 16];
        let mut buf = uninit(12);
        let mut w = FrameWriter::new(&mut buf);
        assert_eq!(
            w.write_rows(&src, 2, 5, 4),
            Err(FrameWriteError::RowLongerThanStride {
                row_bytes: 5,
                stride: 4
            })
        );
        assert!(matches!(
            w.write_rows(&src, 3, 4, 7),
            Err(FrameWriteError::ShortSource {
                needed: 18,
                got: 16,
                ..
            })
        ));
        assert!(matches!(
            w.write_rows(&src, usize::MAX, 1, usize::MAX),
            Err(FrameWriteError::ShortSource {
                needed: usize::MAX,
                ..
            })
        ));
        // Fits the source but not the frame.
        assert!(matches!(
            w.write_rows(&src, 4, 4, 4),
            Err(FrameWriteError::Overflow {
                wanted: 16,
                remaining: 12
            })
        ));
        assert_eq!(w.written(), 0);
        w.write_rows(&src, 0, 4, 4).unwrap();
        w.write_rows(&src, 5, 0, 0).unwrap();
        assert_eq!(w.written(), 0);
    }

    #[test]
    fn fill_hands_out_initialised_bytes_to_overwrite() {
        let mut buf = uninit(6);
        let out = write_frame(&mut buf, |w| {
            w.push(5)?;
            let mid = w.fill(0xAA, 2)?;
            assert_eq!(mid, &[0xAA, 0xAA]);
            mid.copy_from_slice(&[1, 2]);
            let rest = w.fill_rest(3);
            assert_eq!(rest.len(), 3);
            rest[2] = 4;
            assert!(w.is_full());
            assert_eq!(w.fill_rest(9), &[] as &[u8]);
            w.as_written_mut()[0] = 6;
            Ok(())
        })
        .unwrap();
        assert_eq!(out, &[6, 1, 2, 3, 3, 4]);
    }

    #[test]
    fn raw_writes_through_spare_then_advance() {
        let mut buf = uninit(5);
        let out = write_frame(&mut buf, |w| {
            let spare = w.spare_mut();
            assert_eq!(spare.len(), 5);
            for (i, b) in spare.iter_mut().take(3).enumerate() {
                b.write(i as u8 + 1);
            }
            // SAFETY: the first 3 spare bytes were written just above.
            unsafe { w.advance(3) };
            assert_eq!(w.as_written(), &[1, 2, 3]);
            Ok(())
        })
        .unwrap();
        assert_eq!(out, &[1, 2, 3, 0, 0]);
    }

    #[test]
    fn swapping_in_a_writer_over_another_buffer_is_refused() {
        let mut buf = uninit(8);
        // A closure can only swap in a writer that outlives it, i.e. over a `'static` buffer.
        let other: *mut [MaybeUninit<u8>] = Box::into_raw(uninit(8).into_boxed_slice());
        // SAFETY: `other` is a live, unaliased allocation until it is freed at the end.
        let mut foreign = Some(FrameWriter::new(unsafe { &mut *other }));
        let e = write_frame(&mut buf, |w| {
            if let Some(mut f) = foreign.take() {
                f.fill_rest(1);
                core::mem::swap(w, &mut f);
            }
            Ok(())
        })
        .unwrap_err();
        assert_eq!(e, FrameWriteError::ForeignWriter);
        // SAFETY: `other` came from `Box::into_raw` and no writer over it is alive any more.
        drop(unsafe { Box::from_raw(other) });
    }

    #[test]
    fn an_empty_frame_is_fine() {
        let mut buf = uninit(0);
        let out = write_frame(&mut buf, |w| {
            assert!(w.is_full());
            w.extend_from_slice(&[])?;
            assert!(w.push(1).is_err());
            Ok(())
        })
        .unwrap();
        assert!(out.is_empty());
    }
}
