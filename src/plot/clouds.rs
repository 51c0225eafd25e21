//! Sample-cloud plots: scatter panels of clouds in the plane with the
//! obstacles' outlines, clipped to the axes.

use super::*;

/// Scatter of sample clouds in the x–y plane over `x_range` × `y_range`,
/// equal aspect, with obstacle outlines and a legend.
///
/// Equal aspect matters because these are positions in the plane: a squashed
/// axis would distort distances to obstacles. The requested ranges are kept
/// exactly and the plotting box is shrunk to match instead. Points outside
/// the ranges are left out and outlines are clipped to them.
pub fn plot_clouds(
    path: &Path,
    title: &str,
    x_range: (f64, f64),
    y_range: (f64, f64),
    clouds: &[Cloud],
    outlines: &[Outline],
) -> Result<()> {
    let xr = checked_range(path, "x", x_range)?;
    let yr = checked_range(path, "y", y_range)?;
    render_atomic(path, PANEL, |root| {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        draw_cloud_panel(root, title, xr, yr, clouds, outlines).map_err(|e| e.to_string())
    })
}

/// Several cloud panels side by side in one PNG (e.g. initial | final), each
/// with its own title.
///
/// All panels share the ranges and outlines so they can be compared by eye.
/// The image is `900 × n` pixels wide; zero panels is an error rather than a
/// blank image, since it almost certainly means the caller lost its data.
pub fn plot_cloud_panels(
    path: &Path,
    panels: &[(&str, Vec<Cloud>)],
    x_range: (f64, f64),
    y_range: (f64, f64),
    outlines: &[Outline],
) -> Result<()> {
    if panels.is_empty() {
        return Err(Error::Runtime(format!(
            "plot {}: no panels to draw",
            path.display()
        )));
    }
    let xr = checked_range(path, "x", x_range)?;
    let yr = checked_range(path, "y", y_range)?;
    let n = u32::try_from(panels.len())
        .ok()
        .filter(|&n| n <= 64)
        .ok_or_else(|| {
            Error::Runtime(format!(
                "plot {}: too many panels ({})",
                path.display(),
                panels.len()
            ))
        })?;
    render_atomic(path, (PANEL.0 * n, PANEL.1), |root| {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        for (area, (title, clouds)) in root.split_evenly((1, panels.len())).iter().zip(panels) {
            draw_cloud_panel(area, title, xr.clone(), yr.clone(), clouds, outlines)
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    })
}

/// Number of segments used to draw a circle outline.
pub(super) const CIRCLE_SEGMENTS: usize = 72;

/// The outline as a closed polygon in data coordinates, or `None` if it has
/// non-finite values or too few vertices to enclose anything.
pub(super) fn outline_polygon(outline: &Outline) -> Option<Vec<(f64, f64)>> {
    let poly: Vec<(f64, f64)> = match outline {
        Outline::Circle { center, radius } => {
            if !(center[0].is_finite() && center[1].is_finite() && radius.is_finite())
                || *radius <= 0.0
            {
                return None;
            }
            (0..CIRCLE_SEGMENTS)
                .map(|i| {
                    let a = std::f64::consts::TAU * i as f64 / CIRCLE_SEGMENTS as f64;
                    (center[0] + radius * a.cos(), center[1] + radius * a.sin())
                })
                .collect()
        }
        Outline::Polygon(vertices) => {
            if vertices
                .iter()
                .any(|v| !(v[0].is_finite() && v[1].is_finite()))
            {
                return None;
            }
            vertices.iter().map(|v| (v[0], v[1])).collect()
        }
    };
    (poly.len() >= 3).then_some(poly)
}

/// `v` lies in the closed interval `r` (false for NaN).
pub(super) fn within(r: &Range<f64>, v: f64) -> bool {
    r.start <= v && v <= r.end
}

/// Clip `poly` to the rectangle `xr` × `yr` (Sutherland–Hodgman).
///
/// plotters clamps every out-of-range vertex onto the plotting box, which
/// distorts an obstacle that sticks out of the view; clipping in data
/// coordinates keeps the visible part exact.
pub(super) fn clip_to_rect(
    poly: &[(f64, f64)],
    xr: &Range<f64>,
    yr: &Range<f64>,
) -> Vec<(f64, f64)> {
    // Each edge of the box as (is the point inside?, intersection with the edge line).
    type Inside = fn(&(f64, f64), f64) -> bool;
    let edges: [(Inside, f64, bool); 4] = [
        (|p, v| p.0 >= v, xr.start, true),
        (|p, v| p.0 <= v, xr.end, true),
        (|p, v| p.1 >= v, yr.start, false),
        (|p, v| p.1 <= v, yr.end, false),
    ];
    let mut out = poly.to_vec();
    for (inside, v, vertical) in edges {
        let input = std::mem::take(&mut out);
        let Some(&last) = input.last() else { break };
        let cross = |a: (f64, f64), b: (f64, f64)| {
            if vertical {
                let t = (v - a.0) / (b.0 - a.0);
                (v, a.1 + t * (b.1 - a.1))
            } else {
                let t = (v - a.1) / (b.1 - a.1);
                (a.0 + t * (b.0 - a.0), v)
            }
        };
        let mut prev = last;
        for &cur in &input {
            match (inside(&cur, v), inside(&prev, v)) {
                (true, true) => out.push(cur),
                (true, false) => {
                    out.push(cross(prev, cur));
                    out.push(cur);
                }
                (false, true) => out.push(cross(prev, cur)),
                (false, false) => {}
            }
            prev = cur;
        }
    }
    out
}

/// Draw one cloud panel (title, equal-aspect axes, outlines, clouds, legend)
/// into `area`.
pub(super) fn draw_cloud_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    x_range: Range<f64>,
    y_range: Range<f64>,
    clouds: &[Cloud],
    outlines: &[Outline],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    // plotters puts the title almost at the top edge; leave a little room.
    let area = area.margin(8, 0, 0, 0).titled(title, (FONT, 24))?;

    // Shrink the plotting box so one data unit is the same number of pixels
    // on both axes, centring it in the space left after margins and labels.
    let (w, h) = area.dim_in_pixel();
    let avail_w = f64::from(w.saturating_sub(2 * MARGIN + Y_LABEL_AREA).max(1));
    let avail_h = f64::from(h.saturating_sub(2 * MARGIN + X_LABEL_AREA).max(1));
    let aspect = (x_range.end - x_range.start) / (y_range.end - y_range.start);
    let (extra_w, extra_h) = if avail_w / avail_h > aspect {
        (avail_w - avail_h * aspect, 0.0)
    } else {
        (0.0, avail_h - avail_w / aspect)
    };
    // Finite by construction (ranges checked, aspect > 0); `as` saturates.
    let (extra_w, extra_h) = (extra_w.max(0.0) as u32, extra_h.max(0.0) as u32);

    let mut chart = ChartBuilder::on(&area)
        .margin_left(MARGIN + extra_w / 2)
        .margin_right(MARGIN + extra_w - extra_w / 2)
        .margin_top(MARGIN + extra_h / 2)
        .margin_bottom(MARGIN + extra_h - extra_h / 2)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d(x_range.clone(), y_range.clone())?;
    chart
        .configure_mesh()
        .x_desc("x")
        .y_desc("y")
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .draw()?;

    let polygons: Vec<Vec<(f64, f64)>> = outlines
        .iter()
        .filter_map(outline_polygon)
        .map(|p| clip_to_rect(&p, &x_range, &y_range))
        .filter(|p| p.len() >= 3)
        .collect();
    chart.draw_series(
        polygons
            .iter()
            .map(|p| Polygon::new(p.clone(), OBSTACLE_FILL.filled())),
    )?;
    chart.draw_series(polygons.iter().map(|p| {
        let mut closed = p.clone();
        closed.push(p[0]);
        PathElement::new(closed, OBSTACLE_EDGE.stroke_width(1))
    }))?;

    let mut any_label = false;
    for cloud in clouds {
        let color = rgb(cloud.color);
        let dots = chart.draw_series(
            cloud
                .points
                .iter()
                // Out-of-range points would be clamped onto the border by
                // plotters; leave them out instead (this also drops NaN).
                .filter(|p| within(&x_range, p[0]) && within(&y_range, p[1]))
                .map(|p| Circle::new((p[0], p[1]), 2, color.mix(0.7).filled())),
        )?;
        if !cloud.label.is_empty() {
            any_label = true;
            dots.label(cloud.label)
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
        }
    }
    if any_label {
        draw_legend(&mut chart)?;
    }
    Ok(())
}
