//! Helpers shared by the integration tests: finding `shared/` and reading the goldens.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// `shared/golden/liblinear`: `None`, reported as a skip, if it or its `cases.json` is missing
/// outside CI; under CI that fails the test.
pub fn liblinear_golden_dir() -> Option<PathBuf> {
    placed_testkit::shared_with("golden/liblinear", &["cases.json"])
}

pub fn read_f32(path: &Path) -> Vec<f32> {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(b.len() % 4, 0, "{}", path.display());
    b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

pub fn read_f64(path: &Path) -> Vec<f64> {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(b.len() % 8, 0, "{}", path.display());
    b.chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

pub fn read_i8(path: &Path) -> Vec<i8> {
    std::fs::read(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .into_iter()
        .map(|v| v as i8)
        .collect()
}

/// One golden case: the data and, per solver, LIBLINEAR's answer.
pub struct Case {
    pub name: String,
    pub x: Vec<f32>,
    pub y: Vec<i8>,
    pub n: usize,
    pub d: usize,
    pub c: f64,
    pub weight_pos: f64,
    pub weight_neg: f64,
    pub bias_feature: f32,
    pub meta: serde_json::Value,
    pub dir: PathBuf,
}

pub struct Reference {
    pub w: Vec<f64>,
    pub bias: f64,
    pub eps: f64,
    pub primal_objective: f64,
    pub train_accuracy: f64,
}

impl Case {
    pub fn load(dir: &Path, name: &str) -> Case {
        let cases: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("cases.json")).unwrap())
                .unwrap();
        let meta = cases[name].clone();
        let n = meta["n"].as_u64().unwrap() as usize;
        let d = meta["d"].as_u64().unwrap() as usize;
        let x = read_f32(&dir.join(format!("{name}_X.f32")));
        let y = read_i8(&dir.join(format!("{name}_y.i8")));
        assert_eq!(x.len(), n * d);
        assert_eq!(y.len(), n);
        Case {
            name: name.to_string(),
            x,
            y,
            n,
            d,
            c: meta["C"].as_f64().unwrap(),
            weight_pos: meta["weight_pos"].as_f64().unwrap(),
            weight_neg: meta["weight_neg"].as_f64().unwrap(),
            bias_feature: meta["bias_feature"].as_f64().unwrap() as f32,
            meta,
            dir: dir.to_path_buf(),
        }
    }

    pub fn reference(&self, solver: &str) -> Reference {
        let s = &self.meta["solvers"][solver];
        let w = read_f64(&self.dir.join(format!("{}_{solver}_w.f64", self.name)));
        assert_eq!(w.len(), self.d);
        Reference {
            w,
            bias: s["bias"].as_f64().unwrap(),
            eps: s["eps"].as_f64().unwrap(),
            primal_objective: s["primal_objective"].as_f64().unwrap(),
            train_accuracy: s["train_accuracy"].as_f64().unwrap(),
        }
    }
}
