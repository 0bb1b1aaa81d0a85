//! Loading a model from a bank into an existing `PackedModel` of the right shape allocates
//! nothing (what the daemon's LRU of models does on every swap): a counting global allocator
//! watches `Bank::packed_into` and `Bank::fallback_packed_into`.

use placed_detector::params::ModelGeometry;
use placed_model_bank::bank::{BankMeta, PlaceEntry, TrainingSummary, write_bank_bytes};
use placed_model_bank::{Bank, BankError};

#[global_allocator]
static A: placed_testkit::alloc::Counting = placed_testkit::alloc::Counting;

use placed_testkit::alloc::allocations;

fn bank_bytes(g: &ModelGeometry, n: usize) -> Vec<u8> {
    let d = g.cells_w() * g.cells_h() * 10;
    let meta = BankMeta::new(g, 10, [0.0, 0.11, 0.11], "time-n10", -0.5);
    let places: Vec<(PlaceEntry, Vec<f32>)> = (0..n)
        .map(|k| {
            let e = PlaceEntry {
                frame: k as u32,
                lap: 1,
                t: k as f64,
                pose: None,
                appearance: vec![],
                bias: k as f32 * 0.1,
                summary: TrainingSummary::default(),
                crc: 0,
            };
            let w = (0..d)
                .map(|i| ((i * 31 + k * 7) % 97) as f32 * 1e-3)
                .collect();
            (e, w)
        })
        .collect();
    let fallback: Vec<f32> = (0..d).map(|i| (i % 13) as f32 * -1e-3).collect();
    write_bank_bytes(meta, &fallback, &places).unwrap()
}

#[test]
fn packed_into_allocates_nothing_when_the_shape_matches() {
    for g in [ModelGeometry::inria(), ModelGeometry::caltech()] {
        let bytes = bank_bytes(&g, 5);
        let bank = Bank::new(bytes.as_slice()).unwrap();
        let mut slot = bank.packed(0).unwrap();
        let before = allocations();
        for round in 0..3 {
            for k in 0..5 {
                bank.packed_into((k + round) % 5, &mut slot).unwrap();
            }
            bank.fallback_packed_into(&mut slot).unwrap();
        }
        bank.packed_into(3, &mut slot).unwrap();
        let after = allocations();
        assert_eq!(after - before, 0, "packed_into allocated");
        // And the copy is the model.
        assert_eq!(slot, bank.packed(3).unwrap());
        assert_eq!(slot.bias(), 0.3f32);
        let (w, b) = bank.model(3).unwrap();
        assert_eq!(slot.weights(), w);
        assert_eq!(slot.bias(), b);
    }
}

#[test]
fn packed_into_a_model_of_another_shape_reshapes_it() {
    let small = bank_bytes(&ModelGeometry::caltech(), 2);
    let large = bank_bytes(&ModelGeometry::inria(), 2);
    let small = Bank::new(small.as_slice()).unwrap();
    let large = Bank::new(large.as_slice()).unwrap();
    let mut slot = small.packed(1).unwrap();
    large.packed_into(1, &mut slot).unwrap();
    assert_eq!(slot, large.packed(1).unwrap());
    small.fallback_packed_into(&mut slot).unwrap();
    assert_eq!(slot, small.fallback_packed().unwrap());
    assert!(matches!(
        small.packed_into(9, &mut slot),
        Err(BankError::NoSuchModel { index: 9, n: 2 })
    ));
}

/// A boosted bank whose place models have more trees than its fallback (as adapted place
/// models do): a slot made from the fallback with the bank's reserve loads any of them
/// without allocating.
#[test]
fn boosted_models_load_into_a_slot_without_allocating() {
    use placed_detector::boosted::{AcfDetector, BoostedModel, TreeArrays};
    use placed_detector::model::AnyModel;
    use placed_detector::params::PyramidParams;
    use placed_model_bank::bank::write_boosted_bank_bytes;
    let g = ModelGeometry::inria();
    let nf = (g.cells_w() * g.cells_h() * 10) as u32;
    let model = |trees: u32, salt: u32| {
        let mut t = TreeArrays {
            nodes: 7,
            tree_depth: 2,
            ..TreeArrays::default()
        };
        for i in 0..trees {
            for k in 0..7u32 {
                let internal = k < 3;
                t.fids.push(if internal {
                    (i * 131 + k * 17 + salt) % nf
                } else {
                    0
                });
                t.thrs.push(if internal { 0.05 * k as f32 } else { 0.0 });
                t.child.push(if internal { 2 * k + 2 } else { 0 });
                t.hs.push(if internal {
                    0.0
                } else {
                    0.1 * (k + salt) as f32 - 0.6
                });
            }
        }
        let pad = PyramidParams::for_model(&g).pad;
        BoostedModel::new(g.clone(), 10, -1.0, pad, t).unwrap()
    };
    let fallback = AcfDetector {
        model: model(64, 0),
        pyramid: PyramidParams::for_model(&g),
        nms_overlap: 0.65,
    };
    let places: Vec<BoostedModel> = (1..=4).map(|k| model(64 + 8 * k, k)).collect();
    let entries: Vec<PlaceEntry> = (0..4)
        .map(|k| PlaceEntry {
            frame: k,
            lap: 1,
            t: k as f64,
            pose: None,
            appearance: vec![],
            bias: 0.0,
            summary: TrainingSummary::default(),
            crc: 0,
        })
        .collect();
    let pairs: Vec<_> = entries.iter().zip(&places).collect();
    let b = write_boosted_bank_bytes(
        BankMeta::of_boosted(&fallback, "time-n10"),
        &fallback.model,
        &pairs,
    )
    .unwrap();
    let bank = Bank::new(b.as_slice()).unwrap();
    let mut slot = bank.any_model(0).unwrap();
    let before = allocations();
    for round in 0..3 {
        for k in 0..=4 {
            bank.any_model_into((k + round) % 5, &mut slot).unwrap();
        }
    }
    let after = allocations();
    assert_eq!(after - before, 0, "loading boosted models allocated");
    let AnyModel::Boosted(d) = &slot else {
        panic!("a boosted slot")
    };
    // The last load was block (4 + 2) % 5 = 1: place model 0.
    assert_eq!(d.model.trees(), places[0].trees());
}
