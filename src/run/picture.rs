//! The picture of a run's particles, as `picture.svg` and `picture.png`: fluid and outlet
//! particles coloured by speed (viridis), wall and inlet boundary particles (a body's surface
//! included) dark grey, wall and inlet dummies (a body's inside) light grey, non-finite
//! speeds red; axes in the case's length unit, the time in the title, and a colour bar with
//! its scale underneath. Frame, axes, text and colour bar are drawn by `plotters`
//! ([`crate::plot`], its bundled font); the particles are one layer of hard-edged discs of
//! fractional radius ([`Canvas`]: plotters' circles have whole-pixel radii), placed in the
//! plot area as a bitmap in the PNG and as an embedded PNG image in the SVG (plotters embeds
//! a bitmap in an SVG only through the `image` crate, which the tree does not otherwise
//! need; a circle element per particle would make the SVG of a large run tens of MB).

use crate::io::raster::{Canvas, Rgb};
use crate::io::write_atomic;
use crate::particles::{Kind, Particles};
use crate::plot::{
    draw_err, draw_title, encode_png, register_font, tick_format, PngBackend, FAMILY,
};
use crate::scheme::Simulation;
use base64::Engine;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::io;
use std::path::Path;

/// Write the picture of `sim` as `NAME.svg` and `NAME.png` under `dir` (see [`render`]),
/// each atomically; returns the two file names.
pub fn write(dir: &Path, name: &str, sim: &Simulation) -> io::Result<[String; 2]> {
    render(&sim.particles, sim.case.resolution.dx, sim.t)?.write(dir, name)
}

/// Width of the picture in pixels.
pub const WIDTH: u32 = 800;
/// Largest height of the plot area in pixels (tall domains get a narrower plot).
const MAX_PLOT_HEIGHT: f64 = 1200.0;
/// Margin around the plot, room for the y tick labels, the x tick labels, the title, and the
/// strip with the colour bar, in pixels.
const MARGIN: u32 = 12;
const Y_AREA: u32 = 56;
const X_AREA: u32 = 30;
const TITLE_H: u32 = 34;
const BAR_STRIP: u32 = 74;
const TEXT: f64 = 15.0;
const INK: RGBColor = RGBColor(34, 34, 34);

/// Viridis at 0, 1/8, ..., 1.
const VIRIDIS: [[f64; 3]; 9] = [
    [68.0, 1.0, 84.0],
    [71.0, 44.0, 122.0],
    [59.0, 81.0, 139.0],
    [44.0, 113.0, 142.0],
    [33.0, 144.0, 141.0],
    [39.0, 173.0, 129.0],
    [92.0, 200.0, 99.0],
    [170.0, 220.0, 50.0],
    [253.0, 231.0, 37.0],
];

/// Viridis colour of `s` in [0, 1] (clamped).
pub fn viridis(s: f64) -> [u8; 3] {
    let s = if s.is_finite() {
        s.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = s * (VIRIDIS.len() - 1) as f64;
    let k = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - k as f64;
    let mut c = [0u8; 3];
    for (ch, out) in c.iter_mut().enumerate() {
        *out = (VIRIDIS[k][ch] * (1.0 - f) + VIRIDIS[k + 1][ch] * f).round() as u8;
    }
    c
}

/// A number for the title, about 4 significant digits: `0.1235`, `1.500`, `12.35`,
/// `1.50e-5`.
fn label(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".into()
    } else if (1e-2..1.0).contains(&a) {
        format!("{v:.4}")
    } else if (1.0..10.0).contains(&a) {
        format!("{v:.3}")
    } else if (10.0..100.0).contains(&a) {
        format!("{v:.2}")
    } else if (100.0..1e4).contains(&a) {
        format!("{v:.0}")
    } else {
        format!("{v:.2e}")
    }
}

/// A drawn picture: SVG text and PNG bytes of the same figure.
pub struct Picture {
    pub svg: String,
    pub png: Vec<u8>,
    /// The PNG's pixels (8-bit RGB, row-major) and size, for tests.
    pub rgb: Vec<u8>,
    pub size: (u32, u32),
}

impl Picture {
    /// Write `NAME.svg` and `NAME.png` under `dir`, each atomically; returns the file names.
    pub fn write(&self, dir: &Path, name: &str) -> io::Result<[String; 2]> {
        let names = [format!("{name}.svg"), format!("{name}.png")];
        write_atomic(&dir.join(&names[0]), self.svg.as_bytes())?;
        write_atomic(&dir.join(&names[1]), &self.png)?;
        Ok(names)
    }
}

/// Where the particles go: the data ranges of the plot area and its size in pixels, equal
/// scales in x and y so that discs stay round.
struct Layout {
    x: (f64, f64),
    y: (f64, f64),
    plot: (u32, u32),
    scale: f64,
    height: u32,
}

impl Layout {
    fn new(bounds: (f64, f64, f64, f64)) -> Layout {
        let (xmin, xmax, ymin, ymax) = bounds;
        let (wx, wy) = ((xmax - xmin).max(1e-12), (ymax - ymin).max(1e-12));
        let plot_w = WIDTH - 2 * MARGIN - Y_AREA;
        let scale = (plot_w as f64 / wx).min(MAX_PLOT_HEIGHT / wy);
        let plot_h = ((wy * scale).ceil() as u32).max(1);
        // The plot area is plot_w x plot_h at this scale: centre the domain in it.
        let (cx, cy) = (0.5 * (xmin + xmax), 0.5 * (ymin + ymax));
        let (hx, hy) = (0.5 * plot_w as f64 / scale, 0.5 * plot_h as f64 / scale);
        Layout {
            x: (cx - hx, cx + hx),
            y: (cy - hy, cy + hy),
            plot: (plot_w, plot_h),
            scale,
            height: TITLE_H + 2 * MARGIN + plot_h + X_AREA + BAR_STRIP,
        }
    }
}

/// The particle layer: the plot area's pixels with the particles drawn.
fn layer(p: &Particles, dx: f64, lay: &Layout) -> (Canvas, f64) {
    let finite = |i: usize| p.x[i].is_finite() && p.y[i].is_finite();
    let mut cv = Canvas::filled(lay.plot.0, lay.plot.1, [255, 255, 255]);
    let speed = |i: usize| (p.u[i] * p.u[i] + p.v[i] * p.v[i]).sqrt();
    let vmax = (0..p.len())
        .filter(|&i| p.kind[i] == Kind::Fluid)
        .map(speed)
        .filter(|s| s.is_finite())
        .fold(0.0, f64::max);
    let r = (0.5 * dx * lay.scale).max(0.75);
    // Solid particles first, fluid on top.
    for pass in [
        Kind::WallDummy,
        Kind::InletDummy,
        Kind::Wall,
        Kind::InletBoundary,
        Kind::Fluid,
        Kind::Outlet,
    ] {
        for i in (0..p.len()).filter(|&i| p.kind[i] == pass && finite(i)) {
            let c: Rgb = match pass {
                Kind::WallDummy | Kind::InletDummy => [190, 190, 190],
                Kind::Wall | Kind::InletBoundary => [100, 100, 100],
                Kind::Fluid | Kind::Outlet => {
                    let s = speed(i);
                    if !s.is_finite() {
                        [230, 0, 0]
                    } else if vmax > 0.0 {
                        viridis(s / vmax)
                    } else {
                        viridis(0.0)
                    }
                }
            };
            let cx = (p.x[i] - lay.x.0) * lay.scale;
            let cy = (lay.y.1 - p.y[i]) * lay.scale;
            cv.disc(cx, cy, r, c);
        }
    }
    (cv, vmax)
}

/// Draw everything but the particles on `root`; `place` puts the particle layer at the
/// pixel position it is given (the plot area's top-left corner).
fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    lay: &Layout,
    vmax: f64,
    t: f64,
    place: impl FnOnce(&DrawingArea<DB, Shift>, (i32, i32)) -> io::Result<()>,
) -> io::Result<()>
where
    DB::ErrorType: 'static,
{
    register_font()?;
    root.fill(&WHITE).map_err(draw_err)?;
    let font = (FAMILY, TEXT).into_font().color(&INK);
    let (title, rest) = root.split_vertically(TITLE_H);
    let (main, bar) = rest.split_vertically(2 * MARGIN + lay.plot.1 + X_AREA);
    let caption = format!("t = {}: fluid coloured by speed |u|; walls grey", label(t));
    let title_font = (FAMILY, 1.15 * TEXT).into_font().color(&INK);
    draw_title(&title, &caption, &title_font, (WIDTH, TITLE_H))?;

    let mut chart = ChartBuilder::on(&main)
        .margin(MARGIN)
        .x_label_area_size(X_AREA)
        .y_label_area_size(Y_AREA)
        .build_cartesian_2d(lay.x.0..lay.x.1, lay.y.0..lay.y.1)
        .map_err(draw_err)?;
    let (px, py) = chart.plotting_area().get_pixel_range();
    place(root, (px.start, py.start))?;
    let (fx, fy) = (
        tick_format(lay.x.0, lay.x.1, 8),
        tick_format(lay.y.0, lay.y.1, 6),
    );
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(8)
        .y_labels(6)
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .label_style(font.clone())
        .axis_style(RGBColor(68, 68, 68))
        .draw()
        .map_err(draw_err)?;

    // The colour bar: 0 to the largest fluid speed.
    let hi = if vmax > 0.0 { vmax } else { 1.0 };
    let mut cb = ChartBuilder::on(&bar)
        .margin_left(MARGIN + Y_AREA + 80)
        .margin_right(MARGIN + 80)
        .margin_top(8)
        .margin_bottom(6)
        .x_label_area_size(46)
        .build_cartesian_2d(0.0..hi, 0.0..1.0)
        .map_err(draw_err)?;
    let n = 200;
    cb.draw_series((0..n).map(|k| {
        let (a, b) = (k as f64 / n as f64, (k + 1) as f64 / n as f64);
        let c = viridis(0.5 * (a + b));
        Rectangle::new(
            [(a * hi, 0.0), (b * hi, 1.0)],
            RGBColor(c[0], c[1], c[2]).filled(),
        )
    }))
    .map_err(draw_err)?;
    let fb = tick_format(0.0, hi, 6);
    cb.configure_mesh()
        .disable_mesh()
        .disable_y_axis()
        .x_labels(6)
        .x_label_formatter(&fb)
        .label_style(font.clone())
        .axis_desc_style(font)
        .x_desc("speed |u|")
        .axis_style(RGBColor(68, 68, 68))
        .draw()
        .map_err(draw_err)?;
    Ok(())
}

/// The picture of the particles at spacing `dx`, simulated time `t`.
pub fn render(p: &Particles, dx: f64, t: f64) -> io::Result<Picture> {
    let finite = |i: usize| p.x[i].is_finite() && p.y[i].is_finite();
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for i in (0..p.len()).filter(|&i| finite(i)) {
        xmin = xmin.min(p.x[i]);
        xmax = xmax.max(p.x[i]);
        ymin = ymin.min(p.y[i]);
        ymax = ymax.max(p.y[i]);
    }
    if xmin > xmax {
        (xmin, xmax, ymin, ymax) = (0.0, 1.0, 0.0, 1.0);
    }
    // Frame the fluid: its bounds widened by a fifth of its larger extent (at least
    // 4 dx), within the bounds of all particles; walls far from any fluid (a tall
    // tank's side walls above the water) would otherwise take most of the picture.
    let (mut fx0, mut fx1, mut fy0, mut fy1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for i in (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid && finite(i)) {
        fx0 = fx0.min(p.x[i]);
        fx1 = fx1.max(p.x[i]);
        fy0 = fy0.min(p.y[i]);
        fy1 = fy1.max(p.y[i]);
    }
    if fx0 <= fx1 {
        let m = (0.2 * (fx1 - fx0).max(fy1 - fy0)).max(if dx.is_finite() { 4.0 * dx } else { 0.0 });
        xmin = xmin.max(fx0 - m);
        xmax = xmax.min(fx1 + m);
        ymin = ymin.max(fy0 - m);
        ymax = ymax.min(fy1 + m);
    }
    let pad = if dx.is_finite() { 0.5 * dx } else { 0.0 };
    let lay = Layout::new((xmin - pad, xmax + pad, ymin - pad, ymax + pad));
    let (cv, vmax) = layer(p, dx, &lay);
    let size = (WIDTH, lay.height);

    let mut rgb = vec![255u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = PngBackend::new(&mut rgb, size).into_drawing_area();
        draw(&root, &lay, vmax, t, |root, pos| {
            let elem = BitMapElement::with_ref(pos, (cv.width(), cv.height()), cv.pixels())
                .ok_or_else(|| io::Error::other("particle layer of the wrong size"))?;
            root.draw(&elem).map_err(draw_err)
        })?;
        root.present().map_err(draw_err)?;
    }
    let png = encode_png(size.0, size.1, &rgb)?;

    let mut svg = String::new();
    let mut at = (0, 0);
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        draw(&root, &lay, vmax, t, |_, pos| {
            at = pos;
            Ok(())
        })?;
        root.present().map_err(draw_err)?;
    }
    let layer_png = encode_png(cv.width(), cv.height(), cv.pixels())?;
    let image = format!(
        "<image x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" href=\"data:image/png;base64,{}\"/>\n",
        at.0,
        at.1,
        cv.width(),
        cv.height(),
        base64::engine::general_purpose::STANDARD.encode(layer_png)
    );
    let end = svg
        .rfind("</svg>")
        .ok_or_else(|| io::Error::other("plotters wrote an SVG without </svg>"))?;
    svg.insert_str(end, &image);
    Ok(Picture {
        svg,
        png,
        rgb,
        size,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viridis_ends_and_clamping() {
        assert_eq!(viridis(0.0), [68, 1, 84]);
        assert_eq!(viridis(1.0), [253, 231, 37]);
        assert_eq!(viridis(-3.0), viridis(0.0));
        assert_eq!(viridis(7.0), viridis(1.0));
        assert_eq!(viridis(f64::NAN), viridis(0.0));
    }

    #[test]
    fn labels_have_about_four_significant_digits() {
        assert_eq!(label(0.0), "0");
        assert_eq!(label(1.0), "1.000");
        assert_eq!(label(0.123456), "0.1235");
        assert_eq!(label(12.3456), "12.35");
        assert_eq!(label(1.5e-5), "1.50e-5");
    }

    /// The picture comes as SVG and PNG of one size, 800 px wide; the particles are in both
    /// (the layer's pixels in the PNG, the layer embedded in the SVG); the title's text is
    /// drawn (dark pixels in the title strip, where nothing else is drawn); the SVG is the
    /// same for the same particles; empty and non-finite stores do not panic.
    #[test]
    fn renders_svg_and_png_with_particles_and_title() {
        let mut p = Particles::default();
        for k in 0..10 {
            let i = p.push(Kind::Fluid, k as f64 * 0.1, 0.0, 0.01, 0.13);
            p.u[i] = k as f64;
        }
        p.push(Kind::Wall, 0.0, -0.1, 0.01, 0.13);
        p.push(Kind::WallDummy, 0.0, -0.2, 0.01, 0.13);
        let pic = render(&p, 0.1, 0.5).unwrap();
        assert_eq!(&pic.png[..8], b"\x89PNG\r\n\x1a\n");
        assert_eq!(
            u32::from_be_bytes(pic.png[16..20].try_into().unwrap()),
            WIDTH
        );
        assert_eq!(pic.size.0, WIDTH);
        assert!(pic
            .svg
            .starts_with(&format!("<svg width=\"{WIDTH}\" height=\"{}\"", pic.size.1)));
        assert!(pic.svg.contains("<image x=") && pic.svg.contains("t = 0.5000"));
        assert!(pic.svg.trim_end().ends_with("</svg>"));
        let count = |c: [u8; 3]| pic.rgb.chunks(3).filter(|px| *px == c).count();
        // The fastest fluid particle (top of the scale) and the wall particle.
        assert!(count(viridis(1.0)) > 4, "no fluid particle drawn");
        assert!(count([100, 100, 100]) > 4, "no wall particle drawn");
        let w = WIDTH as usize;
        let dark_in_title = pic.rgb[..TITLE_H as usize * w * 3]
            .chunks(3)
            .filter(|px| px.iter().all(|&v| v < 128))
            .count();
        // A title of some 50 glyphs at 17 px: hundreds of dark pixels; a font that failed
        // to render would leave the strip white.
        assert!(
            dark_in_title > 200,
            "{dark_in_title} dark pixels in the title strip"
        );
        assert_eq!(render(&p, 0.1, 0.5).unwrap().svg, pic.svg);
        p.u[3] = f64::NAN;
        p.x[4] = f64::INFINITY;
        render(&p, 0.1, f64::NAN).unwrap();
        render(&Particles::default(), 0.1, 0.0).unwrap();
        // A wall far above the fluid (a tall tank's side wall) leaves the frame as it
        // was: the picture frames the fluid, not every particle.
        let mut tall = p.clone();
        tall.u[3] = 0.0;
        tall.x[4] = 0.4;
        tall.push(Kind::Wall, 0.0, 50.0, 0.01, 0.13);
        let framed = render(&tall, 0.1, 0.5).unwrap();
        tall.y.pop();
        tall.y.push(0.5); // beyond the margin (4 dx = 0.4) as well
        assert_eq!(framed.size, render(&tall, 0.1, 0.5).unwrap().size);
        if let Some(keep) = std::env::var_os("ISPH_SAMPLE_PICTURE") {
            pic.write(std::path::Path::new(&keep), "picture").unwrap();
        }
    }
}
