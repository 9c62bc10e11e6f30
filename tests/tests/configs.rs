//! Every shipped config file loads and checks: robots, skill specs, systems; and every
//! system's skills share its motor field.
#![allow(clippy::unwrap_used)]
#![allow(clippy::too_many_lines)] // a test or a harness reads as one scenario // test helpers may unwrap: a panic is a test failure

use skillfield_tests::repo;

fn files(dir: &str) -> Vec<std::path::PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(repo(dir))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

#[test]
fn every_robot_loads() {
    let robots = files("config/robots");
    assert!(robots.len() >= 3, "{robots:?}");
    for r in robots {
        let robot = skillfield_kinematics::Robot::load(&r).unwrap();
        let mid: Vec<f64> = robot.limits().iter().map(|(a, b)| (a + b) / 2.0).collect();
        assert!(
            robot
                .hand_position(&mid)
                .unwrap()
                .iter()
                .all(|v| v.is_finite())
        );
    }
}

#[test]
fn every_skill_spec_loads() {
    let specs = files("config/skills");
    assert_eq!(specs.len(), 3, "{specs:?}");
    for s in specs {
        let (spec, _) = skillfield_skill::SkillSpec::load(&s).unwrap();
        assert_eq!(spec.motor, "joints", "{}", s.display());
    }
}

#[test]
fn every_system_loads_and_its_skills_share_its_motor_field() {
    let systems = files("config/systems");
    assert!(systems.len() >= 3, "{systems:?}");
    for f in systems {
        let sys = skillfield_system::System::load(&f).unwrap();
        assert!(sys.robot.exists(), "{}", f.display());
        for k in &sys.skills {
            let (spec, _) = skillfield_skill::SkillSpec::load(k.spec.as_ref().unwrap()).unwrap();
            let motor = spec.fields.iter().find(|d| d.name == spec.motor).unwrap();
            let field = skillfield_system::field_from_decl(motor).unwrap();
            assert_eq!(
                field.stable_hash(),
                sys.motor.stable_hash(),
                "{}: skill `{}` has another motor field",
                f.display(),
                k.name
            );
        }
    }
}
