//! A fluid particle that crosses a wall stops the run (StepError::Escaped), and the
//! message names the wall it crossed: left, right, bottom, or a body. One that leaves
//! through an open side is removed and counted, and the run goes on (issue 8).

use isph::config::parse_case;
use isph::particles::Kind;
use isph::scheme::{Simulation, StepError};

/// A tank 1 x 1.5 (walls left, right and bottom, open top), fluid `depth` deep, dx = 0.1,
/// with an optional cylinder.
fn tank(depth: f64, body: &str) -> Simulation {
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
re = 100.0
gravity = [0.0, -1.0]
initial_pressure = "hydrostatic"
[resolution]
dx = 0.1
[time]
t_end = 1.0
dt = 1e-4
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
#[test]
#[ignore = "fails today: issue 8, the lone droplet through the far wall"]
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
