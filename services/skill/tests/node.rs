//! The skill process's decision logic in process: targets from the task table or the
//! defaults, when the response is recomputed, and the local model it publishes. A tiny skill
//! is trained here (two joints, a task field that reads the second).
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

use skillfield_bus::{MAX_DOF, State, Task, TaskTable, name};
use skillfield_skill::{Dataset, Relation, Skill, SkillSpec, Target};
use skillfield_skill_service::{ClimbSlope, SkillNode};

const SPEC: &str = r#"
name = "tiny"
motor = "joints"

[[field]]
name = "joints"
columns = ["a", "b"]
units = [10, 10]
sigma = 0.65
cutoff = 0.01
range = [[0.0, 1.0], [0.0, 1.0]]

[[field]]
name = "b_only"
columns = ["b"]
units = [10]
sigma = 0.65
cutoff = 0.01
range = [[0.0, 1.0]]
"#;

fn skill() -> Skill {
    let spec = SkillSpec::from_toml_str(SPEC, "tiny.toml").unwrap();
    let mut data = Dataset::new(vec!["a".into(), "b".into()], "grid");
    for i in 0..=20 {
        for j in 0..=20 {
            data.push_row(&[i as f64 / 20.0, j as f64 / 20.0]);
        }
    }
    skillfield_skill::train(&spec, SPEC, "tiny.toml", &data, &|_, _| {})
        .unwrap()
        .0
}

fn node(defaults: &[&str], no_refine: bool) -> SkillNode {
    let defaults: Vec<Target> = defaults.iter().map(|t| Target::parse(t).unwrap()).collect();
    SkillNode::new(skill(), "tiny", 0.5, &defaults, no_refine, "tiny.skill").unwrap()
}

fn table(tasks: &[(&str, &[f64], Relation)]) -> TaskTable {
    let mut t = TaskTable::default();
    for (k, (field, values, relation)) in tasks.iter().enumerate() {
        let mut task = Task {
            field: name(field).unwrap(),
            len: values.len() as u32,
            relation: (*relation).into(),
            ..Task::default()
        };
        task.values[..values.len()].copy_from_slice(values);
        t.tasks[k] = task;
        t.count += 1;
    }
    t.seq = 1;
    t
}

fn state(a: f64, b: f64) -> State {
    let mut s = State {
        seq: 7,
        dof: 2,
        joints: [0.0; MAX_DOF],
        ..State::default()
    };
    s.joints[..2].copy_from_slice(&[a, b]);
    s
}

/// The value of joint b where the response is largest (unit centres 0, 1/9, ...).
fn peak_b(response: &skillfield_population::SparseActivation) -> f64 {
    let (k, _) = response.iter().max_by(|x, y| x.1.total_cmp(&y.1)).unwrap();
    f64::from(k % 10) / 9.0
}

#[test]
fn without_a_target_the_response_is_empty_and_carries_no_task() {
    let mut n = node(&[], false);
    let (h, r) = n.on_tick().unwrap();
    assert!(!h.flags.has_task() && !h.flags.has_model());
    assert_eq!((h.seq, h.targets_seq), (1, 0));
    assert!(r.is_empty());
    let info = n.info().unwrap();
    assert_eq!(info.field_count, 1);
    assert_eq!(skillfield_bus::name_str(&info.fields[0].name), "b_only");
}

#[test]
fn the_table_overrides_the_default_and_the_manifold_is_recomputed_only_on_a_change() {
    let mut n = node(&["b_only=0.3"], false);
    let (h, r) = n.on_tick().unwrap();
    assert!(h.flags.has_task());
    assert_eq!(h.targets_seq, 1);
    assert!((peak_b(r) - 3.0 / 9.0).abs() < 0.06, "{}", peak_b(r));
    // The same targets again: no new target set.
    n.on_tasks(table(&[]));
    assert_eq!(n.on_tick().unwrap().0.targets_seq, 1);
    // The table's target wins over the default.
    n.on_tasks(table(&[("b_only", &[0.7], Relation::Equal)]));
    let (h, r) = n.on_tick().unwrap();
    assert_eq!(h.targets_seq, 2);
    assert!((peak_b(r) - 6.0 / 9.0).abs() < 0.12, "{}", peak_b(r));
    // A task with the wrong number of values is not used: the targets stay.
    n.on_tasks(table(&[("b_only", &[0.1, 0.2], Relation::Equal)]));
    assert_eq!(n.on_tick().unwrap().0.targets_seq, 2);
    // The task cleared: back to the default.
    n.on_tasks(table(&[]));
    let (h, r) = n.on_tick().unwrap();
    assert_eq!(h.targets_seq, 3);
    assert!((peak_b(r) - 3.0 / 9.0).abs() < 0.06);
    let targets: Vec<_> = n.targets().collect();
    assert_eq!(targets[0].0, "b_only");
    assert_eq!(targets[0].1.unwrap().0, vec![0.3]);
}

#[test]
fn with_a_state_it_publishes_its_task_error_and_local_model() {
    let mut n = node(&["b_only=0.7"], false);
    n.on_state(state(0.5, 0.2));
    let (h, _) = n.on_tick().unwrap();
    assert!(h.flags.has_task() && h.flags.has_model());
    assert_eq!(h.state_seq, 7);
    assert_eq!(h.task_dims, 1);
    assert!((h.task_error - 0.5).abs() < 1e-6, "{}", h.task_error);
    // Error in task grid steps (9 per unit), Jacobian: b's grid steps per joint grid step.
    assert!((h.error[0] - 4.5).abs() < 0.5, "{}", h.error[0]);
    let j = h.jacobian[0];
    assert!(j[0].abs() < 0.2 && (j[1] - 1.0).abs() < 0.3, "{j:?}");

    // An at-least target already met asks for no motion.
    n.on_tasks(table(&[("b_only", &[0.3], Relation::AtLeast)]));
    n.on_state(state(0.5, 0.6));
    let (h, _) = n.on_tick().unwrap();
    assert!(h.flags.has_task());
    assert_eq!(h.task_error, 0.0);
    assert!(h.error[0].abs() < 1e-6, "{}", h.error[0]);

    // Without refinement: the response only.
    let mut n = node(&["b_only=0.7"], true);
    n.on_state(state(0.5, 0.2));
    let (h, _) = n.on_tick().unwrap();
    assert!(h.flags.has_task() && !h.flags.has_model());
    assert_eq!(h.task_dims, 0);
}

#[test]
fn bad_set_ups_are_refused_naming_what_is_wrong() {
    let e = SkillNode::new(skill(), "a/b", 1.0, &[], false, "tiny.skill")
        .err()
        .unwrap();
    assert!(e.to_string().contains("a/b"), "{e}");
    let e = SkillNode::new(skill(), "tiny", f32::NAN, &[], false, "tiny.skill")
        .err()
        .unwrap();
    assert!(e.to_string().contains("priority"), "{e}");
    let t = [Target::parse("elbow=1").unwrap()];
    let e = SkillNode::new(skill(), "tiny", 1.0, &t, false, "tiny.skill")
        .err()
        .unwrap();
    assert!(e.to_string().contains("no task field `elbow`"), "{e}");
    let t = [Target::parse("b_only=1,2").unwrap()];
    let e = SkillNode::new(skill(), "tiny", 1.0, &t, false, "tiny.skill")
        .err()
        .unwrap();
    assert!(e.to_string().contains("2 values for a 1-D field"), "{e}");
}

/// With `--climb` an at-least target already met keeps steering the local model toward the
/// top of its field; the task error it reports (for status) is still that of the bound.
#[test]
fn a_climbing_at_least_target_keeps_steering_up_once_met() {
    let mut n = node(&[], false).with_climb(true);
    n.on_tasks(table(&[("b_only", &[0.3], Relation::AtLeast)]));
    n.on_state(state(0.5, 0.6));
    let (h, _) = n.on_tick().unwrap();
    assert!(h.flags.has_task() && h.flags.has_model());
    assert_eq!(h.task_error, 0.0, "the bound is met");
    // Toward b's upper end (1.0): 0.4 in task grid steps (9 per unit).
    assert!((h.error[0] - 3.6).abs() < 0.5, "{}", h.error[0]);
    // Equal targets are not affected.
    n.on_tasks(table(&[("b_only", &[0.7], Relation::Equal)]));
    n.on_state(state(0.5, 0.6));
    let (h, _) = n.on_tick().unwrap();
    assert!((h.error[0] - 0.9).abs() < 0.5, "{}", h.error[0]);
}

/// With `--climb-slope observed` a climbing row takes its slope along the arm's latest motion
/// from the observed task value and asks for the gain that slope promises over a short step
/// (`CLIMB_STEP`, 0.1 motor grid steps); once the observed value stops rising (20 responses
/// without a new best) the climb ends and the row holds the bound again.
#[test]
fn an_observed_climb_follows_the_observed_value_and_ends_where_it_stops_rising() {
    let mut n = node(&[], false)
        .with_climb(true)
        .with_climb_slope(ClimbSlope::Observed);
    n.on_tasks(table(&[("b_only", &[0.3], Relation::AtLeast)]));
    let at = |seq: u64, a: f64, b: f64| State { seq, ..state(a, b) };
    n.on_state(at(1, 0.5, 0.5));
    let (h, _) = n.on_tick().unwrap();
    assert!(h.flags.has_model());
    assert_eq!(
        h.error[0], 0.0,
        "no motion observed yet: the met bound holds"
    );
    // The arm moved 0.05 along b (0.45 motor grid steps) and the observed b rose 0.45 task
    // grid steps: slope 1 along b, and the row asks for 1 x 0.1.
    n.on_state(at(2, 0.5, 0.55));
    let (h, _) = n.on_tick().unwrap();
    assert!((h.error[0] - 0.1).abs() < 1e-6, "{}", h.error[0]);
    assert!((h.jacobian[0][1] - 1.0).abs() < 1e-4, "{:?}", h.jacobian[0]);
    // The arm stays where it is: no new best, and after 20 responses the climb has ended.
    let mut last = f32::NAN;
    for k in 0..25 {
        n.on_state(at(3 + k, 0.5, 0.55));
        last = n.on_tick().unwrap().0.error[0];
    }
    assert_eq!(last, 0.0, "the climb ended: the row holds the bound");
}

/// A response names what its local model was computed from: the state (its seq and its
/// simulator's origin), the arbiter's command (its seq and that arbiter's origin) and the
/// newest task table applied, so that after a restart of the simulator or the arbiter nobody
/// takes a model of the process before it for one of the new one.
#[test]
fn a_response_names_the_incarnations_its_model_comes_from() {
    let mut n = node(&["b_only=0.7"], false);
    let mut tasks = table(&[]);
    tasks.seq = 4;
    tasks.origin = 77;
    n.on_tasks(tasks);
    let mut s = state(0.5, 0.2);
    s.origin = 11;
    n.on_state(s);
    n.on_command(Some((&[0.5, 0.3], 40, 22)));
    let (h, _) = n.on_tick().unwrap();
    assert!(h.flags.has_model());
    assert_eq!((h.state_seq, h.state_origin), (7, 11));
    assert_eq!((h.command_seq, h.command_origin), (40, 22));
    assert_eq!((h.tasks_seq, h.tasks_origin), (4, 77));
    assert_eq!(h.origin, skillfield_bus::incarnation());
    // A restarted simulator: the next response names its state.
    let mut s = state(0.5, 0.2);
    s.seq = 1;
    s.origin = 12;
    n.on_state(s);
    n.on_command(None);
    let (h, _) = n.on_tick().unwrap();
    assert_eq!((h.state_seq, h.state_origin), (1, 12));
    assert_eq!((h.command_seq, h.command_origin), (0, 0));
}

/// A skill that has just started publishes its responses before its local models are ready,
/// and says that one is coming; once given the skill they are computed with, it publishes them.
#[test]
fn until_its_models_are_ready_a_skill_says_one_is_pending() {
    let mut n = node(&["b_only=0.7"], false).waiting_for_models();
    n.on_state(state(0.5, 0.2));
    let (h, r) = n.on_tick().unwrap();
    assert!(h.flags.has_task() && !h.flags.has_model() && h.flags.model_pending());
    assert!(r.iter().any(|(_, v)| v > 0.0), "the response goes out");
    n.models_ready(skill());
    let (h, _) = n.on_tick().unwrap();
    assert!(h.flags.has_model() && !h.flags.model_pending());
    // Without refinement nothing is pending.
    let mut n = node(&["b_only=0.7"], true).waiting_for_models();
    n.on_state(state(0.5, 0.2));
    assert!(!n.on_tick().unwrap().0.flags.model_pending());
}

/// A skill that answers within the higher skills' units answers nothing until one answers,
/// then exactly its own response on their units, recomputed when they change without a new
/// target set (the arbiter re-selects for targets only); a skill that does not, ignores them.
#[test]
fn within_the_higher_skills_units_it_answers_its_response_there_only() {
    let mut plain = node(&["b_only=0.3"], true);
    let full: Vec<(u32, f32)> = plain.on_tick().unwrap().1.iter().collect();
    let units: Vec<u32> = (0..100)
        .filter(|u| u % 10 < 5 && (u / 10) % 2 == 0)
        .collect();
    let on = |full: &[(u32, f32)]| -> Vec<(u32, f32)> {
        full.iter()
            .copied()
            .filter(|(i, _)| units.binary_search(i).is_ok())
            .collect()
    };
    plain.on_higher(Some(units.clone()));
    assert_eq!(plain.on_tick().unwrap().1.iter().collect::<Vec<_>>(), full);

    let mut n = node(&["b_only=0.3"], true).with_within_higher(true);
    let (h, r) = n.on_tick().unwrap();
    assert!(
        h.flags.has_task() && r.is_empty(),
        "no higher skill answers yet"
    );
    assert_eq!(h.targets_seq, 1);
    n.on_higher(Some(units.clone()));
    let (h, r) = n.on_tick().unwrap();
    let want = on(&full);
    assert!(!want.is_empty() && want.len() < full.len());
    assert_eq!(r.iter().collect::<Vec<_>>(), want);
    assert_eq!(h.targets_seq, 1, "new units are not new targets");
    n.on_higher(None);
    assert!(n.on_tick().unwrap().1.is_empty(), "the higher skills left");
    // A new target while the units stand: recomputed on them.
    n.on_higher(Some(units.clone()));
    n.on_tasks(table(&[("b_only", &[0.7], Relation::Equal)]));
    let (h, r) = n.on_tick().unwrap();
    assert_eq!(h.targets_seq, 2);
    let got: Vec<(u32, f32)> = r.iter().collect();
    let mut other = node(&["b_only=0.7"], true);
    assert_eq!(
        got,
        on(&other.on_tick().unwrap().1.iter().collect::<Vec<_>>())
    );
}
