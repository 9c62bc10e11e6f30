//! Planar test arms, the posture-quality sensor, and bad robot files.
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

use skillfield_kinematics::{PostureError, Robot, RobotError};
use std::path::{Path, PathBuf};

fn config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../config/robots")
        .join(name)
}

#[test]
fn planar_arms_match_their_closed_form() {
    let two = Robot::load(config("planar_2link.toml")).unwrap();
    let three = Robot::load(config("planar_3link.toml")).unwrap();
    for q in [[0.3, -0.7, 0.2], [1.9, 1.1, -1.4], [-1.2, 0.0, 2.0]] {
        let p = two.hand_position(&q[..2]).unwrap();
        let x = q[0].cos() + 0.8 * (q[0] + q[1]).cos();
        let y = q[0].sin() + 0.8 * (q[0] + q[1]).sin();
        assert!((p[0] - x).abs() < 1e-12 && (p[1] - y).abs() < 1e-12 && p[2] == 0.0);
        let p = three.hand_position(&q).unwrap();
        let (a, b, c) = (q[0], q[0] + q[1], q[0] + q[1] + q[2]);
        let x = 0.5 * a.cos() + 0.4 * b.cos() + 0.3 * c.cos();
        let y = 0.5 * a.sin() + 0.4 * b.sin() + 0.3 * c.sin();
        assert!((p[0] - x).abs() < 1e-12 && (p[1] - y).abs() < 1e-12);
    }
    // Frame origins run from the base to the hand.
    let o = two.frame_origins(&[0.0, 0.0]).unwrap();
    assert_eq!(o.len(), 3);
    assert!((o[1][0] - 1.0).abs() < 1e-12 && (o[2][0] - 1.8).abs() < 1e-12);
}

#[test]
fn posture_quality_is_one_in_the_middle_and_zero_at_any_limit() {
    let arm = Robot::load(config("icub_right_arm.toml")).unwrap();
    let lim = arm.limits();
    let mid: Vec<f64> = lim.iter().map(|(a, b)| (a + b) / 2.0).collect();
    assert!((arm.quality(&mid).unwrap() - 1.0).abs() < 1e-12);
    for k in 0..4 {
        for end in [lim[k].0, lim[k].1, lim[k].1 + 1.0] {
            let mut q = mid.clone();
            q[k] = end;
            assert!(arm.quality(&q).unwrap().abs() < 1e-12, "joint {k} at {end}");
        }
        // Smooth in between: a quarter of the range gives (1 - cos(pi / 2)) / 2 = 0.5.
        let mut q = mid.clone();
        q[k] = lim[k].0 + 0.25 * (lim[k].1 - lim[k].0);
        assert!((arm.quality(&q).unwrap() - 0.5).abs() < 1e-12);
    }
}

#[test]
fn bad_postures_are_refused() {
    let arm = Robot::load(config("planar_2link.toml")).unwrap();
    assert_eq!(
        arm.hand_position(&[0.0]).unwrap_err(),
        PostureError::WrongLength {
            expected: 2,
            got: 1
        }
    );
    assert!(matches!(
        arm.hand_position(&[0.0, f64::NAN]),
        Err(PostureError::NotFinite { ref joint, .. }) if joint == "elbow"
    ));
}

fn parse(text: &str) -> RobotError {
    Robot::from_toml_str(text, "bad.toml", Path::new(".")).unwrap_err()
}

#[test]
fn bad_robot_files_are_refused_naming_the_file_and_the_problem() {
    let e = parse("name = \"x\"\nconvention = \"standard-dh\"\n[[link]]\nname = \"a\"\na = 1.0\n");
    let msg = e.to_string();
    assert!(matches!(e, RobotError::Parse { .. }), "{e:?}");
    assert!(
        msg.contains("bad.toml") && msg.contains("missing field"),
        "{msg}"
    );

    let e = parse("name = \"x\"\nconvention = \"standard-dh\"\n[[link]\n");
    assert!(e.to_string().contains("line 3"), "{e}");

    let e = parse("name = \"x\"\nconvention = \"mdh\"\n");
    assert!(e.to_string().contains("unknown convention `mdh`"), "{e}");

    let link = |min: &str, max: &str| {
        format!(
            "name = \"x\"\nconvention = \"standard-dh\"\n[[link]]\nname = \"a\"\na = 1.0\nd = 0.0\nalpha = 0.0\noffset = 0.0\nmin = {min}\nmax = {max}\n"
        )
    };
    let e = parse(&link("1.0", "-1.0"));
    assert!(e.to_string().contains("joint `a`: limits"), "{e}");
    let e = parse(&link("0.0", "nan"));
    assert!(e.to_string().contains("joint `a`: limits"), "{e}");
    let e = parse(&format!("{}bogus = 1\n", link("-1.0", "1.0")));
    assert!(e.to_string().contains("unknown field `bogus`"), "{e}");

    let e = Robot::load("/nonexistent/robot.toml").unwrap_err();
    assert!(
        matches!(e, RobotError::Read { .. }) && e.to_string().contains("/nonexistent/robot.toml")
    );
}
