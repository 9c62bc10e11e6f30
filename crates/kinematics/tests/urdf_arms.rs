//! URDF arms: forward kinematics against Pinocchio (an independent implementation; the
//! reference CSVs and the script that made them are in `tests/data/`), learned ranges, the
//! tool point, and the chains a serial arm cannot be.
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

use skillfield_kinematics::{LearnedJoint, Robot, RobotError, UrdfArm, UrdfJointKind, urdf_chain};
use std::path::{Path, PathBuf};

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

/// Every row of a reference CSV: joint values, then x, y, z.
fn reference(name: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(repo(&format!("tests/data/{name}"))).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .filter(|l| !l.is_empty())
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (header[..header.len() - 3].to_vec(), rows)
}

/// The chain with every joint in `joints` learned (no ranges, no hold, no tool).
fn all_learned(urdf: &str, root: &str, tip: &str, joints: &[String]) -> Robot {
    let arm = UrdfArm {
        name: "reference".into(),
        root: root.into(),
        tip: tip.into(),
        learned: joints
            .iter()
            .map(|j| LearnedJoint {
                joint: j.clone(),
                name: j.clone(),
                range: None,
            })
            .collect(),
        ..UrdfArm::default()
    };
    let path = repo(urdf);
    Robot::from_urdf_str(
        &arm,
        &std::fs::read_to_string(&path).unwrap(),
        &path.display().to_string(),
    )
    .unwrap()
}

fn max_error(robot: &Robot, rows: &[Vec<f64>]) -> f64 {
    let n = robot.dof();
    rows.iter()
        .map(|r| {
            let p = robot.hand_position(&r[..n]).unwrap();
            (0..3).map(|k| (p[k] - r[n + k]).abs()).fold(0.0, f64::max)
        })
        .fold(0.0, f64::max)
}

#[test]
fn forward_kinematics_matches_pinocchio_on_every_arm() {
    let (joints, rows) = reference("fk_ur5e.csv");
    assert!(rows.len() >= 1000 && joints.len() == 6);
    let ur = all_learned(
        "config/robots/urdf/ur5e.urdf",
        "base_link",
        "tool0",
        &joints,
    );
    let e_ur = max_error(&ur, &rows);

    let (joints, rows) = reference("fk_panda.csv");
    assert!(rows.len() >= 1000 && joints.len() == 7);
    let panda = all_learned(
        "config/robots/urdf/panda.urdf",
        "panda_link0",
        "panda_link8",
        &joints,
    );
    let e_panda = max_error(&panda, &rows);

    // The iCub through its robot file (4 learned joints, the others held at 0).
    let (joints, rows) = reference("fk_icub.csv");
    let icub = Robot::load(repo("config/robots/icub_right_arm_urdf.toml")).unwrap();
    assert_eq!(icub.dof(), joints.len());
    let e_icub = max_error(&icub, &rows);
    println!("max |FK - Pinocchio|: UR5e {e_ur:.2e} m, Panda {e_panda:.2e} m, iCub {e_icub:.2e} m");
    for (arm, e) in [("UR5e", e_ur), ("Panda", e_panda), ("iCub", e_icub)] {
        assert!(e <= 1e-9, "{arm}: {e} m from Pinocchio");
    }
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn scratch(test: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("skillfield-urdf-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn learned_ranges_hold_and_tool_point_come_from_the_robot_file() {
    let dir = scratch("ranges");
    let urdf = repo("config/robots/urdf/ur5e.urdf");
    let file = write(
        &dir,
        "ur.toml",
        &format!(
            r#"name = "ur"
convention = "urdf"
urdf = "{}"
root = "base_link"
tip = "tool0"
tool = [0.0, 0.0, 0.1]
learned = [
  {{ joint = "shoulder_pan_joint", range = [-1.0, 2.0] }},
  {{ joint = "shoulder_lift_joint" }},
  {{ joint = "elbow_joint", name = "elbow" }},
]
hold = {{ wrist_1_joint = 0.5, wrist_2_joint = -0.25 }}
"#,
            urdf.display()
        ),
    );
    let r = Robot::load(&file).unwrap();
    assert_eq!(
        r.joint_names(),
        ["shoulder_pan_joint", "shoulder_lift_joint", "elbow"]
    );
    let tau = std::f64::consts::TAU;
    assert_eq!(
        r.limits(),
        [
            (-tau, tau),
            (-tau, tau),
            (-std::f64::consts::PI, std::f64::consts::PI)
        ]
    );
    assert_eq!(r.ranges()[0], (-1.0, 2.0));
    assert_eq!(r.ranges()[1], (-tau, tau), "no range: the limits");
    // The hand is 0.1 m along tool0's z axis, held joints at their values.
    let q = [0.3, -1.1, 0.7];
    let frames = r.frames(&q).unwrap();
    let tip = frames[frames.len() - 2];
    let hand = r.hand_position(&q).unwrap();
    for k in 0..3 {
        assert!((hand[k] - (tip[(k, 3)] + 0.1 * tip[(k, 2)])).abs() < 1e-12);
    }
    let all = all_learned(
        "config/robots/urdf/ur5e.urdf",
        "base_link",
        "tool0",
        &[
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint",
        ]
        .map(String::from),
    );
    let t = all.frames(&[0.3, -1.1, 0.7, 0.5, -0.25, 0.0]).unwrap();
    let t = t.last().unwrap();
    for k in 0..3 {
        assert!((hand[k] - (t[(k, 3)] + 0.1 * t[(k, 2)])).abs() < 1e-12);
    }

    // A range outside the limits is refused, naming the joint.
    let bad = write(
        &dir,
        "bad.toml",
        &std::fs::read_to_string(&file)
            .unwrap()
            .replace("[-1.0, 2.0]", "[-1.0, 7.0]"),
    );
    let e = Robot::load(&bad).unwrap_err().to_string();
    assert!(
        e.contains("shoulder_pan_joint") && e.contains("learned range"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

const LINKS: &str = r#"<link name="a"/><link name="b"/><link name="c"/><link name="d"/>"#;

fn joint(name: &str, kind: &str, parent: &str, child: &str) -> String {
    format!(
        r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>
<origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#
    )
}

fn urdf(joints: &[String]) -> String {
    format!(r#"<robot name="t">{LINKS}{}</robot>"#, joints.concat())
}

fn learned(names: &[&str]) -> Vec<LearnedJoint> {
    names
        .iter()
        .map(|n| LearnedJoint {
            joint: (*n).into(),
            name: (*n).into(),
            range: None,
        })
        .collect()
}

fn build(text: &str, names: &[&str]) -> Result<Robot, RobotError> {
    let arm = UrdfArm {
        name: "t".into(),
        root: "a".into(),
        tip: "d".into(),
        learned: learned(names),
        ..UrdfArm::default()
    };
    Robot::from_urdf_str(&arm, text, "t.urdf")
}

#[test]
fn chains_that_are_not_serial_arms_are_refused_naming_the_joint() {
    let good = urdf(&[
        joint("j1", "revolute", "a", "b"),
        joint("j2", "continuous", "b", "c"),
        joint("j3", "revolute", "c", "d"),
    ]);
    let chain = urdf_chain(&good, "t.urdf", "a", "d").unwrap();
    assert_eq!(
        chain.iter().map(|j| j.kind).collect::<Vec<_>>(),
        [
            UrdfJointKind::Revolute,
            UrdfJointKind::Continuous,
            UrdfJointKind::Revolute
        ]
    );
    assert_eq!(
        chain[1].limits,
        (-std::f64::consts::PI, std::f64::consts::PI)
    );
    assert_eq!(build(&good, &["j1", "j3"]).unwrap().dof(), 2);

    let msg = |r: Result<Robot, RobotError>| r.unwrap_err().to_string();
    // Out of chain order, twice, not on the chain.
    let e = msg(build(&good, &["j3", "j1"]));
    assert!(e.contains("chain order") && e.contains("`j1`"), "{e}");
    let e = msg(build(&good, &["j1", "j1"]));
    assert!(e.contains("`j1` is learned twice"), "{e}");
    let e = msg(build(&good, &["j9"]));
    assert!(
        e.contains("`j9`") && e.contains("not a movable joint"),
        "{e}"
    );
    // A prismatic or floating joint on the chain.
    for kind in ["prismatic", "floating"] {
        let t = urdf(&[
            joint("j1", "revolute", "a", "b"),
            joint("slide", kind, "b", "c"),
            joint("j3", "revolute", "c", "d"),
        ]);
        let e = msg(build(&t, &["j1"]));
        assert!(
            e.contains("t.urdf") && e.contains("`slide`") && e.contains(kind),
            "{e}"
        );
    }
    // A closed loop: a link with two parent joints, and a walk that comes back.
    let two_parents = urdf(&[
        joint("j1", "revolute", "a", "b"),
        joint("j2", "revolute", "b", "c"),
        joint("j3", "revolute", "c", "d"),
        joint("j4", "revolute", "a", "c"),
    ]);
    let e = msg(build(&two_parents, &["j1"]));
    assert!(e.contains("closed loop") && e.contains("`c`"), "{e}");
    let cycle = urdf(&[
        joint("j2", "revolute", "b", "c"),
        joint("j3", "revolute", "c", "d"),
        joint("j4", "revolute", "d", "b"),
    ]);
    let e = msg(build(&cycle, &["j2"]));
    assert!(e.contains("closed loop"), "{e}");
}
