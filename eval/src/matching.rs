//! Per-frame matching: `bbGt('evalRes')` with `mul = 0`, and its overlap measure `compOas`.

use crate::boxes::{DetResult, Flag, GtBox, GtResult, ScoredBox, desc};

/// The toolbox's (modified) overlap of a detection `dt` and a ground-truth box `gt`, both `[x, y, w, h]`
/// (`bbGt>compOas`): intersection over union, or, when `gt` is an ignore box, intersection over the
/// detection's area. Boxes that only touch overlap 0. The arithmetic is the reference's, operation for
/// operation, so that thresholds compare identically.
pub fn overlap(dt: [f64; 4], gt: [f64; 4], ignore: bool) -> f64 {
    let [dx, dy, dw, dh] = dt;
    let [gx, gy, gw, gh] = gt;
    let w = (dx + dw).min(gx + gw) - dx.max(gx);
    if w <= 0.0 {
        return 0.0;
    }
    let h = (dy + dh).min(gy + gh) - dy.max(gy);
    if h <= 0.0 {
        return 0.0;
    }
    let t = w * h;
    let da = dw * dh;
    let u = if ignore { da } else { da + gw * gh - t };
    t / u
}

/// Matches the detections of one frame to its ground truth, as `bbGt('evalRes', gt, dt, thr)` does.
///
/// Detections are visited by descending score (ties keep their order in `dets`); ground truth is
/// ordered with non-ignored boxes first (ties keep their order in `gt`). Each detection takes the
/// still-unmatched non-ignored box of largest IoU `>= thr` (on equal overlaps the later box in that
/// order wins, as in the reference's `>=` scan); failing that, the first ignore box whose intersection
/// over the detection's area is `>= thr`, which marks the detection [`Flag::Ignored`]. Ignore boxes
/// can absorb any number of detections. Everything else is a false positive.
///
/// Returns the ground truth and the detections in that sorted order (the order the reference writes
/// them), each with `row` = its index in the given slice. The frame numbers of the boxes are not looked
/// at.
pub fn match_frame(gt: &[GtBox], dets: &[ScoredBox], thr: f64) -> (Vec<GtResult>, Vec<DetResult>) {
    let mut dord: Vec<usize> = (0..dets.len()).collect();
    // Stable sort, descending: equal scores keep their file order, as Matlab's sort(...,'descend').
    dord.sort_by(|&a, &b| desc(dets[a].score, dets[b].score));
    let mut gord: Vec<usize> = (0..gt.len()).collect();
    gord.sort_by_key(|&g| gt[g].ignore);

    let mut gres: Vec<GtResult> = gord
        .iter()
        .map(|&g| GtResult {
            gt: gt[g],
            row: g,
            flag: if gt[g].ignore {
                Flag::Ignored
            } else {
                Flag::Unmatched
            },
        })
        .collect();
    let mut dres: Vec<DetResult> = Vec::with_capacity(dets.len());
    for &d in &dord {
        let det = &dets[d];
        let dbox = [det.x, det.y, det.w, det.h];
        let mut best_oa = thr;
        let mut best: Option<(usize, Flag)> = None;
        for (g, r) in gres.iter().enumerate() {
            if r.flag == Flag::Matched {
                continue;
            }
            // Already matched, and only ignore boxes remain: nothing better can come.
            if best.is_some() && r.flag == Flag::Ignored {
                break;
            }
            let b = &r.gt;
            let oa = overlap(dbox, [b.x, b.y, b.w, b.h], b.ignore);
            if oa < best_oa {
                continue;
            }
            best_oa = oa;
            let kind = if r.flag == Flag::Unmatched {
                Flag::Matched
            } else {
                Flag::Ignored
            };
            best = Some((g, kind));
        }
        let flag = match best {
            Some((g, Flag::Matched)) => {
                gres[g].flag = Flag::Matched;
                Flag::Matched
            }
            Some((_, kind)) => kind,
            None => Flag::Unmatched,
        };
        dres.push(DetResult {
            det: *det,
            row: d,
            flag,
        });
    }
    (gres, dres)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gt(x: f64, ignore: bool) -> GtBox {
        GtBox {
            frame: 1,
            x,
            y: 0.0,
            w: 10.0,
            h: 10.0,
            ignore,
            track: None,
        }
    }
    fn dt(x: f64, score: f64) -> ScoredBox {
        ScoredBox {
            frame: 1,
            x,
            y: 0.0,
            w: 10.0,
            h: 10.0,
            score,
        }
    }

    #[test]
    fn overlap_reference_examples() {
        // bbGt('compOas',[0 0 10 10],[0 0 20 20],0) = .25 and with ig=1 → 1.
        assert_eq!(overlap([0., 0., 10., 10.], [0., 0., 20., 20.], false), 0.25);
        assert_eq!(overlap([0., 0., 10., 10.], [0., 0., 20., 20.], true), 1.0);
        assert_eq!(overlap([0., 0., 10., 10.], [10., 0., 10., 10.], false), 0.0);
    }

    #[test]
    fn greedy_by_score_and_ignore_absorbs_many() {
        let g = [gt(100.0, true), gt(0.0, false)];
        let d = [dt(1.0, 0.2), dt(0.0, 0.9), dt(100.0, 0.5), dt(101.0, 0.4)];
        let (gr, dr) = match_frame(&g, &d, 0.5);
        // gt: non-ignored first.
        assert_eq!(gr.iter().map(|r| r.row).collect::<Vec<_>>(), [1, 0]);
        assert_eq!(gr[0].flag, Flag::Matched);
        assert_eq!(gr[1].flag, Flag::Ignored);
        // dets by score: 0.9 takes the gt, 0.5 and 0.4 go to the ignore box, 0.2 is a false positive.
        assert_eq!(dr.iter().map(|r| r.row).collect::<Vec<_>>(), [1, 2, 3, 0]);
        let f: Vec<i8> = dr.iter().map(|r| r.flag.as_i8()).collect();
        assert_eq!(f, [1, -1, -1, 0]);
    }

    #[test]
    fn equal_overlap_later_gt_wins() {
        let g = [gt(-2.0, false), gt(2.0, false)];
        let (gr, _) = match_frame(&g, &[dt(0.0, 1.0)], 0.5);
        assert_eq!(gr[0].flag, Flag::Unmatched);
        assert_eq!(gr[1].flag, Flag::Matched);
    }
}
