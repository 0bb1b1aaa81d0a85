//! Figures: several named curves, solid and dotted, written as PNG and SVG and read back.

use placed_eval::plot::{Figure, FigureKind, LineKind, PlotCurve};
use placed_eval::{EvalOptions, GtBox, ScoredBox, evaluate};

fn result(shift: f64) -> placed_eval::EvalResult {
    let mut g = Vec::new();
    let mut d = Vec::new();
    for f in 1..=20u64 {
        for k in 0..3 {
            let x = 100.0 * k as f64;
            g.push(GtBox {
                frame: f,
                x,
                y: 0.0,
                w: 40.0,
                h: 90.0,
                ignore: k == 2 && f % 5 == 0,
                track: None,
            });
            d.push(ScoredBox {
                frame: f,
                x: x + shift * ((f + k) % 3) as f64,
                y: 0.0,
                w: 40.0,
                h: 90.0,
                score: (f * 7 + k * 13) as f64 % 17.0,
            });
        }
        d.push(ScoredBox {
            frame: f,
            x: 700.0,
            y: 0.0,
            w: 40.0,
            h: 90.0,
            score: f as f64 % 9.0,
        });
    }
    evaluate(&g, &d, &EvalOptions::default()).unwrap()
}

#[test]
fn png_and_svg_with_several_curves() {
    // Set PLACED_EVAL_OUT=DIR to keep the figures for a look.
    let tmp = tempfile::tempdir().unwrap();
    let dir = std::env::var_os("PLACED_EVAL_OUT").map_or(tmp.path().to_path_buf(), Into::into);
    let a = result(5.0);
    let b = result(15.0);
    let mut roc = Figure::roc("test ROC");
    roc.push(PlotCurve::roc("generic", &a));
    roc.push(PlotCurve::roc("capacity", &b).dotted());
    roc.push(PlotCurve::new("empty", vec![]).with_color([0, 0, 0]));
    assert_eq!(roc.curves[1].line, LineKind::Dotted);
    assert!(roc.curves[0].label.contains("LAMR"));
    let mut pr = Figure::pr("");
    pr.push(PlotCurve::pr("generic", &a));
    pr.push(PlotCurve::pr("capacity", &b).dotted());
    assert_eq!(pr.kind, FigureKind::Pr);
    assert!(pr.curves[0].label.contains("AP"));

    for (name, fig) in [("roc", &roc), ("pr", &pr)] {
        let png = dir.join(format!("{name}.png"));
        let svg = dir.join(format!("{name}.svg"));
        fig.save(&png).unwrap();
        fig.save(&svg).unwrap();

        let bytes = std::fs::read(&png).unwrap();
        assert!(
            bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
            "{name}: PNG signature"
        );
        let img = image::load_from_memory(&bytes).unwrap();
        assert_eq!((img.width(), img.height()), fig.size);
        // Not a blank image: the curves and the text left non-white pixels.
        let rgb = img.to_rgb8();
        let dark = rgb
            .pixels()
            .filter(|p| p.0.iter().all(|&c| c < 128))
            .count();
        assert!(dark > 1000, "{name}: only {dark} dark pixels");

        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(text.trim_start().starts_with("<svg"), "{name}: SVG root");
        assert!(text.trim_end().ends_with("</svg>"), "{name}: SVG end");
        assert!(
            text.contains("<text") && text.contains("generic"),
            "{name}: legend text"
        );
        assert_eq!(text.matches("<svg").count(), 1);
    }
    let e = roc.save(dir.join("roc.jpg")).unwrap_err().to_string();
    assert!(e.contains(".png or .svg"), "{e}");
}

#[test]
fn a_miss_rate_curve_past_the_right_edge_is_cut_flat_not_dropped_down_the_edge() {
    use placed_eval::plot::roc_in_view;
    // FPPI 0.001 (left of the axis), 1, 5, then 20 and 50 past the edge at 10.
    let pts = [
        (0.001, 0.9),
        (1.0, 0.5),
        (5.0, 0.3),
        (20.0, 0.2),
        (50.0, 0.1),
    ];
    let v = roc_in_view(&pts);
    assert_eq!(v.len(), 4);
    assert_eq!(v[0], (3.1e-3, 0.9), "clamped onto the left edge");
    assert_eq!(&v[1..3], &pts[1..3]);
    assert_eq!(v[3], (10.0, 0.3), "held at the miss rate it has at FPPI 10");
    // A curve inside the axes is drawn as it is.
    assert_eq!(roc_in_view(&pts[1..3]), pts[1..3].to_vec());
    assert!(roc_in_view(&[]).is_empty());
    // A point exactly at the edge is drawn; with none past it nothing is added.
    assert_eq!(
        roc_in_view(&[(1.0, 0.5), (10.0, 0.4)]),
        [(1.0, 0.5), (10.0, 0.4)]
    );
    // Every point past the edge: the miss rate is 1 up to it (no detection counted yet).
    assert_eq!(roc_in_view(&[(20.0, 0.2)]), [(3.1e-3, 1.0), (10.0, 1.0)]);
}
