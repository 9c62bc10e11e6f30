//! `skillfield demo` end to end on a tiny configuration (few targets, a short sweep): it
//! babbles through the simulator, trains, runs the three experiments through the running
//! system, and writes its tables and pictures (Fig. 4's postures, Fig. 5's joint field on a
//! 6^4 field here instead of 20^4).
#![allow(clippy::unwrap_used)]
#![allow(clippy::too_many_lines)] // a test or a harness reads as one scenario // test helpers may unwrap: a panic is a test failure

use skillfield_tests::{Namespace, TempDir, expect_success, find_processes, skillfield};
use std::time::Duration;

#[test]
fn the_demo_runs_end_to_end_and_writes_its_tables() {
    let dir = TempDir::new("demo");
    let ns = Namespace::new("demo");
    let out = dir.join("out");
    // As the README runs it: no cache variable (the default cache, relative to the working
    // directory) and a relative output folder.
    let stdout = expect_success(
        skillfield()
            .env_remove("SKILLFIELD_CACHE")
            .current_dir(dir.path())
            .args([
                "demo",
                "--out",
                "out",
                "--targets",
                "3",
                "--sweep",
                "3",
                "--fig5-units",
                "6",
            ])
            .args(["--namespace", ns.name()]),
        Duration::from_secs(600),
    );
    for part in [
        "## (a)",
        "## (b) Exp. 1",
        "## (c) Exp. 2",
        "Margin ratio",
        "## Fig. 5",
        "Whole demo",
    ] {
        assert!(stdout.contains(part), "`{part}` missing:\n{stdout}");
    }
    for f in [
        "results.md",
        "grid.csv",
        "a_reach.csv",
        "b_exp1.csv",
        "c_exp2.csv",
        "c_exp2_without_limits.csv",
        "fig4_exp1_postures.png",
        "fig5_joint_field.png",
    ] {
        assert!(out.join(f).exists(), "{f} not written");
    }
    for f in ["fig4_exp1_postures.png", "fig5_joint_field.png"] {
        let bytes = std::fs::read(out.join(f)).unwrap();
        assert!(
            bytes.starts_with(b"\x89PNG") && bytes.len() > 10_000,
            "{f} is no picture"
        );
    }
    // The babbled grid: 10^4 postures recorded from the simulator.
    let grid = std::fs::read_to_string(out.join("grid.csv")).unwrap();
    assert_eq!(grid.lines().count(), 10_001);
    // (a): every random reachable target converged, within a millimetre.
    let a = skillfield_client::read_csv(&out.join("a_reach.csv")).unwrap();
    assert_eq!(a.len(), 3, "one row per target: {a:?}");
    for r in &a {
        assert_eq!(r.status, skillfield_client::ReachStatus::Converged, "{r:?}");
        assert!(r.error_m < 1e-3, "{r:?}");
    }
    // (b): the lowest shoulder roll of the sweep is reachable: the constraint holds within half
    // a grid step and the hand reaches the point.
    let b = skillfield_client::read_csv(&out.join("b_exp1.csv")).unwrap();
    let first = &b[0];
    let (target_roll, roll, err) = (
        first.task("shoulder_roll").unwrap(),
        first.joint("shoulder_roll").unwrap(),
        first.error_m,
    );
    assert!(
        (roll - target_roll).abs() < 0.156,
        "roll {roll} for {target_roll}"
    );
    assert!(err < 5e-3, "reach error {err} at the first sweep step");
    // The trained skills were cached in the default place.
    let cached = std::fs::read_dir(dir.join(".skillfield/cache"))
        .unwrap()
        .count();
    assert!(cached >= 3, "{cached} files in the default cache");
    // Nothing left running.
    assert!(find_processes(&["--namespace", ns.name()]).is_empty());
}
