//! The paper's shape and Table II, measured on a test lap: the numbers and verdicts of
//! report.md's "The paper's shape" section and of the comparison under Table II, in
//! report.json as `shape` and `place_definitions`.

use crate::markdown::fmt3;
use crate::plan::Size;
use crate::report::{BankReport, EvaluationReport, Kind, find_bank, find_eval};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// The gain in AP over the generic model that place models of N = 10–100 frames showed in the
/// paper (about +0.20), the experiment's target on the synthetic route.
pub const TARGET_GAIN: f64 = 0.20;

/// A model's AP on a test lap, by place size.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SizeAp {
    /// The place size as given to `--n`.
    pub n: String,
    /// 11-point AP on the test lap.
    pub ap: f64,
}

/// One N = 10–100 against the generic model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShapeGain {
    /// The place size as given to `--n`.
    pub n: String,
    /// 11-point AP on the test lap.
    pub ap: f64,
    /// AP minus the generic model's.
    pub gain: f64,
    /// `gain >= TARGET_GAIN`.
    pub met: bool,
}

/// How one N's models ended mining, counted the paper's way.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShapeMining {
    /// The place size as given to `--n`.
    pub n: String,
    /// Models in the bank (built map frames; 1 for the whole lap).
    pub models: usize,
    /// Mining stopped with false positives left, all taken before.
    pub stalled: usize,
    /// The round cap with false positives left (or not recorded).
    pub hit_cap: usize,
    /// `(stalled + hit_cap) / models`, from 0 to 1.
    pub share: f64,
}

/// The paper's shape on one test lap, for the main place definition (time when run): the
/// numbers and verdicts of report.md's "The paper's shape" section, in report.json as
/// `shape`. A verdict is `None` when the sizes it compares were not run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Shape {
    /// The lap scored.
    pub test_lap: u32,
    /// The lap the models were built on.
    pub map_lap: u32,
    /// The place definition (`time`, `gist`, `mi`).
    pub place: String,
    /// The generic model's AP on the test lap.
    pub generic_ap: f64,
    /// [`TARGET_GAIN`].
    pub target_gain: f64,
    /// Every N from 10 to 100 that was run and is not the whole lap, in increasing N.
    pub gains: Vec<ShapeGain>,
    /// Sizes given as N = 10–100 that are the whole lap on this lap (N >= its length), so
    /// not counted in `gains`.
    pub mid_as_whole_lap: Vec<String>,
    /// Every one of `gains` met the target.
    pub gain_met: Option<bool>,
    /// The best of N = 10–100.
    pub best_mid: Option<SizeAp>,
    /// N = 1's AP.
    pub n1_ap: Option<f64>,
    /// N = 1 below every N = 10–100.
    pub n1_below: Option<bool>,
    /// The whole-lap model's AP.
    pub whole_lap_ap: Option<f64>,
    /// The whole lap's AP minus the best of N = 10–100 (negative: it falls).
    pub whole_lap_vs_best_mid: Option<f64>,
    /// The whole lap below every N = 10–100: the paper's collapse.
    pub whole_lap_falls: Option<bool>,
    /// The whole lap below the generic model, as the paper's full-lap model fell.
    pub whole_lap_below_generic: Option<bool>,
    /// Per N with a bank, in increasing N (the whole lap last).
    pub not_converged: Vec<ShapeMining>,
    /// [`rising_with_n`] of the shares.
    pub not_converged_trend: Option<String>,
    /// The share never falls from one N to the next and ends above where it starts.
    pub not_converged_rises: Option<bool>,
}

/// One place size's part in the shape: its AP on the test lap and how its bank's models ended
/// mining (`[converged, stalled, at the cap, not recorded]`, as [`BankReport::mining_ends`]).
#[derive(Clone, Debug)]
pub struct ShapeRow {
    /// The place size as given to `--n`.
    pub label: String,
    /// Frames per place; `None` for `lap`.
    pub n: Option<usize>,
    /// The bank is the whole-lap model (`lap`, or N >= the lap's length).
    pub whole: bool,
    /// AP on the test lap.
    pub ap: Option<f64>,
    /// How its bank's models ended mining.
    pub mining: Option<[usize; 4]>,
}

impl Shape {
    /// Measures it on test lap `tl` (models built on `ml`) from the report's evaluations and
    /// banks; `None` without a generic model.
    pub fn measure(
        evals: &[EvaluationReport],
        banks: &[BankReport],
        sizes: &[Size],
        place: &str,
        lap_len: usize,
        (ml, tl): (u32, u32),
    ) -> Option<Shape> {
        let generic_ap = evals
            .iter()
            .find(|e| e.lap == tl && e.kind == Kind::Generic)?
            .summary
            .ap;
        let rows: Vec<ShapeRow> = sizes
            .iter()
            .map(|n| {
                let bank = find_bank(banks, place, n, ml, lap_len);
                ShapeRow {
                    label: n.label.clone(),
                    n: n.n,
                    whole: n.n.is_none() || bank.is_some_and(|b| b.n == "lap"),
                    ap: find_eval(evals, Kind::Place, tl, place, &n.label).map(|e| e.summary.ap),
                    mining: bank.map(BankReport::mining_ends),
                }
            })
            .collect();
        Some(Shape::from_rows(place, (ml, tl), generic_ap, rows))
    }

    /// The shape from each size's numbers (in any order).
    pub fn from_rows(
        place: &str,
        (ml, tl): (u32, u32),
        generic_ap: f64,
        mut rows: Vec<ShapeRow>,
    ) -> Shape {
        rows.sort_by_key(|r| (r.whole, r.n.unwrap_or(usize::MAX)));
        let is_mid = |r: &ShapeRow| r.n.is_some_and(|k| (10..=100).contains(&k));
        let gains: Vec<ShapeGain> = rows
            .iter()
            .filter(|r| is_mid(r) && !r.whole)
            .filter_map(|r| {
                r.ap.map(|ap| ShapeGain {
                    n: r.label.clone(),
                    ap,
                    gain: ap - generic_ap,
                    met: ap - generic_ap >= TARGET_GAIN,
                })
            })
            .collect();
        let mid_as_whole_lap = rows
            .iter()
            .filter(|r| is_mid(r) && r.whole)
            .map(|r| r.label.clone())
            .collect();
        let best_mid = gains
            .iter()
            .max_by(|a, b| a.ap.total_cmp(&b.ap))
            .map(|g| SizeAp {
                n: g.n.clone(),
                ap: g.ap,
            });
        let best = best_mid.as_ref().map(|b| b.ap);
        let worst = gains.iter().map(|g| g.ap).reduce(f64::min);
        let n1_ap = rows
            .iter()
            .find(|r| r.n == Some(1) && !r.whole)
            .and_then(|r| r.ap);
        // The whole lap as `lap` when run, else the first size that is the whole lap.
        let whole_lap_ap = rows
            .iter()
            .filter(|r| r.whole)
            .min_by_key(|r| r.n.is_some())
            .and_then(|r| r.ap);
        let not_converged: Vec<ShapeMining> = rows
            .iter()
            .filter_map(|r| {
                let [c, stalled, hit_cap, unknown] = r.mining?;
                let models = c + stalled + hit_cap + unknown;
                Some(ShapeMining {
                    n: r.label.clone(),
                    models,
                    stalled,
                    hit_cap,
                    share: (stalled + hit_cap) as f64 / models.max(1) as f64,
                })
            })
            .collect();
        let shares: Vec<f64> = not_converged.iter().map(|m| m.share).collect();
        let not_converged_trend = rising_with_n(&shares);
        Shape {
            test_lap: tl,
            map_lap: ml,
            place: place.to_string(),
            generic_ap,
            target_gain: TARGET_GAIN,
            gain_met: (!gains.is_empty()).then(|| gains.iter().all(|g| g.met)),
            gains,
            mid_as_whole_lap,
            n1_below: n1_ap.zip(worst).map(|(one, w)| one < w),
            n1_ap,
            whole_lap_vs_best_mid: whole_lap_ap.zip(best).map(|(w, b)| w - b),
            whole_lap_falls: whole_lap_ap.zip(worst).map(|(w, lo)| w < lo),
            whole_lap_below_generic: whole_lap_ap.map(|w| w < generic_ap),
            whole_lap_ap,
            best_mid,
            not_converged,
            not_converged_rises: not_converged_trend.map(|t| t == RISING),
            not_converged_trend: not_converged_trend.map(str::to_string),
        }
    }

    /// report.md's section.
    pub fn markdown(&self, s: &mut String) {
        let g0 = self.generic_ap;
        for g in &self.gains {
            let _ = writeln!(
                s,
                "- N={}: AP {} vs generic {} ({:+.3}; target >= +{:.2}: {})",
                g.n,
                fmt3(g.ap),
                fmt3(g0),
                g.gain,
                self.target_gain,
                if g.met { "met" } else { "NOT met" }
            );
        }
        if self.gains.is_empty() {
            let _ = writeln!(
                s,
                "- no place model of N=10-100 was run{}: the target gain and the comparisons with N=1 and the whole lap need one",
                if self.mid_as_whole_lap.is_empty() {
                    String::new()
                } else {
                    format!(
                        " (N={} is the whole lap here)",
                        self.mid_as_whole_lap.join(", N=")
                    )
                }
            );
        } else if !self.mid_as_whole_lap.is_empty() {
            let _ = writeln!(
                s,
                "- N={} is the whole lap here (N >= the lap's length), so not counted as N=10-100",
                self.mid_as_whole_lap.join(", N=")
            );
        }
        let mid = || {
            self.gains
                .iter()
                .map(|g| format!("{} at N={}", fmt3(g.ap), g.n))
                .collect::<Vec<_>>()
                .join(", ")
        };
        if let (Some(one), Some(below)) = (self.n1_ap, self.n1_below) {
            let _ = writeln!(
                s,
                "- N=1: AP {} ({} every N=10-100: {})",
                fmt3(one),
                if below { "below" } else { "NOT below" },
                mid()
            );
        }
        if let (Some(w), Some(below)) = (self.whole_lap_ap, self.whole_lap_below_generic) {
            let against_mid = match (self.whole_lap_vs_best_mid, self.whole_lap_falls) {
                (Some(d), Some(falls)) => format!(
                    "{d:+.3} against the best of N=10-100; {} every N=10-100; ",
                    if falls { "below" } else { "NOT below" }
                ),
                _ => String::new(),
            };
            let _ = writeln!(
                s,
                "- whole lap: AP {} ({against_mid}{} the generic model, as the paper's full-lap model fell)",
                fmt3(w),
                if below { "below" } else { "NOT below" }
            );
        }
        let caps: Vec<String> = self
            .not_converged
            .iter()
            .map(|m| {
                let how: Vec<String> = [(m.stalled, "stalled"), (m.hit_cap, "at the cap")]
                    .iter()
                    .filter(|(k, _)| *k > 0)
                    .map(|(k, what)| format!("{k} {what}"))
                    .collect();
                let mut t = format!("N={} {}/{}", m.n, m.stalled + m.hit_cap, m.models);
                if !how.is_empty() {
                    let _ = write!(t, " ({})", how.join(", "));
                }
                t
            })
            .collect();
        let _ = writeln!(
            s,
            "- HNM not converged the paper's way (false positives left: stalled, or at the round cap): {}{}",
            caps.join("; "),
            match &self.not_converged_trend {
                Some(v) => format!("; {v}"),
                None => String::new(),
            }
        );
    }
}

/// One place size's APs by place definition (the paper's Table II), against time's and the
/// generic model's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DefinitionRow {
    /// The place size as given to `--n`.
    pub n: String,
    /// AP on the test lap per place definition run.
    pub ap: BTreeMap<String, f64>,
    /// Each other definition's AP minus time's (empty when time was not run).
    pub vs_time: BTreeMap<String, f64>,
    /// The definition with the highest AP at this N (of equal APs, the last by name).
    pub best: String,
    /// Every definition above the generic model.
    pub all_above_generic: bool,
    /// Mutual information below both time and GIST, as in the paper (`None` unless all three
    /// were run).
    pub mi_lowest: Option<bool>,
}

/// Table II's numbers on one test lap, in report.json as `place_definitions`: the sizes whose
/// models depend on the place definition (not N = 1 or the whole lap), with two or more
/// definitions run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlaceDefinitions {
    /// The lap scored.
    pub test_lap: u32,
    /// The lap the models were built on.
    pub map_lap: u32,
    /// The generic model's AP on the test lap.
    pub generic_ap: f64,
    /// In increasing N.
    pub rows: Vec<DefinitionRow>,
}

impl PlaceDefinitions {
    /// Measures it on test lap `tl` (models built on `ml`) from the report's evaluations and
    /// banks; `None` without a generic model or with fewer than two place definitions.
    pub fn measure(
        evals: &[EvaluationReport],
        banks: &[BankReport],
        sizes: &[Size],
        places: &[String],
        lap_len: usize,
        (ml, tl): (u32, u32),
    ) -> Option<PlaceDefinitions> {
        if places.len() < 2 {
            return None;
        }
        let generic_ap = evals
            .iter()
            .find(|e| e.lap == tl && e.kind == Kind::Generic)?
            .summary
            .ap;
        let per_size = sizes
            .iter()
            .map(|n| {
                let aps = places
                    .iter()
                    .filter(|p| {
                        find_bank(banks, p, n, ml, lap_len).is_some_and(|b| b.place != "any")
                    })
                    .filter_map(|p| {
                        find_eval(evals, Kind::Place, tl, p, &n.label)
                            .map(|e| (p.clone(), e.summary.ap))
                    })
                    .collect();
                (n.label.clone(), aps)
            })
            .collect();
        Some(PlaceDefinitions::from_aps((ml, tl), generic_ap, per_size))
    }

    /// From each size's APs by definition; sizes with fewer than two are left out.
    pub fn from_aps(
        (ml, tl): (u32, u32),
        generic_ap: f64,
        per_size: Vec<(String, BTreeMap<String, f64>)>,
    ) -> PlaceDefinitions {
        let rows = per_size
            .into_iter()
            .filter(|(_, ap)| ap.len() >= 2)
            .map(|(n, ap)| {
                let vs_time = match ap.get("time") {
                    Some(&t) => ap
                        .iter()
                        .filter(|(p, _)| *p != "time")
                        .map(|(p, &a)| (p.clone(), a - t))
                        .collect(),
                    None => BTreeMap::new(),
                };
                let best = ap
                    .iter()
                    .max_by(|a, b| a.1.total_cmp(b.1))
                    .map(|(p, _)| p.clone())
                    .unwrap_or_default();
                let mi_lowest = match (ap.get("time"), ap.get("gist"), ap.get("mi")) {
                    (Some(&t), Some(&g), Some(&m)) => Some(m < t && m < g),
                    _ => None,
                };
                DefinitionRow {
                    all_above_generic: ap.values().all(|&a| a > generic_ap),
                    n,
                    ap,
                    vs_time,
                    best,
                    mi_lowest,
                }
            })
            .collect();
        PlaceDefinitions {
            test_lap: tl,
            map_lap: ml,
            generic_ap,
            rows,
        }
    }

    /// report.md's section under Table II.
    pub fn markdown(&self, s: &mut String) {
        if self.rows.is_empty() {
            return;
        }
        let _ = writeln!(
            s,
            "\nAgainst the paper's Table II (GIST about as good as time, mutual information below both, all above the generic model):\n"
        );
        for r in &self.rows {
            let order = |p: &str| ["time", "gist", "mi"].iter().position(|x| *x == p);
            let mut items: Vec<(&String, &f64)> = r.ap.iter().collect();
            items.sort_by_key(|(p, _)| order(p));
            let parts: Vec<String> = items
                .into_iter()
                .map(|(p, &a)| match r.vs_time.get(p) {
                    Some(d) => format!("{p} {} ({d:+.3})", fmt3(a)),
                    None => format!("{p} {}", fmt3(a)),
                })
                .collect();
            let _ = writeln!(
                s,
                "- N={}: {}; best {}; {} above the generic model ({}){}",
                r.n,
                parts.join(", "),
                r.best,
                if r.all_above_generic {
                    "all"
                } else {
                    "NOT all"
                },
                fmt3(self.generic_ap),
                match r.mi_lowest {
                    Some(true) => "; MI the lowest, as in the paper",
                    Some(false) => "; MI NOT the lowest",
                    None => "",
                }
            );
        }
    }
}

/// The place definition the report's Table I and shape use: time when run, else the first.
pub fn main_place(places: &[String]) -> &str {
    if places.iter().any(|p| p == "time") {
        "time"
    } else {
        places[0].as_str()
    }
}

/// [`rising_with_n`]'s verdict for a share that never falls and ends above where it starts.
pub const RISING: &str = "rising with N, as in the paper";

/// Whether a share (of models whose mining did not converge), given per N in increasing order,
/// rises with N as the paper's did; `None` with fewer than two N.
pub fn rising_with_n(shares: &[f64]) -> Option<&'static str> {
    let (first, last) = (*shares.first()?, *shares.last()?);
    if shares.len() < 2 {
        return None;
    }
    Some(if shares.iter().all(|&x| x == first) {
        "the same at every N"
    } else if last > first && shares.iter().all(|&x| x <= last) {
        if shares.windows(2).all(|w| w[1] >= w[0]) {
            RISING
        } else {
            "highest for the largest place, but not rising at every step"
        }
    } else {
        "NOT rising with N"
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_two_compares_the_place_definitions_per_n() {
        let aps = |v: &[(&str, f64)]| -> BTreeMap<String, f64> {
            v.iter().map(|(p, a)| (p.to_string(), *a)).collect()
        };
        let d = PlaceDefinitions::from_aps(
            (1, 2),
            0.3,
            vec![
                // N=1 is one model for every definition: one AP, left out.
                ("1".into(), aps(&[("time", 0.5)])),
                (
                    "10".into(),
                    aps(&[("time", 0.6), ("gist", 0.62), ("mi", 0.5)]),
                ),
                (
                    "100".into(),
                    aps(&[("time", 0.6), ("gist", 0.4), ("mi", 0.25)]),
                ),
            ],
        );
        assert_eq!((d.map_lap, d.test_lap), (1, 2));
        let ns: Vec<&str> = d.rows.iter().map(|r| r.n.as_str()).collect();
        assert_eq!(ns, ["10", "100"]);
        let r = &d.rows[0];
        assert!((r.vs_time["gist"] - 0.02).abs() < 1e-12 && (r.vs_time["mi"] + 0.1).abs() < 1e-12);
        assert!(!r.vs_time.contains_key("time"));
        assert_eq!(
            (r.best.as_str(), r.all_above_generic, r.mi_lowest),
            ("gist", true, Some(true))
        );
        let r = &d.rows[1];
        assert_eq!(
            (r.best.as_str(), r.all_above_generic, r.mi_lowest),
            ("time", false, Some(true))
        );
        let mut md = String::new();
        d.markdown(&mut md);
        assert!(md.contains("- N=10: time 0.600, gist 0.620 (+0.020), mi 0.500 (-0.100); best gist; all above the generic model (0.300); MI the lowest, as in the paper"), "{md}");
        assert!(md.contains("- N=100: time 0.600, gist 0.400 (-0.200), mi 0.250 (-0.350); best time; NOT all above"), "{md}");
        // Without MI there is no verdict on it; without time, no differences.
        let d = PlaceDefinitions::from_aps(
            (2, 1),
            0.3,
            vec![("10".into(), aps(&[("gist", 0.6), ("mi", 0.7)]))],
        );
        assert_eq!(d.rows[0].mi_lowest, None);
        assert!(d.rows[0].vs_time.is_empty());
        assert_eq!(d.rows[0].best, "mi");
    }

    fn row(label: &str, whole: bool, ap: f64, mining: [usize; 4]) -> ShapeRow {
        ShapeRow {
            label: label.into(),
            n: label.parse().ok(),
            whole,
            ap: Some(ap),
            mining: Some(mining),
        }
    }

    #[test]
    fn the_shape_compares_every_mid_size_and_counts_mining_per_n() {
        // The paper's shape, given out of order: N=10 and N=100 both +0.20 over the generic
        // model, N=1 below both, the whole lap below both, non-convergence rising.
        let rows = vec![
            row("lap", true, 0.30, [0, 1, 0, 0]),
            row("100", false, 0.45, [5, 4, 1, 0]),
            row("1", false, 0.35, [10, 0, 0, 0]),
            row("10", false, 0.50, [9, 1, 0, 0]),
        ];
        let sh = Shape::from_rows("time", (1, 2), 0.2, rows);
        assert_eq!((sh.map_lap, sh.test_lap), (1, 2));
        let gains: Vec<(&str, bool)> = sh.gains.iter().map(|g| (g.n.as_str(), g.met)).collect();
        assert_eq!(gains, [("10", true), ("100", true)]);
        assert!((sh.gains[1].gain - 0.25).abs() < 1e-12);
        assert_eq!(sh.gain_met, Some(true));
        assert_eq!(
            sh.best_mid,
            Some(SizeAp {
                n: "10".into(),
                ap: 0.50
            })
        );
        assert_eq!(sh.n1_below, Some(true));
        assert_eq!(sh.whole_lap_falls, Some(true));
        assert!((sh.whole_lap_vs_best_mid.unwrap() + 0.20).abs() < 1e-12);
        assert_eq!(sh.whole_lap_below_generic, Some(false));
        let shares: Vec<(&str, f64)> = sh
            .not_converged
            .iter()
            .map(|m| (m.n.as_str(), m.share))
            .collect();
        assert_eq!(
            shares,
            [("1", 0.0), ("10", 0.1), ("100", 0.5), ("lap", 1.0)]
        );
        assert_eq!(sh.not_converged[2].models, 10);
        assert_eq!(sh.not_converged_rises, Some(true));
        let mut md = String::new();
        sh.markdown(&mut md);
        assert!(
            md.contains("- N=1: AP 0.350 (below every N=10-100: 0.500 at N=10, 0.450 at N=100)"),
            "{md}"
        );
        assert!(md.contains("- whole lap: AP 0.300 (-0.200 against the best of N=10-100; below every N=10-100; NOT below the generic model"), "{md}");
        assert!(
            md.contains(
                "N=100 5/10 (4 stalled, 1 at the cap); N=lap 1/1 (1 stalled); rising with N"
            ),
            "{md}"
        );

        // "Every", not "the best": N=1 and the whole lap between N=10 and N=100 are not below
        // them; one N short of +0.20 misses the target.
        let rows = vec![
            row("1", false, 0.46, [10, 0, 0, 0]),
            row("10", false, 0.50, [10, 0, 0, 0]),
            row("100", false, 0.39, [10, 0, 0, 0]),
            row("lap", true, 0.47, [1, 0, 0, 0]),
        ];
        let sh = Shape::from_rows("time", (2, 1), 0.2, rows);
        assert_eq!(sh.gain_met, Some(false));
        assert_eq!(
            (sh.n1_below, sh.whole_lap_falls),
            (Some(false), Some(false))
        );
        assert_eq!(sh.not_converged_rises, Some(false));
        assert_eq!(
            sh.not_converged_trend.as_deref(),
            Some("the same at every N")
        );
        let mut md = String::new();
        sh.markdown(&mut md);
        assert!(
            md.contains("N=100: AP 0.390 vs generic 0.200 (+0.190; target >= +0.20: NOT met)"),
            "{md}"
        );
        assert!(
            md.contains("- N=1: AP 0.460 (NOT below every N=10-100"),
            "{md}"
        );

        // An N of at least the lap's length is the whole lap: not a mid size. With no mid size
        // the verdicts that need one are absent, not false.
        let rows = vec![
            row("1", false, 0.40, [6, 0, 0, 0]),
            row("100", true, 0.30, [1, 0, 0, 0]),
            row("lap", true, 0.30, [1, 0, 0, 0]),
        ];
        let sh = Shape::from_rows("gist", (1, 2), 0.2, rows);
        assert!(sh.gains.is_empty());
        assert_eq!(sh.mid_as_whole_lap, ["100"]);
        assert_eq!(sh.gain_met, None);
        assert_eq!((sh.n1_below, sh.whole_lap_falls), (None, None));
        assert_eq!(sh.whole_lap_ap, Some(0.30));
        assert_eq!(sh.whole_lap_below_generic, Some(false));
        let mut md = String::new();
        sh.markdown(&mut md);
        assert!(
            md.contains("no place model of N=10-100 was run (N=100 is the whole lap here)"),
            "{md}"
        );
        assert!(
            md.contains("- whole lap: AP 0.300 (NOT below the generic model"),
            "{md}"
        );
        assert!(!md.contains("- N=1:"), "{md}");
    }
    #[test]
    fn non_convergence_rising_with_n() {
        assert_eq!(rising_with_n(&[]), None);
        assert_eq!(rising_with_n(&[0.5]), None);
        assert_eq!(rising_with_n(&[1.0, 1.0]), Some("the same at every N"));
        assert_eq!(
            rising_with_n(&[0.0, 0.0, 0.7, 1.0]),
            Some("rising with N, as in the paper")
        );
        assert_eq!(
            rising_with_n(&[0.03, 0.0, 0.7, 1.0]),
            Some("highest for the largest place, but not rising at every step")
        );
        assert_eq!(rising_with_n(&[0.0, 0.8, 0.5]), Some("NOT rising with N"));
        assert_eq!(rising_with_n(&[0.5, 0.0]), Some("NOT rising with N"));
    }
}
