//! 2D line plots for the validation reports, drawn with `plotters` and written as SVG and PNG.
//!
//! A [`Plot`] has a title, axis labels, [`Series`] of (x, y) points drawn as lines, markers,
//! both, or dashed lines ([`Style`]), and optional fixed axis ranges. [`Plot::write`] draws it
//! twice through the same code, as `NAME.svg` (vector, text as `<text>` in `sans-serif`) and
//! `NAME.png`: a frame, plotters' ticks and tick labels, a light grid, a legend in the corner
//! of the plot area that hides the fewest points, the title above and the axis labels.
//!
//! Text is DejaVu Sans (`assets/fonts/DejaVuSans.ttf`, its licence beside it), built into
//! the binary and registered with plotters as `sans-serif` ([`FAMILY`]): it rasterises the
//! PNG text and measures the text of both, so the SVG and the PNG have one layout and the
//! output does not depend on the fonts of the machine. The SVG is a pure function of the plot
//! (no dates, no random ids), so a report redrawn from the same data is byte for byte the
//! same.
//!
//! What plotters does not do and this module does: ranges that cover the data with 5%
//! padding ([`Plot::ranges`]); clipping of lines and markers to the axis ranges (plotters
//! clamps points outside the plot area onto its edge, drawing lines that are not in the
//! data); breaking a line at a non-finite point; tick labels with the step's decimals
//! (`tick_format`); choosing the legend's corner; PNG encoding with the `png` crate
//! already in the tree (plotters' own encoder would pull in the `image` crate); and, in
//! [`PngBackend`], two fixes to plotters' bitmap drawing (glyphs placed at their origins;
//! thick lines without mitre spikes).
//!
//! ```no_run
//! use isph::plot::{Plot, Series, Style, PALETTE};
//! let theta: Vec<f64> = (0..=180).map(f64::from).collect();
//! let cp = theta.iter().map(|t| (t, 1.0 - 4.0 * t.to_radians().sin().powi(2)));
//! let plot = Plot {
//!     title: "Pressure on the cylinder".into(),
//!     x_label: "θ (°)".into(),
//!     y_label: "Cp".into(),
//!     series: vec![Series {
//!         label: "potential flow".into(),
//!         points: cp.map(|(t, c)| (*t, c)).collect(),
//!         style: Style::Line,
//!         colour: PALETTE[0],
//!     }],
//!     x_range: Some((0.0, 180.0)),
//!     y_range: None,
//! };
//! plot.write(std::path::Path::new("."), "cp", 800, 500).unwrap();
//! ```

use crate::io::write_atomic;
use plotters::chart::SeriesAnno;
use plotters::coord::ranged1d::Ranged;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters_backend::BackendCoord;
use std::io;
use std::path::Path;
use std::sync::OnceLock;

/// An RGB colour.
pub type Rgb = [u8; 3];

/// The font family all figure text uses; see the [module docs](self).
pub const FAMILY: &str = "sans-serif";

static DEJAVU_SANS: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// Register the bundled font with plotters (once per process). Every drawing function of
/// this crate calls it first; without it plotters has no font and fails on text.
pub fn register_font() -> io::Result<()> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font(FAMILY, FontStyle::Normal, DEJAVU_SANS).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(io::Error::other(
            "the bundled font assets/fonts/DejaVuSans.ttf did not load",
        ))
    }
}

/// plotters' bitmap backend with the text drawn right.
///
/// plotters 0.3.7 rasterises `ab_glyph` text without each glyph's side bearing (its
/// `src/style/font/ab_glyph.rs` places the glyph's ink box, not its origin, at the pen), so
/// "0.5000" comes out as "0.5 000". This backend hands everything to [`BitMapBackend`] except
/// `draw_text`, which lays the glyphs out at their origins with kerning, in the advance
/// widths plotters measures the text with (so the layout is the one the SVG gets), capitals
/// centred in plotters' text box; and thick paths, stroked a segment at a time (see
/// `draw_path`).
pub struct PngBackend<'a>(BitMapBackend<'a>);

impl<'a> PngBackend<'a> {
    /// A backend drawing into `rgb` (8-bit RGB, row-major), `size` pixels.
    pub fn new(rgb: &'a mut [u8], size: (u32, u32)) -> Self {
        PngBackend(BitMapBackend::with_buffer(rgb, size))
    }
}

type BackendResult<E> = Result<(), plotters_backend::DrawingErrorKind<E>>;

impl DrawingBackend for PngBackend<'_> {
    type ErrorType = <BitMapBackend<'static> as DrawingBackend>::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.0.get_size()
    }
    fn ensure_prepared(&mut self) -> BackendResult<Self::ErrorType> {
        self.0.ensure_prepared()
    }
    fn present(&mut self) -> BackendResult<Self::ErrorType> {
        self.0.present()
    }
    fn draw_pixel(
        &mut self,
        p: BackendCoord,
        c: plotters_backend::BackendColor,
    ) -> BackendResult<Self::ErrorType> {
        self.0.draw_pixel(p, c)
    }
    fn draw_line<S: plotters_backend::BackendStyle>(
        &mut self,
        a: BackendCoord,
        b: BackendCoord,
        s: &S,
    ) -> BackendResult<Self::ErrorType> {
        self.0.draw_line(a, b, s)
    }
    fn draw_rect<S: plotters_backend::BackendStyle>(
        &mut self,
        a: BackendCoord,
        b: BackendCoord,
        s: &S,
        fill: bool,
    ) -> BackendResult<Self::ErrorType> {
        self.0.draw_rect(a, b, s, fill)
    }
    fn draw_path<S: plotters_backend::BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        s: &S,
    ) -> BackendResult<Self::ErrorType> {
        // plotters outlines a thick path with mitred joins, which at a sharp turn (a drag
        // history's first steps) shoot a spike far past the vertex: stroke each segment on
        // its own instead (the overlap at the joints is under a line width).
        if s.stroke_width() <= 1 {
            return self.0.draw_path(path, s);
        }
        let pts: Vec<BackendCoord> = path.into_iter().collect();
        if pts.len() < 3 {
            return self.0.draw_path(pts, s);
        }
        for w in pts.windows(2) {
            self.0.draw_path(w.iter().copied(), s)?;
        }
        Ok(())
    }
    fn draw_circle<S: plotters_backend::BackendStyle>(
        &mut self,
        c: BackendCoord,
        r: u32,
        s: &S,
        fill: bool,
    ) -> BackendResult<Self::ErrorType> {
        self.0.draw_circle(c, r, s, fill)
    }
    fn fill_polygon<S: plotters_backend::BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        s: &S,
    ) -> BackendResult<Self::ErrorType> {
        self.0.fill_polygon(vert, s)
    }
    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> BackendResult<Self::ErrorType> {
        self.0.blit_bitmap(pos, size, src)
    }
    fn draw_text<T: plotters_backend::BackendTextStyle>(
        &mut self,
        text: &str,
        style: &T,
        pos: BackendCoord,
    ) -> BackendResult<Self::ErrorType> {
        use ab_glyph::{Font, ScaleFont};
        use plotters_backend::text_anchor::{HPos, VPos};
        let colour = style.color();
        if colour.alpha == 0.0 {
            return Ok(());
        }
        let font = ab_glyph::FontRef::try_from_slice(DEJAVU_SANS)
            .map_err(|e| plotters_backend::DrawingErrorKind::FontError(Box::new(e)))?;
        let size = style.size() as f32;
        let sf = font.as_scaled(size);
        // The box plotters measures: the advances with kerning, size / 1.24 high.
        let mut carets = Vec::new();
        let (mut x, mut prev) = (0f32, None);
        for c in text.chars() {
            let id = sf.glyph_id(c);
            if let Some(p) = prev {
                x += sf.kern(p, id);
            }
            carets.push((id, x));
            x += sf.h_advance(id);
            prev = Some(id);
        }
        let (w, h) = (x.trunc(), (size / 1.24).trunc());
        let cap = font
            .outline_glyph(sf.scaled_glyph('H'))
            .map_or(0.7 * h, |g| g.px_bounds().height());
        let baseline = 0.5 * (h + cap);
        let dx = match style.anchor().h_pos {
            HPos::Left => 0.0,
            HPos::Right => -w,
            HPos::Center => -(w / 2.0).trunc(),
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0.0,
            VPos::Center => -(h / 2.0).trunc(),
            VPos::Bottom => -h,
        };
        let trans = style.transform();
        let (bw, bh) = self.get_size();
        let mut result = Ok(());
        for (id, cx) in carets {
            let glyph = id.with_scale_and_position(size, ab_glyph::point(cx + dx, baseline + dy));
            let Some(outline) = font.outline_glyph(glyph) else {
                continue;
            };
            let b = outline.px_bounds();
            outline.draw(|gx, gy, cov| {
                let (lx, ly) = (b.min.x as i32 + gx as i32, b.min.y as i32 + gy as i32);
                let (tx, ty) = trans.transform(lx, ly);
                let (px, py) = (pos.0 + tx, pos.1 + ty);
                if result.is_ok() && px >= 0 && py >= 0 && px < bw as i32 && py < bh as i32 {
                    let c = plotters_backend::BackendColor {
                        alpha: colour.alpha * cov.clamp(0.0, 1.0) as f64,
                        rgb: colour.rgb,
                    };
                    result = self.0.draw_pixel((px, py), c);
                }
            });
        }
        result
    }
}

/// Draw `caption` centred in the title strip `area` (`width` wide, `height` high) with
/// `font`: the run picture and the snapshot pictures share it.
pub(crate) fn draw_title<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    caption: &str,
    font: &TextStyle<'_>,
    (width, height): (u32, u32),
) -> io::Result<()>
where
    DB::ErrorType: 'static,
{
    let (tw, th) = area.estimate_text_size(caption, font).map_err(draw_err)?;
    let at = (
        ((width as i32 - tw as i32) / 2).max(0),
        (height as i32 - th as i32) / 2 + 4,
    );
    area.draw_text(caption, font, at).map_err(draw_err)?;
    Ok(())
}

/// A plotters drawing error as an I/O error.
pub(crate) fn draw_err<E: std::error::Error + Send + Sync>(
    e: DrawingAreaErrorKind<E>,
) -> io::Error {
    io::Error::other(format!("drawing a figure: {e}"))
}

/// 8-bit RGB pixels (row-major, top row first) as PNG bytes.
pub fn encode_png(width: u32, height: u32, rgb: &[u8]) -> io::Result<Vec<u8>> {
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, width, height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(io::Error::other)?;
        w.write_image_data(rgb).map_err(io::Error::other)?;
    }
    Ok(bytes)
}

/// A figure `NAME.svg` / `NAME.png` in a Markdown report: the SVG shown, the PNG linked.
pub fn markdown_figure(name: &str, caption: &str) -> String {
    format!("![{caption}]({name}.svg)\n\n*{caption}* (PNG: [{name}.png]({name}.png))\n\n")
}

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Style {
    /// A solid line through the points.
    Line,
    /// A filled circle at each point.
    Markers,
    /// A solid line with a circle at each point.
    LineMarkers,
    /// A dashed line through the points.
    Dashed,
}

/// One curve: its legend label (empty: not in the legend), points, style and colour.
#[derive(Clone, Debug)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub style: Style,
    pub colour: Rgb,
}

impl Series {
    pub fn new(
        label: impl Into<String>,
        points: Vec<(f64, f64)>,
        style: Style,
        colour: Rgb,
    ) -> Self {
        Series {
            label: label.into(),
            points,
            style,
            colour,
        }
    }
}

/// A 2D plot; see the [module docs](self).
#[derive(Clone, Debug, Default)]
pub struct Plot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Fixed x range (lo, hi); `None`: the data with 5% padding.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range (lo, hi); `None`: the data with 5% padding.
    pub y_range: Option<(f64, f64)>,
}

/// Ten distinct line colours (matplotlib's "tab10").
pub const PALETTE: [Rgb; 10] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
];

const INK: RGBColor = RGBColor(34, 34, 34);
const FRAME: RGBColor = RGBColor(68, 68, 68);
const GRID: RGBColor = RGBColor(228, 228, 228);
const ZERO: RGBColor = RGBColor(185, 185, 185);
const LEGEND_EDGE: RGBColor = RGBColor(190, 190, 190);

/// The x and y pixel ranges of a plot area.
type PixelArea = (std::ops::Range<i32>, std::ops::Range<i32>);

fn rgb(c: Rgb) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// The range of `vals` for an axis: the given range when usable (swapped if reversed), else
/// the finite values with 5% padding; a single value v gets v +- 10% (+- 1 for zero), no
/// values 0..1.
fn axis_range(given: Option<(f64, f64)>, vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let widen = |v: f64| {
        let d = if v == 0.0 { 1.0 } else { 0.1 * v.abs() };
        (v - d, v + d)
    };
    if let Some((a, b)) = given {
        if a.is_finite() && b.is_finite() {
            let (lo, hi) = (a.min(b), a.max(b));
            return if hi - lo > 1e-12 * lo.abs().max(hi.abs()) {
                (lo, hi)
            } else {
                widen(lo)
            };
        }
    }
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    if !span.is_finite() || span <= 1e-12 * lo.abs().max(hi.abs()) {
        return widen(0.5 * lo + 0.5 * hi);
    }
    (lo - 0.05 * span, hi + 0.05 * span)
}

/// Clip segment a-b to the box (x0, y0, x1, y1) (Liang-Barsky); `None` when it misses.
pub fn clip_segment(
    a: (f64, f64),
    b: (f64, f64),
    (x0, y0, x1, y1): (f64, f64, f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-dx, a.0 - x0),
        (dx, x1 - a.0),
        (-dy, a.1 - y0),
        (dy, y1 - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                if r > t1 {
                    return None;
                }
                t0 = t0.max(r);
            } else {
                if r < t0 {
                    return None;
                }
                t1 = t1.min(r);
            }
        }
    }
    let at = |t: f64| (a.0 + t * dx, a.1 + t * dy);
    Some((at(t0), at(t1)))
}

/// The pieces of the polyline `points` inside the box: broken at non-finite points and where
/// the line leaves the box, each piece at least two points.
fn clipped_paths(points: &[(f64, f64)], bounds: (f64, f64, f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let finite = |p: (f64, f64)| p.0.is_finite() && p.1.is_finite();
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    let flush = |cur: &mut Vec<(f64, f64)>, out: &mut Vec<Vec<(f64, f64)>>| {
        if cur.len() > 1 {
            out.push(std::mem::take(cur));
        }
        cur.clear();
    };
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        if !finite(a) || !finite(b) {
            flush(&mut cur, &mut out);
            continue;
        }
        let Some((ca, cb)) = clip_segment(a, b, bounds) else {
            flush(&mut cur, &mut out);
            continue;
        };
        // The piece continues only where the path does.
        if cur.last() != Some(&ca) {
            flush(&mut cur, &mut out);
            cur.push(ca);
        }
        cur.push(cb);
        if cb != b {
            flush(&mut cur, &mut out);
        }
    }
    flush(&mut cur, &mut out);
    out
}

/// Sizes in pixels for a `width` x `height` figure: text 16 px at 600 px (the smaller side),
/// in proportion otherwise, at least 9 px.
#[derive(Clone, Copy, Debug)]
struct Metrics {
    text: f64,
    line_width: u32,
    marker_r: u32,
}

impl Metrics {
    fn new(width: u32, height: u32) -> Metrics {
        let u = (width.min(height) as f64 / 600.0).clamp(0.3, 3.0);
        Metrics {
            text: (16.0 * u).max(9.0),
            line_width: (2.0 * u).round().max(1.0) as u32,
            marker_r: (3.5 * u).round().max(2.0) as u32,
        }
    }
}

/// Tick labels for the ticks plotters draws on `lo..hi` with about `n` of them: as many
/// decimals as the tick step needs, no "-0"; scientific notation with one mantissa precision
/// for very small steps or large magnitudes (plotters' own labels print 50 as "50.0" and
/// a rounding residue as "-0.0").
pub(crate) fn tick_format(lo: f64, hi: f64, n: usize) -> impl Fn(&f64) -> String {
    let coord: RangedCoordf64 = (lo..hi).into();
    let ticks = coord.key_points(n);
    let step = match ticks.as_slice() {
        [a, b, ..] => (b - a).abs(),
        _ => (hi - lo).abs(),
    };
    let step = if step > 0.0 && step.is_finite() {
        step
    } else {
        1.0
    };
    let max_abs = ticks.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let e_step = (step.log10() + 1e-9).floor() as i32;
    let sci = step < 1e-3 || max_abs >= 1e6;
    move |v: &f64| {
        // Snap rounding residue (and -0) to zero.
        let v = if v.abs() < 1e-9 * step { 0.0 } else { *v };
        if sci {
            if v == 0.0 {
                return "0".into();
            }
            let e_v = (v.abs().log10() + 1e-9).floor() as i32;
            let p = (e_v - e_step).max(0) as usize;
            format!("{v:.p$e}")
        } else {
            let p = (-e_step).max(0) as usize;
            format!("{v:.p$}")
        }
    }
}

/// The corner of the plot area for the legend: the one whose box of `bw` x `bh` pixels
/// (inset by `margin`) covers the fewest points of the series, the lines sampled every 3 px.
/// `to_px` maps data to pixels within the plot area of `pw` x `ph` pixels.
fn legend_corner(
    plot: &Plot,
    to_px: impl Fn((f64, f64)) -> (f64, f64),
    (pw, ph): (f64, f64),
    (bw, bh): (f64, f64),
    margin: f64,
) -> SeriesLabelPosition {
    let ((x0, x1), (y0, y1)) = plot.ranges();
    let bounds = (x0, y0, x1, y1);
    let mut samples: Vec<(f64, f64)> = Vec::new();
    for s in &plot.series {
        if s.style != Style::Markers {
            for path in clipped_paths(&s.points, bounds) {
                for w in path.windows(2) {
                    let (a, b) = (to_px(w[0]), to_px(w[1]));
                    let n = ((b.0 - a.0).hypot(b.1 - a.1) / 3.0).ceil().min(1e4) as usize;
                    for k in 0..=n {
                        let t = if n == 0 { 0.0 } else { k as f64 / n as f64 };
                        samples.push((a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)));
                    }
                }
            }
        }
        samples.extend(
            s.points
                .iter()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .map(|&p| to_px(p)),
        );
    }
    let corners = [
        (SeriesLabelPosition::UpperRight, (pw - margin - bw, margin)),
        (SeriesLabelPosition::UpperLeft, (margin, margin)),
        (
            SeriesLabelPosition::LowerRight,
            (pw - margin - bw, ph - margin - bh),
        ),
        (SeriesLabelPosition::LowerLeft, (margin, ph - margin - bh)),
    ];
    let hidden = |&(x, y): &(f64, f64)| {
        samples
            .iter()
            .filter(|p| p.0 >= x && p.0 <= x + bw && p.1 >= y && p.1 <= y + bh)
            .count()
    };
    corners
        .iter()
        .min_by_key(|(_, c)| hidden(c))
        .map(|(pos, _)| pos.clone())
        .unwrap_or(SeriesLabelPosition::UpperRight)
}

impl Plot {
    /// A plot with a title and axis labels, no series, automatic ranges.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Plot {
        Plot {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            ..Plot::default()
        }
    }

    /// The x and y ranges drawn.
    pub fn ranges(&self) -> ((f64, f64), (f64, f64)) {
        let pts = || self.series.iter().flat_map(|s| s.points.iter());
        let finite = |p: &&(f64, f64)| p.0.is_finite() && p.1.is_finite();
        let xr = axis_range(self.x_range, pts().filter(finite).map(|p| p.0));
        let yr = axis_range(self.y_range, pts().filter(finite).map(|p| p.1));
        (xr, yr)
    }

    /// The plot as `NAME.svg` and `NAME.png` of `width` x `height` pixels under `dir`, each
    /// written atomically; returns the two file names.
    pub fn write(
        &self,
        dir: &Path,
        name: &str,
        width: u32,
        height: u32,
    ) -> io::Result<[String; 2]> {
        let svg = self.svg(width, height)?;
        let png = self.png(width, height)?;
        let names = [format!("{name}.svg"), format!("{name}.png")];
        write_atomic(&dir.join(&names[0]), svg.as_bytes())?;
        write_atomic(&dir.join(&names[1]), &png)?;
        Ok(names)
    }

    /// The plot as SVG text.
    pub fn svg(&self, width: u32, height: u32) -> io::Result<String> {
        check_size(width, height)?;
        let mut s = String::new();
        {
            let root = SVGBackend::with_string(&mut s, (width, height)).into_drawing_area();
            self.draw(&root, Metrics::new(width, height))?;
            root.present().map_err(draw_err)?;
        }
        Ok(s)
    }

    /// The plot as 8-bit RGB pixels, row-major, top row first.
    pub fn rgb(&self, width: u32, height: u32) -> io::Result<Vec<u8>> {
        Ok(self.rgb_and_area(width, height)?.0)
    }

    /// The pixels and the plot area on them (x and y pixel ranges).
    fn rgb_and_area(&self, width: u32, height: u32) -> io::Result<(Vec<u8>, PixelArea)> {
        check_size(width, height)?;
        let mut px = vec![255u8; width as usize * height as usize * 3];
        let area;
        {
            let root = PngBackend::new(&mut px, (width, height)).into_drawing_area();
            area = self.draw(&root, Metrics::new(width, height))?;
            root.present().map_err(draw_err)?;
        }
        Ok((px, area))
    }

    /// The plot as PNG bytes.
    pub fn png(&self, width: u32, height: u32) -> io::Result<Vec<u8>> {
        encode_png(width, height, &self.rgb(width, height)?)
    }

    /// Draw the plot on `root`; returns the plot area.
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        m: Metrics,
    ) -> io::Result<PixelArea>
    where
        DB::ErrorType: 'static,
    {
        register_font()?;
        root.fill(&WHITE).map_err(draw_err)?;
        let ((x0, x1), (y0, y1)) = self.ranges();
        let label_font = (FAMILY, m.text).into_font().color(&INK);
        let title_font = (FAMILY, 1.2 * m.text).into_font().color(&INK);
        let pad = (0.6 * m.text).round() as u32;

        // The y tick labels set the left margin: measure the widest of those plotters draws.
        let y_coord: RangedCoordf64 = (y0..y1).into();
        let n_y = ((root.dim_in_pixel().1 as f64 / (3.0 * m.text)).round() as usize).max(2);
        let n_x = ((root.dim_in_pixel().0 as f64 / (4.5 * m.text)).round() as usize).max(2);
        let (fmt_x, fmt_y) = (tick_format(x0, x1, n_x), tick_format(y0, y1, n_y));
        let widest = y_coord
            .key_points(n_y)
            .iter()
            .map(|v| {
                root.estimate_text_size(&fmt_y(v), &label_font)
                    .map(|(w, _)| w)
                    .unwrap_or(0)
            })
            .max()
            .unwrap_or(0);
        let y_desc = if self.y_label.is_empty() {
            0
        } else {
            (1.6 * m.text) as u32
        };
        let x_desc = if self.x_label.is_empty() {
            0
        } else {
            (1.5 * m.text) as u32
        };

        let mut builder = ChartBuilder::on(root);
        builder
            .margin(pad)
            .margin_right(2 * pad)
            .x_label_area_size((1.7 * m.text) as u32 + x_desc)
            .y_label_area_size(widest + (0.8 * m.text) as u32 + y_desc);
        if !self.title.is_empty() {
            builder.caption(&self.title, title_font);
        }
        let mut chart = builder
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(draw_err)?;
        chart
            .configure_mesh()
            .x_labels(n_x)
            .y_labels(n_y)
            .x_label_formatter(&fmt_x)
            .y_label_formatter(&fmt_y)
            .light_line_style(TRANSPARENT)
            .bold_line_style(GRID.stroke_width(1))
            .axis_style(FRAME.stroke_width(1))
            .label_style(label_font.clone())
            .axis_desc_style(label_font.clone())
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .draw()
            .map_err(draw_err)?;

        // A darker line at zero within the ranges.
        if y0 < 0.0 && y1 > 0.0 {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(x0, 0.0), (x1, 0.0)],
                    ZERO.stroke_width(1),
                )))
                .map_err(draw_err)?;
        }
        if x0 < 0.0 && x1 > 0.0 {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(0.0, y0), (0.0, y1)],
                    ZERO.stroke_width(1),
                )))
                .map_err(draw_err)?;
        }

        let bounds = (x0, y0, x1, y1);
        let dash = (3.0 * m.line_width as f64 + 4.0) as u32;
        for s in &self.series {
            let c = rgb(s.colour);
            let line = c.stroke_width(m.line_width);
            let r = m.marker_r;
            let lines = s.style != Style::Markers;
            let markers = matches!(s.style, Style::Markers | Style::LineMarkers);
            // The first element of the series carries its legend entry.
            let mut labelled = s.label.is_empty();
            if lines {
                for path in clipped_paths(&s.points, bounds) {
                    let anno = if s.style == Style::Dashed {
                        chart
                            .draw_series(DashedLineSeries::new(path, dash, dash / 2 + 2, line))
                            .map_err(draw_err)?
                    } else {
                        chart
                            .draw_series(LineSeries::new(path, line))
                            .map_err(draw_err)?
                    };
                    if !labelled {
                        labelled = true;
                        legend_entry(anno, s, 2 * dash as i32, line, r);
                    }
                }
            }
            if markers {
                let inside = s.points.iter().copied().filter(|&(x, y)| {
                    x.is_finite() && y.is_finite() && x >= x0 && x <= x1 && y >= y0 && y <= y1
                });
                let anno = chart
                    .draw_series(inside.map(|p| Circle::new(p, r, c.filled())))
                    .map_err(draw_err)?;
                if !labelled {
                    legend_entry(anno, s, 2 * dash as i32, line, r);
                }
            }
        }

        // The legend, in the corner that hides the fewest points.
        let entries: Vec<&Series> = self.series.iter().filter(|s| !s.label.is_empty()).collect();
        if !entries.is_empty() {
            let margin = 0.5 * m.text;
            let sample = 2.0 * dash as f64 + 0.5 * m.text;
            let text_w = entries
                .iter()
                .map(|s| {
                    root.estimate_text_size(&s.label, &label_font)
                        .map_or(0, |d| d.0)
                })
                .max()
                .unwrap_or(0) as f64;
            let bw = text_w + sample + 2.0 * margin;
            let bh = entries.len() as f64 * 1.25 * m.text + 2.0 * margin;
            let area = chart.plotting_area();
            let (px, py) = area.get_pixel_range();
            let (pw, ph) = ((px.end - px.start) as f64, (py.end - py.start) as f64);
            let to_px = |(x, y): (f64, f64)| ((x - x0) / (x1 - x0) * pw, (y1 - y) / (y1 - y0) * ph);
            let corner = legend_corner(self, to_px, (pw, ph), (bw, bh), margin);
            chart
                .configure_series_labels()
                .position(corner)
                .margin(margin as u32)
                .legend_area_size(sample as u32)
                .label_font(label_font.clone())
                .background_style(WHITE.mix(0.88))
                .border_style(LEGEND_EDGE)
                .draw()
                .map_err(draw_err)?;
        }
        Ok(chart.plotting_area().get_pixel_range())
    }
}

/// The legend entry of `s`: its label and a sample `w` pixels long of its line and marker.
fn legend_entry<'a, DB: DrawingBackend + 'a>(
    anno: &mut SeriesAnno<'a, DB>,
    s: &Series,
    w: i32,
    line: ShapeStyle,
    r: u32,
) {
    let c = rgb(s.colour).filled();
    anno.label(s.label.clone());
    match s.style {
        Style::Line | Style::Dashed => {
            anno.legend(move |(x, y)| PathElement::new(vec![(x, y), (x + w, y)], line));
        }
        Style::Markers => {
            anno.legend(move |(x, y)| Circle::new((x + w / 2, y), r, c));
        }
        Style::LineMarkers => {
            anno.legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (w, 0)], line)
                    + Circle::new((w / 2, 0), r, c)
            });
        }
    }
}

fn check_size(width: u32, height: u32) -> io::Result<()> {
    if width < 50 || height < 50 || width > 10_000 || height > 10_000 {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("figure size {width} x {height} (50 to 10000 pixels a side)"),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(bytes: &[u8]) -> (u32, u32, Vec<u8>) {
        let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
            .read_info()
            .unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        buf.truncate(info.buffer_size());
        (info.width, info.height, buf)
    }

    fn count(px: &[u8], c: Rgb) -> usize {
        px.chunks(3).filter(|p| *p == c).count()
    }

    #[test]
    fn ranges_pad_and_degenerate() {
        let mut p = Plot::new("", "", "");
        assert_eq!(p.ranges(), ((0.0, 1.0), (0.0, 1.0)));
        p.series.push(Series::new(
            "a",
            vec![(0.0, -1.0), (10.0, 1.0), (f64::NAN, 1e9)],
            Style::Line,
            PALETTE[0],
        ));
        let ((x0, x1), (y0, y1)) = p.ranges();
        // 5% of the spans 10 and 2 on each side.
        assert!((x0 + 0.5).abs() < 1e-12 && (x1 - 10.5).abs() < 1e-12);
        assert!((y0 + 1.1).abs() < 1e-12 && (y1 - 1.1).abs() < 1e-12);
        p.x_range = Some((5.0, 2.0));
        p.y_range = Some((3.0, 3.0));
        assert_eq!(p.ranges().0, (2.0, 5.0));
        let (a, b) = p.ranges().1;
        assert!(a < 3.0 && b > 3.0);
    }

    /// Tick labels carry the step's decimals, no "-0", and share a notation per axis.
    #[test]
    fn tick_labels() {
        let f = tick_format(0.0, 180.0, 10);
        assert_eq!(
            (f(&0.0), f(&40.0), f(&-0.0)),
            ("0".into(), "40".into(), "0".into())
        );
        let f = tick_format(-1.0, 1.2, 10);
        assert_eq!(
            (f(&0.6000000000000001), f(&-1e-17)),
            ("0.6".into(), "0.0".into())
        );
        let f = tick_format(3.2e-6, 9.9e-6, 4);
        assert_eq!(f(&4e-6), "4e-6");
    }

    /// Lines break at non-finite points and where they leave the box; a segment crossing
    /// the box is kept between its crossings.
    #[test]
    fn clipped_paths_break_at_gaps_and_edges() {
        let b = (0.0, 0.0, 1.0, 1.0);
        let p = clipped_paths(
            &[
                (0.1, 0.1),
                (0.5, 0.5),
                (0.5, 2.0),
                (0.9, 0.5),
                (f64::NAN, 0.5),
                (0.2, 0.2),
                (0.3, 0.3),
            ],
            b,
        );
        assert_eq!(p.len(), 3, "{p:?}");
        assert_eq!(p[0], vec![(0.1, 0.1), (0.5, 0.5), (0.5, 1.0)]);
        assert_eq!(p[1].last(), Some(&(0.9, 0.5)));
        assert!((p[1][0].1 - 1.0).abs() < 1e-12);
        assert_eq!(p[2], vec![(0.2, 0.2), (0.3, 0.3)]);
        let cross = clipped_paths(&[(-1.0, 0.5), (2.0, 0.5)], b);
        assert_eq!(cross, vec![vec![(0.0, 0.5), (1.0, 0.5)]]);
        assert!(clipped_paths(&[(2.0, 2.0), (3.0, 3.0)], b).is_empty());
    }

    fn sample() -> Plot {
        // A Cp(theta)-like curve on a cylinder, markers about it, a dashed potential flow.
        let cp = |t: f64| 1.0 - 2.2 * t.to_radians().sin().powi(2);
        let sim: Vec<(f64, f64)> = (0..=180).map(|t| (t as f64, cp(t as f64))).collect();
        let exp: Vec<(f64, f64)> = (0..=18)
            .map(|k| (10.0 * k as f64, cp(10.0 * k as f64) + 0.05))
            .collect();
        let pot: Vec<(f64, f64)> = (0..=180)
            .map(|t| (t as f64, 1.0 - 4.0 * (t as f64).to_radians().sin().powi(2)))
            .collect();
        Plot {
            title: "Pressure coefficient on the cylinder, Re = 40".into(),
            x_label: "θ (degrees from the front stagnation point)".into(),
            y_label: "Cp".into(),
            series: vec![
                Series::new("potential flow", pot, Style::Dashed, PALETTE[7]),
                Series::new("ISPH", sim, Style::Line, PALETTE[0]),
                Series::new("experiment", exp, Style::Markers, PALETTE[3]),
            ],
            x_range: Some((0.0, 180.0)),
            y_range: Some((-1.5, 1.2)),
        }
    }

    /// `write` makes NAME.svg and NAME.png of the requested size; the PNG has every
    /// series' colour and the title's text (dark pixels in the strip above the plot area,
    /// where only the title is drawn: a font that failed to render leaves it white); the
    /// SVG has the title and labels as text and is the same string when drawn again.
    /// ISPH_SAMPLE_PLOT=DIR keeps a copy to look at.
    #[test]
    fn writes_svg_and_png_with_text_and_series() {
        let dir = crate::io::test_dir("plot");
        let p = sample();
        for (w, h) in [(800, 500), (320, 240), (1200, 900)] {
            let names = p.write(&dir, &format!("cp_{w}x{h}"), w, h).unwrap();
            assert_eq!(
                names,
                [format!("cp_{w}x{h}.svg"), format!("cp_{w}x{h}.png")]
            );
            let (dw, dh, px) = decode(&std::fs::read(dir.join(&names[1])).unwrap());
            assert_eq!((dw, dh), (w, h));
            for s in &p.series {
                assert!(count(&px, s.colour) > 10, "{} at {w}x{h}", s.label);
            }
            let m = Metrics::new(w, h);
            let strip =
                (0.5 * m.text) as usize * w as usize * 3..(1.6 * m.text) as usize * w as usize * 3;
            let dark = px[strip]
                .chunks(3)
                .filter(|c| c.iter().all(|&v| v < 110))
                .count();
            // Some 45 glyphs of 10-19 px: well over 100 dark pixels (a blank strip has 0).
            assert!(
                dark > 100,
                "{dark} dark pixels in the title strip at {w}x{h}"
            );
            let svg = std::fs::read_to_string(dir.join(&names[0])).unwrap();
            assert!(svg.starts_with(&format!("<svg width=\"{w}\" height=\"{h}\"")));
            for text in [&p.title, &p.x_label, "Cp", "potential flow", "experiment"] {
                assert!(svg.contains(text), "{text} not in the SVG");
            }
            assert!(svg.contains("font-family=\"sans-serif\""));
            assert_eq!(p.svg(w, h).unwrap(), svg);
        }
        if let Some(keep) = std::env::var_os("ISPH_SAMPLE_PLOT") {
            p.write(Path::new(&keep), "sample", 800, 500).unwrap();
        }
        assert!(p.write(&dir, "zero", 0, 10).is_err());
        std::fs::remove_dir_all(dir).unwrap();
    }

    /// Points outside the fixed ranges leave no ink outside the plot area.
    #[test]
    fn clips_to_the_plot_area() {
        let c = [200, 0, 200];
        let pts = vec![
            (-10.0, -10.0),
            (0.5, 0.5),
            (10.0, 10.0),
            (0.5, 100.0),
            (0.2, -50.0),
        ];
        for style in [
            Style::Line,
            Style::Markers,
            Style::LineMarkers,
            Style::Dashed,
        ] {
            let p = Plot {
                series: vec![Series::new("", pts.clone(), style, c)],
                x_range: Some((0.0, 1.0)),
                y_range: Some((0.0, 1.0)),
                ..Plot::default()
            };
            let (w, h) = (400usize, 300usize);
            let (px, (xr, yr)) = p.rgb_and_area(w as u32, h as u32).unwrap();
            let (ax0, ax1) = (xr.start as usize, xr.end as usize);
            let (ay0, ay1) = (yr.start as usize, yr.end as usize);
            let mut inside = 0;
            for y in 0..h {
                for x in 0..w {
                    let q = &px[(y * w + x) * 3..][..3];
                    // Any pixel tinted towards the series colour.
                    let tinted = q[1] < 200 && q[0] > q[1] + 30 && q[2] > q[1] + 30;
                    if tinted {
                        // Markers reach their radius past the area's edge.
                        let r = Metrics::new(w as u32, h as u32).marker_r as usize + 1;
                        assert!(
                            x + r >= ax0 && x <= ax1 + r && y + r >= ay0 && y <= ay1 + r,
                            "{style:?} ink at ({x}, {y}), area x {ax0}..{ax1}, y {ay0}..{ay1}"
                        );
                        inside += 1;
                    }
                }
            }
            assert!(inside > 0, "{style:?}");
        }

        // A line leaving the range is cut where it crosses the frame. plotters would clamp
        // the points (0.5, 100) and (0.2, -50) onto the frame at (0.5, 1) and (0.2, 0) and
        // draw the false diagonal between them; the true line crosses the box at x = 0.302
        // (top) and 0.300 (bottom), near-vertical.
        let p = Plot {
            series: vec![Series::new(
                "",
                vec![(0.5, 0.5), (0.5, 100.0), (0.2, -50.0)],
                Style::Line,
                c,
            )],
            x_range: Some((0.0, 1.0)),
            y_range: Some((0.0, 1.0)),
            ..Plot::default()
        };
        let (w, h) = (400usize, 300usize);
        let (px, (xr, yr)) = p.rgb_and_area(w as u32, h as u32).unwrap();
        let (ax0, ax1) = (xr.start as f64, xr.end as f64);
        let (ay0, ay1) = (yr.start as f64, yr.end as f64);
        let ink_near = |x: f64, y: f64| {
            let (cx, cy) = (ax0 + x * (ax1 - ax0), ay1 - y * (ay1 - ay0));
            (-2..=2).any(|dy: i64| {
                (-2..=2).any(|dx: i64| {
                    let (i, j) = (
                        (cx.round() as i64 + dx) as usize,
                        (cy.round() as i64 + dy) as usize,
                    );
                    let q = &px[(j * w + i) * 3..][..3];
                    // Tinted towards the series colour (lines are antialiased).
                    q[1] < 200 && q[0] > q[1] + 30 && q[2] > q[1] + 30
                })
            })
        };
        // (y = 0.45: between grid lines.)
        assert!(ink_near(0.301, 0.45), "the crossing line is missing");
        assert!(
            !ink_near(0.335, 0.45),
            "a false line between clamped points"
        );
        assert!(
            !ink_near(0.75, 0.0) && !ink_near(0.75, 1.0),
            "a line along the frame"
        );
    }

    #[test]
    fn empty_and_degenerate_plots_do_not_panic() {
        let c = PALETTE[2];
        let cases = vec![
            Plot::default(),
            Plot::new("Title only", "x", "y"),
            Plot {
                series: vec![Series::new("empty", vec![], Style::Line, c)],
                ..Plot::new("t", "x", "y")
            },
            Plot {
                series: vec![Series::new(
                    "same",
                    vec![(1.0, 2.0); 5],
                    Style::LineMarkers,
                    c,
                )],
                ..Plot::default()
            },
            Plot {
                series: vec![Series::new(
                    "nan",
                    vec![
                        (f64::NAN, 1.0),
                        (1.0, f64::INFINITY),
                        (f64::NEG_INFINITY, 0.0),
                    ],
                    Style::Markers,
                    c,
                )],
                x_range: Some((f64::NAN, 1.0)),
                y_range: Some((0.0, 0.0)),
                ..Plot::default()
            },
            Plot {
                series: vec![Series::new(
                    "huge",
                    vec![(0.0, 1e300), (1.0, -1e300), (2.0, 1e-300)],
                    Style::Dashed,
                    c,
                )],
                y_range: Some((-1.0, 1.0)),
                ..Plot::default()
            },
        ];
        for p in &cases {
            for (w, h) in [(800, 500), (60, 50)] {
                p.svg(w, h).unwrap();
                let px = p.rgb(w, h).unwrap();
                assert_eq!(px.len(), (w * h * 3) as usize);
            }
        }
        // The single-value series draws its markers.
        let px = cases[3].rgb(400, 300).unwrap();
        assert!(count(&px, c) > 0);
    }
}
