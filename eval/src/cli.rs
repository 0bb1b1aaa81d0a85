//! The `placectl eval` command: arguments ([`EvalArgs`]) and body ([`run_cli`]).

use std::path::PathBuf;

use anyhow::Context;
use serde_json::json;

use crate::csv::{read_dets, read_gt};
use crate::diagnose::diagnose;
use crate::frames::{FrameRange, FrameSelection};
use crate::metrics::{DEFAULT_IOU, EvalOptions, evaluate, people_overlap};
use crate::plot::{Figure, PlotCurve};
use crate::report::write_report;

/// Arguments of `placectl eval`: score one detection file against ground truth.
#[derive(Debug, Clone, PartialEq, clap::Args)]
pub struct EvalArgs {
    /// Ground truth CSV: `frame,x,y,w,h,ignore[,...]` with a header line.
    #[arg(long, value_name = "CSV")]
    pub gt: PathBuf,
    /// Detections CSV: `frame,x,y,w,h,score` with a header line.
    #[arg(long, value_name = "CSV")]
    pub dets: PathBuf,
    /// Evaluate only frames A..=B of both files and count every frame of the range for FPPI
    /// (default: every frame present in either file is evaluated and counted).
    #[arg(long, value_name = "A-B")]
    pub frames: Option<FrameRange>,
    /// Write curves (CSV), per-box flags (CSV), the summary (JSON) and the PR and miss-rate/FPPI
    /// plots (PNG and SVG) into this folder.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// Overlap threshold: IoU for normal boxes, intersection over detection area for ignore boxes.
    #[arg(long, default_value_t = DEFAULT_IOU, value_name = "THR")]
    pub iou: f64,
    /// Curve name in the plots' legends (default: the detection file's stem).
    #[arg(long)]
    pub name: Option<String>,
    /// Other detection files to evaluate the same way and draw on the same figures
    /// (`compare_pr.png/svg`, `compare_roc.png/svg` in `--plot DIR`), as `NAME=CSV`; their
    /// summaries go under `"compare"` in the JSON, each with `"people"`: how many ground-truth
    /// people both files find, only the main one (`first_only`), only this one, or neither.
    /// Repeatable.
    #[arg(long, value_name = "NAME=CSV")]
    pub compare: Vec<String>,
}

/// Runs one evaluation and returns its JSON summary: the [`crate::EvalSummary`] fields plus `gt`,
/// `dets` (the input paths) and `files` (what was written into `--plot DIR`, empty without it).
/// Printing it is the caller's job (see [`run_and_print`]).
pub fn run_cli(args: &EvalArgs) -> anyhow::Result<serde_json::Value> {
    let gt = read_gt(&args.gt).context("reading ground truth")?;
    let dets = read_dets(&args.dets).context("reading detections")?;
    let opts = EvalOptions {
        iou: args.iou,
        frames: args
            .frames
            .map_or(FrameSelection::Present, FrameSelection::Range),
    };
    let result = evaluate(&gt, &dets, &opts)?;
    let diagnosis = diagnose(&result);
    let files = match &args.plot {
        Some(dir) => {
            let name = args.name.clone().unwrap_or_else(|| {
                args.dets
                    .file_stem()
                    .map_or("detections".into(), |s| s.to_string_lossy().into_owned())
            });
            write_report(dir, &name, &result).context("writing the report")?
        }
        None => Vec::new(),
    };
    let mut v = serde_json::to_value(result.summary())?;
    let mut others = serde_json::Map::new();
    let mut files = files;
    if !args.compare.is_empty() {
        let main_name = args.name.clone().unwrap_or_else(|| {
            args.dets
                .file_stem()
                .map_or("detections".into(), |s| s.to_string_lossy().into_owned())
        });
        let mut curves = vec![(main_name, result)];
        for spec in &args.compare {
            let (name, path) = spec
                .split_once('=')
                .with_context(|| format!("--compare {spec:?} is not NAME=CSV"))?;
            let d = read_dets(std::path::Path::new(path))
                .with_context(|| format!("reading {name} detections"))?;
            let r = evaluate(&gt, &d, &opts)?;
            let mut o = serde_json::to_value(r.summary())?;
            // Of the people either finds, which both find (`first` = the main detections).
            let people = people_overlap(&curves[0].1, &r).map_err(anyhow::Error::msg)?;
            o.as_object_mut()
                .expect("summary is an object")
                .insert("people".into(), serde_json::to_value(people)?);
            o.as_object_mut()
                .expect("summary is an object")
                .insert("diagnosis".into(), serde_json::to_value(diagnose(&r))?);
            others.insert(name.to_string(), o);
            curves.push((name.to_string(), r));
        }
        if let Some(dir) = &args.plot {
            let mut pr = Figure::pr("precision / recall");
            let mut roc = Figure::roc("miss rate / FPPI");
            for (name, r) in &curves {
                pr.push(PlotCurve::pr(name, r));
                roc.push(PlotCurve::roc(name, r));
            }
            for (fig, stem) in [(&pr, "compare_pr"), (&roc, "compare_roc")] {
                for ext in ["png", "svg"] {
                    let path = dir.join(format!("{stem}.{ext}"));
                    fig.save(&path).context("writing the comparison plots")?;
                    files.push(path);
                }
            }
        }
    }
    let obj = v.as_object_mut().expect("summary is an object");
    obj.insert("diagnosis".into(), serde_json::to_value(diagnosis)?);
    obj.insert("gt".into(), json!(args.gt));
    obj.insert("dets".into(), json!(args.dets));
    obj.insert("files".into(), json!(files));
    if !others.is_empty() {
        obj.insert("compare".into(), serde_json::Value::Object(others));
    }
    Ok(v)
}

/// [`run_cli`], then prints the summary as pretty JSON on stdout.
pub fn run_and_print(args: &EvalArgs) -> anyhow::Result<()> {
    let v = run_cli(args)?;
    println!("{}", serde_json::to_string_pretty(&v)?);
    Ok(())
}
