//! Dynamic neural field (DNF) that selects one solution from a solution manifold.
//! (Overview written below.)

mod error;
mod field;
mod params;
mod superpose;

pub use error::DnfError;
pub use field::Dnf;
pub use params::DnfParams;
pub use superpose::{Plateau, Regime, normalized_priorities, regime, superpose};
