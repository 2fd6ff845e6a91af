// Compressed-row neighbour lists from the cell grid of binning.rs: the CPU's
// neighbours::build_lists (paper section 2.10), row i = the pairs of particle i in the
// CPU's visiting order (CellGrid::for_each_near: cells oy = -1..1, ox = -1..1 around
// i's cell, each cell's particles in `order`), self excluded, j kept when
// |x_ij| < 2 h_ij with h_ij = (h_i + h_j)/2 (kernel::pair_h) and x_ij the minimum image
// (Periodicity::min_image). Two passes: list_count writes row i's pair count to
// counts[i + 1] (the inclusive scan of counts, scan.wgsl, is the row pointer), list_fill
// writes the pairs in the layout of common.wgsl: nbr[k] = j, pair[3k..3k+3] =
// (dx, dy, F) with F = kernel::f(|x_ij|, h_ij).
//
// geom = (x0, y0, cell_w, cell_h, period_x, period_y) (the periods only where that axis
// is periodic), dims = (nx, ny, periodic_x, periodic_y).
//
// This file is the prelude of both passes; lists.rs appends list_count.wgsl or
// list_fill.wgsl, each of which defines write_pair (a no-op when counting) and its entry
// point, so that both passes run this one `visit` and cannot disagree.
@group(0) @binding(0) var<storage, read> x: array<f64>;
@group(0) @binding(1) var<storage, read> y: array<f64>;
@group(0) @binding(2) var<storage, read> h: array<f64>;
@group(0) @binding(3) var<storage, read> geom: array<f64>;
@group(0) @binding(4) var<storage, read> dims: array<u32>;
@group(0) @binding(5) var<storage, read> start: array<u32>;
@group(0) @binding(6) var<storage, read> order: array<u32>;

// kernel::SUPPORT and the Wendland C2 constants of kernel::f.
const SUPPORT: f64 = 2.0lf;
const PI: f64 = 3.141592653589793lf;

// Rust's f64::round: half away from zero (WGSL's round() goes to even). t - trunc(t)
// is exact, so the comparison with 0.5 is too.
fn round_away(t: f64) -> f64 {
    let r = trunc(t);
    if abs(t - r) >= 0.5lf {
        return r + sign(t);
    }
    return r;
}

// Periodicity::min_image along one axis of period l (periodic when l > 0).
fn min_image(d: f64, l: f64) -> f64 {
    if l > 0.0lf {
        return d - l * round_away(d / l);
    }
    return d;
}

// kernel::f(r, h) = 5 alpha (1 - q/2)^3 / h^2, alpha = 7 / (4 pi h^2), zero for q >= 2,
// in the CPU's order of operations.
fn kernel_f(r: f64, hh: f64) -> f64 {
    let q = r / hh;
    if q >= SUPPORT {
        return 0.0lf;
    }
    let a = 7.0lf / (4.0lf * PI * hh * hh);
    let t = 1.0lf - 0.5lf * q;
    return 5.0lf * a * t * t * t / (hh * hh);
}

// CellGrid::near_coords along one axis: floor((v - v0) / w), clamped to the grid when
// periodic; unclamped otherwise (clamped here to -2 .. n + 1, which visits the same
// cells: none beyond one cell outside). NaN gives 0, as Rust's `as isize`.
fn near_axis(v: f64, v0: f64, w: f64, n: u32, periodic: bool) -> i32 {
    let c = floor((v - v0) / w);
    if c != c {
        return 0;
    }
    if periodic {
        return i32(clamp(c, 0.0lf, f64(n - 1u)));
    }
    return i32(clamp(c, -2.0lf, f64(n) + 1.0lf));
}

// neighbours::wrap_index: the cell index along one axis, or -1 for none.
fn wrap(c: i32, n: u32, periodic: bool) -> i32 {
    let ni = i32(n);
    if c >= 0 && c < ni {
        return c;
    }
    if periodic {
        return ((c % ni) + ni) % ni;
    }
    return -1;
}

// Visit the candidates of particle i; with `fill`, write them from slot k0 on; returns
// the number of pairs. (One function for both passes: they must agree exactly.)
fn visit(i: u32, fill: bool, k0: u32) -> u32 {
    let xi = x[i];
    let yi = y[i];
    let hi = h[i];
    let nx = dims[0];
    let ny = dims[1];
    let px = dims[2] != 0u;
    let py = dims[3] != 0u;
    let lx = select(0.0lf, geom[4], px);
    let ly = select(0.0lf, geom[5], py);
    let cx = near_axis(xi, geom[0], geom[2], nx, px);
    let cy = near_axis(yi, geom[1], geom[3], ny, py);
    var k = k0;
    for (var oy = -1; oy <= 1; oy++) {
        let yy = wrap(cy + oy, ny, py);
        if yy < 0 {
            continue;
        }
        for (var ox = -1; ox <= 1; ox++) {
            let xx = wrap(cx + ox, nx, px);
            if xx < 0 {
                continue;
            }
            let c = u32(yy) * nx + u32(xx);
            for (var s = start[c]; s < start[c + 1u]; s++) {
                let j = order[s];
                if j == i {
                    continue;
                }
                let dx = min_image(x[j] - xi, lx);
                let dy = min_image(y[j] - yi, ly);
                let hij = 0.5lf * (hi + h[j]);
                let r2 = dx * dx + dy * dy;
                let sup = SUPPORT * hij;
                if r2 < sup * sup {
                    if fill {
                        write_pair(k, j, dx, dy, kernel_f(sqrt(r2), hij));
                    }
                    k++;
                }
            }
        }
    }
    return k - k0;
}
