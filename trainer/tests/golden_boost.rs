//! Tree training and AdaBoost against Dollar's toolbox (`binaryTreeTrain`, `adaBoostTrain`
//! under Octave, `shared/golden/acf-detect/train/`, see its README): the quantisation, one
//! tree with its root split, and 32 rounds of discrete AdaBoost, on `u8` and on `f32` data.
//! Skips, saying so, when `../shared` is absent (fails under CI).

use placed_trainer::adaboost::{AdaBoostParams, ada_boost_train};
use placed_trainer::tree::{QuantizedData, Samples, TreeParams, Weights, binary_tree_train};
use serde_json::Value;
use std::path::{Path, PathBuf};

const N: usize = 1000;
const F: usize = 200;
/// Tolerance the brief allows for boosting's `f32` sums; the measured differences are printed.
const TOL: f64 = 1e-5;

fn dir() -> Option<PathBuf> {
    placed_testkit::shared_with(
        "golden/acf-detect/train",
        &[
            "X0_u8.u8",
            "X1_u8.u8",
            "X0_f32.f32",
            "X1_f32.f32",
            "X0_f32_quantized.u8",
            "X1_f32_quantized.u8",
            "tree1_u8.json",
            "tree1_f32.json",
            "adaboost_u8.json",
            "adaboost_f32.json",
        ],
    )
}

fn json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

fn bytes(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn floats(path: &Path) -> Vec<f32> {
    bytes(path)
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

/// The data of an array object as `f64` (serde_json's parse may be an `f64` ulp off the
/// written double; every value compared here is an `f32` or an integer, recovered exactly by
/// rounding).
fn data(v: &Value) -> Vec<f64> {
    v["data"]
        .as_array()
        .unwrap_or_else(|| panic!("not an array object: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn f32s(v: &Value) -> Vec<f32> {
    data(v).into_iter().map(|x| x as f32).collect()
}

fn u32s(v: &Value) -> Vec<u32> {
    data(v).into_iter().map(|x| x as u32).collect()
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn tree_params(g: &Value) -> TreeParams {
    let p = &g["pTree"];
    assert_eq!(p["fracFtrs"].as_f64(), Some(1.0));
    TreeParams {
        n_bins: p["nBins"].as_u64().unwrap() as usize,
        max_depth: p["maxDepth"].as_u64().unwrap() as usize,
        min_weight: p["minWeight"].as_f64().unwrap(),
        frac_ftrs: 1.0,
        seed: 0,
    }
}

/// The four sample files of one type.
struct Problem {
    u8: [Vec<u8>; 2],
    f32: [Vec<f32>; 2],
}

impl Problem {
    fn load(d: &Path) -> Problem {
        let p = Problem {
            u8: [bytes(&d.join("X0_u8.u8")), bytes(&d.join("X1_u8.u8"))],
            f32: [floats(&d.join("X0_f32.f32")), floats(&d.join("X1_f32.f32"))],
        };
        assert!(p.u8.iter().all(|v| v.len() == N * F));
        assert!(p.f32.iter().all(|v| v.len() == N * F));
        p
    }
    fn samples(&self, kind: &str) -> [Samples<'_>; 2] {
        match kind {
            "u8" => [
                Samples::u8(&self.u8[0], N, F),
                Samples::u8(&self.u8[1], N, F),
            ],
            _ => [
                Samples::f32(&self.f32[0], N, F),
                Samples::f32(&self.f32[1], N, F),
            ],
        }
    }
}

#[test]
fn one_tree_matches_binary_tree_train() {
    let Some(d) = dir() else { return };
    let prob = Problem::load(&d);
    for kind in ["u8", "f32"] {
        let g = json(&d.join(format!("tree1_{kind}.json")));
        let [x0, x1] = prob.samples(kind);
        let p = tree_params(&g);
        let data = QuantizedData::new(&x0, &x1, p.n_bins).unwrap();
        // The quantisation.
        let q = &g["quantization"];
        assert_eq!(bits(&data.x_min), bits(&f32s(&q["xMin"])), "{kind}: xMin");
        assert_eq!(
            bits(&data.x_step),
            bits(&f32s(&q["xStep"])),
            "{kind}: xStep"
        );
        if kind == "f32" {
            assert_eq!(
                data.x0,
                bytes(&d.join("X0_f32_quantized.u8")),
                "X0 quantised"
            );
            assert_eq!(
                data.x1,
                bytes(&d.join("X1_f32_quantized.u8")),
                "X1 quantised"
            );
        }
        let t = binary_tree_train(&data, Weights::Uniform, &p).unwrap();
        let want = &g["tree"];
        assert_eq!(t.tree.fids, u32s(&want["fids"]), "{kind}: fids");
        assert_eq!(
            bits(&t.tree.thrs),
            bits(&f32s(&want["thrs"])),
            "{kind}: thrs"
        );
        assert_eq!(t.tree.child, u32s(&want["child"]), "{kind}: child");
        assert_eq!(bits(&t.tree.hs), bits(&f32s(&want["hs"])), "{kind}: hs");
        assert_eq!(
            bits(&t.tree.weights),
            bits(&f32s(&want["weights"])),
            "{kind}: weights"
        );
        assert_eq!(t.tree.depth, u32s(&want["depth"]), "{kind}: depth");
        assert_eq!(
            t.err.to_bits(),
            (g["err"].as_f64().unwrap() as f32).to_bits(),
            "{kind}: err"
        );
        // The root's per-feature search.
        let root = t.root_split.expect("the root splits");
        let rs = &g["root_split"];
        assert_eq!(root.fids, (0..F as u32).collect::<Vec<_>>());
        assert_eq!(
            bits(&root.errs),
            bits(&f32s(&rs["errsSt"])),
            "{kind}: errsSt"
        );
        let bins: Vec<u32> = root.bins.iter().map(|&b| u32::from(b)).collect();
        assert_eq!(bins, u32s(&rs["thrsSt"]), "{kind}: thrsSt");
        println!(
            "tree1_{kind}: fids {:?}, thrs, child, hs, weights, depth, err {} and the root's {F} \
             errsSt/thrsSt bit-identical",
            t.tree.fids, t.err
        );
    }
}

/// Largest |a - b| between our `f32`s and the golden `f32` values (the golden doubles hold
/// `f32`-computed values; see [`data`] on reading them).
fn max_diff(ours: &[f32], want: &Value) -> f64 {
    let want = f32s(want);
    assert_eq!(ours.len(), want.len());
    ours.iter()
        .zip(&want)
        .map(|(&a, &b)| (f64::from(a) - f64::from(b)).abs())
        .fold(0.0, f64::max)
}

#[test]
fn adaboost_matches_ada_boost_train() {
    let Some(d) = dir() else { return };
    let prob = Problem::load(&d);
    for kind in ["u8", "f32"] {
        let g = json(&d.join(format!("adaboost_{kind}.json")));
        let [x0, x1] = prob.samples(kind);
        let p = AdaBoostParams {
            tree: tree_params(&g),
            n_weak: g["nWeak"].as_u64().unwrap() as usize,
            discrete: g["discrete"].as_f64() == Some(1.0),
        };
        let t = ada_boost_train(&x0, &x1, &p).unwrap();
        let m = &t.model;
        assert_eq!((m.nodes, m.n_trees), (7, 32), "{kind}: shape");
        assert_eq!(m.fids, u32s(&g["fids"]), "{kind}: fids");
        assert_eq!(bits(&m.thrs), bits(&f32s(&g["thrs"])), "{kind}: thrs");
        assert_eq!(m.child, u32s(&g["child"]), "{kind}: child");
        assert_eq!(m.depth, u32s(&g["depth"]), "{kind}: depth");
        assert_eq!(u64::from(m.tree_depth), g["treeDepth"].as_u64().unwrap());
        let diffs = [
            ("hs", max_diff(&m.hs, &g["hs"])),
            ("weights", max_diff(&m.weights, &g["weights"])),
            ("errs", max_diff(&m.errs, &g["errs"])),
            ("losses", max_diff(&m.losses, &g["losses"])),
            ("H0", max_diff(&t.h0, &g["H0"])),
            ("H1", max_diff(&t.h1, &g["H1"])),
        ];
        for (name, dmax) in diffs {
            assert!(dmax <= TOL, "{kind}: {name} differs by {dmax}");
        }
        // The trained model applied (adaBoostApply) gives the training scores.
        assert_eq!(m.apply(&x0).unwrap(), t.h0);
        assert_eq!(m.apply(&x1).unwrap(), t.h1);
        let exact = |ours: &[f32], v: &Value| bits(ours) == bits(&f32s(v));
        let all_exact = exact(&m.hs, &g["hs"])
            && exact(&m.weights, &g["weights"])
            && exact(&m.errs, &g["errs"])
            && exact(&m.losses, &g["losses"])
            && exact(&t.h0, &g["H0"])
            && exact(&t.h1, &g["H1"]);
        let fp = t.h0.iter().filter(|&&h| h > 0.0).count();
        let fn_ = t.h1.iter().filter(|&&h| h < 0.0).count();
        let count = |k: &str| (g[k].as_f64().unwrap() * N as f64).round() as usize;
        assert_eq!(fp, count("train_fp"), "{kind}: false positives");
        assert_eq!(fn_, count("train_fn"), "{kind}: false negatives");
        println!(
            "adaboost_{kind}: fids, thrs, child, depth equal; max |diff| {}; all f32 values \
             bit-identical: {all_exact}",
            diffs
                .iter()
                .map(|(n, d)| format!("{n} {d:e}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
}
