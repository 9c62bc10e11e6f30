//! The iCub right arm: the project's robot file against iKin's numbers and check values, and
//! the URDF chain of the same arm against the DH table.
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

use skillfield_kinematics::{Robot, RobotError};
use std::path::{Path, PathBuf};

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// iKin's table, limits, workspace box and check values as transcribed from icub-main
/// (`tests/data/icub_right_arm_v1.toml`; its README names the source).
fn reference() -> toml::Table {
    let path = workspace().join("tests/data/icub_right_arm_v1.toml");
    toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
}

/// A 3-vector of floats at `table.key` of the reference file.
fn vec3(r: &toml::Table, table: &str, key: &str) -> [f64; 3] {
    let v = r[table][key].as_array().unwrap();
    assert_eq!(v.len(), 3, "{table}.{key}");
    [0, 1, 2].map(|k| v[k].as_float().unwrap())
}

fn icub() -> Robot {
    Robot::load(workspace().join("config/robots/icub_right_arm.toml")).unwrap()
}

fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
    a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= tol)
}

#[test]
fn learned_joints_and_limits_are_ikins() {
    let arm = icub();
    assert_eq!(
        arm.joint_names(),
        ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow"]
    );
    assert_eq!(arm.joints().len(), 10);
    let reference = reference();
    let lo = reference["project"]["learned_lower"].as_array().unwrap();
    let hi = reference["project"]["learned_upper"].as_array().unwrap();
    for (k, (min, max)) in arm.limits().into_iter().enumerate() {
        assert_eq!(min, lo[k].as_float().unwrap());
        assert_eq!(max, hi[k].as_float().unwrap());
    }
    // Every link's DH numbers are copied exactly.
    let links = reference["link"].as_array().unwrap();
    for (j, l) in arm.joints().iter().zip(links) {
        assert_eq!(j.name, l["name"].as_str().unwrap());
        match &j.model {
            skillfield_kinematics::JointModel::Dh {
                a,
                d,
                alpha,
                offset,
            } => {
                for (got, key) in [(a, "a"), (d, "d"), (alpha, "alpha"), (offset, "offset")] {
                    assert_eq!(*got, l[key].as_float().unwrap(), "{} {key}", j.name);
                }
            }
            other => panic!("DH expected, got {other:?}"),
        }
    }
}

#[test]
fn hand_positions_match_the_check_values() {
    let arm = icub();
    // Zero posture, no clamping.
    let r = reference();
    let p = arm.hand_position(&[0.0; 4]).unwrap();
    let want = vec3(&r, "zero_posture", "hand_position_raw");
    assert!(close(p, want, 1e-9), "{p:?} against {want:?}");
    // Elbow 90.5 deg, the others 0.
    let p = arm
        .hand_position(&[0.0, 0.0, 0.0, 90.5f64.to_radians()])
        .unwrap();
    let want = vec3(&r, "check_values", "elbow_90_5_deg_hand_position");
    assert!(close(p, want, 1e-9), "{p:?} against {want:?}");
    // iKin clamps the elbow into its range: the clamped zero posture.
    let p = arm.hand_position(&arm.clamp(&[0.0; 4])).unwrap();
    let want = vec3(&r, "zero_posture", "hand_position_iKin_clamped");
    assert!(close(p, want, 1e-9), "{p:?} against {want:?}");
}

#[test]
fn the_10_per_joint_grid_spans_the_published_workspace_box() {
    let arm = icub();
    let lim = arm.limits();
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for i in 0..10_000usize {
        let idx = [i / 1000, (i / 100) % 10, (i / 10) % 10, i % 10];
        let q: Vec<f64> = idx
            .iter()
            .zip(&lim)
            .map(|(&k, (a, b))| a + (b - a) * k as f64 / 9.0)
            .collect();
        let p = arm.hand_position(&q).unwrap();
        for d in 0..3 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    let r = reference();
    let (want_lo, want_hi) = (
        vec3(&r, "workspace", "v1_0_min"),
        vec3(&r, "workspace", "v1_0_max"),
    );
    assert!(close(lo, want_lo, 1e-6), "{lo:?} against {want_lo:?}");
    assert!(close(hi, want_hi, 1e-6), "{hi:?} against {want_hi:?}");
}

fn urdf_robot(tip: &str) -> Result<Robot, RobotError> {
    let dir = std::env::temp_dir().join(format!("skillfield-urdf-{}-{tip}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let urdf = workspace().join("config/robots/urdf/iCubGenova03.urdf");
    let file = dir.join("icub_urdf.toml");
    std::fs::write(
        &file,
        format!(
            r#"
name = "icub_right_arm_urdf"
convention = "urdf"
urdf = "{}"
root = "root_link"
tip = "{tip}"
learned = [
  {{ joint = "r_shoulder_pitch", name = "shoulder_pitch" }},
  {{ joint = "r_shoulder_roll", name = "shoulder_roll" }},
  {{ joint = "r_shoulder_yaw", name = "shoulder_yaw" }},
  {{ joint = "r_elbow", name = "elbow" }},
]
"#,
            urdf.display()
        ),
    )
    .unwrap();
    let r = Robot::load(&file);
    std::fs::remove_dir_all(&dir).unwrap();
    r
}

#[test]
fn urdf_chain_agrees_with_the_dh_table_within_0_2_mm() {
    let dh = icub();
    let urdf = Robot::load(workspace().join("config/robots/icub_right_arm_urdf.toml")).unwrap();
    assert_eq!(urdf.joint_names()[..], dh.joint_names()[..]);
    let lim = dh.limits();
    let n = 6;
    let mut worst = 0.0f64;
    for i in 0..n * n * n * n {
        let idx = [i / (n * n * n), (i / (n * n)) % n, (i / n) % n, i % n];
        let q: Vec<f64> = idx
            .iter()
            .zip(&lim)
            .map(|(&k, (a, b))| a + (b - a) * k as f64 / (n - 1) as f64)
            .collect();
        let a = dh.hand_position(&q).unwrap();
        let b = urdf.hand_position(&q).unwrap();
        let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
        worst = worst.max(d);
    }
    eprintln!(
        "largest DH/URDF hand difference over {} postures: {worst:.3e} m",
        n * n * n * n
    );
    assert!(worst < 2e-4, "largest DH/URDF difference {worst} m");
}

#[test]
fn urdf_without_the_named_link_is_refused_naming_the_file_and_link() {
    let e = urdf_robot("r_hand_nonexistent").unwrap_err();
    assert!(matches!(e, RobotError::NoSuchLink { ref link, .. } if link == "r_hand_nonexistent"));
    let msg = e.to_string();
    assert!(
        msg.contains("iCubGenova03.urdf") && msg.contains("r_hand_nonexistent"),
        "{msg}"
    );
}

#[test]
fn the_limit_margin_is_the_worst_joints_distance_to_its_nearer_limit() {
    let r = icub();
    let lim = r.limits();
    let mid: Vec<f64> = lim.iter().map(|(lo, hi)| (lo + hi) / 2.0).collect();
    assert!((r.limit_margin(&mid).unwrap() - 0.5).abs() < 1e-12);
    // One joint a quarter of its range from its upper limit: that joint decides.
    let mut q = mid.clone();
    q[2] = lim[2].1 - 0.25 * (lim[2].1 - lim[2].0);
    assert!((r.limit_margin(&q).unwrap() - 0.25).abs() < 1e-12);
    // At or beyond a limit: 0.
    q[0] = lim[0].0 - 0.1;
    assert_eq!(r.limit_margin(&q).unwrap(), 0.0);
    assert!(r.limit_margin(&mid[..3]).is_err());
}
