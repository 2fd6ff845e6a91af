//! Pictures of the free surface and the vorticity contours at chosen times
//! (`[output] snapshot_times`, on `[output] vorticity_grid`; like the paper's Figs. 14-22),
//! as `snapshots/t-<T>.svg` and `.png`, drawn by `plotters`.
//!
//! What is drawn, over the grid's rectangle at equal scales in x and y:
//! - the vorticity omega on the grid ([`vorticity::on_grid`]) as contour lines at
//!   omega = +-0.5, +-1, ..., +-5 ([`LEVELS`], in U/D), positive (anticlockwise) red, negative
//!   blue, solid, drawn only in the water (all four corners of a grid cell with phi >= 1/2);
//! - the water's edge as the phi = 1/2 contour of the same grid, in black: the free
//!   surface the elevation probes read ([`crate::diagnostics::surface`]), and beside the
//!   bed and the body, whose particles are not water, their outlines;
//! - each circular body as its outline.
//!
//! The contours are traced here by marching squares ([`contour_segments`]): plotters draws
//! lines but has no contouring, and the contouring crates (`contour`) bring geometry
//! crates the tree does not otherwise need for a few dozen lines of code.

use super::error::{IoContext, RunError};
use crate::config::Body;
use crate::diagnostics::surface::SURFACE_FRACTION;
use crate::diagnostics::vorticity::{self, GridField};
use crate::io::write_atomic;
use crate::plot::{
    draw_err, draw_title, encode_png, register_font, tick_format, PngBackend, FAMILY,
};
use crate::scheme::Simulation;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};

/// The directory of the pictures, in the output directory.
pub const DIR: &str = "snapshots";

/// Contour step of the vorticity, U/D, and the number of levels of each sign.
pub const LEVEL_STEP: f64 = 0.5;
pub const LEVELS: usize = 10;

/// Width of a picture, pixels.
const WIDTH: u32 = 900;
/// Largest height of the plot area, pixels.
const MAX_PLOT_HEIGHT: f64 = 700.0;
const MARGIN: u32 = 12;
const Y_AREA: u32 = 56;
const X_AREA: u32 = 34;
const TITLE_H: u32 = 34;
const TEXT: f64 = 15.0;
const INK: RGBColor = RGBColor(34, 34, 34);
const POSITIVE: RGBColor = RGBColor(200, 30, 30);
const NEGATIVE: RGBColor = RGBColor(30, 60, 200);

/// The times of `times` that the step from `t_before` to `t_now` reached (the first step
/// whose end is at or after each; 1e-12 slack as for the frames).
pub(super) fn due(times: &[f64], t_before: f64, t_now: f64) -> Vec<f64> {
    times
        .iter()
        .copied()
        .filter(|&t| t > t_before + 1e-12 && t <= t_now + 1e-12)
        .collect()
}

/// The file stem of the picture for time `t`: `t-<T>`, T as Rust writes it.
pub fn stem(t: f64) -> String {
    format!("t-{t}")
}

/// Remove every picture a run wrote (for `--force`).
pub(super) fn remove_all(out: &Path) -> Result<(), RunError> {
    let dir = out.join(DIR);
    let entries = match fs::read_dir(&dir) {
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
        other => other.at(&dir)?,
    };
    for entry in entries {
        let entry = entry.at(&dir)?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let ours = name.trim_start_matches('.').starts_with("t-")
            && (name.contains(".svg") || name.contains(".png"));
        if ours && entry.file_type().at(&dir)?.is_file() {
            fs::remove_file(entry.path()).at(&entry.path())?;
        }
    }
    Ok(())
}

/// Draw the picture of `sim` for the snapshot time `t` (the state is the one of the step
/// that reached it) into `out/snapshots/`; returns the SVG's path. Needs the case's
/// `vorticity_grid` (checked with the case).
pub(super) fn write(out: &Path, sim: &Simulation, t: f64) -> Result<PathBuf, RunError> {
    let dir = out.join(DIR);
    fs::create_dir_all(&dir).at(&dir)?;
    let svg_path = dir.join(format!("{}.svg", stem(t)));
    let Some(grid) = &sim.case.output.vorticity_grid else {
        return Ok(svg_path);
    };
    let lattice = vorticity::Lattice::of(grid);
    let field = vorticity::on_grid(&sim.particles, &sim.period, &lattice);
    let (svg, png) = render(&field, &sim.case.bodies, sim.t).at(&svg_path)?;
    write_atomic(&svg_path, svg.as_bytes()).at(&svg_path)?;
    let png_path = dir.join(format!("{}.png", stem(t)));
    write_atomic(&png_path, &png).at(&png_path)?;
    Ok(svg_path)
}

/// The segments of the contour `level` of `f` on the grid of `field` (x fastest), in
/// grid coordinates scaled to positions, by marching squares: each cell whose corners
/// straddle the level gets one segment (two at a saddle, split by the cell-centre mean)
/// between the edge crossings, placed by linear interpolation along each edge. Cells with
/// a non-finite corner, or (with `mask`) a corner outside the mask, are skipped.
pub fn contour_segments(
    field: &GridField,
    f: &[f64],
    level: f64,
    mask: Option<&dyn Fn(usize) -> bool>,
) -> Vec<[(f64, f64); 2]> {
    let lat = &field.lattice;
    let mut out = Vec::new();
    if lat.nx < 2 || lat.ny < 2 {
        return out;
    }
    for j in 0..lat.ny - 1 {
        for i in 0..lat.nx - 1 {
            // Corners anticlockwise from the lower left.
            let idx = [
                j * lat.nx + i,
                j * lat.nx + i + 1,
                (j + 1) * lat.nx + i + 1,
                (j + 1) * lat.nx + i,
            ];
            let v = idx.map(|k| f[k]);
            if v.iter().any(|x| !x.is_finite()) || mask.is_some_and(|m| !idx.iter().all(|&k| m(k)))
            {
                continue;
            }
            let pos =
                [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)].map(|(a, b)| lat.point(a, b));
            let above = v.map(|x| x >= level);
            // The crossing on edge e (corners e and e + 1).
            let cross = |e: usize| {
                let (a, b) = (e, (e + 1) % 4);
                let s = (level - v[a]) / (v[b] - v[a]);
                (
                    pos[a][0] + s * (pos[b][0] - pos[a][0]),
                    pos[a][1] + s * (pos[b][1] - pos[a][1]),
                )
            };
            let edges: Vec<usize> = (0..4).filter(|&e| above[e] != above[(e + 1) % 4]).collect();
            match edges.len() {
                2 => out.push([cross(edges[0]), cross(edges[1])]),
                4 => {
                    // A saddle: corners 0 and 2 on one side, 1 and 3 on the other. If the
                    // centre is on corner 0's side, 0 and 2 are joined through it, and the
                    // segments cut off corners 1 and 3; else they cut off 0 and 2.
                    let centre = 0.25 * v.iter().sum::<f64>() >= level;
                    if centre == above[0] {
                        out.push([cross(0), cross(1)]);
                        out.push([cross(2), cross(3)]);
                    } else {
                        out.push([cross(3), cross(0)]);
                        out.push([cross(1), cross(2)]);
                    }
                }
                _ => {}
            }
        }
    }
    out
}

/// Pixel layout: the grid's rectangle at equal scales.
struct Layout {
    x: (f64, f64),
    y: (f64, f64),
    height: u32,
}

impl Layout {
    fn new(field: &GridField) -> Layout {
        let lat = &field.lattice;
        let x = (
            lat.origin[0],
            lat.point(lat.nx - 1, 0)[0].max(lat.origin[0] + 1e-12),
        );
        let y = (
            lat.origin[1],
            lat.point(0, lat.ny - 1)[1].max(lat.origin[1] + 1e-12),
        );
        let plot_w = (WIDTH - 2 * MARGIN - Y_AREA) as f64;
        let scale = (plot_w / (x.1 - x.0)).min(MAX_PLOT_HEIGHT / (y.1 - y.0));
        // Centre the rectangle in a plot area plot_w wide.
        let (cx, hx) = (0.5 * (x.0 + x.1), 0.5 * plot_w / scale);
        let plot_h = ((y.1 - y.0) * scale).ceil() as u32;
        Layout {
            x: (cx - hx, cx + hx),
            y,
            height: TITLE_H + 2 * MARGIN + plot_h.max(1) + X_AREA,
        }
    }
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    lay: &Layout,
    field: &GridField,
    bodies: &[Body],
    t: f64,
) -> io::Result<()>
where
    DB::ErrorType: 'static,
{
    register_font()?;
    root.fill(&WHITE).map_err(draw_err)?;
    let (title, main) = root.split_vertically(TITLE_H);
    let caption = format!(
        "t = {t:.2}: vorticity ±{LEVEL_STEP}, ±{}, … ±{} (red > 0, blue < 0); free surface black",
        2.0 * LEVEL_STEP,
        LEVELS as f64 * LEVEL_STEP
    );
    let title_font = (FAMILY, 1.1 * TEXT).into_font().color(&INK);
    draw_title(&title, &caption, &title_font, (WIDTH, TITLE_H))?;
    let mut chart = ChartBuilder::on(&main)
        .margin(MARGIN)
        .x_label_area_size(X_AREA)
        .y_label_area_size(Y_AREA)
        .build_cartesian_2d(lay.x.0..lay.x.1, lay.y.0..lay.y.1)
        .map_err(draw_err)?;
    let (fx, fy) = (
        tick_format(lay.x.0, lay.x.1, 10),
        tick_format(lay.y.0, lay.y.1, 6),
    );
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(10)
        .y_labels(6)
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .label_style((FAMILY, TEXT).into_font().color(&INK))
        .axis_style(RGBColor(68, 68, 68))
        .draw()
        .map_err(draw_err)?;
    let water = |k: usize| field.phi[k] >= SURFACE_FRACTION;
    for n in 1..=LEVELS {
        for (sign, colour) in [(1.0, POSITIVE), (-1.0, NEGATIVE)] {
            let level = sign * n as f64 * LEVEL_STEP;
            let segs = contour_segments(field, &field.omega, level, Some(&water));
            chart
                .draw_series(
                    segs.into_iter()
                        .map(|s| PathElement::new(s.to_vec(), colour.stroke_width(1))),
                )
                .map_err(draw_err)?;
        }
    }
    let surface = contour_segments(field, &field.phi, SURFACE_FRACTION, None);
    chart
        .draw_series(
            surface
                .into_iter()
                .map(|s| PathElement::new(s.to_vec(), BLACK.stroke_width(2))),
        )
        .map_err(draw_err)?;
    for body in bodies {
        let Body::Circle { centre, diameter } = body;
        let outline: Vec<(f64, f64)> = (0..=180)
            .map(|k| {
                let a = k as f64 * std::f64::consts::PI / 90.0;
                (
                    centre[0] + 0.5 * diameter * a.cos(),
                    centre[1] + 0.5 * diameter * a.sin(),
                )
            })
            .filter(|&(x, y)| x >= lay.x.0 && x <= lay.x.1 && y >= lay.y.0 && y <= lay.y.1)
            .collect();
        chart
            .draw_series(std::iter::once(PathElement::new(
                outline,
                RGBColor(90, 90, 90).stroke_width(2),
            )))
            .map_err(draw_err)?;
    }
    Ok(())
}

/// The picture of `field` with the outlines of `bodies` at time `t`: SVG text and PNG
/// bytes of the same figure.
pub fn render(field: &GridField, bodies: &[Body], t: f64) -> io::Result<(String, Vec<u8>)> {
    let lay = Layout::new(field);
    let size = (WIDTH, lay.height);
    let mut rgb = vec![255u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = PngBackend::new(&mut rgb, size).into_drawing_area();
        draw(&root, &lay, field, bodies, t)?;
        root.present().map_err(draw_err)?;
    }
    let png = encode_png(size.0, size.1, &rgb)?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        draw(&root, &lay, field, bodies, t)?;
        root.present().map_err(draw_err)?;
    }
    Ok((svg, png))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diagnostics::vorticity::Lattice;

    fn field(nx: usize, ny: usize, f: impl Fn(f64, f64) -> f64) -> GridField {
        let lattice = Lattice {
            origin: [-1.0, -1.0],
            spacing: 2.0 / (nx - 1) as f64,
            nx,
            ny,
        };
        let omega: Vec<f64> = (0..lattice.len())
            .map(|k| {
                let [x, y] = lattice.point(k % nx, k / nx);
                f(x, y)
            })
            .collect();
        GridField {
            lattice,
            phi: vec![1.0; omega.len()],
            omega,
        }
    }

    /// The contour of a linear field is its level line exactly (linear interpolation along
    /// the edges is exact there): f = x + 2y at level 0.3, every end point on x + 2y = 0.3
    /// to rounding, one segment per crossed cell. A circle f = x^2 + y^2 at level 0.5: the
    /// end points lie within the interpolation error of the radius (f'' h^2 / 8 over f' on
    /// a grid of spacing h = 0.05: 1e-3 relative), and the segments close around it
    /// (total length 2 pi r to 0.5%).
    #[test]
    fn contours_of_a_plane_and_a_circle() {
        let g = field(41, 41, |x, y| x + 2.0 * y);
        let segs = contour_segments(&g, &g.omega, 0.3, None);
        assert!(!segs.is_empty());
        for s in &segs {
            for &(x, y) in s {
                assert!((x + 2.0 * y - 0.3).abs() < 1e-12, "({x}, {y})");
            }
        }
        let g = field(41, 41, |x, y| x * x + y * y);
        let r = 0.5f64.sqrt();
        let segs = contour_segments(&g, &g.omega, 0.5, None);
        let mut length = 0.0;
        for s in &segs {
            for &(x, y) in s {
                assert!(
                    ((x * x + y * y).sqrt() - r).abs() < 1e-3 * r * 2.0,
                    "({x}, {y})"
                );
            }
            length += ((s[1].0 - s[0].0).powi(2) + (s[1].1 - s[0].1).powi(2)).sqrt();
        }
        let circ = 2.0 * std::f64::consts::PI * r;
        assert!(
            (length - circ).abs() < 5e-3 * circ,
            "{length} against {circ}"
        );
        // A mask that excludes everything, and NaN corners, leave nothing.
        assert!(contour_segments(&g, &g.omega, 0.5, Some(&|_| false)).is_empty());
        let nan = field(5, 5, |_, _| f64::NAN);
        assert!(contour_segments(&nan, &nan.omega, 0.0, None).is_empty());
    }

    /// A saddle cell (corners 1, -1, 1, -1 around it; stored x fastest) gives two segments.
    #[test]
    fn a_saddle_gives_two_segments() {
        let g = GridField {
            lattice: Lattice {
                origin: [0.0, 0.0],
                spacing: 1.0,
                nx: 2,
                ny: 2,
            },
            omega: vec![1.0, -1.0, -1.0, 1.0],
            phi: vec![1.0; 4],
        };
        let segs = contour_segments(&g, &g.omega, 0.1, None);
        assert_eq!(segs.len(), 2);
    }

    /// The picture comes as SVG and PNG; the contours are drawn in both colours; the same
    /// field gives the same SVG.
    #[test]
    fn renders_contours_in_both_colours() {
        let g = field(61, 31, |x, y| 4.0 * (3.0 * x).sin() * (2.0 * y).cos());
        let bodies = [Body::Circle {
            centre: [0.0, 0.0],
            diameter: 0.5,
        }];
        let (svg, png) = render(&g, &bodies, 12.5).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        assert!(svg.contains("t = 12.50"));
        assert!(
            svg.contains("#C81E1E") && svg.contains("#1E3CC8"),
            "both signs drawn"
        );
        assert_eq!(render(&g, &bodies, 12.5).unwrap().0, svg);
    }

    #[test]
    fn due_times_and_stems() {
        assert_eq!(due(&[0.0, 1.0, 2.0, 2.5], 0.9, 2.0), vec![1.0, 2.0]);
        assert!(due(&[1.0], 1.0, 1.5).is_empty());
        assert_eq!(stem(12.5), "t-12.5");
        assert_eq!(stem(200.0), "t-200");
    }
}
