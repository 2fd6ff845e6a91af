//! isph: incompressible SPH for flow past a horizontal cylinder between a plane wall and
//! a free surface (Moballa, Chern & Borthwick 2020, J. Fluids Struct. 103091).

// Stages loop over particle indices into several structure-of-arrays fields at once;
// an index loop says that more plainly than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod analysis;
pub mod bench;
pub mod blasius;
pub mod checkpoint;
pub mod config;
pub mod diagnostics;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod io;
pub mod kernel;
pub mod linalg;
pub mod neighbours;
pub mod operators;
pub mod particles;
pub mod plot;
pub mod provenance;
pub mod run;
pub mod scheme;
pub mod setup;
pub mod zones;
// Case texts shared by the tests, benches and examples (not part of the solver).
#[doc(hidden)]
pub mod testing;
pub mod validate;
pub mod validate_dam_break;
pub mod validate_table1;
pub mod verify;
