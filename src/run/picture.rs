//! A PNG of the particles: fluid and outlet particles coloured by speed (viridis), wall and
//! inlet boundary particles (a body's surface included) dark grey, wall and inlet dummies
//! (a body's inside) light grey, non-finite speeds red; a colour bar with its range
//! underneath. Drawn on a [`Canvas`] in the
//! [`Font::Tiny`] font.

use crate::io::raster::{Canvas, Font};
use crate::io::write_atomic;
use crate::particles::{Kind, Particles};
use crate::scheme::Simulation;
use std::io;
use std::path::Path;

/// Render the particles of `sim` as `picture.png` at `path` (see [`render`]), atomically.
pub(super) fn write(path: &Path, sim: &Simulation) -> io::Result<()> {
    let bytes = render(&sim.particles, sim.case.resolution.dx, sim.t)?;
    write_atomic(path, &bytes)
}

/// Width of the picture in pixels.
pub const WIDTH: u32 = 800;
/// Largest height of the plot area in pixels (tall domains get a narrower plot).
const MAX_PLOT_HEIGHT: f64 = 1200.0;
const MARGIN: u32 = 20;
const BAR_HEIGHT: u32 = 14;
/// Glyphs ([`Font::Tiny`], 3 x 5) are drawn at SCALE x SCALE pixels per cell.
const SCALE: u32 = 2;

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

/// A number for the colour bar in the glyph set of [`Font::Tiny`], about 4 significant digits:
/// `0.1235`, `1.500`, `12.35`, `1.50E-5`.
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
        format!("{v:.2e}").to_uppercase()
    }
}

/// PNG bytes of the particles at spacing `dx`, simulated time `t`.
pub fn render(p: &Particles, dx: f64, t: f64) -> io::Result<Vec<u8>> {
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
    let pad = 0.5 * dx;
    let (xmin, xmax, ymin, ymax) = (xmin - pad, xmax + pad, ymin - pad, ymax + pad);
    let (wx, wy) = ((xmax - xmin).max(1e-12), (ymax - ymin).max(1e-12));
    let plot_w = (WIDTH - 2 * MARGIN) as f64;
    let scale = (plot_w / wx).min(MAX_PLOT_HEIGHT / wy);
    let plot_h = (wy * scale).ceil() as u32;
    let off_x = MARGIN as f64 + 0.5 * (plot_w - wx * scale);
    let bar_top = MARGIN + plot_h + 12;
    let text_top = bar_top + BAR_HEIGHT + 6;
    let height = text_top + Font::Tiny.cap_height() * SCALE + MARGIN;
    let mut cv = Canvas::new(WIDTH, height);

    let speed = |i: usize| (p.u[i] * p.u[i] + p.v[i] * p.v[i]).sqrt();
    let vmax = (0..p.len())
        .filter(|&i| p.kind[i] == Kind::Fluid)
        .map(speed)
        .filter(|s| s.is_finite())
        .fold(0.0, f64::max);
    let r = (0.5 * dx * scale).max(0.75);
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
            let c = match pass {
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
            let cx = off_x + (p.x[i] - xmin) * scale;
            let cy = MARGIN as f64 + (ymax - p.y[i]) * scale;
            cv.disc(cx, cy, r, c);
        }
    }

    // Colour bar with 0 and the maximum speed at its ends.
    let (bar_x0, bar_x1) = (MARGIN + 60, WIDTH - MARGIN - 60);
    for x in bar_x0..bar_x1 {
        let c = viridis((x - bar_x0) as f64 / (bar_x1 - bar_x0 - 1) as f64);
        for y in bar_top..bar_top + BAR_HEIGHT {
            cv.set(x as i64, y as i64, c);
        }
    }
    let ink = [0, 0, 0];
    let text = |cv: &mut Canvas, x: u32, y: u32, s: &str| {
        cv.text(x as i64, y as i64, s, Font::Tiny, SCALE, ink);
    };
    let width = |s: &str| Font::Tiny.text_width(s, SCALE);
    let lo = "0";
    text(&mut cv, bar_x0 - width(lo) - 8, bar_top + 2, lo);
    text(&mut cv, bar_x1 + 8, bar_top + 2, &label(vmax));
    let caption = format!("SPEED   T={}", label(t));
    text(&mut cv, (WIDTH - width(&caption)) / 2, text_top, &caption);
    cv.encode_png()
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
    fn labels_use_the_glyph_set() {
        assert_eq!(label(0.0), "0");
        assert_eq!(label(1.0), "1.000");
        assert_eq!(label(0.123456), "0.1235");
        assert_eq!(label(12.3456), "12.35");
        assert_eq!(label(1.5e-5), "1.50E-5");
        for v in [0.0, 1.0, 0.123456, 1.5e-5, 123456.0, -2.0] {
            for c in label(v).chars() {
                assert!(Font::Tiny.has_glyph(c), "no glyph for {c:?} in {v}");
            }
        }
    }

    /// The picture is a PNG 800 px wide; empty and non-finite stores do not panic.
    #[test]
    fn renders_png() {
        let mut p = Particles::default();
        for k in 0..10 {
            let i = p.push(Kind::Fluid, k as f64 * 0.1, 0.0, 0.01, 0.13);
            p.u[i] = k as f64;
        }
        p.push(Kind::Wall, 0.0, -0.1, 0.01, 0.13);
        p.push(Kind::WallDummy, 0.0, -0.2, 0.01, 0.13);
        let bytes = render(&p, 0.1, 0.5).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), WIDTH);
        p.u[3] = f64::NAN;
        p.x[4] = f64::INFINITY;
        render(&p, 0.1, f64::NAN).unwrap();
        render(&Particles::default(), 0.1, 0.0).unwrap();
    }
}
