//! Localisation events from shared memory: any bytes as an event, then a frame, through the
//! daemon's engine. No panic; the frame is still scored (a bad event means the fallback).
#![no_main]

use libfuzzer_sys::fuzz_target;
use placed_client::{FrameHeader, Localisation, PixelFormat, status};
use placed_fuzz::Cursor;

fuzz_target!(|data: &[u8]| {
    let mut c = Cursor(data);
    let mut e = placed_fuzz::engine()
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    // A few events per input.
    for _ in 0..(c.u32() % 4 + 1) {
        let ev = Localisation {
            version: c.u32() % 3,
            state: c.u32() % 4,
            sequence: c.u64(),
            timestamp_ns: c.u64(),
            map_frame: c.u64() % 8,
            x: c.f64(),
            y: c.f64(),
            yaw: c.f64(),
            has_pose: c.u32() % 3,
            confidence: c.f32(),
        };
        e.on_localisation(&ev);
        let _ = e.prefetch_one();
    }
    let (w, h) = (64u32, 64u32);
    let mut hdr = FrameHeader::new(PixelFormat::Rgb8, w, h, c.u64());
    hdr.timestamp_ns = c.u64();
    let pixels = vec![128u8; (w * h * 3) as usize];
    let mut out = placed_fuzz::detections();
    e.process_frame(&hdr, &pixels, hdr.timestamp_ns, &mut out);
    assert_eq!(out.status, status::OK);
});
