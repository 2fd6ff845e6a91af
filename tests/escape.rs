//! A fluid particle that crosses a wall stops the run (StepError::Escaped), and the
//! message names the wall it crossed: left, right, bottom, an open side, or a body.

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
        (1.5, 0.52, 1.62, "top side (Open)"),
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
