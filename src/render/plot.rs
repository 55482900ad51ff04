//! Line charts (PNG and SVG) and PNG images, with no system fonts or libraries.
//!
//! plotters draws with the DejaVu Sans font embedded by the `dejavu` crate (registered once as
//! "sans-serif"), into an RGB buffer that `image` encodes as PNG, or into an SVG string. Files are written
//! atomically (see [`crate::base::io`]). Charts are 1200×800 px: legible when printed at a column's width.
//!
//! What a chart says and where:
//! * the title has two lines: what the chart shows, and whose run it is ([`Chart::run`]: the scene, its
//!   cement, w/c and seed, see [`crate::scene::LoadedScene::caption`]; for collected charts the case's
//!   values and the replicate count);
//! * nothing is drawn over the data but the data: the legend is a block of rows **below the x axis**
//!   (as many columns as its longest label leaves room for, [`layout`]), the note of a cut range
//!   (below) is its last row, and the labels of vertical marks sit **above the plot area**, each at its
//!   dotted line, stacked in as many rows as it takes for no two to overlap;
//! * one line style means one thing: solid coloured lines are series, dashed coloured lines are series
//!   the chart's caller marks as distinct (the legend says how), a thin solid grey line is the
//!   reference value ([`Chart::reference_y`], with its own legend entry), dotted grey verticals are the
//!   labelled marks, grey shading is the reference band, light colour shading a series' spread;
//! * tick labels have the decimals their step needs and never read "-0" ([`tick_label`]); a log axis
//!   ([`Chart::x_log10_unit`]) has its ticks at whole decades (or 1, 2, 5 × 10^k over less than two),
//!   labelled as the quantity ("10 h"), with minor grid lines at 2…9 × 10^k ([`log_ticks`]).
//!
//! A chart with a fixed y range never hides what it cuts: points beyond it are drawn as triangles on the
//! edge, and a note names the largest (or smallest) value cut.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::coord::types::RangedCoordf64;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::FontStyle;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::base::error::{Error, Result};
use crate::base::io::{write_atomic, write_string_atomic};

/// Chart size in pixels.
pub const CHART_SIZE: (u32, u32) = (1200, 800);

/// Series of at most this many points get a marker at each point (sparse data stays readable).
pub const MARKERS_UP_TO: usize = 12;

/// One curve: points (x, y) and optionally a spread band (x, low, high) drawn shaded behind it.
#[derive(Debug, Clone, Default)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub band: Vec<(f64, f64, f64)>,
    /// Drawn dashed: a series of another kind than the solid ones (its label says which), or one drawn
    /// over a solid one it would hide under.
    pub dashed: bool,
    /// Its place in the palette (None: its place in the chart), so that a curve keeps its colour across
    /// the charts of a study when one of them lacks some of the curves.
    pub colour: Option<usize>,
}

/// A line chart.
#[derive(Debug, Clone, Default)]
pub struct Chart {
    /// What the chart shows (the title's first line).
    pub title: String,
    /// Whose run it is (the title's second line): [`crate::scene::LoadedScene::caption`] or, for
    /// collected charts, the study, the case's values and the replicates.
    pub run: String,
    /// Axis labels, with units, e.g. "distance to the interface (µm)".
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// A horizontal reference line (value, legend label), e.g. the bulk value: thin, solid, grey.
    pub reference_y: Option<(f64, String)>,
    /// A shaded horizontal band (low, high), e.g. the tolerance around a reference, with its legend label.
    pub reference_band: Option<(f64, f64, String)>,
    /// Fixed y range; None fits the data.
    pub y_range: Option<(f64, f64)>,
    /// The x values are log10 of a quantity in this unit ("h"): the ticks are whole decades, labelled as
    /// the quantity ("0.1 h", "10 h", "10⁴ h"). None: a linear axis.
    pub x_log10_unit: Option<String>,
    /// Labelled vertical marks: a dotted grey line at each x, its label above the plot area.
    pub x_marks: Vec<(f64, String)>,
}

/// Registers the embedded DejaVu Sans as "sans-serif" (once); every drawing with text calls it first.
pub fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
            .unwrap_or_else(|_| panic!("the embedded DejaVu Sans font is valid"));
    });
}

/// Writes the chart as PNG to `png` and, when given, as SVG to `svg`.
pub fn line_chart(chart: &Chart, png: &Path, svg: Option<&Path>) -> Result<()> {
    register_font();
    let (w, h) = CHART_SIZE;
    let mut buffer = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
        draw(chart, root).map_err(|e| plot_error(png, e))?;
    }
    write_png_rgb(png, w, h, &buffer)?;
    if let Some(svg) = svg {
        let mut text = String::new();
        {
            let root = SVGBackend::with_string(&mut text, (w, h)).into_drawing_area();
            draw(chart, root).map_err(|e| plot_error(svg, e))?;
        }
        write_string_atomic(svg, &text)?;
    }
    Ok(())
}

fn plot_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Run {
        stage: "plot",
        message: format!("{}: {e}", path.display()),
    }
}

/// Encodes an RGB buffer (row-major, 3 bytes a pixel) as a PNG file.
pub fn write_png_rgb(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    write_atomic(path, |w| {
        image::write_buffer_with_format(
            w,
            rgb,
            width,
            height,
            image::ExtendedColorType::Rgb8,
            image::ImageFormat::Png,
        )
        .map_err(std::io::Error::other)
    })
}

/// Distinguishable colours (Okabe–Ito, safe for colour-blind readers), cycled.
pub fn palette(i: usize) -> RGBColor {
    const COLOURS: [RGBColor; 7] = [
        RGBColor(0, 114, 178),
        RGBColor(213, 94, 0),
        RGBColor(0, 158, 115),
        RGBColor(204, 121, 167),
        RGBColor(230, 159, 0),
        RGBColor(86, 180, 233),
        RGBColor(0, 0, 0),
    ];
    COLOURS[i % COLOURS.len()]
}

/// Width in pixels of `text` in DejaVu Sans at `size` px.
pub fn text_width(text: &str, size: u32) -> i32 {
    register_font();
    ("sans-serif", size)
        .into_font()
        .box_size(text)
        .map_or(0.6 * size as f64 * text.chars().count() as f64, |b| {
            b.0 as f64
        }) as i32
}

// The frame of a chart, in pixels.
const MARGIN: i32 = 24;
const Y_LABEL_AREA: i32 = 110;
const X_LABEL_AREA: i32 = 70;
const TITLE_MAX: u32 = 34;
const RUN_MAX: u32 = 24;
const LEGEND_FONT: u32 = 22;
const LEGEND_ROW: i32 = 32;
/// The sample of a legend entry (line, band) and the gap to its text.
const SAMPLE: i32 = 40;
const SAMPLE_GAP: i32 = 10;
const MARK_FONT: u32 = 20;
const MARK_ROW: i32 = 26;
/// Tick labels: at most this many on each axis.
const TICKS: usize = 10;
const GREY: RGBColor = RGBColor(110, 110, 110);

/// Where everything of a chart goes (pixels, from the top left of the canvas).
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// Font sizes of the title's two lines (shrunk until each fits the width).
    pub title_size: u32,
    pub run_size: u32,
    /// The y of the run line's top.
    pub run_top: i32,
    /// The plotting area: x from `plot_left` to `plot_right`, y from `plot_top` to `plot_bottom`.
    pub plot_left: i32,
    pub plot_right: i32,
    pub plot_top: i32,
    pub plot_bottom: i32,
    /// Top left of each legend entry's cell, in the order of the entries; each cell is `cell_width` wide
    /// and [`LEGEND_ROW`] high.
    pub cells: Vec<(i32, i32)>,
    pub cell_width: i32,
    /// Top left of the note of a cut range (the legend block's last row).
    pub note: Option<(i32, i32)>,
    /// Each mark's label: its left x, its right x and its row above the plot area (0: the lowest).
    pub marks: Vec<(i32, i32, usize)>,
}

impl Layout {
    /// The top of the label row `row` above the plot area.
    pub fn mark_row_top(&self, row: usize) -> i32 {
        self.plot_top - 4 - MARK_ROW * (row as i32 + 1)
    }
}

/// Lays out a chart of the canvas `size`: the title, the labels of the marks at pixel x `mark_px` (each
/// `mark_widths` wide), the plotting area and the legend block of entries `legend_widths` wide (text
/// only) with, when `note_width` is given, the note of a cut range. Nothing overlaps: the legend block is
/// below the x axis's label area, the mark labels above the plot area, each row holding labels at least
/// 12 px apart.
pub fn layout(
    size: (u32, u32),
    title_width: impl Fn(u32) -> i32,
    run_width: impl Fn(u32) -> i32,
    legend_widths: &[i32],
    note_width: Option<i32>,
    marks: &[(i32, i32)],
) -> Layout {
    let (w, h) = (size.0 as i32, size.1 as i32);
    let room = w - 2 * MARGIN;
    let fit = |width: &dyn Fn(u32) -> i32, max: u32| {
        (14..=max).rev().find(|&s| width(s) <= room).unwrap_or(14)
    };
    let title_size = fit(&title_width, TITLE_MAX);
    let run_size = fit(&run_width, RUN_MAX);
    let run_top = MARGIN / 2 + (title_size as f64 * 1.3) as i32;
    let title_bottom = run_top + (run_size as f64 * 1.4) as i32 + 6;
    let (plot_left, plot_right) = (MARGIN + Y_LABEL_AREA, w - MARGIN);
    // Mark labels: on the inner side of their line, in the first row where they overlap no other.
    let mut placed: Vec<(i32, i32, usize)> = Vec::new();
    for &(px, width) in marks {
        let (a, b) = if px > (plot_left + plot_right) / 2 {
            (px - 6 - width, px - 6)
        } else {
            (px + 6, px + 6 + width)
        };
        let shift = (MARGIN - a).max(0) - (b - (w - MARGIN)).max(0);
        let (a, b) = (a + shift, b + shift);
        let row = (0..)
            .find(|&r| {
                placed
                    .iter()
                    .all(|&(pa, pb, pr)| pr != r || b + 12 <= pa || pb + 12 <= a)
            })
            .expect("an empty row exists");
        placed.push((a, b, row));
    }
    let mark_rows = placed.iter().map(|m| m.2 + 1).max().unwrap_or(0) as i32;
    let plot_top = title_bottom + MARK_ROW * mark_rows + if mark_rows > 0 { 8 } else { 0 };
    // The legend: equal columns, as many as the longest entry leaves room for.
    let longest = legend_widths.iter().copied().max().unwrap_or(0);
    let n = legend_widths.len() as i32;
    let columns = (room / (SAMPLE + SAMPLE_GAP + longest + 30)).clamp(1, n.max(1));
    let cell_width = room / columns;
    let rows = (n + columns - 1) / columns + i32::from(note_width.is_some());
    let block = if rows > 0 { rows * LEGEND_ROW + 8 } else { 0 };
    let legend_top = h - MARGIN / 2 - block;
    let cells = (0..n)
        .map(|k| {
            (
                MARGIN + (k % columns) * cell_width,
                legend_top + (k / columns) * LEGEND_ROW,
            )
        })
        .collect();
    let note = note_width.map(|_| (MARGIN, legend_top + (rows - 1) * LEGEND_ROW));
    Layout {
        title_size,
        run_size,
        run_top,
        plot_left,
        plot_right,
        plot_top,
        plot_bottom: legend_top - 8 - X_LABEL_AREA,
        cells,
        cell_width,
        note,
        marks: placed,
    }
}

/// A tick label with `decimals` decimals; zero (also -0, or a value that rounds to it) without a sign.
pub fn tick_label(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.parse::<f64>() == Ok(0.0) {
        format!("{:.decimals$}", 0.0)
    } else {
        s
    }
}

/// The ticks plotters puts on [lo, hi]: at most `max`, a step of 1, 2 or 5 × 10^k.
fn linear_ticks(lo: f64, hi: f64, max: usize) -> Vec<f64> {
    let r: RangedCoordf64 = (lo..hi).into();
    r.key_points(max)
}

/// The decimals the ticks plotters puts on [lo, hi] (at most `max` of them) need: those of their step.
fn tick_decimals(lo: f64, hi: f64, max: usize) -> usize {
    decimals(&linear_ticks(lo, hi, max))
}

/// The decimals ticks need: those of their step.
fn decimals(ticks: &[f64]) -> usize {
    let step = ticks
        .windows(2)
        .map(|t| t[1] - t[0])
        .filter(|s| *s > 0.0)
        .fold(f64::INFINITY, f64::min);
    if step.is_finite() {
        (-step.log10() - 1e-9).ceil().clamp(0.0, 12.0) as usize
    } else {
        2
    }
}

/// Ticks (major, minor) of a log axis over the log10 values [lo, hi]: the whole decades, with the minor
/// ticks at 2…9 × 10^k, when two or more decades fit; else 1, 2 and 5 × 10^k (1…9 × 10^k when fewer than
/// two of those fit), with the minor ticks at 1…9 × 10^k.
pub fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let inside = |v: &f64| (lo - 1e-9..=hi + 1e-9).contains(v);
    let at = |mantissas: &[f64]| -> Vec<f64> {
        (lo.floor() as i32..=hi.ceil() as i32)
            .flat_map(|k| mantissas.iter().map(move |m| m.log10() + f64::from(k)))
            .filter(inside)
            .collect()
    };
    let all = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];
    let decades = at(&[1.0]);
    if decades.len() >= 2 {
        return (decades, at(&all[1..]));
    }
    let major = at(&[1.0, 2.0, 5.0]);
    if major.len() >= 2 {
        (major, at(&all))
    } else {
        (at(&all), Vec::new())
    }
}

/// A tick of a log axis at the log10 value `v`: a whole decade as [`decade_label`], else the value to
/// two figures ("2 h", "0.5 h").
fn log_tick_label(v: f64, unit: &str) -> String {
    if (v - v.round()).abs() < 1e-9 {
        decade_label(v.round() as i32, unit)
    } else {
        format!("{} {unit}", short2(10f64.powf(v)))
            .trim_end()
            .to_string()
    }
}

/// 10^`e` of `unit` as a tick label: "0.01 h", "1 h", "1000 h", "10⁴ h".
pub fn decade_label(e: i32, unit: &str) -> String {
    const SUPERSCRIPT: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let number = match e {
        0..=3 => format!("{}", 10i64.pow(e as u32)),
        -3..=-1 => tick_label(10f64.powi(e), (-e) as usize),
        _ => {
            let digits: String = e
                .unsigned_abs()
                .to_string()
                .chars()
                .map(|c| SUPERSCRIPT[c.to_digit(10).expect("a digit") as usize])
                .collect();
            format!("10{}{digits}", if e < 0 { "⁻" } else { "" })
        }
    };
    format!("{number} {unit}").trim_end().to_string()
}

/// A linear axis with the ticks given: `major` labelled, `minor` light grid lines.
struct Ticked {
    range: RangedCoordf64,
    major: Vec<f64>,
    minor: Vec<f64>,
}

impl Ranged for Ticked {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.range.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.minor.clone()
        } else {
            self.major.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.range.range()
    }
}

/// What a legend entry shows before its label.
enum Key {
    Line {
        colour: RGBColor,
        dashed: bool,
        marker: bool,
        band: bool,
    },
    Band,
    Reference,
}

fn draw<DB: DrawingBackend>(
    chart: &Chart,
    root: DrawingArea<DB, Shift>,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let finite = |v: &f64| v.is_finite();
    let xs = chart
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.0))
        .chain(chart.x_marks.iter().map(|m| m.0))
        .filter(finite);
    let (x0, x1) = min_max(xs).unwrap_or((0.0, 1.0));
    // Room for the markers of sparse series at the ends of the x axis.
    let (x0, x1) = if chart
        .series
        .iter()
        .any(|s| !s.points.is_empty() && s.points.len() <= MARKERS_UP_TO)
    {
        let pad = 0.03 * (x1 - x0).max(1e-12);
        (x0 - pad, x1 + pad)
    } else {
        (x0, x1)
    };
    let x1 = x1.max(x0 + 1e-12);
    let (y0, y1) = chart.y_range.unwrap_or_else(|| {
        let ys = chart
            .series
            .iter()
            .flat_map(|s| {
                s.points
                    .iter()
                    .map(|p| p.1)
                    .chain(s.band.iter().flat_map(|b| [b.1, b.2]))
            })
            .chain(chart.reference_y.as_ref().map(|r| r.0))
            .filter(finite);
        let (lo, hi) = min_max(ys).unwrap_or((0.0, 1.0));
        let pad = 0.05 * (hi - lo).max(1e-12);
        (lo - pad, hi + pad)
    });
    let y1 = y1.max(y0 + 1e-12);

    // The legend's entries: the series, the reference band, the reference line.
    let mut entries: Vec<(Key, String)> = chart
        .series
        .iter()
        .enumerate()
        .filter(|(_, s)| !s.label.is_empty())
        .map(|(i, s)| {
            let key = Key::Line {
                colour: palette(s.colour.unwrap_or(i)),
                dashed: s.dashed,
                marker: !s.points.is_empty() && s.points.len() <= MARKERS_UP_TO,
                band: !s.band.is_empty(),
            };
            (key, s.label.clone())
        })
        .collect();
    if let Some((_, _, label)) = &chart.reference_band {
        entries.push((Key::Band, label.clone()));
    }
    if let Some((_, label)) = &chart.reference_y {
        entries.push((Key::Reference, label.clone()));
    }
    let note = clip_note(chart, y0, y1);
    let (w, _) = CHART_SIZE;
    let plot_width = (w as i32 - MARGIN - (MARGIN + Y_LABEL_AREA)) as f64;
    let mark_px = |x: f64| MARGIN + Y_LABEL_AREA + ((x - x0) / (x1 - x0) * plot_width) as i32;
    let marks: Vec<(i32, i32)> = chart
        .x_marks
        .iter()
        .map(|(x, label)| (mark_px(*x), text_width(label, MARK_FONT)))
        .collect();
    let l = layout(
        CHART_SIZE,
        |s| text_width(&chart.title, s),
        |s| text_width(&chart.run, s),
        &entries
            .iter()
            .map(|e| text_width(&e.1, LEGEND_FONT))
            .collect::<Vec<_>>(),
        note.as_ref().map(|n| text_width(n, LEGEND_FONT)),
        &marks,
    );

    // The title's two lines.
    let centre = w as i32 / 2;
    let top = Pos::new(HPos::Center, VPos::Top);
    root.draw(&Text::new(
        chart.title.clone(),
        (centre, MARGIN / 2),
        TextStyle::from(("sans-serif", l.title_size).into_font()).pos(top),
    ))?;
    root.draw(&Text::new(
        chart.run.clone(),
        (centre, l.run_top),
        TextStyle::from(("sans-serif", l.run_size).into_font())
            .color(&GREY)
            .pos(top),
    ))?;

    let (upper, _) = root.split_vertically(l.plot_bottom + X_LABEL_AREA);
    let (x_major, x_minor) = match &chart.x_log10_unit {
        Some(_) => log_ticks(x0, x1),
        None => (
            linear_ticks(x0, x1, TICKS),
            linear_ticks(x0, x1, 10 * TICKS),
        ),
    };
    let x_decimals = decimals(&x_major);
    let mut ctx = ChartBuilder::on(&upper)
        .margin_top(l.plot_top)
        .margin_left(MARGIN)
        .margin_right(MARGIN)
        .margin_bottom(0)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d(
            Ticked {
                range: (x0..x1).into(),
                major: x_major,
                minor: x_minor,
            },
            y0..y1,
        )?;
    let y_decimals = tick_decimals(y0, y1, TICKS);
    let y_format = |v: &f64| tick_label(*v, y_decimals);
    let x_format = |v: &f64| match &chart.x_log10_unit {
        Some(unit) => log_tick_label(*v, unit),
        None => tick_label(*v, x_decimals),
    };
    ctx.configure_mesh()
        .x_desc(&chart.x_label)
        .y_desc(&chart.y_label)
        .y_labels(TICKS)
        .x_label_formatter(&x_format)
        .y_label_formatter(&y_format)
        .label_style(("sans-serif", 24))
        .axis_desc_style(("sans-serif", 28))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;

    if let Some((lo, hi, _)) = &chart.reference_band {
        ctx.draw_series(std::iter::once(Rectangle::new(
            [(x0, *lo), (x1, *hi)],
            GREY.mix(0.15).filled(),
        )))?;
    }
    if let Some((r, _)) = &chart.reference_y {
        ctx.draw_series(LineSeries::new([(x0, *r), (x1, *r)], GREY.stroke_width(2)))?;
    }
    // The marks: a dotted line from the foot of the plot up to the label's row, and the label.
    for ((x, label), &(a, _, row)) in chart.x_marks.iter().zip(&l.marks) {
        let (px, bottom) = ctx.backend_coord(&(*x, y0));
        let label_top = l.mark_row_top(row);
        let mut y = bottom;
        while y > label_top + MARK_ROW / 2 {
            root.draw(&Circle::new((px, y), 1, GREY.filled()))?;
            y -= 7;
        }
        root.draw(&Text::new(
            label.clone(),
            (a, label_top + MARK_ROW / 2),
            TextStyle::from(("sans-serif", MARK_FONT).into_font())
                .color(&BLACK.mix(0.75))
                .pos(Pos::new(HPos::Left, VPos::Center)),
        ))?;
    }
    // Dashed curves go on top of the solid ones they would hide under.
    let order = (0..chart.series.len())
        .filter(|&i| !chart.series[i].dashed)
        .chain((0..chart.series.len()).filter(|&i| chart.series[i].dashed));
    for i in order {
        let s = &chart.series[i];
        let colour = palette(s.colour.unwrap_or(i));
        if !s.band.is_empty() {
            let upper = s.band.iter().map(|b| (b.0, b.2.clamp(y0, y1)));
            let lower = s.band.iter().rev().map(|b| (b.0, b.1.clamp(y0, y1)));
            let outline: Vec<(f64, f64)> = upper
                .chain(lower)
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .collect();
            ctx.draw_series(std::iter::once(Polygon::new(outline, colour.mix(0.2))))?;
        }
        let points: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect();
        if points.len() <= MARKERS_UP_TO {
            ctx.draw_series(
                points
                    .iter()
                    .filter(|p| (y0..=y1).contains(&p.1))
                    .map(|&p| Circle::new(p, 7, colour.filled())),
            )?;
        }
        // Points beyond a fixed range: a triangle on the edge they left through.
        let (mut above, mut below) = (Vec::new(), Vec::new());
        for &(x, y) in &points {
            if y > y1 {
                above.push((x, y1));
            } else if y < y0 {
                below.push((x, y0));
            }
        }
        ctx.draw_series(
            above
                .iter()
                .chain(&below)
                .map(|&p| TriangleMarker::new(p, 9, colour.filled())),
        )?;
        let clipped: Vec<(f64, f64)> = points.iter().map(|&(x, y)| (x, y.clamp(y0, y1))).collect();
        let style = colour.stroke_width(3);
        if s.dashed {
            ctx.draw_series(DashedLineSeries::new(clipped, 14, 8, style))?;
        } else {
            ctx.draw_series(LineSeries::new(clipped, style))?;
        }
    }

    // The legend block below the x axis.
    let text = TextStyle::from(("sans-serif", LEGEND_FONT).into_font())
        .pos(Pos::new(HPos::Left, VPos::Center));
    for ((key, label), &(x, y)) in entries.iter().zip(&l.cells) {
        let cy = y + LEGEND_ROW / 2;
        let line = [(x, cy), (x + SAMPLE, cy)];
        match *key {
            Key::Line {
                colour,
                dashed,
                marker,
                band,
            } => {
                if band {
                    root.draw(&Rectangle::new(
                        [(x, cy - 10), (x + SAMPLE, cy + 10)],
                        colour.mix(0.2).filled(),
                    ))?;
                }
                if dashed {
                    root.draw(&DashedPathElement::new(line, 9, 6, colour.stroke_width(3)))?;
                } else {
                    root.draw(&PathElement::new(line, colour.stroke_width(3)))?;
                }
                if marker {
                    root.draw(&Circle::new((x + SAMPLE / 2, cy), 6, colour.filled()))?;
                }
            }
            Key::Band => root.draw(&Rectangle::new(
                [(x, cy - 10), (x + SAMPLE, cy + 10)],
                GREY.mix(0.3).filled(),
            ))?,
            Key::Reference => root.draw(&PathElement::new(line, GREY.stroke_width(2)))?,
        }
        root.draw(&Text::new(
            label.clone(),
            (x + SAMPLE + SAMPLE_GAP, cy),
            text.clone(),
        ))?;
    }
    if let (Some(note), Some((x, y))) = (note, l.note) {
        root.draw(&Text::new(
            note,
            (x, y + LEGEND_ROW / 2),
            text.color(&BLACK.mix(0.75)),
        ))?;
    }
    root.present()?;
    Ok(())
}

/// "▲ cut above 2.5 (up to 17.4)" when a fixed range cuts points; None when it cuts none.
fn clip_note(chart: &Chart, y0: f64, y1: f64) -> Option<String> {
    chart.y_range?;
    let ys = || {
        chart
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1))
            .filter(|y| y.is_finite())
    };
    let high = ys()
        .filter(|&y| y > y1)
        .fold(None, |m: Option<f64>, y| Some(m.map_or(y, |m| m.max(y))));
    let low = ys()
        .filter(|&y| y < y0)
        .fold(None, |m: Option<f64>, y| Some(m.map_or(y, |m| m.min(y))));
    let mut parts = Vec::new();
    if let Some(h) = high {
        parts.push(format!("▲ cut above {} (up to {})", short(y1), short(h)));
    }
    if let Some(l) = low {
        parts.push(format!("▼ cut below {} (down to {})", short(y0), short(l)));
    }
    (!parts.is_empty()).then(|| parts.join("; "))
}

/// Four significant digits.
fn short(v: f64) -> String {
    format!("{}", format!("{v:.4e}").parse::<f64>().unwrap_or(v))
}

/// Two significant digits.
fn short2(v: f64) -> String {
    format!("{}", format!("{v:.1e}").parse::<f64>().unwrap_or(v))
}

fn min_max(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values.fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_chart_is_written_as_png_and_svg_with_its_labels() {
        let dir = tempfile::tempdir().unwrap();
        let chart = Chart {
            title: "test".into(),
            run: "quickstart — PCA, w/c 0.40, seed 1".into(),
            x_label: "distance (µm)".into(),
            y_label: "φ".into(),
            series: vec![Series {
                label: "a".into(),
                points: vec![(-0.3, 0.0), (1.0, 1.0), (2.0, f64::NAN)],
                band: vec![(0.0, -0.1, 0.1), (1.0, 0.9, 1.1)],
                dashed: true,
                colour: None,
            }],
            reference_y: Some((1.0, "bulk".into())),
            reference_band: Some((0.95, 1.05, "1 ± 0.05".into())),
            y_range: Some((-0.2, 0.5)),
            x_log10_unit: None,
            x_marks: vec![(0.5, "mark".into())],
        };
        let png = dir.path().join("c.png");
        let svg = dir.path().join("c.svg");
        line_chart(&chart, &png, Some(&svg)).unwrap();
        let img = image::open(&png).unwrap();
        assert_eq!((img.width(), img.height()), CHART_SIZE);
        // Something besides the white background was drawn.
        assert!(img.to_rgb8().pixels().any(|p| p.0 != [255, 255, 255]));
        let text = std::fs::read_to_string(&svg).unwrap();
        for label in [
            "distance (µm)",
            "quickstart — PCA, w/c 0.40, seed 1",
            "bulk",
            "1 ± 0.05",
            "mark",
            // The range cuts the point at 1: the chart says so.
            "cut above 0.5 (up to 1)",
        ] {
            assert!(text.contains(label), "{label} missing");
        }
        // The axes cross zero: the tick there reads 0.0, not -0.0.
        assert!(
            text.contains("\n0.0\n") && !text.contains("\n-0.0\n"),
            "{text}"
        );
        assert_eq!(
            clip_note(
                &Chart {
                    y_range: None,
                    ..chart.clone()
                },
                0.0,
                0.5
            ),
            None
        );
    }

    #[test]
    fn a_series_keeps_its_palette_place_when_the_curves_before_it_are_missing() {
        let dir = tempfile::tempdir().unwrap();
        let hex = |c: RGBColor| format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2);
        let svg_of = |colour: Option<usize>| {
            let chart = Chart {
                title: "P2".into(),
                run: "shape study".into(),
                x_label: "distance (µm)".into(),
                y_label: "P2".into(),
                series: vec![Series {
                    label: "shape = ellipsoid".into(),
                    points: vec![(0.0, 0.3), (1.0, 0.1), (2.0, 0.0)],
                    band: vec![],
                    dashed: false,
                    colour,
                }],
                reference_y: None,
                reference_band: None,
                y_range: None,
                x_log10_unit: None,
                x_marks: vec![],
            };
            let svg = dir.path().join("c.svg");
            line_chart(&chart, &dir.path().join("c.png"), Some(&svg)).unwrap();
            std::fs::read_to_string(&svg).unwrap().to_uppercase()
        };
        // Alone in its chart it takes the first colour, unless it is told its place (the third case).
        let first = svg_of(None);
        assert!(first.contains(&hex(palette(0))) && !first.contains(&hex(palette(2))));
        let third = svg_of(Some(2));
        assert!(third.contains(&hex(palette(2))) && !third.contains(&hex(palette(0))));
    }

    type Rect = (i32, i32, i32, i32);

    fn overlap(a: Rect, b: Rect) -> bool {
        a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3
    }

    #[test]
    fn the_legend_and_the_mark_labels_stay_off_the_plot_and_each_other() {
        let (w, h) = (CHART_SIZE.0 as i32, CHART_SIZE.1 as i32);
        // Two marks 10 px apart with long labels, one far away; six entries, one long; a note.
        let marks = [(600, 300), (610, 300), (1170, 100)];
        let widths = [100, 420, 80, 80, 80, 80];
        let l = layout(
            CHART_SIZE,
            |s| 40 * s as i32,
            |_| 500,
            &widths,
            Some(400),
            &marks,
        );
        let plot = (l.plot_left, l.plot_top, l.plot_right, l.plot_bottom);
        // The x axis's labels and description take the strip under the plot.
        let axis = (0, l.plot_bottom, w, l.plot_bottom + X_LABEL_AREA);
        let mut boxes: Vec<Rect> = l
            .cells
            .iter()
            .map(|&(x, y)| (x, y, x + l.cell_width, y + LEGEND_ROW))
            .collect();
        boxes.extend(l.note.map(|(x, y)| (x, y, x + 400, y + LEGEND_ROW)));
        boxes.extend(l.marks.iter().map(|&(a, b, row)| {
            let top = l.mark_row_top(row);
            (a, top, b, top + MARK_ROW)
        }));
        for (i, b) in boxes.iter().enumerate() {
            assert!(
                !overlap(*b, plot) && !overlap(*b, axis),
                "{b:?} on the plot"
            );
            assert!(
                b.0 >= 0 && b.2 <= w && b.1 >= l.run_top && b.3 <= h,
                "{b:?} off"
            );
            for c in &boxes[..i] {
                assert!(!overlap(*b, *c), "{b:?} on {c:?}");
            }
        }
        // Each entry's sample and text fit its cell.
        assert!(
            widths
                .iter()
                .all(|t| SAMPLE + SAMPLE_GAP + t <= l.cell_width)
        );
        // The near marks' labels take two rows, the far one shares the first.
        assert_eq!(l.marks.iter().map(|m| m.2).collect::<Vec<_>>(), [0, 1, 0]);
        // The title shrinks to the width: 40 px a size step fits the 1152 px at 28 px.
        assert_eq!((l.title_size, l.run_size), (28, RUN_MAX));
        // Without a legend, marks or note the plot takes the whole canvas below the title.
        let bare = layout(CHART_SIZE, |_| 100, |_| 100, &[], None, &[]);
        assert!(bare.cells.is_empty() && bare.plot_top < l.plot_top);
        assert_eq!(bare.plot_bottom, h - MARGIN / 2 - 8 - X_LABEL_AREA);
    }

    #[test]
    fn ticks_never_read_minus_zero() {
        for v in [-0.0, -1e-17, -0.004, 0.0, 1e-17] {
            for d in 0..3 {
                let t = tick_label(v, d);
                assert!(!t.starts_with('-'), "{v} with {d} decimals: {t}");
            }
        }
        assert_eq!(tick_label(-0.0, 1), "0.0");
        assert_eq!(tick_label(-0.5, 1), "-0.5");
        assert_eq!(tick_label(2.0, 0), "2");
        // Steps of 0.5 want one decimal, of 0.02 two, of 20 none.
        assert_eq!(tick_decimals(-1.0, 3.0, 10), 1);
        assert_eq!(tick_decimals(0.0, 0.18, 10), 2);
        assert_eq!(tick_decimals(0.0, 180.0, 10), 0);
    }

    #[test]
    fn decades_are_labelled_as_the_quantity() {
        let labels: Vec<String> = (-2..=5).map(|e| decade_label(e, "h")).collect();
        assert_eq!(
            labels,
            [
                "0.01 h", "0.1 h", "1 h", "10 h", "100 h", "1000 h", "10⁴ h", "10⁵ h"
            ]
        );
        assert_eq!(decade_label(-6, ""), "10⁻⁶");
        // 0.5 h to 2000 h: decades 1 h to 1000 h, minor ticks between.
        let (major, minor) = log_ticks(0.5f64.log10(), 2000f64.log10());
        assert_eq!(
            major
                .iter()
                .map(|v| log_tick_label(*v, "h"))
                .collect::<Vec<_>>(),
            ["1 h", "10 h", "100 h", "1000 h"]
        );
        assert!(minor.iter().any(|v| (v - 2f64.log10()).abs() < 1e-12));
        assert!(minor.iter().all(|v| (v - v.round()).abs() > 1e-9));
        // 0.5 h to 2 h: less than two decades, so 1-2-5.
        let (major, _) = log_ticks(0.5f64.log10(), 2f64.log10());
        assert_eq!(
            major
                .iter()
                .map(|v| log_tick_label(*v, "h"))
                .collect::<Vec<_>>(),
            ["0.5 h", "1 h", "2 h"]
        );
    }
}
