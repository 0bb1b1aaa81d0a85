//! A frame from shared memory (a peer may be buggy or hostile): any header and any payload go
//! through the daemon's engine, which validates and scores or rejects it. No panic; an accepted
//! header really describes the payload.
#![no_main]

use libfuzzer_sys::fuzz_target;
use placed_client::{FrameHeader, status};
use placed_fuzz::{Cursor, MAX_H, MAX_W};

fuzz_target!(|data: &[u8]| {
    let mut c = Cursor(data);
    let hdr = FrameHeader {
        version: c.u32() % 3,
        pixel_format: c.u32() % 5,
        width: c.u32() % (2 * MAX_W),
        height: c.u32() % (2 * MAX_H),
        stride: c.u32() % (8 * MAX_W),
        sequence: c.u64(),
        timestamp_ns: c.u64(),
        frame_id: c.u64(),
        ..FrameHeader::default()
    };
    let pixels = c.rest();
    let valid = hdr.validate(pixels.len(), MAX_W, MAX_H);
    if let Ok(f) = valid {
        let row = hdr.width as u64 * f.bytes_per_pixel() as u64;
        assert!(hdr.stride as u64 >= row);
        assert!(pixels.len() as u64 >= hdr.stride as u64 * (hdr.height as u64 - 1) + row);
    }
    let mut out = placed_fuzz::detections();
    let mut e = placed_fuzz::engine()
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    e.process_frame(&hdr, pixels, hdr.timestamp_ns, &mut out);
    assert_eq!(out.status == status::REJECTED, valid.is_err());
    assert!(
        out.boxes()
            .iter()
            .all(|b| b.score.is_finite() && b.w > 0.0 && b.h > 0.0)
    );
});
