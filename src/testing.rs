//! Case texts shared by the tests, benches and examples: one place that writes the small
//! free-surface tank and the fluid-filled channel they run, so each target states only
//! what differs (size, spacing, step limit) and appends the tables it needs.
//!
//! Here, and not in `tests/`, because benches, examples and the library's own unit tests
//! can reach only the library. Not part of the solver's interface.

/// A free-surface tank: walls left, right and bottom, the top open; gravity [0, -1],
/// Re = 100 and a hydrostatic start; fluid from the floor up to `depth`.
///
/// [`Tank::toml`] writes one key a line, in a fixed order: `dx` is on line 17, `t_end` on
/// line 19 and `max_steps` (when given) on line 20, and tables appended to the text start
/// on the next line. Tests of error positions rely on these line numbers.
#[derive(Clone, Copy, Debug)]
pub struct Tank<'a> {
    /// The case name.
    pub name: &'a str,
    /// The domain and the fluid span x = [0, width].
    pub width: f64,
    /// The domain spans y = [0, height].
    pub height: f64,
    /// The fluid spans y = [0, depth].
    pub depth: f64,
    /// The particle spacing.
    pub dx: f64,
    /// The end time.
    pub t_end: f64,
    /// `time.max_steps`, if any.
    pub max_steps: Option<u64>,
}

impl Tank<'_> {
    /// The case file text, ending with the `[time]` table.
    pub fn toml(&self) -> String {
        let Tank {
            name,
            width,
            height,
            depth,
            dx,
            t_end,
            max_steps,
        } = *self;
        let mut text = format!(
            r#"name = "{name}"
[domain]
x = [0.0, {width:?}]
y = [0.0, {height:?}]
left = "wall"
right = "wall"
bottom = "wall"
top = "open"
[[fluid]]
x = [0.0, {width:?}]
y = [0.0, {depth:?}]
[physics]
re = 100.0
gravity = [0.0, -1.0]
initial_pressure = "hydrostatic"
[resolution]
dx = {dx:?}
[time]
t_end = {t_end:?}
"#
        );
        if let Some(n) = max_steps {
            text += &format!("max_steps = {n}\n");
        }
        text
    }
}

/// A collapsing column (a small dam break): fluid 0.5 wide and 1 high at the left of a
/// tank 1.5 wide and 1.2 high (walls left, right and bottom, open top), g = 1, Re = 1000,
/// at spacing `dx`, t_end = 1. Its fluid runs along the bed within a few tens of steps.
pub fn collapsing_column(dx: f64) -> String {
    format!(
        r#"name = "column"
[domain]
x = [0.0, 1.5]
y = [0.0, 1.2]
left = "wall"
right = "wall"
bottom = "wall"
top = "open"
[[fluid]]
x = [0.0, 0.5]
y = [0.0, 1.0]
[physics]
re = 1000.0
gravity = [0.0, -1.0]
[resolution]
dx = {dx:?}
[time]
t_end = 1.0
"#
    )
}

/// An open channel `length` long with fluid 1 deep over a bed (inlet left, outlet
/// right, bottom wall, free surface, domain 1.5 high), Re = 100, g = 1, hydrostatic
/// pressure, at rest or (`uniform_start`) at the inlet velocity, dx = 0.1, t_end = 1;
/// `tables` (the `[inlet]` table, and `[outlet]` if wanted) follow.
pub fn open_channel(length: f64, uniform_start: bool, tables: &str) -> String {
    let start = if uniform_start {
        "initial_velocity = \"uniform\"\n"
    } else {
        ""
    };
    format!(
        r#"name = "channel"
[domain]
x = [0.0, {length:?}]
y = [0.0, 1.5]
left = "inlet"
right = "outlet"
bottom = "wall"
top = "open"
[[fluid]]
x = [0.0, {length:?}]
y = [0.0, 1.0]
[physics]
re = 100.0
gravity = [0.0, -1.0]
{start}initial_pressure = "hydrostatic"
[resolution]
dx = 0.1
[time]
t_end = 1.0
{tables}"#
    )
}

/// The tank of the benchmarks (benches/step.rs, examples/timing.rs and the algebraic
/// multigrid tests): fluid 2 x 1 in a domain 1.5 high, `per_unit` particles per unit
/// length, so (2 per_unit) x per_unit fluid particles; t_end = 1.
pub fn benchmark_tank(name: &str, per_unit: usize) -> Tank<'_> {
    Tank {
        name,
        width: 2.0,
        height: 1.5,
        depth: 1.0,
        dx: 1.0 / per_unit as f64,
        t_end: 1.0,
        max_steps: None,
    }
}

/// A rectangle filled with fluid, the free surface off: with an `inlet` velocity, an
/// inlet on the left (and a uniform start at that velocity) and an outlet at p = 0 on the
/// right, else walls; `sides` on the bottom and top; optionally a cylinder at the origin.
#[derive(Clone, Copy, Debug)]
pub struct Channel<'a> {
    /// The case name.
    pub name: &'a str,
    /// The domain and the fluid span `x`.
    pub x: [f64; 2],
    /// The domain and the fluid span `y`.
    pub y: [f64; 2],
    /// `Some(u)`: the left side an inlet at speed `u`, the right an outlet; `None`: walls.
    pub inlet: Option<f64>,
    /// The kind of the bottom and top sides (`"wall"` or `"periodic"`).
    pub sides: &'a str,
    /// The diameter of a circle centred at the origin, if any.
    pub cylinder: Option<f64>,
    /// The Reynolds number.
    pub re: f64,
    /// The particle spacing.
    pub dx: f64,
    /// The end time.
    pub t_end: f64,
    /// `time.max_steps`, if any.
    pub max_steps: Option<u64>,
}

impl Channel<'_> {
    /// The stream of `verification/stagnation.rs` (a uniform stream from an inlet at
    /// `x0`, periodic sides 4.2 apart, onto a cylinder D = 1 at the origin, Re = 180,
    /// dx = 0.2) to `t_end`; also `examples/rhie_chow_residual.rs`'s.
    pub fn stagnation_stream(x0: f64, t_end: f64) -> Channel<'static> {
        Channel {
            name: "stagnation",
            x: [x0, 8.0],
            y: [-2.1, 2.1],
            inlet: Some(1.0),
            sides: "periodic",
            cylinder: Some(1.0),
            re: 180.0,
            dx: 0.2,
            t_end,
            max_steps: None,
        }
    }

    /// The case file text, ending with the `[free_surface]` table.
    pub fn toml(&self) -> String {
        let Channel {
            name,
            x: [x0, x1],
            y: [y0, y1],
            inlet,
            sides,
            cylinder,
            re,
            dx,
            t_end,
            max_steps,
        } = *self;
        let (left, right) = match inlet {
            Some(_) => ("inlet", "outlet"),
            None => ("wall", "wall"),
        };
        let mut text = format!(
            r#"name = "{name}"
[domain]
x = [{x0:?}, {x1:?}]
y = [{y0:?}, {y1:?}]
left = "{left}"
right = "{right}"
bottom = "{sides}"
top = "{sides}"
[[fluid]]
x = [{x0:?}, {x1:?}]
y = [{y0:?}, {y1:?}]
"#
        );
        if let Some(d) = cylinder {
            text +=
                &format!("[[body]]\nshape = \"circle\"\ncentre = [0.0, 0.0]\ndiameter = {d:?}\n");
        }
        text += &format!("[physics]\nre = {re:?}\n");
        if inlet.is_some() {
            text += "initial_velocity = \"uniform\"\n";
        }
        text += &format!("[resolution]\ndx = {dx:?}\n[time]\nt_end = {t_end:?}\n");
        if let Some(n) = max_steps {
            text += &format!("max_steps = {n}\n");
        }
        if let Some(u) = inlet {
            text += &format!("[inlet]\nvelocity = {u:?}\n[outlet]\npressure = \"zero\"\n");
        }
        text + "[free_surface]\nenabled = false\n"
    }
}

/// The wave-absorption channel (issue 11; `scheme::absorption`): the [`open_channel`]
/// `length` long, still, with a fixed inlet level, Re = 1000, spacing `dx`, to `t_end`,
/// and absorption layers `inlet_layer` and `outlet_layer` long (0: none; `outlet_keys`
/// is appended inside the outlet's absorption table, e.g. `, velocity = false`). Lay the
/// pulse with [`long_wave_pulse`].
pub fn wave_channel(
    length: f64,
    dx: f64,
    [inlet_layer, outlet_layer]: [f64; 2],
    outlet_keys: &str,
    t_end: f64,
) -> crate::config::Case {
    let tables = format!(
        "[inlet]\nvelocity = 0.0\nmoving_level = false\n\
         absorption = {{ length = {inlet_layer:?} }}\n\
         [outlet]\nabsorption = {{ length = {outlet_layer:?}{outlet_keys} }}\n"
    );
    let mut case = crate::config::parse_case(&open_channel(length, false, &tables), "wave.toml")
        .expect("the wave channel is a valid case");
    case.physics.re = 1000.0;
    case.resolution.dx = dx;
    case.time.t_end = t_end;
    case
}

/// A right-going long-wave pulse on still water of depth 1 (g = 1) laid out in `p`: the
/// elevation eta(x) = `amplitude` exp(-((x - `centre`) / `width`)^2), made by stretching
/// each fluid column by 1 + eta (as the standing wave's `surface_wave` does), the
/// pressure hydrostatic under the stretched top row (`top`, the still top row's y), and
/// the velocity u = eta sqrt(g / d) of a long wave moving right (linear shallow water).
pub fn long_wave_pulse(
    p: &mut crate::particles::Particles,
    top: f64,
    [amplitude, width, centre]: [f64; 3],
) {
    for i in 0..p.len() {
        if p.kind[i] != crate::particles::Kind::Fluid {
            continue;
        }
        let eta = amplitude * (-((p.x[i] - centre) / width).powi(2)).exp();
        let stretch = 1.0 + eta;
        p.y[i] *= stretch;
        p.p[i] = top * stretch - p.y[i];
        p.u[i] = eta;
    }
}

/// Runs the [`wave_channel`] `case` with the [`long_wave_pulse`] `pulse` to its t_end and
/// returns the surface elevation at each of `probes` (`diagnostics::surface`, less the
/// still surface that the unperturbed channel gives there) at t = 0, `every`, 2 `every`,
/// ...: `out[k][j]` at time k `every` and probe j, interpolated linearly between the
/// steps on either side, so that runs with other step sequences compare at the same
/// instants.
pub fn wave_channel_series(
    case: crate::config::Case,
    pulse: [f64; 3],
    probes: &[f64],
    every: f64,
) -> Vec<Vec<f64>> {
    use crate::diagnostics::surface::surface_heights;
    use crate::scheme::{Order, Simulation};
    let dx = case.resolution.dx;
    let t_end = case.time.t_end;
    let mut p = crate::setup::build(&case);
    let still = surface_heights(&p, &crate::setup::periodicity(&case), probes);
    long_wave_pulse(&mut p, 1.0 - 0.5 * dx, pulse);
    let mut sim = Simulation::from_state(case, p, 0.0, 0, 0.0);
    sim.refresh_neighbours(Order::Reorder);
    sim.detect_free_surface();
    sim.initial_dt = sim.time_step();
    let eta = |sim: &Simulation| -> Vec<f64> {
        let h = surface_heights(&sim.particles, &sim.period, probes);
        h.iter().zip(&still).map(|(h, s)| h - s).collect()
    };
    let mut out = vec![eta(&sim)];
    let (mut t0, mut e0) = (sim.t, out[0].clone());
    while sim.t < t_end {
        sim.advance().expect("the wave channel runs");
        let e1 = eta(&sim);
        while (out.len() as f64) * every <= sim.t.min(t_end) {
            let w = (out.len() as f64 * every - t0) / (sim.t - t0);
            out.push(e0.iter().zip(&e1).map(|(a, b)| a + (b - a) * w).collect());
        }
        (t0, e0) = (sim.t, e1);
    }
    out
}
