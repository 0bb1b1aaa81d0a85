//! The `placectl eval` command: arguments ([`EvalArgs`]) and body ([`run_cli`]).

use std::path::PathBuf;

use anyhow::Context;
use serde_json::json;

use crate::csv::{read_dets, read_gt};
use crate::frames::{FrameRange, FrameSelection};
use crate::metrics::{DEFAULT_IOU, EvalOptions, evaluate};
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
    let obj = v.as_object_mut().expect("summary is an object");
    obj.insert("gt".into(), json!(args.gt));
    obj.insert("dets".into(), json!(args.dets));
    obj.insert("files".into(), json!(files));
    Ok(v)
}

/// [`run_cli`], then prints the summary as pretty JSON on stdout.
pub fn run_and_print(args: &EvalArgs) -> anyhow::Result<()> {
    let v = run_cli(args)?;
    println!("{}", serde_json::to_string_pretty(&v)?);
    Ok(())
}
