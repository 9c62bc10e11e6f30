//! The offline CLI through the real binary: fk, babble, train, inspect, query, and bad input
//! (clear error naming the file, non-zero exit, no partial output).
#![allow(clippy::unwrap_used)]
#![allow(clippy::too_many_lines)] // a test or a harness reads as one scenario // test helpers may unwrap: a panic is a test failure

use skillfield_tests::{
    TempDir, babble_and_train, expect_failure, expect_success, repo, skillfield,
};
use std::time::Duration;

const DEADLINE: Duration = Duration::from_secs(120);
const ICUB: &str = "config/robots/icub_right_arm.toml";

fn ok(args: &[&str]) -> String {
    expect_success(skillfield().args(args), DEADLINE)
}

fn fails(args: &[&str]) -> String {
    expect_failure(skillfield().args(args), DEADLINE)
}

fn parse_csv(text: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

/// Check values of tests/data/icub_right_arm_v1.toml (no clamping).
#[test]
fn fk_reproduces_the_check_values_from_flags_and_from_csv() {
    let robot = repo(ICUB);
    let robot = robot.to_str().unwrap();
    let elbow = 90.5f64.to_radians().to_string();
    let out = ok(&[
        "fk",
        "--robot",
        robot,
        "--joints",
        &format!("0,0,0,{elbow}"),
    ]);
    let (header, rows) = parse_csv(&out);
    assert_eq!(
        header,
        [
            "shoulder_pitch",
            "shoulder_roll",
            "shoulder_yaw",
            "elbow",
            "x",
            "y",
            "z"
        ]
    );
    let want = [-0.225739887, 0.094116078, 0.009764133];
    for d in 0..3 {
        assert!((rows[0][4 + d] - want[d]).abs() < 1e-9, "{out}");
    }
    // At least 9 significant digits in every coordinate.
    let last = out.lines().nth(1).unwrap();
    for v in last.split(',').skip(4) {
        let digits = v
            .trim_start_matches('-')
            .replace('.', "")
            .trim_start_matches('0')
            .len();
        assert!(digits >= 9, "`{v}` has {digits} significant digits");
    }

    let dir = TempDir::new("fk");
    let input = dir.join("joints.csv");
    std::fs::write(
        &input,
        format!("shoulder_pitch,shoulder_roll,shoulder_yaw,elbow\n0,0,0,0\n0,0,0,{elbow}\n-0.8,1.2,0.5,1.0\n"),
    )
    .unwrap();
    let out = ok(&["fk", "--robot", robot, "--input", input.to_str().unwrap()]);
    let (_, rows) = parse_csv(&out);
    assert_eq!(rows.len(), 3);
    let zero = [-0.010816596766, 0.094116077867, -0.17678];
    for d in 0..3 {
        assert!((rows[0][4 + d] - zero[d]).abs() < 1e-9, "{out}");
        assert!((rows[1][4 + d] - want[d]).abs() < 1e-9, "{out}");
    }
    assert_eq!(
        &rows[2][..4],
        &[-0.8, 1.2, 0.5, 1.0],
        "joints repeated as given"
    );
}

#[test]
fn fk_refuses_bad_input_naming_file_line_and_column() {
    let robot = repo(ICUB);
    let robot = robot.to_str().unwrap();
    let dir = TempDir::new("fk-bad");
    let cases = [
        (
            "shoulder_pitch,shoulder_roll,shoulder_yaw\n0,0,0\n",
            "missing columns [\"elbow\"]",
        ),
        (
            "shoulder_pitch,shoulder_roll,shoulder_yaw,elbow,wrist\n0,0,0,0,0\n",
            "unknown columns [\"wrist\"]",
        ),
        (
            "shoulder_roll,shoulder_pitch,shoulder_yaw,elbow\n0,0,0,0\n",
            "out of chain order",
        ),
        (
            "shoulder_pitch,shoulder_roll,shoulder_yaw,elbow\n0,0,0,0\n0,nan,0,0\n",
            "line 3, column `shoulder_roll`",
        ),
        (
            "shoulder_pitch,shoulder_roll,shoulder_yaw,elbow\n0,0,0,0\n0,0,0\n",
            "line 3: 3 values",
        ),
        (
            "shoulder_pitch,shoulder_roll,shoulder_yaw,elbow\n0,0,x,0\n",
            "`x` is not a number",
        ),
    ];
    for (k, (text, want)) in cases.iter().enumerate() {
        let f = dir.join(&format!("bad{k}.csv"));
        std::fs::write(&f, text).unwrap();
        let err = fails(&["fk", "--robot", robot, "--input", f.to_str().unwrap()]);
        assert!(err.contains(f.to_str().unwrap()), "file not named: {err}");
        assert!(err.contains(want), "expected `{want}` in: {err}");
    }
    let err = fails(&["fk", "--robot", robot, "--joints", "0,0,0"]);
    assert!(
        err.contains("3 values given") && err.contains("4 learned joints"),
        "{err}"
    );
    let err = fails(&["fk", "--robot", "/no/such/robot.toml", "--joints", "0"]);
    assert!(err.contains("/no/such/robot.toml"), "{err}");
    // The cause is printed once, after what failed (it was printed twice).
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
    let dir = TempDir::new("fk-dir");
    for args in [
        vec![
            "fk",
            "--robot",
            dir.path().to_str().unwrap(),
            "--joints",
            "0",
        ],
        vec!["launch", dir.path().to_str().unwrap()],
    ] {
        let err = fails(&args);
        assert_eq!(err.matches("Is a directory").count(), 1, "{args:?}: {err}");
    }
    let err = fails(&["launch", "/no/such/system.toml"]);
    assert!(err.contains("/no/such/system.toml: cannot read"), "{err}");
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
}

#[test]
fn a_urdf_robot_without_the_named_link_is_refused() {
    let dir = TempDir::new("urdf");
    let robot = dir.join("arm.toml");
    std::fs::write(
        &robot,
        format!(
            "name = \"arm\"\nconvention = \"urdf\"\nurdf = \"{}\"\nroot = \"root_link\"\ntip = \"l_hand_missing\"\nlearned = [{{ joint = \"r_elbow\" }}]\n",
            repo("config/robots/urdf/iCubGenova03.urdf").display()
        ),
    )
    .unwrap();
    let err = fails(&["fk", "--robot", robot.to_str().unwrap(), "--joints", "0.5"]);
    assert!(
        err.contains("iCubGenova03.urdf") && err.contains("no link named `l_hand_missing`"),
        "{err}"
    );
    // With the right tip the same file works, and agrees with the DH robot.
    std::fs::write(
        &robot,
        std::fs::read_to_string(&robot)
            .unwrap()
            .replace("l_hand_missing", "r_hand_dh_frame"),
    )
    .unwrap();
    let out = ok(&["fk", "--robot", robot.to_str().unwrap(), "--joints", "0.5"]);
    assert!(out.starts_with("r_elbow,x,y,z\n"), "{out}");
}

#[test]
fn babble_writes_the_grid_and_seeded_random_postures() {
    let dir = TempDir::new("babble");
    let robot = repo(ICUB);
    let robot = robot.to_str().unwrap();
    let grid = dir.join("grid.csv");
    ok(&[
        "babble",
        "--robot",
        robot,
        "--grid",
        "10",
        "--out",
        grid.to_str().unwrap(),
    ]);
    let (header, rows) = parse_csv(&std::fs::read_to_string(&grid).unwrap());
    assert_eq!(
        header,
        [
            "shoulder_pitch",
            "shoulder_roll",
            "shoulder_yaw",
            "elbow",
            "x",
            "y",
            "z",
            "quality"
        ]
    );
    assert_eq!(rows.len(), 10_000);
    // 10 distinct values per joint, the limits included.
    let limits = [
        (-1.6667894356545847, 0.08726646259971647),
        (0.0, 2.8064894372068823),
        (-0.6457718232379019, 1.7453292519943295),
        (0.09599310885968812, 1.8500490071139892),
    ];
    for (k, (lo, hi)) in limits.iter().enumerate() {
        let mut vals: Vec<f64> = rows.iter().map(|r| r[k]).collect();
        vals.sort_by(f64::total_cmp);
        vals.dedup();
        assert_eq!(vals.len(), 10, "joint {k}");
        assert_eq!((vals[0], vals[9]), (*lo, *hi), "joint {k}");
    }
    assert!(rows.iter().all(|r| (0.0..=1.0).contains(&r[7])));
    assert_eq!(rows[0][7], 0.0, "the first grid posture is at the limits");

    let a = dir.join("a.csv");
    let b = dir.join("b.csv");
    let c = dir.join("c.csv");
    for (p, seed) in [(&a, "7"), (&b, "7"), (&c, "8")] {
        ok(&[
            "babble",
            "--robot",
            robot,
            "--random",
            "500",
            "--seed",
            seed,
            "--out",
            p.to_str().unwrap(),
        ]);
    }
    let (ta, tb, tc) = (
        std::fs::read(&a).unwrap(),
        std::fs::read(&b).unwrap(),
        std::fs::read(&c).unwrap(),
    );
    assert_eq!(ta, tb, "same seed, same postures");
    assert_ne!(ta, tc, "another seed, other postures");
    let (_, rows) = parse_csv(&String::from_utf8(ta).unwrap());
    assert_eq!(rows.len(), 500);
    for r in &rows {
        for (k, (lo, hi)) in limits.iter().enumerate() {
            assert!(r[k] >= *lo && r[k] <= *hi);
        }
    }
    assert_eq!(
        dir.files(),
        ["a.csv", "b.csv", "c.csv", "grid.csv"],
        "no temporary files left"
    );
}

/// The paper's Exp. 1 network trained end to end from the CLI, then inspected and queried.
#[test]
fn train_inspect_and_query_the_icub_kinematics_skill() {
    let dir = TempDir::new("train");
    let data = dir.join("grid.csv");
    let skill = dir.join("kin.skill");
    let robot = repo(ICUB);
    ok(&[
        "babble",
        "--robot",
        robot.to_str().unwrap(),
        "--grid",
        "10",
        "--out",
        data.to_str().unwrap(),
    ]);
    let out = ok(&[
        "train",
        "--skill",
        repo("config/skills/icub_kinematics.toml").to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
        "--out",
        skill.to_str().unwrap(),
    ]);
    for part in [
        "samples            10000",
        "non-zero weights",
        "% of 619920000",
        "training time",
    ] {
        assert!(out.contains(part), "`{part}` missing: {out}");
    }
    let frac: f64 = out
        .lines()
        .find(|l| l.contains("of all possible"))
        .and_then(|l| l.split_whitespace().nth(3))
        .unwrap()
        .parse()
        .unwrap();
    // Sigma 0.65 and cut-off 0.01 on the paper's grid: near the paper's 1.24 %.
    assert!((0.8..1.6).contains(&frac), "non-zero fraction {frac} %");

    let out = ok(&["inspect", skill.to_str().unwrap()]);
    for part in [
        "skill `icub_kinematics`",
        "joints (motor): 10000 units",
        "hand: 61992 units",
        "x [-0.364049, 0.310058] x42",
        "rows = units of `hand`",
        "10000 samples",
    ] {
        assert!(out.contains(part), "`{part}` missing: {out}");
    }

    // Inverse query of a reachable point: several separate solution regions; the best one's
    // posture puts the hand near the target (checked with fk, the robot's side).
    let target = "-0.288444,0.277683,0.188802"; // fk of (-0.8, 1.2, 0.5, 1.0)
    let png = dir.join("inverse.png");
    let out = ok(&[
        "query",
        skill.to_str().unwrap(),
        "--given",
        &format!("hand={target}"),
        "--want",
        "joints",
        "--plot",
        png.to_str().unwrap(),
    ]);
    assert!(out.contains("separate region(s)"), "{out}");
    let regions: usize = out
        .split("maximum")
        .nth(1)
        .and_then(|s| s.split(',').nth(1))
        .and_then(|s| s.split_whitespace().next())
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        regions >= 2,
        "a redundant arm has several solution regions: {out}"
    );
    let best: Vec<f64> = out
        .lines()
        .find(|l| l.trim_start().starts_with("1 "))
        .unwrap()
        .split_whitespace()
        .skip(3)
        .map(|v| v.trim_end_matches(',').parse().unwrap())
        .collect();
    let q = best
        .iter()
        .map(|v| v.to_string())
        .collect::<Vec<_>>()
        .join(",");
    let fk = ok(&["fk", "--robot", robot.to_str().unwrap(), "--joints", &q]);
    let (_, rows) = parse_csv(&fk);
    let t: Vec<f64> = target.split(',').map(|v| v.parse().unwrap()).collect();
    let err = (0..3)
        .map(|d| (rows[0][4 + d] - t[d]).powi(2))
        .sum::<f64>()
        .sqrt();
    // Readout alone (Eq. 17) on the coarse grid is a few cm off (DESIGN.md section 5).
    assert!(
        err < 0.05,
        "best region's posture {q} puts the hand {err} m from the target"
    );
    let png_bytes = std::fs::read(&png).unwrap();
    assert_eq!(&png_bytes[1..4], b"PNG");

    // Forward query: a posture's hand region decodes near its true position.
    let out = ok(&[
        "query",
        skill.to_str().unwrap(),
        "--given",
        "joints=-0.8,1.2,0.5,1.0",
        "--want",
        "hand",
    ]);
    let top: Vec<f64> = out
        .lines()
        .find(|l| l.trim_start().starts_with("1 "))
        .unwrap()
        .split_whitespace()
        .skip(3)
        .map(|v| v.trim_end_matches(',').parse().unwrap())
        .collect();
    let err = (0..3).map(|d| (top[d] - t[d]).powi(2)).sum::<f64>().sqrt();
    assert!(err < 0.02, "forward query off by {err} m: {out}");

    // Query errors.
    let err = fails(&[
        "query",
        skill.to_str().unwrap(),
        "--given",
        "hand=1,2",
        "--want",
        "joints",
    ]);
    assert!(
        err.contains("2 components") && err.contains("3 dimensions"),
        "{err}"
    );
    let err = fails(&[
        "query",
        skill.to_str().unwrap(),
        "--given",
        "arm=1,2",
        "--want",
        "joints",
    ]);
    assert!(err.contains("no field `arm`"), "{err}");
    let err = fails(&[
        "query",
        skill.to_str().unwrap(),
        "--given",
        "hand=1,nan,2",
        "--want",
        "joints",
    ]);
    assert!(err.contains("not finite"), "{err}");
}

#[test]
fn train_refuses_bad_input_and_leaves_no_partial_file() {
    let dir = TempDir::new("train-bad");
    let data = dir.join("data.csv");
    std::fs::write(&data, "shoulder_pitch,shoulder_roll,shoulder_yaw,elbow,x,y,z,quality\n0,0,0,0.1,0,0,0,0\n0.1,0.1,0.1,0.2,0.1,0.1,0.1,0.1\n").unwrap();
    let out = dir.join("out.skill");
    let spec = repo("config/skills/icub_kinematics.toml");
    // A spec naming a column the data lacks.
    let bad_spec = dir.join("spec.toml");
    std::fs::write(
        &bad_spec,
        std::fs::read_to_string(&spec)
            .unwrap()
            .replace("\"x\", \"y\", \"z\"", "\"x\", \"y\", \"height\""),
    )
    .unwrap();
    let err = fails(&[
        "train",
        "--skill",
        bad_spec.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        err.contains("spec.toml") && err.contains("`height`") && err.contains("data.csv"),
        "{err}"
    );
    // Malformed data, with its line.
    let bad_data = dir.join("bad.csv");
    std::fs::write(&bad_data, "shoulder_pitch,shoulder_roll,shoulder_yaw,elbow,x,y,z,quality\n0,0,0,0,0,0,0,0\n0,0,0,0,0,inf,0,0\n").unwrap();
    let err = fails(&[
        "train",
        "--skill",
        spec.to_str().unwrap(),
        "--data",
        bad_data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(err.contains("bad.csv: line 3, column `y`"), "{err}");
    // A spec that does not parse, with its line.
    let broken = dir.join("broken.toml");
    std::fs::write(&broken, "name = \"x\"\nmotor = [\n").unwrap();
    let err = fails(&[
        "train",
        "--skill",
        broken.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        err.contains("broken.toml") && err.contains("line 2"),
        "{err}"
    );
    // An output directory that does not exist.
    let err = fails(&[
        "train",
        "--skill",
        spec.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
        "--out",
        "/no/such/dir/x.skill",
    ]);
    assert!(err.contains("/no/such/dir/x.skill"), "{err}");
    assert_eq!(
        dir.files(),
        ["bad.csv", "broken.toml", "data.csv", "spec.toml"],
        "no output, no temporary file"
    );
}

#[test]
fn damaged_skill_files_are_refused_by_inspect_and_query() {
    let dir = TempDir::new("damaged");
    let data = dir.join("data.csv");
    let robot = repo("config/robots/icub_right_arm.toml");
    ok(&[
        "babble",
        "--robot",
        robot.to_str().unwrap(),
        "--random",
        "300",
        "--out",
        data.to_str().unwrap(),
    ]);
    let skill = dir.join("roll.skill");
    ok(&[
        "train",
        "--skill",
        repo("config/skills/icub_shoulder_roll.toml")
            .to_str()
            .unwrap(),
        "--data",
        data.to_str().unwrap(),
        "--out",
        skill.to_str().unwrap(),
    ]);
    let good = std::fs::read(&skill).unwrap();
    let mut corrupt = good.clone();
    let n = corrupt.len();
    corrupt[n - 10] ^= 0xff;
    let mut newer = good.clone();
    newer[8] = 99;
    let cases: [(&str, Vec<u8>, &str); 4] = [
        (
            "truncated.skill",
            good[..good.len() / 2].to_vec(),
            "truncated",
        ),
        ("corrupt.skill", corrupt, "corrupted"),
        ("newer.skill", newer, "format version 99 is newer"),
        (
            "text.skill",
            b"hello".to_vec(),
            "not a skillfield skill file",
        ),
    ];
    for (name, bytes, want) in cases {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        for args in [
            vec!["inspect", p.to_str().unwrap()],
            vec![
                "query",
                p.to_str().unwrap(),
                "--given",
                "shoulder_roll=1",
                "--want",
                "joints",
            ],
        ] {
            let err = fails(&args);
            assert!(err.contains(name) && err.contains(want), "{args:?}: {err}");
        }
    }
    // The good one answers: a shoulder-roll target activates the postures with that roll.
    let out = ok(&[
        "query",
        skill.to_str().unwrap(),
        "--given",
        "shoulder_roll=1.25",
        "--want",
        "joints",
    ]);
    assert!(out.contains("field `joints`"), "{out}");
}

/// The number of active units `query` reports.
fn active_units(out: &str) -> usize {
    out.split(" of ")
        .next()
        .unwrap()
        .rsplit(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

#[test]
fn at_least_targets_activate_every_posture_above_the_bound() {
    let dir = TempDir::new("at-least");
    let skill = babble_and_train(
        &dir,
        &repo("config/skills/icub_joint_limits.toml"),
        "limits",
        7,
    );
    let skill_s = skill.to_str().unwrap();
    let grid = dir.join("limits.csv");
    let grid_s = grid.to_str().unwrap();
    let query = |given: &str| ok(&["query", skill_s, "--given", given, "--want", "joints"]);
    // Quality at least 0.4 takes in the postures near 0.4 and every better one.
    let (near, above, top) = (
        active_units(&query("quality=0.4")),
        active_units(&query("quality>=0.4")),
        active_units(&query("quality=1")),
    );
    assert!(above > near && above > top, "{near} / {above} / {top}");
    assert!(
        above < active_units(&query("quality>=0")),
        "a bound of 0 takes everything"
    );
    let err = fails(&[
        "query",
        skill_s,
        "--given",
        "quality>=x",
        "--want",
        "joints",
    ]);
    assert!(err.contains("`quality>=x`: `x` is not a number"), "{err}");
    // `reach --without` names a skill of the system.
    let err = fails(&[
        "reach",
        "--system",
        &repo("config/systems/icub_exp2.toml").to_string_lossy(),
        "--targets",
        grid_s,
        "--out",
        dir.join("r.csv").to_str().unwrap(),
        "--without",
        "nosuch",
    ]);
    assert!(
        err.contains("--without nosuch") && err.contains("reach, limits"),
        "{err}"
    );
    // Bad `--tolerance`, `--timeout`, `--settle-window`: refused naming the flag, before
    // anything starts.
    for (flag, value, says) in [
        ("--tolerance", "-1", "--tolerance -1: a distance in metres"),
        (
            "--tolerance",
            "NaN",
            "--tolerance NaN: a distance in metres",
        ),
        ("--timeout", "0", "--timeout must be > 0"),
        ("--settle-window", "0", "--settle-window must be > 0"),
    ] {
        let err = fails(&[
            "reach",
            "--system",
            &repo("config/systems/icub_reach.toml").to_string_lossy(),
            "--targets",
            grid_s,
            "--out",
            dir.join("r.csv").to_str().unwrap(),
            flag,
            value,
        ]);
        assert!(err.contains(says), "{flag} {value}: {err}");
    }
    assert!(!dir.join("r.csv").exists(), "nothing is written");
}

/// `margins` compares reached and selected postures with the limit of each target: a posture
/// that reaches its target cannot beat the limit, and the limit is at least its margin.
#[test]
fn margins_reports_the_fraction_of_the_limit_and_refuses_bad_files() {
    let dir = TempDir::new("margins");
    let robot = repo(ICUB);
    let robot = robot.to_str().unwrap();
    // Two postures and their hands (the true kinematics), as `reach` would record them.
    let postures = [[-0.8, 1.2, 0.5, 1.0], [-1.5, 0.2, 1.6, 0.2]];
    let mut rows = Vec::new();
    for q in postures {
        let h = hand_of(robot, q);
        rows.push(reach_row(h, q, [f64::NAN; 4], q, (1.0, 0.5), "converged"));
    }
    let results = dir.join("results.csv");
    skillfield_client::write_csv(&results, &rows).unwrap();
    let per_target = dir.join("per_target.csv");
    let out = ok(&[
        "margins",
        "--robot",
        robot,
        "--results",
        results.to_str().unwrap(),
        "--out",
        per_target.to_str().unwrap(),
    ]);
    assert!(out.contains("targets: 2 (2 reachable"), "{out}");
    let row = out.lines().find(|l| l.contains("results.csv |")).unwrap();
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    // | file | rows | reached | of the limit | selected | of the limit |
    assert_eq!(cells[2], "2", "{row}");
    let of_limit: f64 = cells[4].parse().unwrap();
    assert!(of_limit > 0.0 && of_limit <= 1.0, "{row}");
    assert_eq!(cells[5], "NaN", "no selection: {row}");
    let text = std::fs::read_to_string(&per_target).unwrap();
    for line in text.lines().skip(1) {
        let v: Vec<&str> = line.split(',').collect();
        let (limit, reached): (f64, f64) = (v[4].parse().unwrap(), v[5].parse().unwrap());
        assert!(limit >= reached - 1e-9, "{line}");
    }
    // A target nobody reaches, and files that cannot be used.
    let far = dir.join("far.csv");
    std::fs::write(&far, "x,y,z\n2.0,2.0,2.0\n").unwrap();
    let out = ok(&[
        "margins",
        "--robot",
        robot,
        "--targets",
        far.to_str().unwrap(),
    ]);
    assert!(
        out.contains("targets: 1 (0 reachable") && out.contains("mean limit none"),
        "{out}"
    );
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "a,b\n1,2\n").unwrap();
    let err = fails(&[
        "margins",
        "--robot",
        robot,
        "--targets",
        bad.to_str().unwrap(),
    ]);
    assert!(
        err.contains("bad.csv") && err.contains("no column `x`"),
        "{err}"
    );
    let err = fails(&["margins", "--robot", robot]);
    assert!(err.contains("give --results"), "{err}");
}

/// `margins` reports the reach time against the minimum-time move (the largest joint distance
/// from `start_<joint>` to the final posture over the speed limit) and the walk from the
/// selection to the final posture, from the columns `reach` writes.
#[test]
fn margins_reports_time_against_the_minimum_time_move_and_the_walk() {
    let dir = TempDir::new("margins-time");
    let robot = repo(ICUB);
    let robot = robot.to_str().unwrap();
    // (final, start, selected, seconds, arrived_s, status): the largest joint distances from
    // the start are 0.3 and 0.6 rad (0.2 and 0.4 s at 1.5 rad/s), the walks 0.1 and 0.2 rad.
    let rows = [
        (
            [-0.8, 1.2, 0.5, 1.0],
            [-0.8, 1.2, 0.4, 0.7],
            [-0.8, 1.1, 0.5, 1.0],
            0.5,
            0.24,
            "converged",
        ),
        (
            [-1.0, 1.0, 0.6, 1.2],
            [-0.4, 1.1, 0.6, 1.2],
            [-1.0, 1.0, 0.6, 1.4],
            0.6,
            0.44,
            "timeout",
        ),
    ];
    let rows: Vec<_> = rows
        .iter()
        .enumerate()
        .map(|(k, (fin, start, sel, secs, arrived, status))| {
            let mut r = reach_row(
                hand_of(robot, *fin),
                *fin,
                *sel,
                *start,
                (*secs, *arrived),
                status,
            );
            r.error_m = 0.001 * (k + 1) as f64;
            r
        })
        .collect();
    let results = dir.join("timed.csv");
    skillfield_client::write_csv(&results, &rows).unwrap();
    let out = ok(&[
        "margins",
        "--robot",
        robot,
        "--results",
        results.to_str().unwrap(),
    ]);
    let row = out
        .lines()
        .filter(|l| l.contains("timed.csv |"))
        .nth(1)
        .unwrap_or_else(|| panic!("a time row: {out}"));
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    // | file | converged | median error | p95 | median seconds | median minimum | s/min | arrived/min | walk |
    assert_eq!(cells[2], "50 %", "{row}");
    assert_eq!(cells[3], "1.000 mm", "{row}");
    assert_eq!(cells[4], "2.000 mm", "{row}");
    assert_eq!(cells[5], "0.500 s", "{row}");
    assert_eq!(cells[6], "0.200 s", "{row}");
    assert_eq!(
        cells[7], "1.50, 2.50",
        "seconds 0.5 / 0.2 and 0.6 / 0.4: {row}"
    );
    assert_eq!(
        cells[8], "1.10, 1.20",
        "arrived 0.24 / 0.2 and 0.44 / 0.4: {row}"
    );
    assert_eq!(cells[9], "0.100, 0.200", "{row}");
    // Another speed limit scales the minimum time.
    let out = ok(&[
        "margins",
        "--robot",
        robot,
        "--results",
        results.to_str().unwrap(),
        "--max-velocity",
        "3",
    ]);
    let row = out
        .lines()
        .filter(|l| l.contains("timed.csv |"))
        .nth(1)
        .unwrap();
    assert!(row.contains("| 0.100 s | 3.00, 5.00 |"), "{row}");
    let err = fails(&[
        "margins",
        "--robot",
        robot,
        "--results",
        results.to_str().unwrap(),
        "--max-velocity",
        "0",
    ]);
    assert!(err.contains("--max-velocity"), "{err}");
    // A start that is not a number names its line and column.
    let bad = dir.join("bad_start.csv");
    let csv = std::fs::read_to_string(&results).unwrap();
    let mut lines: Vec<String> = csv.lines().map(String::from).collect();
    let mut cells: Vec<String> = lines[2].split(',').map(String::from).collect();
    let k = cells.len() - 3;
    cells[k] = "x".into();
    lines[2] = cells.join(",");
    std::fs::write(&bad, lines.join("\n") + "\n").unwrap();
    let err = fails(&[
        "margins",
        "--robot",
        robot,
        "--results",
        bad.to_str().unwrap(),
    ]);
    assert!(
        err.contains("bad_start.csv")
            && err.contains("line 3")
            && err.contains("start_shoulder_yaw"),
        "{err}"
    );
}

#[test]
fn record_and_replay_refuse_bad_input_naming_it() {
    let dir = TempDir::new("recbad");
    // An unknown topic: the error lists the topics (before any namespace is opened).
    let out = dir.join("x.mcap");
    let err = fails(&[
        "record",
        "--out",
        out.to_str().unwrap(),
        "--topics",
        "state,nosuch",
        "--namespace",
        "recbadoffline",
    ]);
    assert!(err.contains("unknown topic `nosuch`"), "{err}");
    assert!(
        err.contains("state, command, selection, dnf/input"),
        "{err}"
    );
    assert!(
        !out.exists() && !dir.join("x.mcap.part").exists(),
        "no file left"
    );
    // Not an MCAP file, a missing one, an empty one, a bad speed.
    let text = dir.join("notes.txt");
    std::fs::write(&text, "not a recording\n").unwrap();
    let err = fails(&["replay", text.to_str().unwrap()]);
    assert!(err.contains("notes.txt: not an MCAP file"), "{err}");
    let err = fails(&["replay", dir.join("missing.mcap").to_str().unwrap()]);
    assert!(err.contains("missing.mcap: cannot read"), "{err}");
    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"\x89MCAP0\r\n").unwrap();
    let err = fails(&["replay", empty.to_str().unwrap()]);
    assert!(
        err.contains("empty.mcap: truncated before its first bus message"),
        "{err}"
    );
    let err = fails(&["replay", empty.to_str().unwrap(), "--speed", "0"]);
    assert!(err.contains("--speed 0: give a positive factor"), "{err}");
}

/// An MCAP file with one `/bus/state` channel whose schema says `schema_name` and
/// `layout` (what `skillfield record` writes, with another build's type or layout).
fn recording_of(path: &std::path::Path, schema_name: &str, layout: &str, message: &[u8]) {
    let f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .create(f)
        .unwrap();
    let schema = w
        .add_schema(schema_name, "skillfield-bus-layout", layout.as_bytes())
        .unwrap();
    let ch = w
        .add_channel(schema, "/bus/state", "skillfield-bus", &Default::default())
        .unwrap();
    let header = mcap::records::MessageHeader {
        channel_id: ch,
        sequence: 1,
        log_time: 1,
        publish_time: 1,
    };
    w.write_to_known_channel(&header, message).unwrap();
    w.finish().unwrap();
}

#[test]
fn replay_refuses_a_recording_of_another_build_naming_the_types() {
    let dir = TempDir::new("recother");
    let size = size_of::<skillfield_bus::State>();
    let msg = vec![0u8; size];
    let fixed = |bytes: usize| format!(r#"{{"layout":"fixed","bytes":{bytes}}}"#);
    // An older version of the type (before the messages named their publisher's
    // incarnation).
    let v0 = dir.join("v0.mcap");
    recording_of(&v0, "skillfield::State/1", &fixed(size), &msg);
    let err = fails(&[
        "replay",
        v0.to_str().unwrap(),
        "--namespace",
        "recotheroffline",
    ]);
    assert!(
        err.contains("recorded by another build")
            && err.contains(
                "`/bus/state`: recorded as skillfield::State/1, this build has skillfield::State/2"
            ),
        "{err}"
    );
    // The same name, another layout.
    let grown = dir.join("grown.mcap");
    recording_of(&grown, "skillfield::State/2", &fixed(size + 8), &msg);
    let err = fails(&[
        "replay",
        grown.to_str().unwrap(),
        "--namespace",
        "recotheroffline",
    ]);
    assert!(
        err.contains(&format!(
            "recorded layout {} bytes, this build's {size} bytes",
            size + 8
        )),
        "{err}"
    );
}

/// The hand of posture `q` of the iCub (`fk`, the true kinematics).
fn hand_of(robot: &str, q: [f64; 4]) -> [f64; 3] {
    let out = ok(&[
        "fk",
        "--robot",
        robot,
        "--joints",
        &format!("{},{},{},{}", q[0], q[1], q[2], q[3]),
    ]);
    let v: Vec<f64> = out
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .skip(4)
        .map(|x| x.parse().unwrap())
        .collect();
    [v[0], v[1], v[2]]
}

/// A row as `reach` writes it: the hand on `target` at posture `fin`.
fn reach_row(
    target: [f64; 3],
    fin: [f64; 4],
    selected: [f64; 4],
    start: [f64; 4],
    (seconds, arrived_s): (f64, f64),
    status: &str,
) -> skillfield_client::ReachRow {
    let names = ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow"];
    skillfield_client::ReachRow {
        target,
        tasks: Vec::new(),
        joints: names.iter().map(|n| n.to_string()).zip(fin).collect(),
        hand: target,
        error_m: 0.0,
        status: status.parse().unwrap(),
        cycles: 100,
        reselections: 0,
        set_unix_s: 1.8e9,
        seconds,
        arrived_s,
        first_command_s: 0.05,
        selected: selected.to_vec(),
        start: start.to_vec(),
    }
}
