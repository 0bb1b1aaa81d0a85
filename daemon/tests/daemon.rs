//! The daemon's documented behaviour, through real iceoryx2 services in one process: model
//! swaps without tearing, fallback before the first event, lost, unknown places, out-of-order
//! and malformed events, malformed frames, BGR frames, dropping stale frames.

mod common;
use common::*;
use placed_client::{FrameHeader, Localisation, NO_ID, PixelFormat, flags, monotonic_ns, status};

#[test]
fn every_result_names_one_model_and_matches_it_under_a_storm_of_swaps() {
    swap_storm(rig(
        "swap",
        "[models]\nlru_models = 4\nprefetch_ahead = 2\n",
    ));
}

/// The same with a bank of boosted models whose place models have more trees than the
/// fallback: each frame's boxes equal `placectl detect --bank --place` offline.
#[test]
fn a_boosted_bank_swaps_per_event_as_a_linear_one() {
    let rig = rig_of(
        make_boosted_bank,
        "swapb",
        "[models]\nlru_models = 4\nprefetch_ahead = 2\n",
        |_| {},
    );
    assert_eq!(
        placed_model_bank::Bank::read(&rig.bank).unwrap().kind(),
        placed_detector::model::ModelKind::Boosted
    );
    swap_storm(rig);
}

/// A place whose bank entry chose the generic model is scored with the fallback, flagged so,
/// and never loaded; the other places use their own models.
#[test]
fn places_that_chose_the_generic_model_are_scored_with_it() {
    let mut rig = rig_of(make_bank_with_choices, "choice", "", |_| {});
    let frame = noise_frame(5);
    let fallback = offline(&rig.bank, 0, &frame);
    for (seq, k) in [0u32, 3, 4, 7, 3, 11].into_iter().enumerate() {
        rig.loc
            .send(&Localisation::at_frame(
                map_frame(k),
                seq as u64,
                monotonic_ns(),
            ))
            .unwrap();
        rig.send_frame(seq as u64, &frame);
        let d = rig.result();
        if GENERIC_CHOSEN.contains(&k) {
            assert_eq!(d.model_index, 0, "place {k}");
            assert_eq!(
                d.flags & (flags::FALLBACK | flags::GENERIC_CHOSEN),
                flags::FALLBACK | flags::GENERIC_CHOSEN
            );
            assert_eq!(boxes(&d), fallback);
        } else {
            assert_eq!(d.model_index, k + 1, "place {k}");
            assert_eq!(d.flags & flags::GENERIC_CHOSEN, 0);
            assert_eq!(boxes(&d), offline(&rig.bank, k + 1, &frame));
        }
    }
    // Prefetching (idle polls) never loads a place that uses the generic model.
    for _ in 0..100 {
        rig.daemon.poll_once().unwrap();
    }
    for k in GENERIC_CHOSEN {
        assert!(
            !rig.daemon.engine().lru_holds(k + 1),
            "place {k} was loaded"
        );
    }
}

fn swap_storm(mut rig: Rig) {
    let frames: Vec<Vec<u8>> = (0..3).map(noise_frame).collect();
    // Offline results per (frame, block).
    let want: Vec<Vec<_>> = (0..3)
        .map(|f| {
            (0..=PLACES)
                .map(|b| offline(&rig.bank, b, &frames[f]))
                .collect()
        })
        .collect();
    let mut r = Rng(99);
    let mut seq_ev = 0;
    let mut last_named = None;
    for seq in 0..60u64 {
        // 0..5 events before each frame, at random places (some not in the bank).
        for _ in 0..(r.next_u64() % 6) {
            let k = (r.next_u64() % (PLACES as u64 + 2)) as u32;
            let mf = if k < PLACES {
                map_frame(k)
            } else {
                5000 + k as u64
            };
            rig.loc
                .send(&Localisation::at_frame(mf, seq_ev, monotonic_ns()))
                .unwrap();
            last_named = Some((mf, seq_ev));
            seq_ev += 1;
        }
        let f = (seq % 3) as usize;
        rig.send_frame(seq, &frames[f]);
        let d = rig.result();
        assert_eq!(d.frame_sequence, seq);
        assert_eq!(d.status, status::OK);
        let block = d.model_index;
        // The model is the one the latest event before the frame named.
        match last_named {
            None => {
                assert_eq!(block, 0);
                assert_ne!(d.flags & flags::NO_EVENT, 0);
            }
            Some((mf, s)) => {
                assert_eq!(d.localisation_sequence, s);
                if mf >= 5000 {
                    assert_eq!(block, 0);
                    assert_ne!(d.flags & flags::UNKNOWN_PLACE, 0);
                    assert_eq!(d.model_frame, NO_ID);
                } else {
                    assert_eq!(d.model_frame, mf);
                    assert_eq!(block as u64, mf - 99);
                }
            }
        }
        // ... and its boxes are exactly that model's, offline.
        assert!(
            block == 0 || !want[f][block as usize].is_empty(),
            "the test's models find windows in its frames"
        );
        assert_eq!(
            boxes(&d),
            want[f][block as usize],
            "frame {seq} block {block}"
        );
    }
    let c = rig.daemon.engine().counters();
    assert!(c.model_swaps > 20, "{c:?}");
    assert!(c.model_misses > 0 && c.model_hits > 0, "{c:?}");
    assert_eq!(c.frames_out, 60);
}

#[test]
fn fallback_lost_unknown_pose_and_out_of_order() {
    let mut rig = rig("fallback", "");
    let px = noise_frame(5);
    let fb = offline(&rig.bank, 0, &px);
    // Before any event: fallback.
    rig.send_frame(0, &px);
    let d = rig.result();
    assert_eq!(d.model_index, 0);
    assert_eq!(d.flags, flags::FALLBACK | flags::NO_EVENT);
    assert_eq!(d.localisation_sequence, NO_ID);
    assert_eq!(boxes(&d), fb);
    // A pose near map frame 3 (x = 6 m).
    rig.loc
        .send(&Localisation::at_pose(6.4, 0.3, 0.0, 1, monotonic_ns()))
        .unwrap();
    rig.send_frame(1, &px);
    let d = rig.result();
    assert_eq!(
        (d.model_frame, d.flags & flags::FALLBACK),
        (map_frame(3), 0)
    );
    assert_eq!(boxes(&d), offline(&rig.bank, 4, &px));
    // Far from every map frame: unknown place, fallback.
    rig.loc
        .send(&Localisation::at_pose(500.0, 0.0, 0.0, 2, monotonic_ns()))
        .unwrap();
    rig.send_frame(2, &px);
    let d = rig.result();
    assert_eq!(
        d.flags & (flags::FALLBACK | flags::UNKNOWN_PLACE),
        flags::FALLBACK | flags::UNKNOWN_PLACE
    );
    assert_eq!(boxes(&d), fb);
    // Lost.
    rig.loc
        .send(&Localisation::lost(3, monotonic_ns()))
        .unwrap();
    rig.send_frame(3, &px);
    let d = rig.result();
    assert_eq!(
        d.flags & (flags::FALLBACK | flags::LOST),
        flags::FALLBACK | flags::LOST
    );
    assert_eq!(d.localisation_sequence, 3);
    // Back on the map, then an event older than that one: ignored.
    let t = monotonic_ns();
    rig.loc
        .send(&Localisation::at_frame(map_frame(5), 4, t))
        .unwrap();
    rig.loc
        .send(&Localisation::at_frame(map_frame(7), 5, t - 1_000_000))
        .unwrap();
    rig.send_frame(4, &px);
    let d = rig.result();
    assert_eq!(d.model_frame, map_frame(5));
    assert_eq!(d.localisation_sequence, 4);
    // Malformed events: wrong version, unknown state, neither frame nor pose.
    let mut bad = Localisation::at_frame(map_frame(1), 6, monotonic_ns());
    bad.version = 9;
    rig.loc.send(&bad).unwrap();
    let mut bad = Localisation::at_frame(map_frame(1), 7, monotonic_ns());
    bad.state = 17;
    rig.loc.send(&bad).unwrap();
    let mut bad = Localisation::at_frame(NO_ID, 8, monotonic_ns());
    bad.has_pose = 0;
    rig.loc.send(&bad).unwrap();
    rig.send_frame(5, &px);
    let d = rig.result();
    assert_eq!(d.model_frame, map_frame(5));
    let c = *rig.daemon.engine().counters();
    assert_eq!(c.loc_out_of_order, 1);
    assert_eq!(c.loc_rejected, 3);
    assert_eq!(c.loc_unknown, 1);
    assert_eq!(c.loc_lost, 1);
    assert_eq!(c.fallback_frames, 3);
}

#[test]
fn an_event_stamped_after_a_frame_waits_for_a_later_frame() {
    let mut rig = rig("future", "");
    let px = noise_frame(6);
    let h = FrameHeader::new(PixelFormat::Rgb8, W, H, 0);
    // The event is stamped 1 s after the frame was captured: it must not apply to it.
    rig.loc
        .send(&Localisation::at_frame(
            map_frame(2),
            0,
            h.timestamp_ns + 1_000_000_000,
        ))
        .unwrap();
    rig.frames.send(&h, &px).unwrap();
    let d = rig.result();
    assert_eq!(d.model_index, 0);
    let mut h2 = h;
    h2.sequence = 1;
    h2.timestamp_ns += 2_000_000_000;
    rig.frames.send(&h2, &px).unwrap();
    let d = rig.result();
    assert_eq!(d.model_frame, map_frame(2));
}

#[test]
fn malformed_frames_get_a_rejected_result_and_bgr_frames_match_rgb() {
    let mut rig = rig("frames", "");
    let px = noise_frame(8);
    // Truncated payload.
    let h = FrameHeader::new(PixelFormat::Rgb8, W, H, 0);
    rig.frames.send(&h, &px[..px.len() - 1]).unwrap();
    assert_eq!(rig.result().status, status::REJECTED);
    // Too large for the configured maximum.
    let h = FrameHeader::new(PixelFormat::Rgb8, W * 2, H / 2, 1);
    rig.frames.send(&h, &px).unwrap();
    assert_eq!(rig.result().status, status::REJECTED);
    // Unknown pixel format, wrong version.
    let mut h = FrameHeader::new(PixelFormat::Rgb8, W, H, 2);
    h.pixel_format = 77;
    rig.frames.send(&h, &px).unwrap();
    assert_eq!(rig.result().status, status::REJECTED);
    let mut h = FrameHeader::new(PixelFormat::Rgb8, W, H, 3);
    h.version = 0;
    rig.frames.send(&h, &px).unwrap();
    assert_eq!(rig.result().status, status::REJECTED);
    // BGR, with a padded stride.
    let stride = W as usize * 3 + 16;
    let mut bgr = vec![0u8; stride * H as usize];
    for y in 0..H as usize {
        for x in 0..W as usize {
            let s = (y * W as usize + x) * 3;
            let d = y * stride + x * 3;
            bgr[d] = px[s + 2];
            bgr[d + 1] = px[s + 1];
            bgr[d + 2] = px[s];
        }
    }
    let mut h = FrameHeader::new(PixelFormat::Bgr8, W, H, 4);
    h.stride = stride as u32;
    rig.frames.send(&h, &bgr).unwrap();
    let d = rig.result();
    assert_eq!(d.status, status::OK);
    assert_eq!(boxes(&d), offline(&rig.bank, 0, &px));
    assert_eq!(rig.daemon.engine().counters().frames_rejected, 4);
}

#[test]
fn when_behind_it_scores_the_newest_frame_and_counts_the_rest() {
    let mut rig = rig("stale", "");
    let px = noise_frame(9);
    for s in 0..3 {
        rig.send_frame(s, &px);
    }
    let d = rig.result();
    assert_eq!(d.frame_sequence, 2);
    assert_eq!(d.frames_dropped, 2);
    rig.send_frame(3, &px);
    let d = rig.result();
    assert_eq!(d.frame_sequence, 3);
    // A gap in the driver's sequence (frames lost before the daemon) counts too.
    rig.send_frame(10, &px);
    let d = rig.result();
    assert_eq!(d.frames_dropped, 8);
    let c = rig.daemon.engine().counters();
    assert_eq!((c.frames_in, c.frames_out), (5, 3));
}

#[test]
fn nan_and_infinite_poses_are_unknown_places_not_panics() {
    let mut rig = rig("nanpose", "");
    let px = noise_frame(11);
    for (i, (x, y)) in [
        (f64::NAN, 0.0),
        (f64::INFINITY, 1.0),
        (0.0, f64::NEG_INFINITY),
    ]
    .into_iter()
    .enumerate()
    {
        rig.loc
            .send(&Localisation::at_pose(
                x,
                y,
                f64::NAN,
                i as u64,
                monotonic_ns(),
            ))
            .unwrap();
        rig.send_frame(i as u64, &px);
        let d = rig.result();
        assert_eq!(d.status, status::OK);
        assert_ne!(d.flags & flags::UNKNOWN_PLACE, 0);
        assert_eq!(d.model_index, 0);
    }
    assert_eq!(rig.daemon.engine().counters().loc_unknown, 3);
}

#[test]
fn a_flood_of_events_is_bounded_and_the_newest_wins() {
    let mut rig = rig("flood", "[localisation]\nqueue = 8\n");
    let t = monotonic_ns();
    for i in 0..5000u64 {
        let k = (i % PLACES as u64) as u32;
        rig.loc
            .send(&Localisation::at_frame(map_frame(k), i, t + i))
            .unwrap();
        if i % 40 == 0 {
            rig.daemon.poll_once().unwrap();
        }
    }
    let mut h = FrameHeader::new(PixelFormat::Rgb8, W, H, 0);
    h.timestamp_ns = t + 10_000;
    rig.frames.send(&h, &noise_frame(12)).unwrap();
    let d = rig.result();
    // Every event that reached the daemon is accounted for; the result uses the latest one it
    // had received (the transport keeps the newest 64 per subscriber when flooded).
    let c = *rig.daemon.engine().counters();
    assert!(c.loc_events > 0 && c.loc_events <= 5000);
    assert_eq!(d.status, status::OK);
    assert!(d.localisation_sequence != NO_ID);
    assert_eq!(
        d.model_frame,
        map_frame((d.localisation_sequence % PLACES as u64) as u32)
    );
}

#[test]
fn a_bank_replaced_by_rename_while_running_keeps_the_old_mapping_valid() {
    let mut rig = rig("replace", "[models]\nlru_models = 2\nprefetch_ahead = 1\n");
    let px = noise_frame(13);
    let want = offline(&rig.bank, 9, &px);
    // Replace the file by rename (what `placectl bank build` does) with a different bank.
    let other = rig.dir.path().join("other.bank");
    std::fs::write(&other, b"not a bank at all").unwrap();
    std::fs::rename(&other, &rig.bank).unwrap();
    // A model never loaded before is read from the old mapping, intact.
    rig.loc
        .send(&Localisation::at_frame(map_frame(8), 0, monotonic_ns()))
        .unwrap();
    rig.send_frame(0, &px);
    let d = rig.result();
    assert_eq!(d.model_frame, map_frame(8));
    assert_eq!(boxes(&d), want);
    assert_eq!(rig.daemon.engine().counters().model_errors, 0);
}

#[test]
fn copy_mode_reads_the_bank_into_memory() {
    let mut rig = rig_with("copy", "", |c| {
        c.bank.load = placed_daemon::config::BankLoad::Copy
    });
    let px = noise_frame(14);
    rig.loc
        .send(&Localisation::at_frame(map_frame(1), 0, monotonic_ns()))
        .unwrap();
    rig.send_frame(0, &px);
    let d = rig.result();
    assert_eq!(boxes(&d), offline(&rig.bank, 2, &px));
}

#[test]
fn a_corrupt_weight_block_falls_back_and_is_flagged() {
    let dir = tempfile::tempdir().unwrap();
    let bank = make_bank(dir.path());
    // Flip a byte inside the last place model's weights (its block CRC no longer matches).
    let mut b = std::fs::read(&bank).unwrap();
    let n = b.len();
    b[n - 200] ^= 0x40;
    std::fs::write(&bank, &b).unwrap();
    let ns = format!("placed-dtest-{}-corrupt", std::process::id());
    let cfg = config(&bank, &ns, "");
    let mut daemon = placed_daemon::Daemon::new(&cfg).unwrap();
    let names = placed_client::ServiceNames::new(&ns, "cam0").unwrap();
    let tr = placed_client::Transport::new("peer").unwrap();
    let frames = tr.frame_publisher(&names, (W * H * 3) as usize).unwrap();
    let loc = tr.localisation_publisher(&names).unwrap();
    let dets = tr.detections_subscriber(&names).unwrap();
    loc.send(&Localisation::at_frame(
        map_frame(PLACES - 1),
        0,
        monotonic_ns(),
    ))
    .unwrap();
    let px = noise_frame(15);
    frames
        .send(&FrameHeader::new(PixelFormat::Rgb8, W, H, 0), &px)
        .unwrap();
    let d = loop {
        daemon.poll_once().unwrap();
        if let Some(d) = dets.try_receive().unwrap() {
            break *d;
        }
    };
    assert_eq!(d.status, status::OK);
    assert_eq!(d.model_index, 0);
    assert_ne!(d.flags & flags::FALLBACK, 0);
    assert_ne!(d.flags & placed_daemon::engine::FLAG_MODEL_ERROR, 0);
    assert_eq!(daemon.engine().counters().model_errors, 1);
    // verify_on_start refuses the bank outright.
    let strict = config(&bank, &format!("{ns}-strict"), "");
    let mut strict = strict;
    strict.bank.verify_on_start = true;
    let e = placed_daemon::Daemon::new(&strict).unwrap_err().to_string();
    assert!(e.contains("checksum"), "{e}");
}

#[test]
fn a_client_that_never_reads_does_not_slow_four_that_do() {
    let mut rig = rig("slow", "");
    let names = rig.names.clone();
    let tr = placed_client::Transport::new("clients").unwrap();
    let never_reads = tr.detections_subscriber(&names).unwrap();
    let readers: Vec<_> = (0..4)
        .map(|_| tr.detections_subscriber(&names).unwrap())
        .collect();
    let mut got = [0u64; 4];
    let px = noise_frame(16);
    let n = 3 * placed_client::limits::DETECTIONS_BUFFER as u64;
    for seq in 0..n {
        rig.send_frame(seq, &px);
        // One round of the daemon's loop publishes the result; it returns (never blocks)
        // although one subscriber's queue is full from the 16th frame on.
        while !rig.daemon.poll_once().unwrap() {}
        for (i, r) in readers.iter().enumerate() {
            let d = r
                .receive_timeout(std::time::Duration::from_secs(5))
                .unwrap()
                .unwrap();
            assert_eq!(d.frame_sequence, seq);
            got[i] += 1;
        }
    }
    assert_eq!(got, [n; 4]);
    // The slow one holds only the newest results (overflow drops its oldest).
    let mut kept = vec![];
    while let Some(d) = never_reads.try_receive().unwrap() {
        kept.push(d.frame_sequence);
    }
    let buf = placed_client::limits::DETECTIONS_BUFFER as u64;
    assert_eq!(kept, (n - buf..n).collect::<Vec<_>>());
}
