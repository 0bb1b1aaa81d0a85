//! Reading a toolbox ACF detector (`acfTrain`'s `detector` struct) exported to JSON.
//!
//! The format (see `shared/golden/acf-detect/README.md`): an object with `clf` (the
//! `adaBoostTrain` model), `opts` (the detector options) and optionally `info` (the channel
//! types). Arrays are objects `{shape, dtype, order, data}` with `shape` the MATLAB size and
//! `data` the flat column-major list; `float32` values are written as the exact double of the
//! float. Scalars may be plain numbers or one-element lists.
//!
//! Read here: `clf.fids`, `thrs`, `child`, `hs` (nodes x trees) and `treeDepth`;
//! `opts.modelDs`, `modelDsPad`, `stride`, `cascThr`, `shrink` (or `pPyramid.pChns.shrink`)
//! and `pPyramid.pad`; the channel count from `info` (the sum of `nChns`) or, without `info`,
//! from `pPyramid.pChns` (3 colour + 1 magnitude + `nOrients` histograms). Everything else
//! (training options, NMS, the pyramid's other parameters) is ignored by [`from_acf_json`];
//! [`acf_detector_from_json`] also reads the pyramid (`opts.pPyramid`) and NMS (`opts.pNms`)
//! options `acfDetect` runs with, and refuses those the engine's channels do not implement.

use super::{BoostedError, BoostedModel, TreeArrays};
use crate::params::{ChnsParams, ModelGeometry, PyramidParams};
use serde_json::Value;

fn err(s: impl Into<String>) -> BoostedError {
    BoostedError::Format(s.into())
}

/// The member `key` of object `v` (`path` names `v` in messages).
fn field<'a>(v: &'a Value, path: &str, key: &str) -> Result<&'a Value, BoostedError> {
    v.get(key)
        .ok_or_else(|| err(format!("missing field {path}.{key}")))
}

/// A number given as a number, a one-element list, or a one-element array object.
fn scalar(v: &Value, what: &str) -> Result<f64, BoostedError> {
    match v {
        Value::Number(n) => n
            .as_f64()
            .ok_or_else(|| err(format!("{what}: not a number"))),
        Value::Array(a) if a.len() == 1 => scalar(&a[0], what),
        Value::Object(_) => match numbers(v, what)?.as_slice() {
            [x] => Ok(*x),
            _ => Err(err(format!("{what}: expected one number"))),
        },
        _ => Err(err(format!("{what}: expected a number"))),
    }
}

/// A list of numbers, or the data of an array object.
fn numbers(v: &Value, what: &str) -> Result<Vec<f64>, BoostedError> {
    let list = match v {
        Value::Array(a) => a,
        Value::Object(_) => {
            let data = field(v, what, "data")?
                .as_array()
                .ok_or_else(|| err(format!("{what}.data: expected a list")))?;
            if let Some(shape) = v.get("shape") {
                let dims = numbers(shape, &format!("{what}.shape"))?;
                let n = dims.iter().try_fold(1usize, |acc, &d| {
                    (d >= 0.0 && d.fract() == 0.0)
                        .then(|| acc.checked_mul(d as usize))
                        .flatten()
                });
                if n != Some(data.len()) {
                    return Err(err(format!(
                        "{what}: shape {dims:?} does not match {} values",
                        data.len()
                    )));
                }
            }
            data
        }
        Value::Number(_) => return Ok(vec![scalar(v, what)?]),
        _ => return Err(err(format!("{what}: expected numbers"))),
    };
    list.iter()
        .enumerate()
        .map(|(i, x)| {
            x.as_f64()
                .ok_or_else(|| err(format!("{what}[{i}]: not a number")))
        })
        .collect()
}

/// An array object's MATLAB shape `[rows, cols]` (a missing second dimension is 1).
fn shape2(v: &Value, what: &str) -> Result<[usize; 2], BoostedError> {
    let dims = numbers(field(v, what, "shape")?, &format!("{what}.shape"))?;
    let as_usize = |d: f64| (d >= 0.0 && d.fract() == 0.0).then_some(d as usize);
    match dims.as_slice() {
        [r] => Ok([
            as_usize(*r).ok_or_else(|| err(format!("{what}: bad shape")))?,
            1,
        ]),
        [r, c, rest @ ..] if rest.iter().all(|&d| d == 1.0) => Ok([
            as_usize(*r).ok_or_else(|| err(format!("{what}: bad shape")))?,
            as_usize(*c).ok_or_else(|| err(format!("{what}: bad shape")))?,
        ]),
        _ => Err(err(format!("{what}: expected a 2-D shape, got {dims:?}"))),
    }
}

fn u32s(v: &Value, what: &str) -> Result<Vec<u32>, BoostedError> {
    numbers(v, what)?
        .into_iter()
        .enumerate()
        .map(|(i, x)| {
            if x >= 0.0 && x <= u32::MAX as f64 && x.fract() == 0.0 {
                Ok(x as u32)
            } else {
                Err(err(format!("{what}[{i}] = {x}: not a uint32")))
            }
        })
        .collect()
}

/// `float32` values written as exact doubles. serde_json's default number parser may land a
/// few `f64` ulps from the written double, far below half an `f32` ulp, so rounding to `f32`
/// recovers the stored float; a value further than that from every `f32` (a model stored in
/// double precision) is an error rather than silently rounded.
fn f32s(v: &Value, what: &str) -> Result<Vec<f32>, BoostedError> {
    numbers(v, what)?
        .into_iter()
        .enumerate()
        .map(|(i, x)| {
            let f = x as f32;
            if f.is_finite() && (f as f64 - x).abs() <= x.abs() * f64::EPSILON * 8.0 {
                Ok(f)
            } else {
                Err(err(format!("{what}[{i}] = {x}: not a float32 value")))
            }
        })
        .collect()
}

fn count(v: f64, what: &str) -> Result<usize, BoostedError> {
    if v >= 0.0 && v.fract() == 0.0 && v < (1u64 << 32) as f64 {
        Ok(v as usize)
    } else {
        Err(err(format!("{what} = {v}: not a count")))
    }
}

/// Reads a toolbox ACF detector from its JSON export (see the module doc) into a validated
/// [`BoostedModel`].
///
/// Errors: malformed JSON, a missing or mistyped field, tree arrays of different shapes,
/// non-`float32` thresholds or leaf values ([`BoostedError::Format`]), and everything
/// [`BoostedModel::new`] rejects ([`BoostedError::Model`]).
pub fn from_acf_json(text: &str) -> Result<BoostedModel, BoostedError> {
    let v: Value = serde_json::from_str(text).map_err(|e| err(format!("not JSON: {e}")))?;
    model_from_value(&v)
}

/// A toolbox detector with the options `acfDetect` runs it with.
#[derive(Clone, Debug)]
pub struct AcfDetector {
    /// The trees, window geometry and cascade threshold.
    pub model: BoostedModel,
    /// `opts.pPyramid` as stored (`nOctUp` included; `acfModify` changes it before detecting
    /// small people, see [`AcfDetector::pyramid_for_min_height`]).
    pub pyramid: PyramidParams,
    /// `opts.pNms.overlap` (type `maxg`, overlap over the smaller area).
    pub nms_overlap: f32,
}

impl AcfDetector {
    /// The stored pyramid with `nOctUp` set so that a person of `min_height` pixels fills the
    /// model's object box (`ceil(log2(modelDs(1) / min_height))` octaves up, at least 0):
    /// `acfModify(detector, 'nOctUp', 1)` for the INRIA model and 50 px.
    pub fn pyramid_for_min_height(&self, min_height: f64) -> PyramidParams {
        let mut p = self.pyramid.clone();
        let up = (self.model.geometry().object_h / min_height.max(1.0))
            .log2()
            .ceil();
        p.n_oct_up = if up.is_finite() && up > 0.0 {
            up as usize
        } else {
            0
        };
        p
    }
}

/// Reads a toolbox ACF detector from its JSON export with its pyramid and NMS options.
///
/// The pyramid fields missing from `opts.pPyramid` take `chnsPyramid`'s defaults (`nPerOct`
/// 8, `nOctUp` 0, `nApprox` `nPerOct - 1`, lambdas estimated, `pad` [0 0], `minDs` [16 16],
/// `smooth` 1) and the channel fields `chnsCompute`'s; a missing `pNms` is `maxg` 0.65.
///
/// Errors: everything [`from_acf_json`] rejects, malformed options ([`BoostedError::Format`]),
/// and channel or NMS options the engine does not implement ([`BoostedError::Model`]): a
/// colour space other than LUV, a disabled or custom channel type, `colorChn` or `full` in
/// `pGradMag`, `softBin`, `useHog` or a `binSize` other than `shrink` in `pGradHist`, an NMS
/// other than `maxg` over the smaller area, a pad different from the model's, a channel count
/// different from the model's.
pub fn acf_detector_from_json(text: &str) -> Result<AcfDetector, BoostedError> {
    let v: Value = serde_json::from_str(text).map_err(|e| err(format!("not JSON: {e}")))?;
    let model = model_from_value(&v)?;
    let opts = field(&v, "", "opts")?;
    let pyramid = pyramid_from_opts(opts, model.geometry().shrink)?;
    let unsupported = |s: String| Err(BoostedError::Model(s));
    if pyramid.pad != model.pad() {
        return unsupported(format!(
            "pPyramid.pad {:?} differs from the model's pad {:?}",
            pyramid.pad,
            model.pad()
        ));
    }
    if pyramid.chns.n_channels() != model.channels() {
        return unsupported(format!(
            "the pyramid computes {} channels, the model reads {}",
            pyramid.chns.n_channels(),
            model.channels()
        ));
    }
    let nms_overlap = match opts.get("pNms") {
        None | Some(Value::Null) => 0.65,
        Some(n) => {
            for (key, want) in [("type", "maxg"), ("ovrDnm", "min")] {
                if let Some(t) = n.get(key)
                    && !text_is(Some(t), want)
                {
                    return unsupported(format!("pNms.{key} {t}: only {want:?} is implemented"));
                }
            }
            match n.get("overlap") {
                None => 0.5,
                Some(o) => scalar(o, "opts.pNms.overlap")? as f32,
            }
        }
    };
    Ok(AcfDetector {
        model,
        pyramid,
        nms_overlap,
    })
}

fn text_is(v: Option<&Value>, want: &str) -> bool {
    v.and_then(Value::as_str) == Some(want)
}

/// `opts.pPyramid` as [`PyramidParams`] (see [`acf_detector_from_json`]).
fn pyramid_from_opts(opts: &Value, shrink: usize) -> Result<PyramidParams, BoostedError> {
    let pp = field(opts, "opts", "pPyramid")?;
    let unsupported = |s: String| Err(BoostedError::Model(s));
    // A number at `path` below `v`, `None` when absent, null or an empty list.
    let num = |v: &Value, path: &[&str]| -> Result<Option<f64>, BoostedError> {
        let mut at = v;
        for k in path {
            match at.get(k) {
                Some(x) => at = x,
                None => return Ok(None),
            }
        }
        match at {
            Value::Null => Ok(None),
            Value::Array(a) if a.is_empty() => Ok(None),
            x => scalar(x, &path.join(".")).map(Some),
        }
    };
    let cnt = |v: &Value, path: &[&str], default: usize| -> Result<usize, BoostedError> {
        num(v, path)?.map_or(Ok(default), |x| count(x, &path.join(".")))
    };
    let pair = |key: &str, default: [usize; 2]| -> Result<[usize; 2], BoostedError> {
        match pp.get(key) {
            None | Some(Value::Null) => Ok(default),
            Some(x) => match numbers(x, key)?.as_slice() {
                [h, w] => Ok([count(*h, key)?, count(*w, key)?]),
                other => Err(err(format!(
                    "opts.pPyramid.{key}: expected [h, w], got {other:?}"
                ))),
            },
        }
    };
    let n_per_oct = cnt(pp, &["nPerOct"], 8)?;
    let n_oct_up = cnt(pp, &["nOctUp"], 0)?;
    let n_approx = match num(pp, &["nApprox"])? {
        None => n_per_oct.saturating_sub(1),
        Some(x) if x < 0.0 => n_per_oct.saturating_sub(1),
        Some(x) => count(x, "nApprox")?,
    };
    let lambdas = match pp.get("lambdas") {
        None | Some(Value::Null) => None,
        Some(x) => match numbers(x, "opts.pPyramid.lambdas")?.as_slice() {
            [] => None,
            [a, b, c] => Some([*a as f32, *b as f32, *c as f32]),
            other => {
                return Err(err(format!(
                    "opts.pPyramid.lambdas: expected 3 values, got {other:?}"
                )));
            }
        },
    };
    let pad = pair("pad", [0, 0])?;
    let min_ds = pair("minDs", [16, 16])?;
    let smooth = num(pp, &["smooth"])?.unwrap_or(1.0) as f32;

    let pc = pp.get("pChns").cloned().unwrap_or(Value::Null);
    let chns_shrink = cnt(&pc, &["shrink"], shrink)?;
    if chns_shrink != shrink {
        return unsupported(format!(
            "pChns.shrink {chns_shrink} differs from opts.shrink {shrink}"
        ));
    }
    for key in ["pColor", "pGradMag", "pGradHist"] {
        if num(&pc, &[key, "enabled"])?.is_some_and(|e| e == 0.0) {
            return unsupported(format!(
                "pChns.{key} is disabled: the engine computes all ten channels"
            ));
        }
    }
    match pc.get("pCustom") {
        None | Some(Value::Null) => {}
        Some(Value::Array(a)) if a.is_empty() => {}
        Some(_) => return unsupported("pChns.pCustom: custom channels are not implemented".into()),
    }
    if let Some(cs) = pc.get("pColor").and_then(|c| c.get("colorSpace"))
        && !text_is(Some(cs), "luv")
    {
        return unsupported(format!("pColor.colorSpace {cs}: only luv is implemented"));
    }
    for (path, what) in [
        (["pGradMag", "colorChn"], "colorChn"),
        (["pGradMag", "full"], "full"),
        (["pGradHist", "softBin"], "softBin"),
        (["pGradHist", "useHog"], "useHog"),
    ] {
        if let Some(x) = num(&pc, &path)?
            && x != 0.0
        {
            return unsupported(format!("{}.{what} = {x}: only 0 is implemented", path[0]));
        }
    }
    if let Some(b) = num(&pc, &["pGradHist", "binSize"])?
        && b != shrink as f64
    {
        return unsupported(format!(
            "pGradHist.binSize {b}: only binSize = shrink ({shrink}) is implemented"
        ));
    }
    let defaults = ChnsParams::default();
    let chns = ChnsParams {
        shrink,
        color_smooth: num(&pc, &["pColor", "smooth"])?.map_or(defaults.color_smooth, |x| x as f32),
        norm_rad: cnt(&pc, &["pGradMag", "normRad"], defaults.norm_rad)?,
        norm_const: num(&pc, &["pGradMag", "normConst"])?.map_or(defaults.norm_const, |x| x as f32),
        n_orients: cnt(&pc, &["pGradHist", "nOrients"], defaults.n_orients)?,
    };
    Ok(PyramidParams {
        chns,
        n_per_oct,
        n_oct_up,
        n_approx,
        lambdas,
        pad,
        min_ds,
        smooth,
    })
}

/// The detector in `v` (see [`from_acf_json`]).
fn model_from_value(v: &Value) -> Result<BoostedModel, BoostedError> {
    let clf = field(v, "", "clf")?;
    let opts = field(v, "", "opts")?;

    let arr = |name: &str| field(clf, "clf", name);
    let shape = shape2(arr("fids")?, "clf.fids")?;
    for name in ["thrs", "child", "hs"] {
        let s = shape2(arr(name)?, &format!("clf.{name}"))?;
        if s != shape {
            return Err(err(format!(
                "clf.{name} has shape {s:?}, clf.fids {shape:?}"
            )));
        }
    }
    let tree_depth = match clf.get("treeDepth") {
        None | Some(Value::Null) => 0,
        Some(d) => count(scalar(d, "clf.treeDepth")?, "clf.treeDepth")? as u32,
    };
    let trees = TreeArrays {
        nodes: shape[0],
        fids: u32s(arr("fids")?, "clf.fids")?,
        thrs: f32s(arr("thrs")?, "clf.thrs")?,
        child: u32s(arr("child")?, "clf.child")?,
        hs: f32s(arr("hs")?, "clf.hs")?,
        tree_depth,
    };

    let pair = |name: &str| -> Result<[f64; 2], BoostedError> {
        match numbers(field(opts, "opts", name)?, &format!("opts.{name}"))?.as_slice() {
            [h, w] => Ok([*h, *w]),
            other => Err(err(format!("opts.{name}: expected [h, w], got {other:?}"))),
        }
    };
    let model_ds = pair("modelDs")?;
    let model_ds_pad = pair("modelDsPad")?;
    let ppyr = field(opts, "opts", "pPyramid")?;
    let pchns = ppyr.get("pChns");
    let shrink = match (opts.get("shrink"), pchns.and_then(|p| p.get("shrink"))) {
        (Some(s), _) | (None, Some(s)) => count(scalar(s, "opts.shrink")?, "opts.shrink")?,
        (None, None) => return Err(err("missing field opts.shrink")),
    };
    let stride = count(
        scalar(field(opts, "opts", "stride")?, "opts.stride")?,
        "opts.stride",
    )?;
    let casc_thr = scalar(field(opts, "opts", "cascThr")?, "opts.cascThr")? as f32;
    let pad = match numbers(field(ppyr, "opts.pPyramid", "pad")?, "opts.pPyramid.pad")?.as_slice() {
        [h, w] => [count(*h, "pad")?, count(*w, "pad")?],
        other => {
            return Err(err(format!(
                "opts.pPyramid.pad: expected [h, w], got {other:?}"
            )));
        }
    };
    let channels = match v.get("info") {
        Some(Value::Array(types)) => {
            let mut n = 0;
            for (i, t) in types.iter().enumerate() {
                let what = format!("info[{i}].nChns");
                n += count(
                    scalar(field(t, &format!("info[{i}]"), "nChns")?, &what)?,
                    &what,
                )?;
            }
            n
        }
        Some(_) => return Err(err("info: expected a list of channel types")),
        None => {
            let p = pchns.ok_or_else(|| err("missing field opts.pPyramid.pChns (or info)"))?;
            let enabled = |key: &str| -> Result<bool, BoostedError> {
                Ok(match p.get(key).and_then(|k| k.get("enabled")) {
                    None => true,
                    Some(e) => scalar(e, &format!("pChns.{key}.enabled"))? != 0.0,
                })
            };
            let orients = match p.get("pGradHist").and_then(|g| g.get("nOrients")) {
                None => 6,
                Some(n) => count(scalar(n, "nOrients")?, "nOrients")?,
            };
            3 * usize::from(enabled("pColor")?)
                + usize::from(enabled("pGradMag")?)
                + orients * usize::from(enabled("pGradHist")?)
        }
    };
    let geometry = ModelGeometry {
        window_w: model_ds_pad[1],
        window_h: model_ds_pad[0],
        object_w: model_ds[1],
        object_h: model_ds[0],
        shrink,
        stride,
    };
    BoostedModel::new(geometry, channels, casc_thr, pad, trees)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A one-tree depth-2 detector in the export format.
    fn doc(fids: &str, child: &str, thr0: &str) -> String {
        format!(
            r#"{{"clf": {{
              "fids": {{"shape": [7, 1], "dtype": "uint32", "data": {fids}}},
              "thrs": {{"shape": [7, 1], "dtype": "single", "data": [{thr0}, 0.25, 0.75, 0, 0, 0, 0]}},
              "child": {{"shape": [7, 1], "dtype": "uint32", "data": {child}}},
              "hs": {{"shape": [7, 1], "dtype": "single", "data": [0, 0, 0, -1.5, 0.5, 1.25, 2]}},
              "treeDepth": 2}},
             "opts": {{"modelDs": [100, 41], "modelDsPad": [128, 64], "stride": 4,
               "cascThr": -1, "shrink": 4,
               "pPyramid": {{"pad": [16, 12], "pChns": {{"shrink": 4}}}}}},
             "info": [{{"nChns": 3}}, {{"nChns": 1}}, {{"nChns": 6}}]}}"#
        )
    }

    const FIDS: &str = "[5119, 1, 2, 0, 0, 0, 0]";
    const CHILD: &str = "[2, 4, 6, 0, 0, 0, 0]";

    #[test]
    fn reads_a_small_detector() {
        let m = from_acf_json(&doc(FIDS, CHILD, "0.5")).unwrap();
        assert_eq!(m.n_trees(), 1);
        assert_eq!(m.channels(), 10);
        assert_eq!(m.casc_thr(), -1.0);
        assert_eq!(m.pad(), [16, 12]);
        assert!(m.is_full_depth2());
        assert_eq!(m.geometry(), &ModelGeometry::inria());
        assert_eq!(m.trees().hs[6], 2.0);
    }

    #[test]
    fn rejects_bad_files() {
        let bad = [
            doc("[5120, 1, 2, 0, 0, 0, 0]", CHILD, "0.5"),
            doc(FIDS, "[2, 7, 6, 0, 0, 0, 0]", "0.5"),
            doc(FIDS, CHILD, "0.1"),
            doc("[-1, 1, 2, 0, 0, 0, 0]", CHILD, "0.5"),
            doc("[1, 1, 2, 0, 0, 0]", CHILD, "0.5"),
            doc(FIDS, CHILD, "\"x\""),
            "{".into(),
            "{\"clf\": {}}".into(),
            doc(FIDS, CHILD, "0.5").replace("\"stride\": 4", "\"stride\": 0"),
            doc(FIDS, CHILD, "0.5").replace("[128, 64]", "[128]"),
        ];
        for (i, text) in bad.iter().enumerate() {
            assert!(from_acf_json(text).is_err(), "case {i} accepted");
        }
        // Without `info`, channels come from pChns (3 + 1 + 6 by default).
        let no_info = doc(FIDS, CHILD, "0.5").replace(
            r#""info": [{"nChns": 3}, {"nChns": 1}, {"nChns": 6}]"#,
            r#""x": 0"#,
        );
        assert_eq!(from_acf_json(&no_info).unwrap().channels(), 10);
    }

    /// `pPyramid` and `pNms` as `acfTrain` stores them for the INRIA detector.
    const FULL_OPTS: &str = r#""pPyramid": {"pChns": {"shrink": 4,
        "pColor": {"enabled": 1, "smooth": 1, "colorSpace": "luv"},
        "pGradMag": {"enabled": 1, "colorChn": 0, "normRad": 5, "normConst": 0.005, "full": 0},
        "pGradHist": {"enabled": 1, "binSize": [], "nOrients": 6, "softBin": 0, "useHog": 0,
          "clipHog": 0.2},
        "pCustom": [], "complete": 1},
      "nPerOct": 8, "nOctUp": 0, "nApprox": 7, "lambdas": [0, 0.11579, 0.11579],
      "pad": [16, 12], "minDs": [100, 41], "smooth": 1, "concat": 1, "complete": 1},
      "pNms": {"type": "maxg", "overlap": 0.65, "ovrDnm": "min"}"#;

    fn full_doc() -> String {
        doc(FIDS, CHILD, "0.5").replace(
            r#""pPyramid": {"pad": [16, 12], "pChns": {"shrink": 4}}"#,
            FULL_OPTS,
        )
    }

    #[test]
    fn reads_the_pyramid_and_nms_options() {
        let d = acf_detector_from_json(&full_doc()).unwrap();
        let mut want = PyramidParams::for_model(&ModelGeometry::inria());
        want.lambdas = Some([0.0, 0.11579, 0.11579]);
        assert_eq!(d.pyramid, want);
        assert_eq!(d.nms_overlap, 0.65);
        assert_eq!(d.model.pad(), [16, 12]);
        for (min_height, up) in [(50.0, 1), (100.0, 0), (200.0, 0), (20.0, 3), (0.0, 7)] {
            assert_eq!(
                d.pyramid_for_min_height(min_height).n_oct_up,
                up,
                "{min_height}"
            );
        }
        // Fields left out take chnsPyramid's defaults; a missing pNms is maxg 0.65.
        let d = acf_detector_from_json(&doc(FIDS, CHILD, "0.5")).unwrap();
        assert_eq!(
            (d.pyramid.n_per_oct, d.pyramid.n_oct_up, d.pyramid.n_approx),
            (8, 0, 7)
        );
        assert_eq!((d.pyramid.lambdas, d.pyramid.min_ds), (None, [16, 16]));
        assert_eq!(
            (d.pyramid.chns.clone(), d.nms_overlap),
            (ChnsParams::default(), 0.65)
        );
    }

    #[test]
    fn refuses_options_the_engine_does_not_implement() {
        for (from, to) in [
            (r#""softBin": 0"#, r#""softBin": 1"#),
            (r#""useHog": 0"#, r#""useHog": 1"#),
            (r#""binSize": []"#, r#""binSize": 2"#),
            (r#""colorChn": 0"#, r#""colorChn": 1"#),
            (r#""full": 0"#, r#""full": 1"#),
            (r#""colorSpace": "luv""#, r#""colorSpace": "rgb""#),
            (r#""pColor": {"enabled": 1"#, r#""pColor": {"enabled": 0"#),
            (r#""pCustom": []"#, r#""pCustom": [{"name": "x"}]"#),
            (r#""type": "maxg""#, r#""type": "max""#),
            (r#""ovrDnm": "min""#, r#""ovrDnm": "union""#),
            (r#""pChns": {"shrink": 4"#, r#""pChns": {"shrink": 2"#),
        ] {
            let text = full_doc().replace(from, to);
            assert_ne!(text, full_doc(), "{from}");
            let e = acf_detector_from_json(&text).unwrap_err();
            assert!(matches!(e, BoostedError::Model(_)), "{to}: {e}");
        }
        // Malformed options are format errors.
        let text = full_doc().replace(r#""minDs": [100, 41]"#, r#""minDs": [100]"#);
        assert!(matches!(
            acf_detector_from_json(&text),
            Err(BoostedError::Format(_))
        ));
        // The trees alone still load (e.g. the Caltech model, whose softBin is 1).
        let text = full_doc().replace(r#""softBin": 0"#, r#""softBin": 1"#);
        assert!(from_acf_json(&text).is_ok());
    }
}
