//! What the paper's literal values (`DnfParams::default()`) do: they do not select. These
//! numbers are quoted in the crate documentation.
#![allow(clippy::unwrap_used)] // test helpers: a panic is the failure report

mod common;

use common::{active_units, steps_to_rest, units_where};
use skillfield_dnf::{Dnf, DnfParams};

#[test]
fn literal_model_keeps_two_peaks_and_never_rests() {
    // Two 12-unit plateaus at 0.5 and 0.4 in a 40-unit field.
    let mut dnf = Dnf::new(&[40], DnfParams::default()).unwrap();
    let a = units_where(&dnf, |c| (24..36).contains(&c[0]));
    let b = units_where(&dnf, |c| (4..16).contains(&c[0]));
    let mut input = vec![0.0; 40];
    a.iter().for_each(|&i| input[i] = 0.5);
    b.iter().for_each(|&i| input[i] = 0.4);
    dnf.run_until_settled(&input, 3000, 1e-6).unwrap();
    // Both plateaus are fully active, and activation spreads beyond them: measured 40 of 40.
    assert!(a.iter().chain(&b).all(|&i| dnf.output()[i] > 0.0));
    assert!(active_units(&dnf).len() > a.len() + b.len());
    // Self-sustained: no rest within 2000 steps after the input is removed.
    assert_eq!(steps_to_rest(&mut dnf, 2000), 2000);
    assert!(!dnf.is_at_rest());

    // 2-D: two 16-unit lines keep two separate peaks (measured: 2 regions, 102 active units).
    let mut dnf = Dnf::new(&[20, 20], DnfParams::default()).unwrap();
    let a = units_where(&dnf, |c| c[0] == 14 && (2..18).contains(&c[1]));
    let b = units_where(&dnf, |c| c[0] == 5 && (2..18).contains(&c[1]));
    let mut input = vec![0.0; 400];
    a.iter().for_each(|&i| input[i] = 0.5);
    b.iter().for_each(|&i| input[i] = 0.4);
    dnf.run_until_settled(&input, 3000, 1e-6).unwrap();
    assert_eq!(dnf.peak_count(), 2);
    assert!(active_units(&dnf).len() > 64);
}

#[test]
fn literal_model_spreads_over_hundreds_of_units_4d() {
    // A 1000-unit hyperplane at 0.4 in 10^4 units: measured 432 active units after settling,
    // and the activity does not decay when the input is removed.
    let mut dnf = Dnf::new(&[10, 10, 10, 10], DnfParams::default()).unwrap();
    let plane = units_where(&dnf, |c| c[2] == 4);
    let mut input = vec![0.0; dnf.len()];
    plane.iter().for_each(|&i| input[i] = 0.4);
    dnf.run_until_settled(&input, 1000, 1e-5).unwrap();
    assert!(
        active_units(&dnf).len() > 200,
        "{}",
        active_units(&dnf).len()
    );
    assert_eq!(steps_to_rest(&mut dnf, 500), 500);
}
