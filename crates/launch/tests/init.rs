//! `init` on the repository's URDFs with small fields: what it chooses, what it writes, what
//! it refuses.
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

use skillfield_kinematics::Robot;
use skillfield_launch::init::{
    HandUnits, InitOptions, JointUnits, init, parse_bytes, parse_hand_units, parse_ranges,
};
use skillfield_launch::no_progress;
use skillfield_skill::SkillSpec;
use skillfield_system::System;
use std::path::{Path, PathBuf};

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

fn scratch(test: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("skillfield-init-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn ur5e(out: PathBuf) -> InitOptions {
    InitOptions {
        urdf: repo("config/robots/urdf/ur5e.urdf"),
        root: "base_link".into(),
        tip: "tool0".into(),
        out,
        tip_offset: None,
        joints: None,
        hold: Vec::new(),
        units: Some(JointUnits::All(4)),
        hand: Some(HandUnits::All(6)),
        ranges: Vec::new(),
        name: None,
        memory_budget: 4 << 30,
        storage: None,
        force: false,
    }
}

#[test]
fn init_learns_the_joints_that_move_the_hand_and_writes_a_system_that_loads() {
    let dir = scratch("ur5e");
    let out = dir.join("ur5e");
    let r = init(&ur5e(out.clone()), &no_progress).unwrap();
    // wrist_3 turns tool0 about its own origin: held, and said why.
    let learned: Vec<&str> = r.learned.iter().map(|(j, _, _)| j.as_str()).collect();
    assert_eq!(
        learned,
        [
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint"
        ]
    );
    assert_eq!(
        r.held,
        [(
            "wrist_3_joint".to_string(),
            0.0,
            "it does not move the hand"
        )]
    );
    // +-2 pi limits are learned over [-pi, pi]; the elbow's +-pi as they are.
    let pi = std::f64::consts::PI;
    assert!(
        r.learned
            .iter()
            .all(|(_, u, rg)| *u == 4 && *rg == (-pi, pi))
    );
    assert!(r.weights > 0 && r.peak_bytes == r.weights * skillfield_launch::init::BYTES_PER_WEIGHT);

    for f in [
        "robot.toml",
        "skills/reach.toml",
        "skills/joint_limits.toml",
        "system.toml",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let robot = Robot::load(out.join("robot.toml")).unwrap();
    assert_eq!(robot.dof(), 5);
    assert_eq!(robot.ranges()[0], (-pi, pi));
    assert_eq!(
        robot.limits()[0],
        (-2.0 * pi, 2.0 * pi),
        "the simulator keeps the URDF limits"
    );
    let sys = System::load(&out.join("system.toml")).unwrap();
    assert_eq!(sys.motor.dims().len(), 5);
    assert_eq!(sys.motor.dims()[0].name, "shoulder_pan_joint");
    assert_eq!(sys.skills.len(), 2);
    // Every skill's motor field is the system's (the arbiter compares their hashes).
    for s in &sys.skills {
        let (spec, _) = SkillSpec::load(s.spec.as_ref().unwrap()).unwrap();
        let motor = spec.fields.iter().find(|f| f.name == "joints").unwrap();
        assert_eq!(motor.units, [4; 5]);
        let range = motor.range.as_ref().unwrap();
        for (d, [lo, hi]) in sys.motor.dims().iter().zip(range) {
            assert_eq!((d.lo, d.hi), (*lo, *hi));
        }
    }
    let (reach, _) = SkillSpec::load(&out.join("skills/reach.toml")).unwrap();
    assert_eq!(reach.fields[1].units, [6, 6, 6]);

    // An existing directory is refused without --force, replaced with it.
    let e = init(&ur5e(out.clone()), &no_progress)
        .unwrap_err()
        .to_string();
    assert!(e.contains("exists") && e.contains("--force"), "{e}");
    let mut again = ur5e(out.clone());
    again.force = true;
    again.units = Some(JointUnits::All(3));
    init(&again, &no_progress).unwrap();
    assert!(
        std::fs::read_to_string(out.join("system.toml"))
            .unwrap()
            .contains("units = [3, 3, 3, 3, 3]")
    );
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left.len(), 1, "no staging directory is left: {left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_tool_offset_makes_the_last_wrist_move_the_hand_and_ranges_and_holds_are_taken() {
    let dir = scratch("tool");
    let mut o = ur5e(dir.join("arm"));
    o.tip_offset = Some([0.0, 0.05, 0.1]);
    let r = init(&o, &no_progress).unwrap();
    assert_eq!(r.learned.len(), 6, "with a tool point wrist_3 moves it");
    assert!(
        std::fs::read_to_string(dir.join("arm/robot.toml"))
            .unwrap()
            .contains("tool = [0.0, 0.05, 0.1]")
    );

    let mut o = ur5e(dir.join("arm2"));
    o.joints = Some(vec![
        "shoulder_pan_joint".into(),
        "shoulder_lift_joint".into(),
        "elbow_joint".into(),
    ]);
    o.hold = vec![("wrist_1_joint".into(), -1.5)];
    o.ranges = parse_ranges("range", "shoulder_lift_joint=-3.1:0,elbow_joint=-2:2").unwrap();
    let r = init(&o, &no_progress).unwrap();
    assert_eq!(r.learned[1].2, (-3.1, 0.0));
    assert_eq!(r.learned[2].2, (-2.0, 2.0));
    assert!(
        r.held
            .contains(&("wrist_1_joint".to_string(), -1.5, "--hold"))
    );
    assert!(
        r.held
            .contains(&("wrist_2_joint".to_string(), 0.0, "not in --joints"))
    );
    let robot = Robot::load(dir.join("arm2/robot.toml")).unwrap();
    assert_eq!(robot.ranges()[1], (-3.1, 0.0));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_choices_are_refused_naming_the_flag_and_nothing_is_written() {
    let dir = scratch("bad");
    let out = dir.join("arm");
    let refuse = |f: &dyn Fn(&mut InitOptions)| {
        let mut o = ur5e(out.clone());
        f(&mut o);
        let e = init(&o, &no_progress).unwrap_err();
        assert!(!out.exists(), "nothing written after: {e:#}");
        format!("{e:#}")
    };
    let e = refuse(&|o| o.joints = Some(vec!["elbow_joint".into(), "shoulder_pan_joint".into()]));
    assert!(e.contains("chain order"), "{e}");
    let e = refuse(&|o| o.joints = Some(vec!["gripper".into()]));
    assert!(
        e.contains("--joints") && e.contains("`gripper`") && e.contains("shoulder_pan_joint"),
        "{e}"
    );
    let e = refuse(&|o| o.hold = vec![("nope".into(), 0.0)]);
    assert!(e.contains("--hold") && e.contains("`nope`"), "{e}");
    let e = refuse(&|o| o.ranges = vec![("elbow_joint".into(), (-4.0, 0.0))]);
    assert!(
        e.contains("--range") && e.contains("elbow_joint") && e.contains("limits"),
        "{e}"
    );
    let e = refuse(&|o| o.ranges = vec![("wrist_3_joint".into(), (-1.0, 1.0))]);
    assert!(
        e.contains("--range") && e.contains("not a learned joint"),
        "{e}"
    );
    let e = refuse(&|o| o.tip = "no_such_link".into());
    assert!(e.contains("ur5e.urdf") && e.contains("no_such_link"), "{e}");
    let e = refuse(&|o| o.memory_budget = 1 << 20);
    assert!(e.contains("--memory-budget"), "{e}");
    // It names the field sizes that need it (4 units per joint here).
    assert!(e.contains("motor field 4 x 4 x"), "{e}");
    assert!(e.contains("hand field "), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn without_units_the_fields_shrink_to_fit_the_memory_budget() {
    let dir = scratch("budget");
    let mut o = ur5e(dir.join("arm"));
    o.units = None;
    o.memory_budget = 200 << 20;
    let r = init(&o, &no_progress).unwrap();
    let u = r.learned[0].1;
    assert!(
        u < 10 && r.learned.iter().all(|(_, v, _)| *v == u),
        "{:?}",
        r.learned
    );
    assert!(r.peak_bytes <= o.memory_budget);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sizes_parse_with_their_units_and_bad_ones_name_the_flag() {
    assert_eq!(
        parse_hand_units("hand-units", "25mm").unwrap(),
        HandUnits::Spacing(0.025)
    );
    assert_eq!(
        parse_hand_units("hand-units", "0.1m").unwrap(),
        HandUnits::Spacing(0.1)
    );
    assert_eq!(
        parse_hand_units("hand-units", "20,21,22").unwrap(),
        HandUnits::Each([20, 21, 22])
    );
    assert_eq!(parse_bytes("memory-budget", "4GiB").unwrap(), 4 << 30);
    assert_eq!(
        parse_bytes("memory-budget", "1500M").unwrap(),
        1_500_000_000
    );
    assert_eq!(
        parse_ranges("range", "a=-1.5:-0.5").unwrap(),
        [("a".to_string(), (-1.5, -0.5))]
    );
    for (f, e) in [
        (
            parse_hand_units("hand-units", "1,2").map(|_| ()),
            "--hand-units",
        ),
        (
            parse_bytes("memory-budget", "4 parsecs").map(|_| ()),
            "--memory-budget",
        ),
        (parse_ranges("range", "a=1:0").map(|_| ()), "--range"),
        (parse_ranges("range", "a=1").map(|_| ()), "--range"),
    ] {
        assert!(f.unwrap_err().to_string().starts_with(e));
    }
}

/// Six learned joints (the UR5e with a tool point off wrist 3's axis, 4 units per joint to keep
/// the test quick): the skills keep their samples, the hand field is sized by what the answer
/// holds of the oracle's solutions, and the written specs load and train.
#[test]
fn six_joints_keep_their_samples_and_the_hand_field_is_sized_by_the_manifold() {
    let dir = scratch("ur5e6");
    let out = dir.join("ur5e6");
    let o = InitOptions {
        tip_offset: Some([0.05, 0.0, 0.1]),
        units: Some(JointUnits::All(5)),
        hand: None,
        name: Some("ur5e6".into()),
        ..ur5e(out.clone())
    };
    let r = init(&o, &no_progress).unwrap();
    assert_eq!(r.learned.len(), 6, "wrist 3 moves the tool point");
    assert_eq!(r.storage, skillfield_skill::Storage::Samples);
    assert_eq!(r.weights, 0);
    let held = r.manifold_held.unwrap();
    assert!((0.0..=1.0).contains(&held), "{held}");
    for spec in ["skills/reach.toml", "skills/joint_limits.toml"] {
        let (s, _) = SkillSpec::load(&out.join(spec)).unwrap();
        assert_eq!(s.storage, skillfield_skill::Storage::Samples, "{spec}");
    }
    System::load(&out.join("system.toml")).unwrap();
    // --storage weights on the same arm is the weights path (here: refused over a tiny budget,
    // naming the sizes).
    let o = InitOptions {
        storage: Some(skillfield_skill::Storage::Weights),
        memory_budget: 1 << 20,
        force: true,
        ..o
    };
    let e = init(&o, &no_progress).unwrap_err().to_string();
    assert!(e.contains("non-zero weights"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
