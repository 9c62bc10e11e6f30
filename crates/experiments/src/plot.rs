//! Pictures of field activations (plotters; PNG, or SVG when the path ends in `.svg`).
//!
//! A 1-D field is drawn as a curve. A field of 2 or more dimensions is drawn as one heat map
//! per pair of dimensions, each the maximum of the activation over the other dimensions (a
//! max projection: every solution region shows, in the spirit of the paper's Fig. 5).

use anyhow::{Context, Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use skillfield_population::FieldSpec;
use std::path::Path;
use std::sync::Once;

fn register_fonts() {
    static FONTS: Once = Once::new();
    FONTS.call_once(|| {
        // A font compiled into the binary, so pictures need no system font libraries.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            epaint_default_fonts::UBUNTU_LIGHT,
        );
    });
}

/// `picture!(path, size, draw_fn(args...))`: [`write_picture`] with `draw_fn(root, args...)`
/// on a PNG or an SVG drawing area of `size` (one generic drawing function, two backends).
macro_rules! picture {
    ($path:expr, $size:expr, $draw:ident ( $($arg:expr),* $(,)? )) => {
        write_picture($path, |tmp, svg| {
            if svg {
                $draw(SVGBackend::new(tmp, $size).into_drawing_area(), $($arg),*)
            } else {
                $draw(BitMapBackend::new(tmp, $size).into_drawing_area(), $($arg),*)
            }
        })
    };
}

/// Draws into a temporary file beside `path` with `draw` (given the temporary path and
/// whether to write SVG), then renames it over `path`: no partial pictures.
fn write_picture(path: &Path, draw: impl FnOnce(&Path, bool) -> Result<()>) -> Result<()> {
    let svg = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("svg"));
    let tmp = path.with_file_name(format!(
        ".{}.tmp-{}.{}",
        path.file_name()
            .map_or_else(|| "plot".into(), |n| n.to_string_lossy()),
        std::process::id(),
        if svg { "svg" } else { "png" }
    ));
    match draw(&tmp, svg).and_then(|()| {
        std::fs::rename(&tmp, path).with_context(|| format!("{}: cannot write", path.display()))
    }) {
        Ok(()) => Ok(()),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e.context(format!("{}: cannot draw the plot", path.display())))
        }
    }
}

/// Max projection of `act` onto dimensions `(a, b)`: the maximum over the other dimensions
/// (every solution region shows, wherever it lies in the hidden ones).
pub(crate) fn project(field: &FieldSpec, act: &[f32], a: usize, b: usize) -> Vec<Vec<f32>> {
    let shape = field.shape();
    let mut grid = vec![vec![0f32; shape[b]]; shape[a]];
    for (j, &v) in act.iter().enumerate() {
        if v > 0.0 {
            let c = field.unit_coords(j);
            let cell = &mut grid[c[a]][c[b]];
            *cell = cell.max(v);
        }
    }
    grid
}

/// A 1-D field's activation as a curve.
fn draw_curve<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    field: &FieldSpec,
    act: &[f32],
    title: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing: {e}");
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(err)?;
    let d = &field.dims()[0];
    let mut chart = ChartBuilder::on(&root)
        .margin(20)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(d.lo..d.hi, 0f64..1.05)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(d.name.as_str())
        .y_desc("activation")
        .draw()
        .map_err(err)?;
    let pts: Vec<(f64, f64)> = act
        .iter()
        .enumerate()
        .map(|(j, &a)| (field.centre(j)[0], a as f64))
        .collect();
    chart
        .draw_series(LineSeries::new(pts.clone(), BLUE.stroke_width(2)))
        .map_err(err)?;
    chart
        .draw_series(pts.iter().map(|p| Circle::new(*p, 3, BLUE.filled())))
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Draws `act` over `field` into `path` (PNG, or SVG for a `.svg` path).
pub fn activation_slices(field: &FieldSpec, act: &[f32], title: &str, path: &Path) -> Result<()> {
    register_fonts();
    let dims = field.dims();
    if dims.len() == 1 {
        return picture!(path, (800, 600), draw_curve(field, act, title));
    }
    let max = act.iter().copied().fold(0.0, f32::max);
    let panels: Vec<HeatPanel> = (0..dims.len())
        .flat_map(|a| (a + 1..dims.len()).map(move |b| (a, b)))
        .map(|(a, b)| HeatPanel {
            title: format!("{} x {}", dims[a].name, dims[b].name),
            x: dims[a].clone(),
            y: dims[b].clone(),
            x_label: dims[a].name.clone(),
            y_label: dims[b].name.clone(),
            cells: project(field, act, a, b),
            max,
        })
        .collect();
    let cols = panels.len().min(3);
    let rows = panels.len().div_ceil(cols);
    let size = if panels.len() == 1 {
        (800, 600)
    } else {
        (1200, 450 * rows as u32)
    };
    picture!(path, size, draw_heat(&panels, (rows, cols), title))
}

/// One arm posture to draw: the points its links run through, a label, and the target.
pub struct Posture {
    /// Frame origins from the base to the hand (m).
    pub points: Vec<[f64; 3]>,
    /// Legend text.
    pub label: String,
}

/// Draws arm postures in two projections (side: x-z, front: y-z), in the spirit of the
/// paper's Fig. 4, with the target point marked. PNG, or SVG for a `.svg` path.
pub fn arm_postures(
    postures: &[Posture],
    target: [f64; 3],
    title: &str,
    path: &Path,
) -> Result<()> {
    register_fonts();
    let size = (1200, 620);
    picture!(path, size, draw_arms(postures, target, title))
}

fn draw_arms<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    postures: &[Posture],
    target: [f64; 3],
    title: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing: {e}");
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(err)?;
    let panels = root.split_evenly((1, 2));
    let all: Vec<[f64; 3]> = postures
        .iter()
        .flat_map(|p| p.points.iter().copied())
        .chain(std::iter::once(target))
        .collect();
    let span = |k: usize| {
        let lo = all.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min);
        let hi = all.iter().map(|p| p[k]).fold(f64::NEG_INFINITY, f64::max);
        (lo, hi)
    };
    for (panel, (a, b, name)) in panels.iter().zip([
        (0usize, 2usize, "side view: x (backwards) / z (up), m"),
        (1, 2, "front view: y (right) / z (up), m"),
    ]) {
        let (alo, ahi) = span(a);
        let (blo, bhi) = span(b);
        // Equal scales on both axes, so the links keep their lengths.
        let half = ((ahi - alo).max(bhi - blo) / 2.0 + 0.03).max(0.05);
        let (ac, bc) = ((alo + ahi) / 2.0, (blo + bhi) / 2.0);
        let mut chart = ChartBuilder::on(panel)
            .caption(name, ("sans-serif", 16))
            .margin(14)
            .x_label_area_size(32)
            .y_label_area_size(44)
            .build_cartesian_2d((ac - half)..(ac + half), (bc - half)..(bc + half))
            .map_err(err)?;
        chart
            .configure_mesh()
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(err)?;
        for (k, p) in postures.iter().enumerate() {
            let color = Palette99::pick(k).to_rgba();
            let pts: Vec<(f64, f64)> = p.points.iter().map(|q| (q[a], q[b])).collect();
            let series = chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(3)))
                .map_err(err)?;
            if a == 0 {
                series.label(p.label.as_str()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(3))
                });
            }
            chart
                .draw_series(pts.iter().map(|q| Circle::new(*q, 3, color.filled())))
                .map_err(err)?;
        }
        chart
            .draw_series(std::iter::once(Cross::new(
                (target[a], target[b]),
                8,
                RED.stroke_width(3),
            )))
            .map_err(err)?;
        if a == 0 {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 12))
                .draw()
                .map_err(err)?;
        }
    }
    root.present().map_err(err)?;
    Ok(())
}

/// One heat map: `cells[i][k]` is the value at unit `i` of `x` and unit `k` of `y`.
pub struct HeatPanel {
    /// Caption.
    pub title: String,
    /// Horizontal dimension.
    pub x: skillfield_population::Dim,
    /// Vertical dimension.
    pub y: skillfield_population::Dim,
    /// Axis labels.
    pub x_label: String,
    /// See `x_label`.
    pub y_label: String,
    /// Values, `x.units` rows of `y.units`.
    pub cells: Vec<Vec<f32>>,
    /// The value drawn brightest (values are clamped to `[0, max]`).
    pub max: f32,
}

/// Draws heat maps in rows of `cols` into `path` (PNG, or SVG for a `.svg` path).
pub fn heat_panels(panels: &[HeatPanel], cols: usize, title: &str, path: &Path) -> Result<()> {
    register_fonts();
    let cols = cols.clamp(1, panels.len().max(1));
    let rows = panels.len().div_ceil(cols).max(1);
    let size = (380 * cols as u32, 360 * rows as u32 + 40);
    picture!(path, size, draw_heat(panels, (rows, cols), title))
}

fn draw_heat<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    panels: &[HeatPanel],
    grid: (usize, usize),
    title: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing: {e}");
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 18)).map_err(err)?;
    for (area, p) in root.split_evenly(grid).iter().zip(panels) {
        let (sa, sb) = (p.x.spacing(), p.y.spacing());
        let mut chart = ChartBuilder::on(area)
            .caption(p.title.as_str(), ("sans-serif", 12))
            .margin(8)
            .x_label_area_size(32)
            .y_label_area_size(40)
            .build_cartesian_2d(
                (p.x.lo - sa / 2.0)..(p.x.hi + sa / 2.0),
                (p.y.lo - sb / 2.0)..(p.y.hi + sb / 2.0),
            )
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(p.x_label.as_str())
            .y_desc(p.y_label.as_str())
            .label_style(("sans-serif", 11))
            .draw()
            .map_err(err)?;
        let max = f64::from(p.max.max(1e-9));
        chart
            .draw_series(p.cells.iter().enumerate().flat_map(|(i, row)| {
                row.iter().enumerate().map(move |(k, &v)| {
                    let x = p.x.lo + i as f64 * sa;
                    let y = p.y.lo + k as f64 * sb;
                    let c = ViridisRGB::get_color_normalized(f64::from(v).min(max), 0.0, max);
                    Rectangle::new(
                        [(x - sa / 2.0, y - sb / 2.0), (x + sa / 2.0, y + sb / 2.0)],
                        c.filled(),
                    )
                })
            }))
            .map_err(err)?;
    }
    root.present().map_err(err)?;
    Ok(())
}
