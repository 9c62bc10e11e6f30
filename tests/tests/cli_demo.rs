//! `skillfield demo` end to end through the real binary.
#![allow(clippy::unwrap_used)]
#![allow(clippy::too_many_lines)] // a test or a harness reads as one scenario // test helpers may unwrap: a panic is a test failure

use skillfield_tests::{run, skillfield};
use std::time::Duration;

const DEADLINE: Duration = Duration::from_secs(120);

#[test]
fn demo_prints_both_roots_both_elbows_and_one_selection() {
    let (status, out, err) = run(skillfield().args(["demo", "--core"]), DEADLINE);
    assert!(status.success(), "demo failed: {err}");
    // Fig. 3: two maxima at -1 and +1.
    assert!(
        out.contains("2 separate maxima: x = -1.00") && out.contains("x = +1.00"),
        "{out}"
    );
    // The planar arm: two branches, the average misses, the field picks one peak.
    assert!(
        out.contains("2 separate regions above half the maximum"),
        "{out}"
    );
    assert!(out.contains("averaging the branches misses"), "{out}");
    let dnf = out
        .lines()
        .find(|l| l.starts_with("dynamic neural field:"))
        .expect("a DNF line");
    assert!(dnf.contains(": 1 peak"), "{dnf}");
    let err_m: f64 = dnf
        .rsplit("error ")
        .next()
        .and_then(|s| s.trim_end_matches(" m").parse().ok())
        .expect("an error in metres");
    assert!(err_m < 0.1, "selected posture misses by {err_m} m: {dnf}");
}

#[test]
fn unreachable_target_gives_no_command() {
    let (status, out, err) = run(
        skillfield().args(["demo", "--core", "--target", "5,5"]),
        DEADLINE,
    );
    assert!(status.success(), "{err}");
    assert!(
        out.contains("out of reach: no solution, no command"),
        "{out}"
    );
}

#[test]
fn bad_target_is_refused_with_a_clear_error() {
    for bad in ["nan,1", "1", "a,b", "1,2,3"] {
        let (status, _, err) = run(
            skillfield().args(["demo", "--core", "--target", bad]),
            DEADLINE,
        );
        assert!(!status.success(), "`{bad}` accepted");
        assert!(
            err.contains("--target") && err.contains(bad),
            "{bad}: {err}"
        );
    }
}
