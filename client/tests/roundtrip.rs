//! Publish and receive every payload through real iceoryx2 services (one process, two nodes).

use placed_client::*;
use std::time::Duration;

fn names(tag: &str) -> ServiceNames {
    ServiceNames::new(&format!("placed-test-{}-{tag}", std::process::id()), "cam0").unwrap()
}

#[test]
fn frames_travel_zero_copy_with_their_header() {
    let n = names("frames");
    let a = Transport::new("pub").unwrap();
    let b = Transport::new("sub").unwrap();
    let sub = b.frame_subscriber(&n).unwrap();
    let publ = a.frame_publisher(&n, 64).unwrap();
    let pixels: Vec<u8> = (0..4 * 3 * 3).map(|i| i as u8).collect();
    let mut h = FrameHeader::new(PixelFormat::Rgb8, 4, 3, 41);
    h.frame_id = 7;
    publ.send(&h, &pixels).unwrap();
    let got = sub
        .receive_timeout(Duration::from_secs(2))
        .unwrap()
        .expect("a frame");
    assert_eq!(*got.user_header(), h);
    assert_eq!(got.payload(), &pixels[..]);
    assert_eq!(
        got.user_header().validate(got.payload().len(), 640, 480),
        Ok(PixelFormat::Rgb8)
    );
}

#[test]
fn fixed_payloads_and_blocking_receive() {
    let n = names("fixed");
    let a = Transport::new("pub").unwrap();
    let b = Transport::new("sub").unwrap();
    let sub = b.localisation_subscriber(&n).unwrap();
    let publ = a.localisation_publisher(&n).unwrap();
    assert!(sub.try_receive().unwrap().is_none());
    let t0 = std::time::Instant::now();
    assert!(
        sub.receive_timeout(Duration::from_millis(50))
            .unwrap()
            .is_none()
    );
    assert!(t0.elapsed() >= Duration::from_millis(50));
    for i in 0..5 {
        publ.send(&Localisation::at_frame(100 + i, i, monotonic_ns()))
            .unwrap();
    }
    for i in 0..5 {
        let s = sub
            .receive_timeout(Duration::from_secs(1))
            .unwrap()
            .unwrap();
        assert_eq!(s.map_frame, 100 + i);
        assert_eq!(s.sequence, i);
        assert_eq!(s.version, WIRE_VERSION);
    }

    let dsub = b.detections_subscriber(&n).unwrap();
    let dpub = a.detections_publisher(&n).unwrap();
    dpub.send_with(|d| {
        d.version = WIRE_VERSION;
        d.frame_sequence = 9;
        d.n_boxes = 2;
        d.boxes[1].score = 3.5;
    })
    .unwrap();
    let d = dsub
        .receive_timeout(Duration::from_secs(1))
        .unwrap()
        .unwrap();
    assert_eq!(d.frame_sequence, 9);
    assert_eq!(d.boxes().len(), 2);
    assert_eq!(d.boxes()[1].score, 3.5);
    assert_eq!(d.boxes()[0], DetBox::default());
}

#[test]
fn a_client_that_never_reads_loses_its_oldest_results_and_never_blocks_the_publisher() {
    let n = names("overflow");
    let a = Transport::new("pub").unwrap();
    let b = Transport::new("sub").unwrap();
    let sub = b.detections_subscriber(&n).unwrap();
    let publ = a.detections_publisher(&n).unwrap();
    let total = limits::DETECTIONS_BUFFER as u64 * 3;
    for i in 0..total {
        publ.send_with(|d| d.frame_sequence = i).unwrap();
    }
    let mut seen = vec![];
    while let Some(s) = sub.try_receive().unwrap() {
        seen.push(s.frame_sequence);
    }
    let want: Vec<u64> = (total - limits::DETECTIONS_BUFFER as u64..total).collect();
    assert_eq!(seen, want);
}

#[test]
fn a_frame_fill_that_writes_nothing_sends_zeros_not_stale_memory() {
    let n = names("unwritten");
    let a = Transport::new("pub").unwrap();
    let b = Transport::new("sub").unwrap();
    let sub = b.frame_subscriber(&n).unwrap();
    let publ = a.frame_publisher(&n, 48).unwrap();
    let h = FrameHeader::new(PixelFormat::Rgb8, 4, 4, 1);
    // Leave 0xFF in the segment, so that unwritten bytes would show as stale data.
    for _ in 0..3 {
        publ.send(&h, &[0xFF; 48]).unwrap();
        let got = sub.receive_timeout(Duration::from_secs(2)).unwrap();
        assert_eq!(got.expect("a frame").payload(), &[0xFF; 48][..]);
    }
    publ.send_with(&h, 48, |_| Ok(())).unwrap();
    let got = sub
        .receive_timeout(Duration::from_secs(2))
        .unwrap()
        .expect("a frame");
    assert_eq!(got.payload(), &[0u8; 48][..]);
    drop(got);
    // A partial write keeps what was written and zero-fills the rest.
    let ts = publ
        .send_with_stamped(&h, 48, |w| w.write_rows(&[7; 40], 2, 12, 16))
        .unwrap();
    let got = sub
        .receive_timeout(Duration::from_secs(2))
        .unwrap()
        .expect("a frame");
    assert_eq!(got.user_header().timestamp_ns, ts);
    assert_eq!(&got.payload()[..24], &[7u8; 24][..]);
    assert_eq!(&got.payload()[24..], &[0u8; 24][..]);
}

#[test]
fn a_frame_fill_that_fails_or_overflows_sends_nothing() {
    let n = names("failfill");
    let a = Transport::new("pub").unwrap();
    let b = Transport::new("sub").unwrap();
    let sub = b.frame_subscriber(&n).unwrap();
    let publ = a.frame_publisher(&n, 16).unwrap();
    let h = FrameHeader::new(PixelFormat::Rgb8, 4, 4, 1);
    let e = publ
        .send_with(&h, 16, |w| w.extend_from_slice(&[1; 17]))
        .unwrap_err();
    assert!(e.to_string().contains("17 bytes"), "{e}");
    let e = publ
        .send_with(&h, 16, |w| {
            w.push(1)?;
            Err(FrameWriteError::fill("no image"))
        })
        .unwrap_err();
    assert!(e.to_string().contains("no image"), "{e}");
    // Only the refused frames were dropped: a short write is still sent (zero-filled), and it
    // is the only frame waiting.
    publ.send_with(&h, 16, |w| w.extend_from_slice(&[1; 8]))
        .unwrap();
    let got = sub
        .receive_timeout(Duration::from_secs(2))
        .unwrap()
        .expect("a frame");
    assert_eq!(
        got.payload(),
        &[1, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0]
    );
    drop(got);
    assert!(sub.try_receive().unwrap().is_none());
    // The failed loans were returned: the publisher keeps working.
    for _ in 0..4 {
        publ.send(&h, &[3; 16]).unwrap();
        assert_eq!(
            sub.receive_timeout(Duration::from_secs(2))
                .unwrap()
                .expect("a frame")
                .payload(),
            &[3u8; 16][..]
        );
    }
}
