//! PNG plots of training curves, parameter sweeps and sample clouds.
//!
//! Plots are for a human looking at a run, so they must never be the reason a
//! run fails: non-finite points are skipped, empty inputs give an empty (but
//! valid) chart, and every error is a [`crate::Error`] naming the file.
//!
//! Rendering uses plotters' bitmap backend with the DejaVu Sans font embedded
//! in the binary, so plots look the same on machines without system fonts.
//! Files are written atomically: rendered to a temporary `.png` beside the
//! target and renamed only when complete.

mod clouds;

pub use clouds::{plot_cloud_panels, plot_clouds};

use crate::error::{Error, Result};
use crate::io;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::ops::Range;
use std::path::Path;
use std::sync::OnceLock;

/// An RGB colour.
pub type Rgb = (u8, u8, u8);

/// A named set of 2-D points drawn as small dots.
///
/// Borrowed rather than owned so callers can plot their sample buffers
/// without copying them.
pub struct Cloud<'a> {
    /// Legend entry; an empty label is left out of the legend.
    pub label: &'a str,
    /// Dot colour.
    pub color: Rgb,
    /// The points, `[x, y]`; non-finite ones are skipped.
    pub points: &'a [[f64; 2]],
}

/// A line series.
pub struct Series<'a> {
    /// Legend entry; an empty label is left out of the legend.
    pub label: &'a str,
    /// Line (and marker) colour.
    pub color: Rgb,
    /// The points, `(x, y)` in drawing order; non-finite ones are skipped.
    pub points: &'a [(f64, f64)],
}

/// An obstacle outline in the plane, filled grey.
///
/// Mirrors the obstacle shapes of the scene so a plot shows what the samples
/// had to avoid.
#[derive(Debug, Clone, PartialEq)]
pub enum Outline {
    /// A disc.
    Circle {
        /// Centre `[x, y]`.
        center: [f64; 2],
        /// Radius in data units.
        radius: f64,
    },
    /// A simple polygon given by its vertices `[x, y]` in order.
    Polygon(Vec<[f64; 2]>),
}

/// Pixel size of one panel.
const PANEL: (u32, u32) = (900, 700);
/// Font family name the embedded font is registered under.
const FONT: &str = "sans-serif";
/// Series with at most this many points also get a marker at each point.
const MARKER_MAX_POINTS: usize = 50;
const MARGIN: u32 = 15;
const X_LABEL_AREA: u32 = 45;
const Y_LABEL_AREA: u32 = 70;
const OBSTACLE_FILL: RGBColor = RGBColor(190, 190, 190);
const OBSTACLE_EDGE: RGBColor = RGBColor(110, 110, 110);

static FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Register the embedded font once per process. plotters keeps fonts in a
/// global table and has no system-font fallback with the `ab_glyph` feature,
/// so without this every text draw fails.
fn ensure_font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(Error::Runtime(
            "plot: the embedded DejaVuSans font could not be loaded".into(),
        ))
    }
}

fn rgb(c: Rgb) -> RGBColor {
    RGBColor(c.0, c.1, c.2)
}

/// Render into a temporary PNG beside `path` with `draw`, then rename it to
/// `path`. On any error the temporary file is removed and the old `path`
/// (if any) is left untouched.
fn render_atomic<F>(path: &Path, size: (u32, u32), draw: F) -> Result<()>
where
    F: FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), String>,
{
    ensure_font()?;
    io::ensure_parent(path)?;
    let temp = io::temp_path_keep_ext(path);
    let outcome = {
        let root = BitMapBackend::new(&temp, size).into_drawing_area();
        draw(&root).and_then(|()| root.present().map_err(|e| e.to_string()))
        // The backend is dropped here; on error it may still flush a partial
        // image to `temp`, which is removed below.
    };
    match outcome {
        Ok(()) => io::commit_temp(&temp, path).inspect_err(|_| {
            let _ = std::fs::remove_file(&temp);
        }),
        Err(message) => {
            let _ = std::fs::remove_file(&temp);
            Err(Error::Runtime(format!(
                "plot {}: {message}",
                path.display()
            )))
        }
    }
}

/// Whether `v` can go on an axis: finite, and small enough that the padded
/// range and plotters' tick arithmetic stay finite (a value of 1e308 made
/// plotters loop forever).
fn plottable(v: f64) -> bool {
    v.is_finite() && v.abs() <= 1e100
}

/// `(min, max)` of the [`plottable`] values, or `None` if there are none.
fn finite_bounds(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| plottable(*v))
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// A linear axis range covering `bounds` with a little headroom; a
/// degenerate or missing range is widened so plotters gets a non-empty axis.
fn linear_range(bounds: Option<(f64, f64)>, pad_fraction: f64) -> Range<f64> {
    match bounds {
        None => 0.0..1.0,
        Some((lo, hi)) if hi > lo => {
            let pad = (hi - lo) * pad_fraction;
            (lo - pad)..(hi + pad)
        }
        Some((v, _)) => {
            let pad = if v == 0.0 { 0.5 } else { v.abs() * 0.1 };
            (v - pad)..(v + pad)
        }
    }
}

/// A logarithmic axis range for positive `lo..=hi`, padded by a small factor
/// (or a decade each side if degenerate).
fn log_range(lo: f64, hi: f64) -> Range<f64> {
    if hi > lo {
        let f = (hi / lo).powf(0.05);
        (lo / f)..(hi * f)
    } else {
        (lo / 10.0)..(hi * 10.0)
    }
}

fn finite_pairs(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    points
        .iter()
        .copied()
        .filter(|(x, y)| plottable(*x) && plottable(*y))
        .collect()
}

/// Line plot (e.g. training cost per epoch, or final distance against a
/// swept parameter). With `log_y` the y axis is logarithmic (only if all
/// y > 0, else fall back to linear). Also draws markers at each point when a
/// series has ≤ 50 points.
///
/// "All y > 0" is judged over the finite points, since non-finite ones are
/// skipped anyway; the fallback exists because a cost curve that touches zero
/// should still produce a plot rather than an error.
pub fn plot_series(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    log_y: bool,
) -> Result<()> {
    let clean: Vec<Vec<(f64, f64)>> = series.iter().map(|s| finite_pairs(s.points)).collect();
    let all = || clean.iter().flatten();
    let x_range = linear_range(finite_bounds(all().map(|p| p.0)), 0.02);
    let y_bounds = finite_bounds(all().map(|p| p.1));
    let use_log = log_y && y_bounds.is_some_and(|(lo, _)| lo > 0.0);

    render_atomic(path, PANEL, |root| {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        match (use_log, y_bounds) {
            (true, Some((lo, hi))) => draw_line_chart(
                root,
                title,
                x_label,
                y_label,
                x_range,
                log_range(lo, hi).log_scale(),
                series,
                &clean,
            ),
            _ => draw_line_chart(
                root,
                title,
                x_label,
                y_label,
                x_range,
                linear_range(y_bounds, 0.05),
                series,
                &clean,
            ),
        }
        .map_err(|e| e.to_string())
    })
}

/// The body of [`plot_series`], generic over the y coordinate so the linear
/// and logarithmic cases share one implementation.
#[allow(clippy::too_many_arguments)]
fn draw_line_chart<DB, Y>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    x_label: &str,
    y_label: &str,
    x_range: Range<f64>,
    y_spec: Y,
    series: &[Series],
    clean: &[Vec<(f64, f64)>],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    DB: DrawingBackend,
    Y: AsRangedCoord<Value = f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FONT, 26))
        .margin(MARGIN)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d(x_range, y_spec)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .draw()?;

    let mut any_label = false;
    for (s, points) in series.iter().zip(clean) {
        let color = rgb(s.color);
        let line = chart.draw_series(std::iter::once(PathElement::new(
            points.clone(),
            color.stroke_width(2),
        )))?;
        if !s.label.is_empty() {
            any_label = true;
            line.label(s.label).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        }
        if points.len() <= MARKER_MAX_POINTS {
            chart.draw_series(points.iter().map(|&p| Circle::new(p, 3, color.filled())))?;
        }
    }
    if any_label {
        draw_legend(&mut chart)?;
    }
    Ok(())
}

fn draw_legend<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    DB: DrawingBackend + 'a,
    X: Ranged,
    Y: Ranged,
{
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.5))
        .label_font((FONT, 15))
        .draw()
}

/// Check a requested axis range: finite with `lo < hi`.
fn checked_range(path: &Path, axis: &str, (lo, hi): (f64, f64)) -> Result<Range<f64>> {
    if lo.is_finite() && hi.is_finite() && lo < hi {
        Ok(lo..hi)
    } else {
        Err(Error::Runtime(format!(
            "plot {}: {axis} range must be finite with min < max, got ({lo}, {hi})",
            path.display()
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::clouds::clip_to_rect;
    use super::*;

    /// Check the PNG signature and return the IHDR width and height.
    fn png_size(path: &Path) -> (u32, u32) {
        let bytes = std::fs::read(path).unwrap();
        assert!(bytes.len() > 24, "file too short");
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "not a PNG");
        assert_eq!(&bytes[12..16], b"IHDR");
        let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
        (w, h)
    }

    /// Nothing but the final file is left in the directory (no temp files).
    fn only_file(dir: &Path, name: &str) {
        let names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, vec![name.to_string()]);
    }

    #[test]
    fn series_linear_and_log() {
        let dir = tempfile::tempdir().unwrap();
        let cost: Vec<(f64, f64)> = (0..200)
            .map(|i| (i as f64, 10.0 / (1.0 + i as f64)))
            .collect();
        let sweep = [
            (0.1, 3.0),
            (0.2, f64::NAN),
            (0.3, 1.0),
            (f64::INFINITY, 2.0),
        ];
        let series = [
            Series {
                label: "cost",
                color: (200, 30, 30),
                points: &cost,
            },
            Series {
                label: "sweep",
                color: (30, 30, 200),
                points: &sweep,
            },
        ];
        for (name, log_y) in [("lin.png", false), ("log.png", true)] {
            let path = dir.path().join(name);
            plot_series(&path, "Training", "epoch", "cost", &series, log_y).unwrap();
            assert_eq!(png_size(&path), PANEL);
        }
    }

    #[test]
    fn series_log_falls_back_to_linear() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out").join("fallback.png");
        let pts = [
            (0.0, 1.0),
            (1.0, 0.0),
            (2.0, -3.0),
            (3.0, f64::NEG_INFINITY),
        ];
        let series = [Series {
            label: "d",
            color: (0, 0, 0),
            points: &pts,
        }];
        plot_series(&path, "Sweep", "k", "distance", &series, true).unwrap();
        assert_eq!(png_size(&path), PANEL);
        only_file(path.parent().unwrap(), "fallback.png");
    }

    #[test]
    fn series_empty_inputs() {
        let dir = tempfile::tempdir().unwrap();
        let nan = [(f64::NAN, f64::NAN)];
        let one = [(1.0, 5.0)];
        let cases: [(&str, Vec<Series>); 3] = [
            ("none.png", vec![]),
            (
                "nan.png",
                vec![Series {
                    label: "",
                    color: (1, 2, 3),
                    points: &nan,
                }],
            ),
            (
                "one.png",
                vec![Series {
                    label: "one",
                    color: (1, 2, 3),
                    points: &one,
                }],
            ),
        ];
        for (name, series) in &cases {
            for log_y in [false, true] {
                let path = dir.path().join(name);
                plot_series(&path, "", "", "", series, log_y).unwrap();
                assert_eq!(png_size(&path), PANEL);
            }
        }
    }

    #[test]
    fn clouds_with_outlines() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("clouds.png");
        let a: Vec<[f64; 2]> = (0..500)
            .map(|i| {
                let t = i as f64 * 0.1;
                [t.cos() * t * 0.1, t.sin() * t * 0.1]
            })
            .collect();
        let b = [
            [1.0, 1.0],
            [f64::NAN, 0.0],
            [0.0, f64::INFINITY],
            [50.0, 50.0],
        ];
        let clouds = [
            Cloud {
                label: "samples",
                color: (20, 120, 220),
                points: &a,
            },
            Cloud {
                label: "odd",
                color: (220, 60, 20),
                points: &b,
            },
            Cloud {
                label: "empty",
                color: (0, 160, 0),
                points: &[],
            },
        ];
        let outlines = [
            Outline::Circle {
                center: [1.0, -1.0],
                radius: 0.5,
            },
            Outline::Polygon(vec![[-2.0, 1.0], [-1.0, 1.0], [-1.0, 2.0]]),
            Outline::Polygon(vec![[0.0, 0.0]]),
            Outline::Circle {
                center: [f64::NAN, 0.0],
                radius: 1.0,
            },
        ];
        plot_clouds(
            &path,
            "Samples",
            (-3.0, 3.0),
            (-3.0, 3.0),
            &clouds,
            &outlines,
        )
        .unwrap();
        assert_eq!(png_size(&path), PANEL);
        // Wide and tall ranges exercise both equal-aspect branches.
        plot_clouds(&path, "wide", (-10.0, 10.0), (-1.0, 1.0), &clouds, &[]).unwrap();
        plot_clouds(&path, "tall", (-1.0, 1.0), (-10.0, 10.0), &[], &[]).unwrap();
        assert_eq!(png_size(&path), PANEL);
        only_file(dir.path(), "clouds.png");
    }

    #[test]
    fn clouds_bad_range_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.png");
        let err = plot_clouds(&path, "t", (1.0, 1.0), (0.0, 1.0), &[], &[]).unwrap_err();
        assert!(err.to_string().contains("bad.png"), "{err}");
        assert!(plot_clouds(&path, "t", (0.0, 1.0), (f64::NAN, 1.0), &[], &[]).is_err());
        assert!(!path.exists());
    }

    #[test]
    fn cloud_panels_side_by_side() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("panels.png");
        let init = [[0.0, 0.0], [0.5, 0.5], [f64::NAN, 1.0]];
        let fin = [[2.0, 2.0]];
        let panels = vec![
            (
                "initial",
                vec![Cloud {
                    label: "x0",
                    color: (0, 0, 255),
                    points: &init[..],
                }],
            ),
            (
                "final",
                vec![Cloud {
                    label: "xT",
                    color: (255, 0, 0),
                    points: &fin[..],
                }],
            ),
            ("empty", vec![]),
        ];
        let outlines = [Outline::Circle {
            center: [1.0, 1.0],
            radius: 0.3,
        }];
        plot_cloud_panels(&path, &panels, (-1.0, 3.0), (-1.0, 3.0), &outlines).unwrap();
        assert_eq!(png_size(&path), (3 * PANEL.0, PANEL.1));
        let err = plot_cloud_panels(
            &dir.path().join("none.png"),
            &[],
            (0.0, 1.0),
            (0.0, 1.0),
            &[],
        )
        .unwrap_err();
        assert!(err.to_string().contains("none.png"), "{err}");
        only_file(dir.path(), "panels.png");
    }

    #[test]
    fn outlines_are_clipped_to_the_view() {
        let square = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
        let clipped = clip_to_rect(&square, &(0.0..2.0), &(-0.5..2.0));
        let area = |p: &[(f64, f64)]| {
            let n = p.len();
            (0..n)
                .map(|i| p[i].0 * p[(i + 1) % n].1 - p[(i + 1) % n].0 * p[i].1)
                .sum::<f64>()
                .abs()
                / 2.0
        };
        assert!((area(&clipped) - 1.5).abs() < 1e-12, "{clipped:?}");
        assert!(clipped.iter().all(|p| p.0 >= 0.0 && p.1 >= -0.5));
        assert!(clip_to_rect(&square, &(5.0..6.0), &(5.0..6.0)).is_empty());
    }

    #[test]
    fn temp_name_keeps_png_extension() {
        let t = io::temp_path_keep_ext(Path::new("/x/y/cost.png"));
        assert_eq!(t.parent(), Some(Path::new("/x/y")));
        assert_eq!(t.extension().and_then(|e| e.to_str()), Some("png"));
        assert_ne!(t.file_name(), Some("cost.png".as_ref()));
    }
}
