//! Your own arm through the real binary: `init` from a URDF, then `fk`, `babble`, `inspect`
//! and `reach` on what it wrote (small fields: 5 units per joint), and `init`'s refusals.
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure
#![allow(clippy::too_many_lines)] // a test reads as one scenario

use skillfield_tests::{Namespace, TempDir, expect_failure, expect_success, repo, skillfield};
use std::time::Duration;

const DEADLINE: Duration = Duration::from_secs(120);

fn ok(args: &[&str]) -> String {
    expect_success(skillfield().args(args), DEADLINE)
}

#[test]
fn init_then_reach_on_a_ur5e_with_small_fields() {
    let dir = TempDir::new("arms-ur5e");
    let urdf = repo("config/robots/urdf/ur5e.urdf");
    let out = dir.join("ur5e");
    let (urdf, out_s) = (urdf.to_str().unwrap(), out.to_str().unwrap());
    let said = ok(&[
        "init",
        "--urdf",
        urdf,
        "--root",
        "base_link",
        "--tip",
        "tool0",
        "--out",
        out_s,
        "--units",
        "5",
        "--hand-units",
        "8",
    ]);
    assert!(
        said.contains("held    wrist_3_joint = 0.0000 rad (it does not move the hand)"),
        "{said}"
    );
    assert!(
        said.contains(&format!("skillfield launch {out_s}/system.toml")),
        "{said}"
    );

    // A second init into the same directory is refused and leaves it as it was.
    let before = std::fs::read_to_string(out.join("system.toml")).unwrap();
    let e = expect_failure(
        skillfield().args([
            "init",
            "--urdf",
            urdf,
            "--root",
            "base_link",
            "--tip",
            "tool0",
            "--out",
            out_s,
        ]),
        DEADLINE,
    );
    assert!(e.contains("exists") && e.contains("--force"), "{e}");
    assert_eq!(
        std::fs::read_to_string(out.join("system.toml")).unwrap(),
        before
    );

    let robot = out.join("robot.toml");
    let robot = robot.to_str().unwrap();
    let fk = ok(&["fk", "--robot", robot, "--joints", "0,0,0,0,0"]);
    assert!(
        fk.starts_with(
            "shoulder_pan_joint,shoulder_lift_joint,elbow_joint,wrist_1_joint,wrist_2_joint,x,y,z"
        ),
        "{fk}"
    );
    assert!(
        fk.contains(",0.817200000000000,0.232899999959102,0.062799999952231"),
        "{fk}"
    );
    let targets = dir.join("targets.csv");
    let targets_s = targets.to_str().unwrap();
    ok(&[
        "babble",
        "--robot",
        robot,
        "--random",
        "3",
        "--seed",
        "5",
        "--targets",
        "--out",
        targets_s,
    ]);
    assert!(
        std::fs::read_to_string(&targets)
            .unwrap()
            .starts_with("x,y,z\n")
    );

    let ns = Namespace::new("arms");
    let results = dir.join("results.csv");
    let system = out.join("system.toml");
    let mut reach = skillfield();
    reach
        .env("SKILLFIELD_CACHE", dir.join("cache"))
        .args([
            "reach",
            "--system",
            system.to_str().unwrap(),
            "--targets",
            targets_s,
        ])
        .args([
            "--out",
            results.to_str().unwrap(),
            "--namespace",
            ns.name(),
            "--timeout",
            "20",
        ]);
    let said = expect_success(&mut reach, Duration::from_secs(300));
    let text = std::fs::read_to_string(&results).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for c in [
        "shoulder_pan_joint",
        "wrist_2_joint",
        "selected_elbow_joint",
        "error_m",
        "status",
    ] {
        assert!(header.contains(&c), "{c} in {header:?}");
    }
    let col = |name: &str| header.iter().position(|c| *c == name).unwrap();
    let (status, first) = (col("status"), col("first_command_s"));
    let joints: Vec<usize> = [
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "elbow_joint",
        "wrist_1_joint",
        "wrist_2_joint",
    ]
    .iter()
    .map(|j| col(j))
    .collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 3, "{said}");
    // Every target got a selection and a command, and the arm stayed inside the URDF limits
    // (+-2 pi; the elbow +-pi). Precision needs full-size fields: 5 units per joint are steps
    // of 1.6 rad, too coarse for the refinement (the arms bench measures 10 units per joint).
    for r in &rows {
        assert!(
            ["converged", "missed", "timeout"].contains(&r[status]),
            "{r:?}\n{said}"
        );
        let t: f64 = r[first].parse().unwrap();
        assert!(t.is_finite() && t > 0.0, "{r:?}");
        for (k, &j) in joints.iter().enumerate() {
            let q: f64 = r[j].parse().unwrap();
            let lim = if k == 2 {
                std::f64::consts::PI
            } else {
                std::f64::consts::TAU
            };
            assert!(q.abs() <= lim + 1e-9, "{r:?}");
        }
    }
    let inspect = ok(&[
        "inspect",
        dir.join("cache")
            .read_dir()
            .unwrap()
            .filter_map(|e| {
                let p = e.ok()?.path();
                (p.extension()? == "skill" && p.to_string_lossy().contains("ur5e_reach"))
                    .then_some(p)
            })
            .next()
            .unwrap()
            .to_str()
            .unwrap(),
    ]);
    assert!(inspect.contains("joints (motor): 3125 units"), "{inspect}");
}

#[test]
fn init_refuses_bad_flags_naming_them() {
    let dir = TempDir::new("arms-bad");
    let urdf = repo("config/robots/urdf/panda.urdf");
    let out = dir.join("panda");
    let base = |extra: &[&str]| {
        let mut c = skillfield();
        c.args([
            "init",
            "--urdf",
            urdf.to_str().unwrap(),
            "--root",
            "panda_link0",
            "--tip",
            "panda_link8",
        ])
        .args(["--out", out.to_str().unwrap()])
        .args(extra);
        c
    };
    for (extra, want) in [
        (&["--units", "1"][..], "--units"),
        (&["--tip-offset=0,0"][..], "--tip-offset"),
        (&["--hold", "panda_joint3"][..], "--hold"),
        (&["--range", "panda_joint4=-1:-2"][..], "--range"),
        (&["--memory-budget", "lots"][..], "--memory-budget"),
        (
            &["--joints", "panda_joint2,panda_joint1"][..],
            "chain order",
        ),
    ] {
        let e = expect_failure(&mut base(extra), DEADLINE);
        assert!(e.contains(want), "{extra:?}: {e}");
        assert!(!out.exists(), "{extra:?} wrote {}", out.display());
    }
    // The `=` form takes a negative tool offset; off joint 7's axis, all 7 joints move the hand.
    let said = expect_success(
        &mut base(&[
            "--tip-offset=0,0.05,-0.05",
            "--units",
            "4",
            "--hand-units",
            "50mm",
        ]),
        DEADLINE,
    );
    assert!(said.contains("panda: 7 learned joints"), "{said}");
    assert!(
        std::fs::read_to_string(out.join("robot.toml"))
            .unwrap()
            .contains("tool = [0.0, 0.05, -0.05]")
    );
}
