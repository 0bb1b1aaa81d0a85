//! Choosing, per place, between its own model and the generic one, on mapping frames the place
//! model did not train on (`PlaceTraining::hold_out`).
//!
//! A place's frames are split: every other one (by the place's own order, nearest first) is
//! held out, the rest trains the model; a place of fewer than four frames trains on all of
//! them and is measured on the four next-nearest frames instead. Both models then detect in
//! the held-out frames and are scored against the mapping lap's ground truth (average
//! precision, the evaluator's protocol); the place model is used only if it is strictly
//! better there (`HeldOut::place_wins`). The measure goes into the model file's metadata,
//! hence into the bank, so the daemon and `placectl detect --bank` make the same choice.

use super::{PlaceKind, PlaceSize, training_frames};
use crate::hnm::NegImage;
use crate::places::MapFrame;
use anyhow::{Context, Result};
use placed_dataset::{Route, RouteFrame};
use placed_detector::detect::{Detector, DetectorConfig, Model};
use placed_eval::{EvalOptions, GtBox, ScoredBox, evaluate};
use placed_model_bank::bank::HeldOut;
use rayon::prelude::*;
use std::collections::{BTreeSet, HashMap};

/// Frames added around a place too small to split.
const RING: usize = 4;

/// `(training frames, held-out frames)` of place `i` (lap indices).
pub(super) fn split(
    kind: PlaceKind,
    map: &[MapFrame],
    i: usize,
    n: PlaceSize,
    frame_step: usize,
) -> Result<(Vec<usize>, Vec<usize>)> {
    let frames = training_frames(kind, map, i, n, frame_step)?;
    if frames.len() >= RING {
        let train = frames.iter().copied().step_by(2).collect();
        let held = frames.iter().copied().skip(1).step_by(2).collect();
        return Ok((train, held));
    }
    let size = PlaceSize::N(frames.len() + RING);
    let ring: Vec<usize> = training_frames(kind, map, i, size, frame_step)?
        .into_iter()
        .filter(|j| !frames.contains(j))
        .collect();
    Ok((frames, ring))
}

/// The held-out frames' images, ground truth and the generic model's detections, computed
/// once for every place that holds them out.
pub(super) struct Judge<'a> {
    all: &'a [NegImage],
    lap: &'a [&'a RouteFrame],
    gt: HashMap<usize, Vec<GtBox>>,
    generic: HashMap<usize, Vec<ScoredBox>>,
    cfg: DetectorConfig,
}

impl<'a> Judge<'a> {
    /// Detects with `generic` in every frame of `held` (lap indices, the union over places).
    pub(super) fn new(
        all: &'a [NegImage],
        lap: &'a [&'a RouteFrame],
        route: &Route,
        generic: &Model,
        cfg: DetectorConfig,
        held: &BTreeSet<usize>,
    ) -> Result<Judge<'a>> {
        let gt = held
            .iter()
            .map(|&j| (j, route.boxes(lap[j].frame).to_vec()))
            .collect();
        let dets: Vec<(usize, Vec<ScoredBox>)> = held
            .par_iter()
            .map_init(Detector::new, |det, &j| {
                Ok((j, detect(det, &all[j], lap[j].frame, generic, &cfg)?))
            })
            .collect::<Result<_>>()?;
        Ok(Judge {
            all,
            lap,
            gt,
            generic: dets.into_iter().collect(),
            cfg,
        })
    }

    /// The place model `model` against the generic model on `held`.
    pub(super) fn measure(&self, model: &Model, held: &[usize]) -> Result<HeldOut> {
        let mut det = Detector::new();
        let mut place = Vec::new();
        let mut generic = Vec::new();
        let mut gt = Vec::new();
        for &j in held {
            place.extend(detect(
                &mut det,
                &self.all[j],
                self.lap[j].frame,
                model,
                &self.cfg,
            )?);
            generic.extend(self.generic[&j].iter().copied());
            gt.extend(self.gt[&j].iter().copied());
        }
        let people = gt.iter().filter(|b| !b.ignore).count();
        let ap = |dets: &[ScoredBox]| -> Result<f32> {
            if people == 0 {
                return Ok(0.0);
            }
            Ok(evaluate(&gt, dets, &EvalOptions::default())
                .context("scoring held-out frames")?
                .ap as f32)
        };
        Ok(HeldOut {
            frames: held.len() as u32,
            people: people as u32,
            place_ap: ap(&place)?,
            generic_ap: ap(&generic)?,
        })
    }
}

fn detect(
    det: &mut Detector,
    img: &NegImage,
    frame: u32,
    model: &Model,
    cfg: &DetectorConfig,
) -> Result<Vec<ScoredBox>> {
    let mut out = Vec::new();
    det.detect(&img.image.view(), model, cfg, &mut out)
        .with_context(|| format!("detecting in held-out frame {frame}"))?;
    Ok(out
        .iter()
        .map(|d| ScoredBox::from((frame as u64, d)))
        .collect())
}
