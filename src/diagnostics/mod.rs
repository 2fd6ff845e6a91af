//! Quantities read off the particle state after a step: forces on bodies, surface
//! pressure, wake measures, free-surface elevation, vorticity on a grid.

pub mod forces;
pub mod front;
pub mod surface;
pub mod vorticity;
pub mod wake;
pub mod wall_distance;
