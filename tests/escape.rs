//! A fluid particle that crosses a wall stops the run (StepError::Escaped), and the
//! message names the wall it crossed: left, right, bottom, or a body. One that leaves
//! through an open side is removed and counted, and the run goes on (issue 8).

use isph::config::parse_case;
use isph::particles::Kind;
use isph::scheme::{Simulation, StepError};

/// A tank 1 x 1.5 (walls left, right and bottom, open top), fluid `depth` deep, dx = 0.1,
/// with an optional cylinder.
fn tank(depth: f64, body: &str) -> Simulation {
    tank_with(depth, 100.0, 1e-4, body)
}

/// As [`tank`], at Reynolds number `re` with the fixed time step `dt`.
fn tank_with(depth: f64, re: f64, dt: f64, body: &str) -> Simulation {
    let text = format!(
        r#"name = "escape"
[domain]
x = [0.0, 1.0]
y = [0.0, 1.5]
left = "wall"
right = "wall"
bottom = "wall"
top = "open"
[[fluid]]
x = [0.0, 1.0]
y = [0.0, {depth}]
[physics]
re = {re}
gravity = [0.0, -1.0]
initial_pressure = "hydrostatic"
[resolution]
dx = 0.1
[time]
t_end = 1.0
dt = {dt}
{body}"#
    );
    Simulation::new(parse_case(&text, "escape.toml").unwrap())
}

/// Put the first fluid particle at (x, y) and take one step (dt = 1e-4: it moves by
/// far less than the one-spacing slack of the check, so it is still where it was put).
fn escape_at(sim: &mut Simulation, x: f64, y: f64) -> String {
    let p = &mut sim.particles;
    let i = (0..p.len()).find(|&i| p.kind[i] == Kind::Fluid).unwrap();
    p.x[i] = x;
    p.y[i] = y;
    match sim.advance() {
        Err(e @ StepError::Escaped { .. }) => e.to_string(),
        other => panic!("expected an escape, got {other:?}"),
    }
}

#[test]
fn escape_message_names_the_wall() {
    // Off the lattice of the dummies, and within a kernel support of other particles
    // (a particle alone makes the pressure equation singular before the check).
    for (depth, x, y, wall) in [
        (1.0, -0.22, 0.52, "left wall"),
        (1.0, 1.22, 0.52, "right wall"),
        (1.0, 0.52, -0.22, "bottom wall"),
    ] {
        let msg = escape_at(&mut tank(depth, ""), x, y);
        assert!(
            msg.contains(&format!("left the domain through the {wall} at (")),
            "{msg}"
        );
    }
}

#[test]
fn escape_into_a_body_names_the_body() {
    let body = "[[body]]\nshape = \"circle\"\ncentre = [0.5, 0.5]\ndiameter = 0.6\n";
    // Near the centre of the cylinder: 0.27 inside its surface, more than the slack dx.
    let msg = escape_at(&mut tank(1.0, body), 0.52, 0.52);
    assert!(msg.contains("through the surface of body 1 at ("), "{msg}");
}

/// Splash thrown out through the open top leaves the domain: the particle is removed at
/// the step boundary and counted in the step's statistics (`steps.csv`, `left_open`),
/// and the run goes on; the dummies' links still point at their boundary particles.
/// Without the removal the same particle stopped the run with "left the domain through
/// the top side (Open)".
#[test]
fn a_particle_through_the_open_top_is_removed_and_counted() {
    let mut sim = tank(1.5, "");
    let p = &mut sim.particles;
    let fluid = p.count(Kind::Fluid);
    let i = (0..p.len()).find(|&i| p.kind[i] == Kind::Fluid).unwrap();
    // 0.12 above the top at y = 1.5: more than the slack of one spacing (0.1).
    p.x[i] = 0.52;
    p.y[i] = 1.62;
    let id = p.id[i];
    let st = sim.advance().expect("the run goes on");
    assert_eq!(st.left_open, 1);
    let p = &sim.particles;
    assert_eq!(p.count(Kind::Fluid), fluid - 1);
    assert!(!(0..p.len()).any(|k| p.kind[k] == Kind::Fluid && p.id[k] == id));
    for k in 0..p.len() {
        if p.kind[k].is_dummy() {
            let b = p.link[k] as usize;
            assert_eq!(p.kind[b], Kind::Wall, "dummy {k}");
            // A dummy sits on its boundary particle's normal, within the dummy layers.
            let d = (p.x[k] - p.x[b]).hypot(p.y[k] - p.y[b]);
            assert!(
                d > 0.0 && d < 0.5,
                "dummy {k} {d} from its boundary particle"
            );
        }
    }
    // The next step counts nothing more.
    assert_eq!(sim.advance().unwrap().left_open, 0);
}

/// Issue 8, the validation dam break's far-wall escape in its smallest form: two
/// droplets one spacing apart (dx 0.02), 2 dx above the bed, thrown at U = 2.5 along
/// the bed into the right wall, g = 1 and Re 4.27e4 as in `validation/dam-break.toml`
/// (they fall about one spacing before they reach the wall). In that case a splash droplet with no fluid
/// neighbours reaches the wall at 1.6 to 2.5, the contact walls slow it over about ten
/// steps, and once it is level with the wall line its pair vectors to the boundary
/// particles lie along the wall, the walls fall to their static bound and it coasts
/// through (README method notes, "a lone droplet goes through the far wall"). A single
/// droplet is stopped at 2.5, 4 and 6; the pair is not. Ignored: it fails today
/// (`fluid particle 0 left the domain through the right wall at (1.020614, 0.043718)`
/// at t = 0.2287; at U = 4 and 6 too). The fix is to make it pass, not to change its numbers.
/// It passes since the contact walls stop each arriving droplet by itself
/// (`scheme::contact`, the tests below).
#[test]
fn two_droplets_thrown_at_a_wall_stay_in_the_tank() {
    let text = r#"name = "two-droplets"
[domain]
x = [0.0, 1.0]
y = [0.0, 1.0]
left = "wall"
right = "wall"
bottom = "wall"
top = "open"
[[fluid]]
x = [0.5, 0.54]
y = [0.04, 0.06]
[physics]
re = 42700.0
gravity = [0.0, -1.0]
reference_velocity = 2.5
initial_velocity = "uniform"
initial_pressure = "zero"
[resolution]
dx = 0.02
[time]
t_end = 0.5
"#;
    let mut sim = Simulation::new(parse_case(text, "two-droplets.toml").unwrap());
    assert_eq!(sim.particles.count(Kind::Fluid), 2);
    // The droplets reach the wall at t = 0.19; by t = 0.5 they have had 0.3 to stop.
    while sim.t < 0.5 {
        if let Err(e) = sim.advance() {
            panic!("at t = {:.4}: {e}", sim.t);
        }
    }
}

/// A tank 1 x 1 (walls left, right and bottom, open top) at dx = 0.02, g = 1 and
/// Re 4.27e4 as in `validation/dam-break.toml`, with a fixed step of 0.002 (the CFL
/// step at U = 2.5) and no shifting (its Taylor correction of u, eq. 36, would move
/// the velocity measured here), and one fluid particle for each (x, y, u) given
/// (velocity (u, 0)).
fn droplets(at: &[(f64, f64, f64)]) -> Simulation {
    // A block of one column and as many rows as droplets; then moved where asked.
    let top = 0.5 + 0.02 * at.len() as f64;
    let text = format!(
        r#"name = "droplets"
[domain]
x = [0.0, 1.0]
y = [0.0, 1.0]
left = "wall"
right = "wall"
bottom = "wall"
top = "open"
[[fluid]]
x = [0.5, 0.52]
y = [0.5, {top}]
[physics]
re = 42700.0
gravity = [0.0, -1.0]
initial_pressure = "zero"
[resolution]
dx = 0.02
[time]
t_end = 1.0
dt = 0.002
[shifting]
enabled = false
"#
    );
    let mut sim = Simulation::new(parse_case(&text, "droplets.toml").unwrap());
    let p = &mut sim.particles;
    let fluid: Vec<usize> = (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid).collect();
    assert_eq!(fluid.len(), at.len());
    for (&i, &(x, y, u)) in fluid.iter().zip(at) {
        (p.x[i], p.y[i], p.u[i], p.v[i]) = (x, y, u, 0.0);
    }
    sim
}

/// The velocity of the fluid particle nearest to (x, y).
fn velocity_near(sim: &Simulation, x: f64, y: f64) -> (f64, f64) {
    let p = &sim.particles;
    let i = (0..p.len())
        .filter(|&i| p.kind[i] == Kind::Fluid)
        .min_by(|&a, &b| {
            let d = |k: usize| (p.x[k] - x).hypot(p.y[k] - y);
            d(a).total_cmp(&d(b))
        })
        .unwrap();
    (p.u[i], p.v[i])
}

/// Issue 8's mechanism, one step of it: a splash droplet moving at U = 2.5 into the
/// right wall (wall line x = 1), placed so that its intermediate position x* = x^n +
/// dt U (eq. 9) is at contact, half a spacing from the wall line. The contact walls
/// (`scheme::contact`) take the pressure that leaves it no approach at all after the
/// correction (eq. 12): its u is 0 to round-off (1e-9 of U; the wall values are held
/// exact, the droplet's own increment is 0). With the Laplacian wall rows that were
/// there before (bounded below by p_s) it fails: u = 2.10 after the step, a sixth of
/// U taken off (README: about ten steps to stop such a droplet).
#[test]
fn a_droplet_arriving_at_contact_is_stopped_in_one_step() {
    let (dt, u) = (0.002, 2.5);
    let x0 = 0.99 - dt * u;
    let mut sim = droplets(&[(x0, 0.5, u)]);
    sim.advance().unwrap();
    let (ux, _) = velocity_near(&sim, 0.99, 0.5);
    assert!(ux.abs() < 1e-9 * u, "u after the step {ux}");
}

/// The two-droplet form of issue 8's far-wall escape (`two_droplets_thrown_at_a_wall_
/// stay_in_the_tank`), one step of it: the droplet arriving as in the test above, and a
/// second one a spacing above it leaving the wall at the same speed, inside the support
/// of the same contact walls. The arriving droplet is stopped exactly as when it is
/// alone: each fluid neighbour asks the walls for its own push, and one that leaves asks
/// for none. With the Laplacian wall rows that were there before, whose divergence
/// summed both droplets, the leaver's separation cancelled part of the arriver's
/// approach: it kept u = 2.27 after the step, against 2.10 when alone.
#[test]
fn a_droplet_leaving_a_wall_does_not_let_another_through() {
    let (dt, u) = (0.002, 2.5);
    let x0 = 0.99 - dt * u;
    let mut sim = droplets(&[(x0, 0.5, u), (x0, 0.52, -u)]);
    sim.advance().unwrap();
    let (ux, _) = velocity_near(&sim, 0.99, 0.5);
    assert!(ux.abs() < 1e-9 * u, "u after the step {ux}");
    // The leaver goes on leaving: the walls did not pull it back.
    let (lx, _) = velocity_near(&sim, x0 - dt * u, 0.52);
    assert!(lx < -0.9 * u, "the leaver's u {lx}");
}

/// Two free-surface particles that meet (issue 8, `scheme::surface_contact`): two
/// drops, taken from the tank's top row, are thrown at each other at 1.5 each (about
/// 2 sqrt(g H) here) from 0.8 dx apart, far above the surface. Both have p = 0, so
/// nothing in the projection stops them (the viscous term, at Re = 1e5, hardly), and
/// without the contact condition they pass through each other. With it the pair closes
/// to the contact distance dx / 2 and stops closing; the final move's mean velocity
/// lets it in by at most half of one step's approach (3 dt = 0.3 dx), so the bound is
/// 0.3 dx.
#[test]
fn two_drops_thrown_at_each_other_stop_at_contact() {
    for contact in [true, false] {
        let mut sim = tank_with(
            0.5,
            1e5,
            0.01,
            &format!("[free_surface]\ncontact = {contact}\n"),
        );
        let dx = 0.1;
        let p = &mut sim.particles;
        let top = (0..p.len())
            .filter(|&i| p.kind[i] == Kind::Fluid)
            .map(|i| p.y[i])
            .fold(f64::MIN, f64::max);
        let row: Vec<usize> = (0..p.len())
            .filter(|&i| p.kind[i] == Kind::Fluid && (p.y[i] - top).abs() < 1e-9)
            .collect();
        let (a, b) = (row[2], row[6]);
        (p.x[a], p.y[a], p.u[a]) = (0.5 - 0.4 * dx, 1.2, 1.5);
        (p.x[b], p.y[b], p.u[b]) = (0.5 + 0.4 * dx, 1.2, -1.5);
        let (ida, idb) = (p.id[a], p.id[b]);
        let (mut closest, mut contacts) = (f64::MAX, 0);
        for _ in 0..20 {
            contacts += sim.advance().unwrap().surface_contacts;
            let p = &sim.particles;
            let (ia, ib) = (
                (0..p.len()).find(|&i| p.id[i] == ida).unwrap(),
                (0..p.len()).find(|&i| p.id[i] == idb).unwrap(),
            );
            closest = closest.min((p.x[ia] - p.x[ib]).hypot(p.y[ia] - p.y[ib]));
        }
        eprintln!(
            "contact {contact}: closest approach {:.3} dx, {contacts} contacts",
            closest / dx
        );
        if contact {
            assert!(closest >= 0.3 * dx, "closest approach {closest}");
            // steps.csv's `surface_contacts` counts them.
            assert!(contacts > 0);
        } else {
            assert_eq!(contacts, 0);
            assert!(
                closest < 0.3 * dx,
                "the test must fail without contact: {closest}"
            );
        }
    }
}
