//! Figures in the style of Dollar's toolbox: precision-recall, and miss rate against false positives per
//! image on log-log axes, several named curves per figure, written as PNG or SVG.
//!
//! Text is drawn with DejaVu Sans embedded in the binary (registered once with plotters' `ab_glyph`
//! backend), so no system font is needed for either format.
//!
//! ```no_run
//! # fn demo(a: &placed_eval::EvalResult, b: &placed_eval::EvalResult) -> Result<(), placed_eval::EvalError> {
//! use placed_eval::plot::{Figure, PlotCurve};
//! let mut fig = Figure::roc("PETS09-S2L1");
//! fig.push(PlotCurve::roc("generic", a));
//! fig.push(PlotCurve::roc("place capacity", b).dotted());
//! fig.save("roc.png")?;
//! fig.save("roc.svg")?;
//! # Ok(()) }
//! ```

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::coord::combinators::BindKeyPoints;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::EvalError;
use crate::metrics::EvalResult;

/// Line style of a curve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LineKind {
    /// A continuous line.
    #[default]
    Solid,
    /// A dotted line (e.g. an upper bound such as a place model's capacity).
    Dotted,
}

/// One named curve of a figure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlotCurve {
    /// Legend text (the constructors put the metric in it).
    pub label: String,
    /// `(x, y)` points in drawing order: `(fppi, miss rate)` for an ROC figure, `(recall, precision)`
    /// for a PR figure.
    pub points: Vec<(f64, f64)>,
    /// Solid or dotted.
    pub line: LineKind,
    /// RGB colour; `None` takes the next colour of the figure's palette.
    pub color: Option<[u8; 3]>,
}

impl PlotCurve {
    /// A curve with the given label and points, solid, palette colour.
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        PlotCurve {
            label: label.into(),
            points,
            line: LineKind::Solid,
            color: None,
        }
    }

    /// The miss-rate/FPPI curve of `result`, labelled `"{name} (LAMR xx.xx%)"`.
    pub fn roc(name: &str, result: &EvalResult) -> Self {
        PlotCurve::new(
            format!("{name} (LAMR {:.2}%)", result.lamr * 100.0),
            result.roc.iter().map(|p| (p.fppi, p.miss_rate)).collect(),
        )
    }

    /// The precision-recall curve of `result`, labelled `"{name} (AP 0.xxx, F1 0.xxx)"`.
    pub fn pr(name: &str, result: &EvalResult) -> Self {
        PlotCurve::new(
            format!("{name} (AP {:.3}, F1 {:.3})", result.ap, result.max_f1),
            result.pr.iter().map(|p| (p.recall, p.precision)).collect(),
        )
    }

    /// The same curve, dotted.
    pub fn dotted(mut self) -> Self {
        self.line = LineKind::Dotted;
        self
    }

    /// The same curve, in colour `rgb`.
    pub fn with_color(mut self, rgb: [u8; 3]) -> Self {
        self.color = Some(rgb);
        self
    }
}

/// Which axes a figure has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FigureKind {
    /// Miss rate (log, 0.05..1) against FPPI (log, 10^-2.5..10), as `acfTest.m` draws it.
    Roc,
    /// Precision (0..1) against recall (0..1).
    Pr,
}

/// A figure: axes, title and curves. Draw it with [`Figure::save`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Figure {
    /// The axes.
    pub kind: FigureKind,
    /// Title drawn above the plot (empty for none).
    pub title: String,
    /// Size in pixels (PNG) or user units (SVG).
    pub size: (u32, u32),
    /// The curves, drawn and listed in the legend in this order.
    pub curves: Vec<PlotCurve>,
}

/// Colours given to curves without one (Matlab's default line colours, then black).
const PALETTE: [[u8; 3]; 8] = [
    [0, 114, 189],
    [217, 83, 25],
    [237, 177, 32],
    [126, 47, 142],
    [119, 172, 48],
    [77, 190, 238],
    [162, 20, 47],
    [0, 0, 0],
];

const ROC_X: (f64, f64) = (3.1e-3, 10.0);
const ROC_Y: (f64, f64) = (0.05, 1.0);
/// The miss-rate ticks of Dollar's figures.
const ROC_Y_TICKS: [f64; 9] = [0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.64, 0.8, 1.0];

/// A miss-rate/FPPI curve (a step function of FPPI) as drawn in the figure's range: points
/// past the right edge are cut and the curve held flat to the edge at the miss rate it has
/// there (that of the last point at or below it, as the LAMR reads it; 1 when there is none)
/// instead of dropping down the edge; the rest clamped into the axes (the left edge gathers
/// the points of fewer false positives).
pub fn roc_in_view(pts: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let clamp = |(x, y): (f64, f64)| (x.clamp(ROC_X.0, ROC_X.1), y.clamp(ROC_Y.0, ROC_Y.1));
    let mut v: Vec<(f64, f64)> = pts
        .iter()
        .filter(|p| p.0 <= ROC_X.1)
        .map(|&p| clamp(p))
        .collect();
    if v.len() < pts.len() {
        let at_edge = v.last().map_or(1.0, |p| p.1);
        if v.is_empty() {
            v.push((ROC_X.0, at_edge));
        }
        v.push((ROC_X.1, at_edge));
    }
    v
}

impl Figure {
    /// An empty miss-rate/FPPI figure.
    pub fn roc(title: impl Into<String>) -> Self {
        Figure {
            kind: FigureKind::Roc,
            title: title.into(),
            size: (800, 600),
            curves: Vec::new(),
        }
    }

    /// An empty precision-recall figure.
    pub fn pr(title: impl Into<String>) -> Self {
        Figure {
            kind: FigureKind::Pr,
            title: title.into(),
            size: (800, 600),
            curves: Vec::new(),
        }
    }

    /// Adds a curve.
    pub fn push(&mut self, curve: PlotCurve) -> &mut Self {
        self.curves.push(curve);
        self
    }

    /// Writes the figure to `path`: PNG if it ends in `.png`, SVG if it ends in `.svg`.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), EvalError> {
        let path = path.as_ref();
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("png") => self.save_png(path),
            Some("svg") => self.save_svg(path),
            _ => Err(EvalError::Plot {
                path: path.to_path_buf(),
                message: "unknown format: the file name must end in .png or .svg".into(),
            }),
        }
    }

    /// Writes the figure as a PNG file.
    pub fn save_png(&self, path: impl AsRef<Path>) -> Result<(), EvalError> {
        let path = path.as_ref();
        let err = |message: String| EvalError::Plot {
            path: path.to_path_buf(),
            message,
        };
        let (w, h) = self.size;
        let mut buf = vec![0u8; w as usize * h as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            self.draw(&root).map_err(err)?;
            root.present().map_err(|e| err(e.to_string()))?;
        }
        let img = image::RgbImage::from_raw(w, h, buf)
            .ok_or_else(|| err("bitmap buffer has the wrong size".into()))?;
        img.save_with_format(path, image::ImageFormat::Png)
            .map_err(|e| err(format!("cannot write PNG: {e}")))
    }

    /// The figure as an SVG document.
    pub fn to_svg(&self) -> Result<String, String> {
        let mut s = String::new();
        {
            let root = SVGBackend::with_string(&mut s, self.size).into_drawing_area();
            self.draw(&root)?;
            root.present().map_err(|e| e.to_string())?;
        }
        Ok(s)
    }

    /// Writes the figure as an SVG file.
    pub fn save_svg(&self, path: impl AsRef<Path>) -> Result<(), EvalError> {
        let path = path.as_ref();
        let svg = self.to_svg().map_err(|message| EvalError::Plot {
            path: path.to_path_buf(),
            message,
        })?;
        std::fs::write(path, svg).map_err(|e| EvalError::io(path, e))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        register_font()?;
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        root.fill(&WHITE).map_err(e)?;
        let mut builder = ChartBuilder::on(root);
        builder
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(64);
        if !self.title.is_empty() {
            builder.caption(&self.title, (FONT, 22));
        }
        match self.kind {
            FigureKind::Roc => {
                let mut chart = builder
                    .build_cartesian_2d(
                        (ROC_X.0..ROC_X.1).log_scale(),
                        (ROC_Y.0..ROC_Y.1)
                            .log_scale()
                            .with_key_points(ROC_Y_TICKS.to_vec()),
                    )
                    .map_err(e)?;
                chart
                    .configure_mesh()
                    .x_desc("false positives per image")
                    .y_desc("miss rate")
                    .x_label_formatter(&|v| tick(*v))
                    .y_label_formatter(&|v| tick(*v))
                    .label_style((FONT, 14))
                    .axis_desc_style((FONT, 16))
                    .draw()
                    .map_err(e)?;
                self.draw_curves(&mut chart, roc_in_view).map_err(e)?;
                draw_legend(&mut chart).map_err(e)
            }
            FigureKind::Pr => {
                let mut chart = builder.build_cartesian_2d(0.0..1.0, 0.0..1.0).map_err(e)?;
                chart
                    .configure_mesh()
                    .x_desc("recall")
                    .y_desc("precision")
                    .x_label_formatter(&|v| tick(*v))
                    .y_label_formatter(&|v| tick(*v))
                    .label_style((FONT, 14))
                    .axis_desc_style((FONT, 16))
                    .draw()
                    .map_err(e)?;
                let clamp = |pts: &[(f64, f64)]| {
                    pts.iter()
                        .map(|&(x, y)| (x.clamp(0.0, 1.0), y.clamp(0.0, 1.0)))
                        .collect()
                };
                self.draw_curves(&mut chart, clamp).map_err(e)?;
                draw_legend(&mut chart).map_err(e)
            }
        }
    }

    fn draw_curves<'a, DB, CT>(
        &self,
        chart: &mut ChartContext<'a, DB, CT>,
        in_view: impl Fn(&[(f64, f64)]) -> Vec<(f64, f64)>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
    where
        DB: DrawingBackend + 'a,
        CT: CoordTranslate<From = (f64, f64)>,
    {
        let mut next = 0;
        for c in &self.curves {
            let rgb = c.color.unwrap_or_else(|| {
                let k = PALETTE[next % PALETTE.len()];
                next += 1;
                k
            });
            let color = RGBColor(rgb[0], rgb[1], rgb[2]);
            let style = color.stroke_width(2);
            let pts = in_view(&c.points);
            match c.line {
                LineKind::Solid => {
                    chart
                        .draw_series(LineSeries::new(pts, style))?
                        .label(c.label.clone())
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
                }
                LineKind::Dotted => {
                    chart
                        .draw_series(DashedLineSeries::new(pts, 2, 4, style))?
                        .label(c.label.clone())
                        .legend(move |(x, y)| {
                            DashedPathElement::new(vec![(x, y), (x + 24, y)], 2, 4, style)
                        });
                }
            }
        }
        Ok(())
    }
}

fn draw_legend<'a, DB, CT>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    DB: DrawingBackend + 'a,
    CT: CoordTranslate,
{
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 15))
        .draw()
}

/// The font family name plot text uses (registered by [`register_font`]).
const FONT: &str = "sans-serif";

/// Registers the embedded DejaVu Sans with plotters, once per process.
fn register_font() -> Result<(), String> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular())
            .map_err(|_| "the embedded DejaVu Sans font could not be parsed".to_string())
    })
    .clone()
}

/// Tick label: up to 3 significant decimals, trailing zeros dropped (`0.01`, `0.5`, `1`).
fn tick(v: f64) -> String {
    let s = if v.abs() >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.4}")
    };
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() || s == "-" {
        "0".into()
    } else {
        s.to_string()
    }
}

/// A generic line chart (e.g. latency percentile spectra and time series): named series of
/// `(x, y)` points, optional log-scale x, written as PNG.
#[derive(Debug, Clone, PartialEq)]
pub struct LineChart {
    /// Title above the plot.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// Log-scale x axis (all x must be > 0).
    pub x_log: bool,
    /// Series `(label, points)`, drawn in palette colours.
    pub series: Vec<(String, Vec<(f64, f64)>)>,
    /// Draw points instead of lines (time series of many samples).
    pub points: bool,
}

impl LineChart {
    /// Writes the chart as a PNG of `w x h` pixels.
    pub fn save_png(&self, path: impl AsRef<Path>, w: u32, h: u32) -> Result<(), EvalError> {
        let path = path.as_ref();
        let err = |message: String| EvalError::Plot {
            path: path.to_path_buf(),
            message,
        };
        let mut buf = vec![0u8; w as usize * h as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            self.draw(&root).map_err(err)?;
            root.present().map_err(|e| err(e.to_string()))?;
        }
        let img = image::RgbImage::from_raw(w, h, buf)
            .ok_or_else(|| err("bitmap buffer has the wrong size".into()))?;
        img.save_with_format(path, image::ImageFormat::Png)
            .map_err(|e| err(format!("cannot write PNG: {e}")))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        register_font()?;
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        root.fill(&WHITE).map_err(e)?;
        let all = || {
            self.series
                .iter()
                .flat_map(|(_, p)| p.iter())
                .filter(|p| p.0.is_finite() && p.1.is_finite())
        };
        let (mut x0, mut x1, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
        for &(x, y) in all() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y1 = y1.max(y);
        }
        if !x0.is_finite() {
            (x0, x1, y1) = (1.0, 10.0, 1.0);
        }
        if x1 <= x0 {
            x1 = x0 + 1.0;
        }
        let y1 = if y1 > 0.0 { y1 * 1.05 } else { 1.0 };
        let mut builder = ChartBuilder::on(root);
        builder
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(72);
        if !self.title.is_empty() {
            builder.caption(&self.title, (FONT, 20));
        }
        macro_rules! body {
            ($chart:expr) => {{
                let mut chart = $chart;
                chart
                    .configure_mesh()
                    .x_desc(self.x_label.as_str())
                    .y_desc(self.y_label.as_str())
                    .label_style((FONT, 13))
                    .axis_desc_style((FONT, 15))
                    .draw()
                    .map_err(e)?;
                for (i, (label, pts)) in self.series.iter().enumerate() {
                    let c = PALETTE[i % PALETTE.len()];
                    let col = RGBColor(c[0], c[1], c[2]);
                    let pts: Vec<(f64, f64)> = pts
                        .iter()
                        .copied()
                        .filter(|p| {
                            p.0.is_finite() && p.1.is_finite() && (!self.x_log || p.0 > 0.0)
                        })
                        .collect();
                    if self.points {
                        chart
                            .draw_series(pts.iter().map(|&p| Circle::new(p, 1, col.filled())))
                            .map_err(e)?
                            .label(label.as_str())
                            .legend(move |(x, y)| {
                                Rectangle::new([(x, y - 3), (x + 14, y + 3)], col.filled())
                            });
                    } else {
                        chart
                            .draw_series(LineSeries::new(pts, col.stroke_width(2)))
                            .map_err(e)?
                            .label(label.as_str())
                            .legend(move |(x, y)| {
                                PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2))
                            });
                    }
                }
                chart
                    .configure_series_labels()
                    .position(SeriesLabelPosition::UpperLeft)
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .label_font((FONT, 14))
                    .draw()
                    .map_err(e)?;
            }};
        }
        if self.x_log {
            body!(
                builder
                    .build_cartesian_2d((x0.max(1e-9)..x1).log_scale(), 0.0..y1)
                    .map_err(e)?
            );
        } else {
            body!(builder.build_cartesian_2d(x0..x1, 0.0..y1).map_err(e)?);
        }
        Ok(())
    }
}
