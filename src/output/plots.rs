//! PNG plots for validation and diagnostics: line charts, side-by-side panels, scalar-field colour
//! maps with optional velocity arrows, and particle scatter plots coloured by class.
//!
//! Everything is rendered with `plotters` into an in-memory RGB buffer and only written to disk at
//! the very end, so a failed plot never leaves a half-drawn file behind. Text uses the DejaVu Sans
//! font embedded in the binary (registered once with plotters' `ab_glyph` support), so no system
//! fonts or fontconfig are needed.
//!
//! All functions return `anyhow::Error` with a one-line message of the form
//! `plot <path>: <problem>` instead of panicking (bad input, missing folder, unwritable file, ...).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Once;

use anyhow::{anyhow, bail, Result};
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::FontStyle;

/// Font family name used for every text element.
const FONT: &str = "sans-serif";

/// DejaVu Sans, embedded so PNG text works on machines without system fonts.
static FONT_BYTES: &[u8] = include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/DejaVuSans.ttf"));
static FONT_INIT: Once = Once::new();
static FONT_OK: AtomicBool = AtomicBool::new(false);

/// Size of a single [`line_chart`] image in pixels.
const LINE_CHART_SIZE: (u32, u32) = (900, 650);
/// Space around a chart's plot area, px: the margin, the wider right margin, the x-axis labels.
const MARGIN: u32 = 15;
const MARGIN_RIGHT: u32 = 25;
const X_LABEL_AREA: u32 = 60;
/// Size of one panel of [`panels`] in pixels.
const PANEL_SIZE: (u32, u32) = (700, 600);

/// Light grey used for grid lines.
const GRID: RGBColor = RGBColor(220, 220, 220);
/// Lighter grey used for the minor grid lines.
const GRID_MINOR: RGBColor = RGBColor(240, 240, 240);
/// Colour of NaN cells in [`field_map`].
const NAN_GREY: RGBColor = RGBColor(160, 160, 160);

/// How a [`Series`] is drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Style {
    /// Solid line, 2 px wide.
    #[default]
    Line,
    /// Filled circles of radius 4 px, no line.
    Points,
    /// Solid line with a filled circle at every point.
    LinePoints,
    /// Dashed line, 2 px wide.
    Dashed,
}

/// One data series of a [`Chart`].
///
/// Non-finite points (NaN, ±inf) are skipped; lines are broken at them.
#[derive(Clone, Debug, Default)]
pub struct Series {
    /// Legend text; an empty label gives no legend entry.
    pub label: String,
    /// The (x, y) data points, drawn in the given order.
    pub points: Vec<(f64, f64)>,
    /// How the series is drawn.
    pub style: Style,
}

/// Description of one 2-D line/point chart.
#[derive(Clone, Debug, Default)]
pub struct Chart {
    /// Caption above the chart.
    pub title: String,
    /// Label of the horizontal axis.
    pub x_label: String,
    /// Label of the vertical axis.
    pub y_label: String,
    /// Logarithmic x axis (all x values must then be > 0).
    pub log_x: bool,
    /// Logarithmic y axis (all y values must then be > 0).
    pub log_y: bool,
    /// Optional fixed ranges; None = fit to data with 5% margin (log axes: fit in log space).
    pub x_range: Option<(f64, f64)>,
    /// Optional fixed y range; None = fit to data with 5% margin (log axes: fit in log space).
    pub y_range: Option<(f64, f64)>,
    /// The data series, each drawn in its own colour.
    pub series: Vec<Series>,
    /// Corner of the legend box.
    pub legend: Legend,
}

/// Where the legend sits inside the plot area.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Legend {
    #[default]
    UpperRight,
    UpperLeft,
    LowerRight,
    LowerLeft,
}

/// One chart, 900x650 px PNG.
///
/// Each series gets a distinct colour; the legend (series labels) sits in the upper-right corner
/// on a white background. Errors (empty chart or series, no finite data, non-positive value on a
/// log axis, invalid fixed range, missing/unwritable folder, file name not ending in `.png`) are
/// returned, never panicked.
pub fn line_chart(path: &Path, chart: &Chart) -> Result<()> {
    with_path(path, || {
        let prepared = prepare_chart(chart)?;
        render(path, LINE_CHART_SIZE, |root| draw_chart(root, chart, &prepared, &ChartFonts::LARGE))
    })
}

/// The corner of a [`line_chart`] whose legend box would cover the fewest data points (ties go
/// to the upper right, then upper left, lower right, lower left). The box is estimated from the
/// labels' lengths and the number of labelled series at the line chart's font size.
pub fn quiet_corner(chart: &Chart) -> Result<Legend> {
    let prep = prepare_chart(chart)?;
    // the plot area of a line chart: its size less the margins, the axis-label areas and (about)
    // the caption; the legend's rows and characters at its font size, likewise estimated
    let f = ChartFonts::LARGE;
    let plot_w = f64::from(LINE_CHART_SIZE.0 - MARGIN - MARGIN_RIGHT - f.y_area);
    let plot_h = f64::from(LINE_CHART_SIZE.1 - 2 * MARGIN - X_LABEL_AREA - (f.title + 14));
    let labels: Vec<&str> = chart.series.iter().map(|s| s.label.as_str()).filter(|l| !l.is_empty()).collect();
    let box_w = (labels.iter().map(|l| l.chars().count()).max().unwrap_or(0) as f64 * 9.0 + 60.0) / plot_w;
    let box_h = (labels.len() as f64 * 21.0 + 20.0) / plot_h;
    // each point as a fraction of the axes (0 at the left / bottom), log axes in log space
    let frac = |v: f64, (lo, hi): (f64, f64), log: bool| {
        if log {
            (v.log10() - lo.log10()) / (hi.log10() - lo.log10())
        } else {
            (v - lo) / (hi - lo)
        }
    };
    let pts: Vec<(f64, f64)> = chart
        .series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .map(|&(x, y)| (frac(x, prep.x, chart.log_x), frac(y, prep.y, chart.log_y)))
        .collect();
    let corners = [
        (Legend::UpperRight, 1.0 - box_w, 1.0 - box_h),
        (Legend::UpperLeft, 0.0, 1.0 - box_h),
        (Legend::LowerRight, 1.0 - box_w, 0.0),
        (Legend::LowerLeft, 0.0, 0.0),
    ];
    let covered = |x0: f64, y0: f64| {
        // a margin of a marker's size around the box
        let (mx, my) = (8.0 / plot_w, 8.0 / plot_h);
        pts.iter()
            .filter(|p| p.0 >= x0 - mx && p.0 <= x0 + box_w + mx && p.1 >= y0 - my && p.1 <= y0 + box_h + my)
            .count()
    };
    let mut best = (Legend::UpperRight, usize::MAX);
    for (corner, x0, y0) in corners {
        let n = covered(x0, y0);
        if n < best.1 {
            best = (corner, n);
        }
    }
    Ok(best.0)
}

/// Several charts side by side in one PNG (each panel 700x600), e.g. u-profile and v-profile.
///
/// Every chart is validated like in [`line_chart`]; an empty `charts` slice is an error.
pub fn panels(path: &Path, charts: &[Chart]) -> Result<()> {
    with_path(path, || {
        if charts.is_empty() {
            bail!("no charts given for the panels");
        }
        let prepared = charts
            .iter()
            .enumerate()
            .map(|(i, c)| prepare_chart(c).map_err(|e| anyhow!("panel {}: {e}", i + 1)))
            .collect::<Result<Vec<_>>>()?;
        let n = u32::try_from(charts.len()).map_err(|_| anyhow!("too many panels"))?;
        let width = PANEL_SIZE.0.checked_mul(n).ok_or_else(|| anyhow!("too many panels"))?;
        render(path, (width, PANEL_SIZE.1), |root| {
            let areas = root.split_evenly((1, charts.len()));
            for ((area, chart), prep) in areas.iter().zip(charts).zip(&prepared) {
                draw_chart(area, chart, prep, &ChartFonts::PANEL)?;
            }
            Ok(())
        })
    })
}

/// A scalar field on a regular nx*ny grid over [x0,x1]x[y0,y1] drawn as a colour map (viridis-like
/// colormap implemented by hand as a small table with linear interpolation), with a colour bar and the
/// value range labelled, plus optional arrows: `arrows` is a list of (x, y, ux, uy) drawn as short
/// line segments with a small head, scaled so the longest arrow is ~0.8 of a grid spacing of the
/// arrow lattice. `values` is row-major with index iy*nx+ix, iy=0 at y0. NaN values are drawn grey.
///
/// `extent` is `[x0, x1, y0, y1]`. The map keeps the physical aspect ratio (square cells stay
/// square). Arrows are centred on their (x, y) position; the lattice spacing is the smallest
/// coordinate step if the arrow positions form a regular lattice, else `sqrt(area / n_arrows)`.
/// Arrows with non-finite components or positions outside the extent are skipped.
#[allow(clippy::too_many_arguments)]
pub fn field_map(
    path: &Path,
    title: &str,
    nx: usize,
    ny: usize,
    extent: [f64; 4],
    values: &[f64],
    value_label: &str,
    arrows: &[(f64, f64, f64, f64)],
) -> Result<()> {
    with_path(path, || {
        let ext = check_extent(extent)?;
        if nx == 0 || ny == 0 {
            bail!("grid size {nx}x{ny} is empty");
        }
        let n = nx.checked_mul(ny).ok_or_else(|| anyhow!("grid size {nx}x{ny} overflows"))?;
        if values.len() != n {
            bail!("grid {nx}x{ny} needs {n} values, got {}", values.len());
        }
        let (mut vmin, mut vmax) = (f64::INFINITY, f64::NEG_INFINITY);
        let mut n_nan = 0usize;
        for &v in values {
            if v.is_finite() {
                vmin = vmin.min(v);
                vmax = vmax.max(v);
            } else {
                n_nan += 1;
            }
        }
        let finite = vmin <= vmax;
        let (cb_lo, cb_hi) = if finite { widen_if_flat(vmin, vmax) } else { (0.0, 1.0) };
        check_plottable((cb_lo, cb_hi), false, "value range")?;
        let arrows = prepare_arrows(arrows, &ext);

        let (pw, ph) = fit_aspect(&ext, 800.0, 640.0);
        let cb_w = 150;
        let map_w = MAP_ML + MAP_YL + pw + MAP_MR;
        let map_h = MAP_MT + ph + MAP_XL + MAP_MB;
        let size = (map_w + cb_w, TITLE_H + map_h);

        let mut subtitle = if finite {
            format!(
                "{value_label}: min = {}, max = {}",
                fmt_value_like(vmin, vmin.abs().max(vmax.abs())),
                fmt_value_like(vmax, vmin.abs().max(vmax.abs()))
            )
        } else {
            format!("{value_label}: no finite values")
        };
        if n_nan > 0 {
            subtitle.push_str(&format!("   (grey: {n_nan} NaN cells)"));
        }

        render(path, size, |root| {
            let (head, body) = root.split_vertically(TITLE_H);
            draw_title(&head, title, &subtitle)?;
            let (map_area, cb_area) = body.split_horizontally(map_w);

            // --- the map itself ---
            let mut cc = map_chart(&map_area, &ext)?;
            let plot = cc.plotting_area().strip_coord_spec();
            let (w, h) = plot.dim_in_pixel();
            let (dx, dy) = ((ext.x1 - ext.x0) / nx as f64, (ext.y1 - ext.y0) / ny as f64);
            let inv_range = 1.0 / (cb_hi - cb_lo);
            // Cell column of every pixel column, computed once.
            let cols: Vec<usize> = (0..w)
                .map(|px| {
                    let x = ext.x0 + (px as f64 + 0.5) / w as f64 * (ext.x1 - ext.x0);
                    (((x - ext.x0) / dx) as usize).min(nx - 1)
                })
                .collect();
            for py in 0..h {
                let y = ext.y1 - (py as f64 + 0.5) / h as f64 * (ext.y1 - ext.y0);
                let iy = (((y - ext.y0) / dy).max(0.0) as usize).min(ny - 1);
                let row = &values[iy * nx..(iy + 1) * nx];
                for (px, &ix) in cols.iter().enumerate() {
                    let v = row[ix];
                    let c = if v.is_finite() { viridis((v - cb_lo) * inv_range) } else { NAN_GREY };
                    plot.draw_pixel((px as i32, py as i32), &c)?;
                }
            }
            draw_arrows(&plot, &ext, &arrows)?;
            // Redraw the axes on top of the pixels (the frame line).
            cc.configure_mesh().disable_mesh().x_labels(0).y_labels(0).axis_style(BLACK).draw()?;

            // --- colour bar ---
            let mut cb = ChartBuilder::on(&cb_area)
                .margin_top(MAP_MT)
                .margin_bottom(MAP_MB)
                .margin_left(15)
                .margin_right(10)
                .x_label_area_size(MAP_XL)
                .right_y_label_area_size(cb_w - 15 - 10 - 28)
                .build_cartesian_2d(0f64..1f64, cb_lo..cb_hi)?;
            let bar = cb.plotting_area().strip_coord_spec();
            let (bw, bh) = bar.dim_in_pixel();
            for py in 0..bh {
                let t = 1.0 - (py as f64 + 0.5) / bh as f64;
                let c = if finite { viridis(t) } else { NAN_GREY };
                bar.draw(&Rectangle::new([(0, py as i32), (bw as i32, py as i32 + 1)], c.filled()))?;
            }
            let yfmt = linear_formatter(cb_lo, cb_hi);
            cb.configure_mesh()
                .disable_mesh()
                .disable_x_axis()
                .x_labels(0)
                .y_labels(8)
                .set_tick_mark_size(LabelAreaPosition::Right, 5)
                .axis_style(BLACK)
                .y_label_formatter(&yfmt)
                .y_desc(value_label)
                .label_style((FONT, 15))
                .axis_desc_style((FONT, 17))
                .draw()?;
            Ok(())
        })
    })
}

/// Particle scatter: points coloured by an integer class (0,1,... use distinct colours), square axes.
///
/// `extent` is `[x0, x1, y0, y1]`; the axes keep the physical aspect ratio. Each point is
/// `(x, y, class)`; `class_labels[class]` names a class in the legend (shown to the right of the
/// plot, with particle counts); classes without a label are shown as `class N`. Points outside
/// the extent or with non-finite coordinates are skipped. The marker radius shrinks with the
/// number of particles (4 px down to 1 px).
pub fn scatter_classes(
    path: &Path,
    title: &str,
    extent: [f64; 4],
    points: &[(f64, f64, u32)],
    class_labels: &[&str],
) -> Result<()> {
    with_path(path, || {
        let ext = check_extent(extent)?;
        if points.is_empty() {
            bail!("no particles given");
        }
        let inside: Vec<(f64, f64, u32)> = points.iter().copied().filter(|&(x, y, _)| ext.contains(x, y)).collect();
        let n_classes = inside.iter().map(|p| p.2 as usize + 1).max().unwrap_or(0).max(class_labels.len());
        if n_classes > 4096 {
            bail!("too many particle classes ({n_classes})");
        }
        let mut counts = vec![0usize; n_classes];
        for p in &inside {
            counts[p.2 as usize] += 1;
        }
        let labels: Vec<String> = (0..n_classes)
            .map(|c| {
                let name = class_labels.get(c).map_or_else(|| format!("class {c}"), |s| s.to_string());
                format!("{name} ({})", counts[c])
            })
            .collect();
        let legend_w = labels.iter().map(|l| l.chars().count() as u32 * 9 + 60).max().unwrap_or(0).clamp(150, 400);

        let (pw, ph) = fit_aspect(&ext, 800.0, 640.0);
        let map_w = MAP_ML + MAP_YL + pw + MAP_MR;
        let map_h = MAP_MT + ph + MAP_XL + MAP_MB;
        let size = (map_w + legend_w, TITLE_H + map_h);
        let subtitle = format!("{} points shown (of {})", inside.len(), points.len());
        let radius = marker_radius(&inside, &ext, pw, ph);

        render(path, size, |root| {
            let (head, body) = root.split_vertically(TITLE_H);
            draw_title(&head, title, &subtitle)?;
            let (map_area, legend_area) = body.split_horizontally(map_w);

            let mut cc = map_chart(&map_area, &ext)?;
            for (class, &count) in counts.iter().enumerate() {
                if count == 0 {
                    continue;
                }
                let style = class_colour(class).filled();
                cc.draw_series(
                    inside
                        .iter()
                        .filter(|p| p.2 as usize == class)
                        .map(|&(x, y, _)| Circle::new((x, y), radius, style)),
                )?;
            }
            cc.configure_mesh().disable_mesh().x_labels(0).y_labels(0).axis_style(BLACK).draw()?;

            // Legend column to the right of the plot.
            let text = TextStyle::from((FONT, 16).into_font()).color(&BLACK);
            let y0 = (MAP_MT + 10) as i32;
            for (class, label) in labels.iter().enumerate() {
                let y = y0 + 26 * class as i32;
                legend_area.draw(&Circle::new((18, y), 6, class_colour(class).filled()))?;
                legend_area.draw_text(label, &text.pos(Pos::new(HPos::Left, VPos::Center)), (32, y))?;
            }
            Ok(())
        })
    })
}

// ------------------------------------------------------------------------------------------------
// Shared plumbing
// ------------------------------------------------------------------------------------------------

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Height of the title strip of [`field_map`] / [`scatter_classes`].
const TITLE_H: u32 = 72;
/// Map layout (pixels): margins and label-area sizes around the plotting area.
const MAP_ML: u32 = 10;
const MAP_MR: u32 = 20;
const MAP_MT: u32 = 10;
const MAP_MB: u32 = 10;
const MAP_YL: u32 = 80;
const MAP_XL: u32 = 50;

/// Runs `f` and prefixes any error with the path, flattened to one line.
fn with_path(path: &Path, f: impl FnOnce() -> Result<()>) -> Result<()> {
    f().map_err(|e| {
        let msg = format!("{e:#}").replace(['\n', '\r'], " ");
        anyhow!("plot {}: {msg}", path.display())
    })
}

/// Registers the embedded font with plotters exactly once.
fn ensure_font() -> Result<()> {
    FONT_INIT.call_once(|| {
        let ok = plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok();
        FONT_OK.store(ok, Ordering::SeqCst);
    });
    if FONT_OK.load(Ordering::SeqCst) {
        Ok(())
    } else {
        bail!("the embedded font assets/DejaVuSans.ttf could not be loaded")
    }
}

/// Checks that `path` names a PNG file in an existing folder.
fn check_target(path: &Path) -> Result<()> {
    let is_png = path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if path.is_dir() {
        bail!("is a directory, not a file");
    }
    if !is_png {
        bail!("file name must end in .png");
    }
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if !parent.exists() {
        bail!("folder {} does not exist", parent.display());
    }
    if !parent.is_dir() {
        bail!("{} is not a folder", parent.display());
    }
    Ok(())
}

/// Renders into an in-memory RGB buffer of `size` with `draw`, then writes the PNG to `path`.
/// Panics inside plotters are caught and turned into errors.
fn render(path: &Path, size: (u32, u32), draw: impl FnOnce(&Area<'_>) -> Result<()>) -> Result<()> {
    ensure_font()?;
    check_target(path)?;
    let (w, h) = size;
    let len = (w as usize)
        .checked_mul(h as usize)
        .and_then(|n| n.checked_mul(3))
        .ok_or_else(|| anyhow!("image size {w}x{h} is too large"))?;
    let outcome = catch_unwind(AssertUnwindSafe(|| -> Result<()> {
        let mut buf = vec![255u8; len];
        {
            let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
            root.fill(&WHITE)?;
            draw(&root)?;
            root.present()?;
        }
        // encode in memory, then write through write_atomic: a full disk names its fix and never
        // leaves a truncated PNG under the real name
        let mut png = Vec::new();
        use image::ImageEncoder;
        image::codecs::png::PngEncoder::new(&mut png)
            .write_image(&buf, w, h, image::ColorType::Rgb8)
            .map_err(|e| anyhow!("cannot encode PNG: {e}"))?;
        super::write_atomic(path, &png)?;
        Ok(())
    }));
    match outcome {
        Ok(r) => r,
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            bail!("internal plotting error: {msg}")
        }
    }
}

/// Distinct colours: the ten "tab10" colours, then golden-angle hues.
fn class_colour(i: usize) -> RGBColor {
    const TAB10: [RGBColor; 10] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    if let Some(c) = TAB10.get(i) {
        *c
    } else {
        let hue = ((i - TAB10.len()) as f64 * 0.618_033_988_75 + 0.05).fract();
        let c = HSLColor(hue, 0.75, 0.45).to_rgba();
        RGBColor(c.0, c.1, c.2)
    }
}

/// Viridis-like colour map: an 11-entry table with linear interpolation, `t` clamped to [0, 1].
fn viridis(t: f64) -> RGBColor {
    const TABLE: [(f64, f64, f64); 11] = [
        (68.0, 1.0, 84.0),
        (72.0, 36.0, 117.0),
        (65.0, 68.0, 135.0),
        (53.0, 95.0, 141.0),
        (42.0, 120.0, 142.0),
        (33.0, 145.0, 140.0),
        (34.0, 168.0, 132.0),
        (66.0, 190.0, 113.0),
        (122.0, 209.0, 81.0),
        (189.0, 223.0, 38.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let s = t * (TABLE.len() - 1) as f64;
    let i = (s.floor() as usize).min(TABLE.len() - 2);
    let f = s - i as f64;
    let (a, b) = (TABLE[i], TABLE[i + 1]);
    let mix = |p: f64, q: f64| (p + (q - p) * f).round().clamp(0.0, 255.0) as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

// ------------------------------------------------------------------------------------------------
// Line charts
// ------------------------------------------------------------------------------------------------

/// Font sizes for a chart.
struct ChartFonts {
    title: u32,
    desc: u32,
    ticks: u32,
    legend: u32,
    y_area: u32,
}

impl ChartFonts {
    const LARGE: ChartFonts = ChartFonts { title: 26, desc: 20, ticks: 16, legend: 17, y_area: 85 };
    const PANEL: ChartFonts = ChartFonts { title: 24, desc: 19, ticks: 15, legend: 16, y_area: 85 };
}

/// Validated axis ranges of a chart.
struct PreparedChart {
    x: (f64, f64),
    y: (f64, f64),
}

fn prepare_chart(chart: &Chart) -> Result<PreparedChart> {
    let name = if chart.title.is_empty() { "chart".to_string() } else { format!("chart '{}'", chart.title) };
    if chart.series.is_empty() {
        bail!("{name} has no series");
    }
    for (i, s) in chart.series.iter().enumerate() {
        let sname = if s.label.is_empty() { format!("series {}", i + 1) } else { format!("series '{}'", s.label) };
        if s.points.is_empty() {
            bail!("{sname} of {name} is empty");
        }
        for &(x, y) in s.points.iter().filter(|p| p.0.is_finite() && p.1.is_finite()) {
            if chart.log_x && x <= 0.0 {
                bail!("{sname} of {name} has x = {} <= 0 on a log x axis", num(x));
            }
            if chart.log_y && y <= 0.0 {
                bail!("{sname} of {name} has y = {} <= 0 on a log y axis", num(y));
            }
        }
    }
    let finite =
        || chart.series.iter().flat_map(|s| s.points.iter().copied()).filter(|p| p.0.is_finite() && p.1.is_finite());
    if finite().next().is_none() {
        bail!("{name} has no finite data points");
    }
    let fixed = |r: Option<(f64, f64)>, log: bool, axis: &str| -> Result<Option<(f64, f64)>> {
        match r {
            Some(r) => Ok(Some(check_fixed_range(r, log, axis).map_err(|e| anyhow!("{name}: {e}"))?)),
            None => Ok(None),
        }
    };
    let fx = fixed(chart.x_range, chart.log_x, "x")?;
    let fy = fixed(chart.y_range, chart.log_y, "y")?;
    let within = |v: f64, r: Option<(f64, f64)>| r.is_none_or(|(lo, hi)| v >= lo && v <= hi);
    // Data bounds of one coordinate, preferring points visible along the other (fixed) axis.
    let bounds = |coord: fn(&(f64, f64)) -> f64, other: fn(&(f64, f64)) -> f64, r_other| {
        let fold = |it: &mut dyn Iterator<Item = (f64, f64)>| {
            it.fold((f64::INFINITY, f64::NEG_INFINITY), |b, p| (b.0.min(coord(&p)), b.1.max(coord(&p))))
        };
        let visible = fold(&mut finite().filter(|p| within(other(p), r_other)));
        if visible.0 <= visible.1 {
            visible
        } else {
            fold(&mut finite())
        }
    };
    let x = fx.unwrap_or_else(|| fit_range(bounds(|p| p.0, |p| p.1, fy), chart.log_x));
    let y = fy.unwrap_or_else(|| fit_range(bounds(|p| p.1, |p| p.0, fx), chart.log_y));
    check_plottable(x, chart.log_x, "x range").map_err(|e| anyhow!("{name}: {e}"))?;
    check_plottable(y, chart.log_y, "y range").map_err(|e| anyhow!("{name}: {e}"))?;
    Ok(PreparedChart { x, y })
}

/// Checks that an axis range can be drawn: finite, neither overflowing nor subnormal, and not
/// narrower than ~1e-12 of its magnitude (plotters' tick generation cannot cope with those).
/// Log axes are checked in log10 space and must stay within 1e-250..1e250.
fn check_plottable((lo, hi): (f64, f64), log: bool, what: &str) -> Result<()> {
    let ok = |a: f64, b: f64| {
        let (span, mag) = (b - a, a.abs().max(b.abs()));
        a.is_finite() && b.is_finite() && span.is_finite() && span > 1e-250 && span > 1e-12 * mag && mag < 1e250
    };
    let fine = if log { lo >= 1e-250 && hi <= 1e250 && ok(lo.log10(), hi.log10()) } else { ok(lo, hi) };
    if !fine {
        bail!("{what} [{}, {}] cannot be plotted (not finite, too wide or too narrow)", num(lo), num(hi));
    }
    Ok(())
}

/// Validates a user-given axis range.
fn check_fixed_range((lo, hi): (f64, f64), log: bool, axis: &str) -> Result<(f64, f64)> {
    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
        bail!("{axis}_range ({}, {}) must be finite with min < max", num(lo), num(hi));
    }
    if log && lo <= 0.0 {
        bail!("{axis}_range ({}, {}) must be positive on a log {axis} axis", num(lo), num(hi));
    }
    Ok((lo, hi))
}

/// Data range with a 5% margin on each side (in log space for log axes).
fn fit_range((lo, hi): (f64, f64), log: bool) -> (f64, f64) {
    if log {
        let (a, b) = (lo.log10(), hi.log10());
        let (a, b) = if b - a > 1e-12 { (a, b) } else { (a - 0.5, b + 0.5) };
        let m = 0.05 * (b - a);
        (10f64.powf(a - m), 10f64.powf(b + m))
    } else {
        let (a, b) = widen_if_flat(lo, hi);
        let m = 0.05 * (b - a);
        (a - m, b + m)
    }
}

/// Makes a zero-width range usable: `[v - d, v + d]` with d = 5% of |v| (or 1 for v = 0).
fn widen_if_flat(lo: f64, hi: f64) -> (f64, f64) {
    let scale = lo.abs().max(hi.abs());
    if hi - lo > scale * 1e-12 && hi > lo {
        (lo, hi)
    } else {
        let d = if scale > 0.0 { 0.05 * scale } else { 1.0 };
        (lo - d, hi + d)
    }
}

fn draw_chart(area: &Area<'_>, chart: &Chart, prep: &PreparedChart, fonts: &ChartFonts) -> Result<()> {
    let (x, y) = (prep.x.0..prep.x.1, prep.y.0..prep.y.1);
    // Log axes get their own tick positions: plotters only labels whole decades.
    let log = |r: std::ops::Range<f64>| {
        let (bold, light) = log_ticks(r.start, r.end);
        r.log_scale().with_key_points(bold).with_light_points(light)
    };
    match (chart.log_x, chart.log_y) {
        (false, false) => draw_chart_in(area, chart, prep, fonts, x, y),
        (true, false) => draw_chart_in(area, chart, prep, fonts, log(x), y),
        (false, true) => draw_chart_in(area, chart, prep, fonts, x, log(y)),
        (true, true) => draw_chart_in(area, chart, prep, fonts, log(x), log(y)),
    }
}

fn draw_chart_in<X, Y>(
    area: &Area<'_>,
    chart: &Chart,
    prep: &PreparedChart,
    fonts: &ChartFonts,
    x_spec: X,
    y_spec: Y,
) -> Result<()>
where
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let mut builder = ChartBuilder::on(area);
    builder.margin(MARGIN).margin_right(MARGIN_RIGHT).x_label_area_size(X_LABEL_AREA).y_label_area_size(fonts.y_area);
    if !chart.title.is_empty() {
        builder.caption(&chart.title, (FONT, fonts.title));
    }
    let mut cc = builder.build_cartesian_2d(x_spec, y_spec)?;

    let xfmt: Box<dyn Fn(&f64) -> String> =
        if chart.log_x { Box::new(log_formatter) } else { Box::new(linear_formatter(prep.x.0, prep.x.1)) };
    let yfmt: Box<dyn Fn(&f64) -> String> =
        if chart.log_y { Box::new(log_formatter) } else { Box::new(linear_formatter(prep.y.0, prep.y.1)) };
    cc.configure_mesh()
        .x_desc(&chart.x_label)
        .y_desc(&chart.y_label)
        .label_style((FONT, fonts.ticks))
        .axis_desc_style((FONT, fonts.desc))
        .bold_line_style(GRID)
        .light_line_style(GRID_MINOR)
        .axis_style(BLACK)
        .x_labels(8)
        .y_labels(8)
        .x_label_formatter(&*xfmt)
        .y_label_formatter(&*yfmt)
        .draw()?;

    let mut any_label = false;
    for (i, s) in chart.series.iter().enumerate() {
        let colour = class_colour(i);
        let line = colour.stroke_width(2);
        let dot = colour.filled();
        let runs = clip_runs(&s.points, prep, chart.log_x, chart.log_y);
        match s.style {
            Style::Line | Style::LinePoints => {
                for r in &runs {
                    cc.draw_series(LineSeries::new(r.iter().copied(), line))?;
                }
            }
            Style::Dashed => {
                for r in &runs {
                    cc.draw_series(DashedLineSeries::new(r.iter().copied(), 10, 6, line))?;
                }
            }
            Style::Points => {}
        }
        if matches!(s.style, Style::Points | Style::LinePoints) {
            let inside = |p: &&(f64, f64)| {
                let tol_x = 1e-9 * (prep.x.1 - prep.x.0);
                let tol_y = 1e-9 * (prep.y.1 - prep.y.0);
                p.0 >= prep.x.0 - tol_x && p.0 <= prep.x.1 + tol_x && p.1 >= prep.y.0 - tol_y && p.1 <= prep.y.1 + tol_y
            };
            cc.draw_series(s.points.iter().filter(inside).map(|&p| Circle::new(p, 4, dot)))?;
        }
        if s.label.is_empty() {
            continue;
        }
        any_label = true;
        let anno = cc.draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?;
        anno.label(s.label.as_str());
        match s.style {
            Style::Line => {
                anno.legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], line));
            }
            Style::Points => {
                anno.legend(move |(x, y)| Circle::new((x + 12, y), 4, dot));
            }
            Style::LinePoints => {
                anno.legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + PathElement::new(vec![(0, 0), (24, 0)], line)
                        + Circle::new((12, 0), 4, dot)
                });
            }
            Style::Dashed => {
                anno.legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + PathElement::new(vec![(0, 0), (8, 0)], line)
                        + PathElement::new(vec![(14, 0), (24, 0)], line)
                });
            }
        }
    }
    if any_label {
        cc.configure_series_labels()
            .position(match chart.legend {
                Legend::UpperRight => SeriesLabelPosition::UpperRight,
                Legend::UpperLeft => SeriesLabelPosition::UpperLeft,
                Legend::LowerRight => SeriesLabelPosition::LowerRight,
                Legend::LowerLeft => SeriesLabelPosition::LowerLeft,
            })
            .background_style(WHITE)
            .border_style(RGBColor(150, 150, 150))
            .label_font((FONT, fonts.legend))
            .legend_area_size(30)
            .margin(12)
            .draw()?;
    }
    Ok(())
}

/// Splits a polyline into runs of finite points and clips it to the chart's axis ranges
/// (segment clipping in axis space, i.e. log10 space for log axes), so that nothing is drawn
/// outside the plot and lines break at NaN/inf.
fn clip_runs(points: &[(f64, f64)], prep: &PreparedChart, log_x: bool, log_y: bool) -> Vec<Vec<(f64, f64)>> {
    let fwd = |v: f64, log: bool| if log { v.log10() } else { v };
    let back = |v: f64, log: bool| if log { 10f64.powf(v) } else { v };
    let (x0, x1) = (fwd(prep.x.0, log_x), fwd(prep.x.1, log_x));
    let (y0, y1) = (fwd(prep.y.0, log_y), fwd(prep.y.1, log_y));
    let to_axis = |p: (f64, f64)| (fwd(p.0, log_x), fwd(p.1, log_y));
    let to_data = |p: (f64, f64)| (back(p.0, log_x), back(p.1, log_y));
    let inside = |p: (f64, f64)| p.0 >= x0 && p.0 <= x1 && p.1 >= y0 && p.1 <= y1;

    let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    let mut flush = |current: &mut Vec<(f64, f64)>| {
        if !current.is_empty() {
            runs.push(std::mem::take(current));
        }
    };
    let mut prev: Option<(f64, f64)> = None;
    for &p in points {
        if !(p.0.is_finite() && p.1.is_finite()) {
            flush(&mut current);
            prev = None;
            continue;
        }
        let q = to_axis(p);
        match prev {
            None => {
                if inside(q) {
                    current.push(p);
                }
            }
            Some(a) => match clip_segment(a, q, (x0, x1, y0, y1)) {
                Some(c) => {
                    if c.cut_start || current.is_empty() {
                        flush(&mut current);
                        current.push(to_data(c.start));
                    }
                    current.push(if c.cut_end { to_data(c.end) } else { p });
                    if c.cut_end {
                        flush(&mut current);
                    }
                }
                None => flush(&mut current),
            },
        }
        prev = Some(q);
    }
    flush(&mut current);
    runs
}

/// A segment clipped by [`clip_segment`].
struct Clipped {
    start: (f64, f64),
    end: (f64, f64),
    cut_start: bool,
    cut_end: bool,
}

/// Liang-Barsky clipping of segment a-b to the box (x0, x1, y0, y1); None if fully outside.
fn clip_segment(a: (f64, f64), b: (f64, f64), (x0, x1, y0, y1): (f64, f64, f64, f64)) -> Option<Clipped> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [(-dx, a.0 - x0), (dx, x1 - a.0), (-dy, a.1 - y0), (dy, y1 - a.1)] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    let at = |t: f64| (a.0 + t * dx, a.1 + t * dy);
    Some(Clipped { start: at(t0), end: at(t1), cut_start: t0 > 0.0, cut_end: t1 < 1.0 })
}

// ------------------------------------------------------------------------------------------------
// Maps (field_map, scatter_classes)
// ------------------------------------------------------------------------------------------------

/// Validated `[x0, x1, y0, y1]`.
struct Extent {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
}

impl Extent {
    fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.x0 && x <= self.x1 && y >= self.y0 && y <= self.y1
    }
}

fn check_extent(e: [f64; 4]) -> Result<Extent> {
    let [x0, x1, y0, y1] = e;
    if !e.iter().all(|v| v.is_finite()) || x1 <= x0 || y1 <= y0 {
        bail!("extent [{}, {}, {}, {}] must be finite with x0 < x1 and y0 < y1", num(x0), num(x1), num(y0), num(y1));
    }
    check_plottable((x0, x1), false, "extent x range")?;
    check_plottable((y0, y1), false, "extent y range")?;
    Ok(Extent { x0, x1, y0, y1 })
}

/// Plot-area size (pixels) with the extent's aspect ratio, fitting in `max_w` x `max_h`.
fn fit_aspect(e: &Extent, max_w: f64, max_h: f64) -> (u32, u32) {
    let aspect = (e.x1 - e.x0) / (e.y1 - e.y0);
    let (w, h) = if aspect >= max_w / max_h { (max_w, max_w / aspect) } else { (max_h * aspect, max_h) };
    (w.round().max(100.0) as u32, h.round().max(100.0) as u32)
}

/// Marker radius (1..4 px) so that neighbouring particles roughly touch: half the median
/// nearest-neighbour distance in pixels (sampled on up to ~2000 particles, via a cell grid).
fn marker_radius(points: &[(f64, f64, u32)], e: &Extent, pw: u32, ph: u32) -> i32 {
    const CELL: f64 = 8.0; // pixels; distances >= CELL are all treated as "far"
    if points.len() < 2 {
        return 4;
    }
    let px: Vec<(f64, f64)> = points
        .iter()
        .map(|&(x, y, _)| ((x - e.x0) / (e.x1 - e.x0) * pw as f64, (y - e.y0) / (e.y1 - e.y0) * ph as f64))
        .collect();
    let (nx, ny) = ((pw as f64 / CELL) as usize + 1, (ph as f64 / CELL) as usize + 1);
    let cell_of = |p: (f64, f64)| (((p.0 / CELL) as usize).min(nx - 1), ((p.1 / CELL) as usize).min(ny - 1));
    let mut cells: Vec<Vec<usize>> = vec![Vec::new(); nx * ny];
    for (i, &p) in px.iter().enumerate() {
        let (cx, cy) = cell_of(p);
        cells[cy * nx + cx].push(i);
    }
    let stride = (px.len() / 2000).max(1);
    let mut nn: Vec<f64> = px
        .iter()
        .step_by(stride)
        .map(|&p| {
            let (cx, cy) = cell_of(p);
            let mut best = CELL;
            for jy in cy.saturating_sub(1)..=(cy + 1).min(ny - 1) {
                for jx in cx.saturating_sub(1)..=(cx + 1).min(nx - 1) {
                    for &j in &cells[jy * nx + jx] {
                        let d = (px[j].0 - p.0).hypot(px[j].1 - p.1);
                        if d > 1e-6 && d < best {
                            best = d;
                        }
                    }
                }
            }
            best
        })
        .collect();
    nn.sort_by(f64::total_cmp);
    (0.5 * nn[nn.len() / 2]).round().clamp(1.0, 4.0) as i32
}

/// Title (large) and subtitle (small), centred in `area`.
fn draw_title(area: &Area<'_>, title: &str, subtitle: &str) -> Result<()> {
    let (w, _) = area.dim_in_pixel();
    let centre = Pos::new(HPos::Center, VPos::Top);
    let big = TextStyle::from((FONT, 24).into_font()).color(&BLACK).pos(centre);
    let small = TextStyle::from((FONT, 16).into_font()).color(&RGBColor(60, 60, 60)).pos(centre);
    area.draw_text(title, &big, (w as i32 / 2, 10))?;
    area.draw_text(subtitle, &small, (w as i32 / 2, 44))?;
    Ok(())
}

/// Chart with the map layout (fixed margins, equal-aspect plotting area), light grey grid,
/// tick labels and axis labels "x" / "y".
fn map_chart<'a, 'b>(
    area: &'a Area<'b>,
    e: &Extent,
) -> Result<ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>> {
    let mut cc = ChartBuilder::on(area)
        .margin_left(MAP_ML)
        .margin_right(MAP_MR)
        .margin_top(MAP_MT)
        .margin_bottom(MAP_MB)
        .x_label_area_size(MAP_XL)
        .y_label_area_size(MAP_YL)
        .build_cartesian_2d(e.x0..e.x1, e.y0..e.y1)?;
    let xfmt = linear_formatter(e.x0, e.x1);
    let yfmt = linear_formatter(e.y0, e.y1);
    cc.configure_mesh()
        .set_all_tick_mark_size(5)
        .axis_style(BLACK)
        .x_desc("x")
        .y_desc("y")
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 18))
        .bold_line_style(GRID)
        .light_line_style(GRID_MINOR)
        .x_labels(8)
        .y_labels(8)
        .x_label_formatter(&xfmt)
        .y_label_formatter(&yfmt)
        .draw()?;
    Ok(cc)
}

/// Arrows ready for drawing: centre (x, y) and displacement (dx, dy) in data units.
fn prepare_arrows(arrows: &[(f64, f64, f64, f64)], e: &Extent) -> Vec<(f64, f64, f64, f64)> {
    let valid: Vec<_> =
        arrows.iter().copied().filter(|&(x, y, u, v)| u.hypot(v).is_finite() && e.contains(x, y)).collect();
    let umax = valid.iter().map(|a| a.2.hypot(a.3)).fold(0.0f64, f64::max);
    if valid.is_empty() || umax <= 0.0 || !umax.is_finite() {
        return Vec::new();
    }
    let scale = 0.8 * lattice_spacing(&valid, e) / umax;
    valid.into_iter().map(|(x, y, u, v)| (x, y, u * scale, v * scale)).collect()
}

/// Spacing of the arrow lattice: the smallest coordinate step if the positions form a regular
/// (possibly incomplete) lattice, else sqrt(area / n).
fn lattice_spacing(arrows: &[(f64, f64, f64, f64)], e: &Extent) -> f64 {
    let (wx, wy) = (e.x1 - e.x0, e.y1 - e.y0);
    let n = arrows.len() as f64;
    let fallback = (wx * wy / n).sqrt().min(0.25 * wx.max(wy));
    let uniq = |mut v: Vec<f64>, tol: f64| {
        v.sort_by(f64::total_cmp);
        v.dedup_by(|a, b| (*a - *b).abs() <= tol);
        v
    };
    let ux = uniq(arrows.iter().map(|a| a.0).collect(), 1e-9 * wx);
    let uy = uniq(arrows.iter().map(|a| a.1).collect(), 1e-9 * wy);
    if (ux.len() * uy.len()) as f64 > 2.0 * n {
        return fallback;
    }
    let min_step = |u: &[f64]| u.windows(2).map(|w| w[1] - w[0]).fold(f64::INFINITY, f64::min);
    let step = min_step(&ux).min(min_step(&uy));
    if step.is_finite() && step > 0.0 {
        step
    } else {
        fallback
    }
}

/// Draws arrows (white with a dark outline, centred on their position) on the pixel-space
/// plotting area `plot` covering extent `e`.
fn draw_arrows(plot: &Area<'_>, e: &Extent, arrows: &[(f64, f64, f64, f64)]) -> Result<()> {
    let (w, h) = plot.dim_in_pixel();
    let sx = w as f64 / (e.x1 - e.x0);
    let sy = h as f64 / (e.y1 - e.y0);
    let mut shapes = Vec::with_capacity(arrows.len());
    for &(x, y, dx, dy) in arrows {
        let (cx, cy) = ((x - e.x0) * sx, (e.y1 - y) * sy);
        let (ddx, ddy) = (dx * sx, -dy * sy);
        let len = ddx.hypot(ddy);
        if len < 1.0 {
            continue;
        }
        let tail = (cx - 0.5 * ddx, cy - 0.5 * ddy);
        let tip = (cx + 0.5 * ddx, cy + 0.5 * ddy);
        let head = (0.35 * len).clamp(2.0, 7.0);
        let (ux, uy) = (ddx / len, ddy / len);
        let (c, s) = (25f64.to_radians().cos(), 25f64.to_radians().sin());
        // Back-pointing unit vector rotated by +-25 degrees.
        let wing = |sgn: f64| {
            let (bx, by) = (-ux, -uy);
            (tip.0 + head * (bx * c - sgn * by * s), tip.1 + head * (sgn * bx * s + by * c))
        };
        let p = |q: (f64, f64)| (q.0.round() as i32, q.1.round() as i32);
        shapes.push([p(tail), p(tip), p(wing(1.0)), p(wing(-1.0))]);
    }
    let halo = RGBColor(20, 20, 20).mix(0.7).stroke_width(3);
    for style in [halo, WHITE.stroke_width(1)] {
        for [tail, tip, w1, w2] in &shapes {
            plot.draw(&PathElement::new(vec![*tail, *tip], style))?;
            plot.draw(&PathElement::new(vec![*w1, *tip, *w2], style))?;
        }
    }
    Ok(())
}

// ------------------------------------------------------------------------------------------------
// Tick-label formatting
// ------------------------------------------------------------------------------------------------

/// Compact number for error messages: plain for moderate magnitudes, else scientific.
fn num(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-4..1e9).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// Removes trailing zeros (and a trailing '.') from a decimal number string.
fn trim_zeros(s: &str) -> String {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s.to_string()
    }
}

/// Scientific notation with `sig` significant digits, trimmed: 1.5e-4, 2e6.
fn fmt_sci(v: f64, sig: usize) -> String {
    let s = format!("{:.*e}", sig.saturating_sub(1), v);
    match s.split_once('e') {
        Some((m, e)) => format!("{}e{e}", trim_zeros(m)),
        None => s,
    }
}

/// A single value with ~4 significant digits (used for log-axis ticks).
fn fmt_value(v: f64) -> String {
    fmt_value_like(v, v.abs())
}

/// `v` with ~4 significant digits relative to magnitude `mag`, so that values shown together
/// (e.g. min and max) share one notation: plain for 1e-3 <= mag < 1e5, else scientific.
fn fmt_value_like(v: f64, mag: f64) -> String {
    if v == 0.0 {
        return "0".to_string();
    }
    if !v.is_finite() || !mag.is_finite() || mag <= 0.0 {
        return format!("{v}");
    }
    if (1e-3..1e5).contains(&mag) {
        let dec = (3 - mag.log10().floor() as i32).max(0) as usize;
        trim_zeros(&format!("{v:.dec$}"))
    } else {
        let sig = (4 + (v.abs() / mag).log10().floor() as i32).clamp(1, 4) as usize;
        fmt_sci(v, sig)
    }
}

/// Labelled (bold) and grid-only (light) tick positions for a log axis over [lo, hi], lo > 0:
/// decades (thinned to at most ~8) for wide ranges, 1-2-5 or 1..9 per decade for narrower
/// ranges, and "nice" linear steps when the range spans less than half a decade.
fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let (a, b) = (lo.log10(), hi.log10());
    let decades = b - a;
    let inside = |v: &f64| *v >= lo * (1.0 - 1e-9) && *v <= hi * (1.0 + 1e-9);
    let per_decade = |mantissas: &[f64], stride: i32| -> Vec<f64> {
        (a.floor() as i32..=b.ceil() as i32)
            .filter(|k| k.rem_euclid(stride) == 0)
            .flat_map(|k| mantissas.iter().map(move |m| m * 10f64.powi(k)))
            .filter(inside)
            .collect()
    };
    let all = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];
    // Smallest 1/2/5 x 10^n decade stride giving at most `n` ticks.
    let stride = |n: f64| {
        let raw = (decades / n).max(1.0);
        let p = 10f64.powf(raw.log10().floor());
        [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * p).find(|s| *s >= raw).unwrap_or(10.0 * p) as i32
    };
    let light = if decades <= 12.0 { per_decade(&all, 1) } else { per_decade(&[1.0], stride(60.0)) };
    let bold = if decades > 8.0 {
        per_decade(&[1.0], stride(8.0))
    } else if decades >= 2.5 {
        per_decade(&[1.0], 1)
    } else if decades >= 1.5 {
        per_decade(&[1.0, 2.0, 5.0], 1)
    } else if decades >= 1.0 {
        per_decade(&[1.0, 2.0, 3.0, 5.0], 1)
    } else if decades >= 0.5 {
        per_decade(&all, 1)
    } else {
        // Narrow range: linear steps of 1, 2 or 5 x 10^k giving 3..8 ticks.
        let raw = (hi - lo) / 5.0;
        let p = 10f64.powf(raw.log10().floor());
        let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * p).find(|s| (hi - lo) / s <= 8.0).unwrap_or(10.0 * p);
        let first = (lo / step).ceil() as i64;
        let last = (hi / step).floor() as i64;
        (first..=last).map(|i| i as f64 * step).collect()
    };
    (bold, light)
}

/// Tick labels for a log axis.
fn log_formatter(v: &f64) -> String {
    fmt_value(*v)
}

/// Tick labels for a linear axis over [lo, hi]: enough decimals for ~10 ticks, scientific
/// notation for very large or very small magnitudes.
fn linear_formatter(lo: f64, hi: f64) -> impl Fn(&f64) -> String {
    let span = (hi - lo).abs().max(f64::MIN_POSITIVE);
    let step = span / 10.0;
    let mag = lo.abs().max(hi.abs());
    let sci = !(1e-3..1e5).contains(&mag);
    let dec = ((-step.log10()).ceil() as i32 + 1).clamp(0, 12) as usize;
    let sig = ((mag / step).log10().ceil() as i32 + 2).clamp(2, 8) as usize;
    move |v: &f64| {
        let v = if v.abs() < span * 1e-9 { 0.0 } else { *v };
        if v == 0.0 {
            "0".to_string()
        } else if sci {
            fmt_sci(v, sig)
        } else {
            trim_zeros(&format!("{v:.dec$}"))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_legend_goes_to_the_corner_with_the_fewest_points() {
        let series = |points: Vec<(f64, f64)>| Series { label: "a series".into(), points, style: Style::Points };
        // a diagonal from lower left to upper right leaves the other two corners free
        let mut c =
            Chart { series: vec![series((0..20).map(|i| (i as f64, i as f64)).collect())], ..Default::default() };
        assert_eq!(quiet_corner(&c).unwrap(), Legend::UpperLeft);
        // points in three corners: the lower right is free
        c.series = vec![series(vec![(0.0, 0.0), (0.0, 10.0), (10.0, 10.0)])];
        assert_eq!(quiet_corner(&c).unwrap(), Legend::LowerRight);
        // on log axes the fractions are taken in log space: 1, 10, 100 are evenly spread, so the
        // falling diagonal leaves the upper right free (on linear axes 10 would sit low)
        c.log_x = true;
        c.log_y = true;
        c.series = vec![series(vec![(1.0, 100.0), (10.0, 10.0), (100.0, 1.0), (1.0, 1.0)])];
        assert_eq!(quiet_corner(&c).unwrap(), Legend::UpperRight);
        // an empty chart is an error, not a corner
        c.series.clear();
        assert!(quiet_corner(&c).is_err());
    }
}
