//! Quantities read off the particle state after a step: forces on bodies, surface
//! pressure, wake measures.

pub mod forces;
pub mod front;
pub mod wake;
pub mod wall_distance;
