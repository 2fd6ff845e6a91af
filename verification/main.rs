//! Verification suite: operators on manufactured fields, and whole-solver cases with
//! closed-form answers. Run by `cargo test --release`.
#![allow(clippy::needless_range_loop)]

mod cylinder_array;
mod free_surface;
mod open_boundaries;
mod operators;
mod rhie_chow;
mod solver;
mod stagnation;
mod time_integration;
