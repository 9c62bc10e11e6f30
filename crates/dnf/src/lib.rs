//! Dynamic neural field (DNF) that selects one solution from a solution manifold.
//!
//! Sigma-pi networks retrieve a *solution manifold* as an activation over a motor field (a
//! regular N-D grid of units). This crate implements the decision stage of Hemion, Joublin and
//! Rohlfing, "Integration of sensorimotor mappings by making use of redundancies":
//!
//! - [`superpose`] combines the responses of several skills with priorities into one input
//!   landscape (Eq. 19), turning graded responses into plateaus with a [`Plateau`]
//!   nonlinearity and reporting the priority [`Regime`] ([`Regime::Strict`] or
//!   [`Regime::Weighted`]).
//! - [`Dnf`] is an Amari field over the same grid (Eq. 12-14). Stepped with that input it
//!   forms one localized peak on the strongest plateau, follows input that moves gradually,
//!   ignores noise, and falls back to rest when the input goes away
//!   ([`Dnf::is_at_rest`]: then no motor command is issued).
//! - [`Dnf::readout_grid`] is the population readout (Eq. 17, normalised) in grid coordinates.
//!
//! The grid shape is a `&[usize]`, row-major (last dimension fastest). A step is O(units): the
//! Gaussian excitation of Eq. 14 is separable (one 1-D pass per dimension over the bounding box
//! of the active units, skipped when none is active) and the `-w_I` term is global inhibition.
//! Stepping never allocates.
//!
//! ```
//! use skillfield_dnf::{Dnf, DnfParams, Plateau, superpose};
//! # fn main() -> Result<(), skillfield_dnf::DnfError> {
//! let shape = [20, 20];
//! // Two skills: one allows row 5, the other column 12 (responses in [0, 1]).
//! let row: Vec<f32> = (0..400).map(|i| if i / 20 == 5 { 1.0 } else { 0.0 }).collect();
//! let col: Vec<f32> = (0..400).map(|i| if i % 20 == 12 { 1.0 } else { 0.0 }).collect();
//! let mut input = vec![0.0; 400];
//! superpose(&[(0.6, &row), (0.4, &col)], &Plateau::default(), &mut input)?;
//! let mut dnf = Dnf::new(&shape, DnfParams::selective())?;
//! dnf.run_until_settled(&input, 1500, 1e-5)?;
//! assert_eq!(dnf.peak_count(), 1);
//! let target = dnf.readout_grid().expect("a peak formed");
//! assert!((target[0] - 5.0).abs() < 0.5 && (target[1] - 12.0).abs() <= 1.0);
//! # Ok(())
//! # }
//! ```
//!
//! # The paper's literal values do not select
//!
//! [`DnfParams::default`] is the paper's model taken literally (Sec. IV-A: `tau` 15, `h` -0.1,
//! `w_E` 1.26, `w_I` 0.004, `sigma_E` 0.6, un-normalised Gaussian, input used as is, explicit
//! Euler step). Measured (tests in `tests/literal.rs`):
//!
//! - a saturated unit excites itself by 1.26 > `-h`, so peaks are self-sustained: after the
//!   input is removed the field does not return to rest within 2000 steps;
//! - excitation at distance 1 (0.31) exceeds `-h`, so activity spreads: a 1000-unit hyperplane
//!   at 0.4 in a 10^4 field ends with 432 active units; two 12-unit plateaus (0.5, 0.4) in a
//!   40-unit field activate all 40 units;
//! - the global inhibition (0.004 per active unit) cannot suppress a second peak: two 16-unit
//!   lines (0.5, 0.4) in 20x20 keep two separate peaks (102 active units).
//!
//! # Tuned preset
//!
//! [`DnfParams::selective`] keeps `tau` and `sigma_E` and changes the rest (its doc has the
//! table): normalised kernel with total excitation `w_E` = 5, global inhibition `w_I` = 1.5
//! integrated implicitly, `h` = -3, input gain 10. Why:
//!
//! - **localization**: a uniform plateau only breaks up into one peak if the local loop gain
//!   exceeds 1; on a curve through a 4-D grid only about 30 % of the normalised kernel lies on
//!   the manifold, hence `w_E` = 5;
//! - **selection**: the inhibition of one peak must push every other plateau unit below zero,
//!   so it is of the order of the input drive per active unit (1.5, not 0.004);
//! - **stability**: with such inhibition `w_I * n / tau` is far above 2 when a plateau of
//!   hundreds of units first crosses threshold, and the explicit step of Eq. 12 flickers
//!   between all-on and all-off; integrating the inhibition term implicitly
//!   ([`DnfParams::implicit_inhibition`]) has the same fixed points and is stable;
//! - **rest**: `h` = -3 with the strong inhibition makes peaks input-driven: a peak dies within
//!   about 16 steps of its input going away, and the field rests without input;
//! - **input scale**: gain 10 makes input plateaus in `[0, 1]` overcome `h`. The input
//!   threshold is `-h / gain` = 0.3 ([`DnfParams::input_threshold`]): a plateau below 0.3 alone
//!   never forms a peak (it still counts at intersections).
//!
//! Measured with the preset (tests in `tests/selection.rs` and `tests/superposition.rs`): one
//! peak on the stronger of two plateaus 0.5 / 0.4 (4 of 12 units active in 1-D, 3 of 16 in
//! 2-D, 4-12 of 100 in 4-D, 8 of 1000 for a hyperplane); settling within about 150-700
//! steps; readout lag at most 1.5 units for an input moving 0.02 units per step; under
//! uniform input noise of +-0.05 the readout stays within 0.5 units and no second peak forms.
//!
//! Limitation: perfectly equal plateaus placed mirror-symmetrically in the grid keep two
//! peaks (nothing breaks the symmetry); any difference in level, or noise, decides.

mod error;
mod field;
mod params;
mod sparse;
mod superpose;

pub use error::DnfError;
pub use field::Dnf;
pub use params::DnfParams;
pub use sparse::SparseDnf;
pub use superpose::{
    Plateau, Regime, normalized_priorities, regime, superpose, superpose_units, tilt_toward,
};
