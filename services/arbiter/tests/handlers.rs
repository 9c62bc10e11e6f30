//! The arbiter's decision logic in process, with scripted inputs and a scripted clock: no bus,
//! no other process. Each test drives [`Arbiter`]'s handlers as the process loop would.
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

use skillfield_arbiter::{Arbiter, ComposeOptions, Config, RefineSettings, StallSettings};
use skillfield_bus::field::FieldEncoder;
use skillfield_bus::{
    Command, MAX_DOF, MAX_SKILLS, ResponseFlags, ResponseHeader, SkillState, State, Status, Unit,
    name,
};
use skillfield_dnf::{DnfParams, Plateau};
use skillfield_population::{Dim, FieldSpec};
use std::time::{Duration, Instant};

/// A 2-D motor field of 10 x 10 units on [0, 1]^2 (spacing 1/9).
fn motor() -> FieldSpec {
    FieldSpec::new(
        "joints",
        vec![Dim::new("a", 0.0, 1.0, 10), Dim::new("b", 0.0, 1.0, 10)],
        0.65,
        0.01,
    )
    .unwrap()
}

fn config() -> Config {
    Config {
        motor: motor(),
        dnf: DnfParams::selective(),
        support_floor: None,
        prefer_near: 0.0,
        edge_floor: 0.0,
        plateau: Plateau::default(),
        stale: Duration::from_millis(200),
        compose: ComposeOptions::default(),
        reselect: 1.5,
        settle: 0.002,
        refine: RefineSettings::default(),
        stall: StallSettings::default(),
    }
}

/// A skill's scripted output: a response peaked at `at` (the field's encoding of it), with a
/// task, at `priority`.
#[derive(Clone)]
struct Script {
    name: &'static str,
    header: ResponseHeader,
    response: Vec<f32>,
    /// What puts the response on the wire (its units when it changed, else the header
    /// alone), as a skill's outbox does.
    wire: FieldEncoder,
}

impl Script {
    fn new(skill: &'static str, at: [f64; 2], priority: f32) -> Self {
        let m = motor();
        let header = ResponseHeader {
            name: name(skill).unwrap(),
            skill_id: skill.len() as u64 * 7919 + skill.as_bytes()[0] as u64,
            field_hash: m.stable_hash(),
            priority,
            flags: ResponseFlags::new(true, false),
            targets_seq: 1,
            ..ResponseHeader::default()
        };
        Self {
            name: skill,
            header,
            response: m.encode(&at).unwrap().to_dense(m.units()),
            wire: FieldEncoder::new(m.units()),
        }
    }

    /// The same skill whose response holds a second solution at `other`, weaker by `weaker`
    /// (a factor on its encoding): two branches of a manifold.
    fn and(mut self, other: [f64; 2], weaker: f32) -> Self {
        let m = motor();
        let b = m.encode(&other).unwrap().to_dense(m.units());
        for (r, v) in self.response.iter_mut().zip(b) {
            *r = r.max(v * weaker);
        }
        self
    }

    /// The next message of its response, as a skill with one reader sends it at `now`.
    fn message(&mut self, now: Instant) -> (ResponseHeader, Vec<Unit>) {
        self.wire.set_dense(&self.response);
        let content = self.wire.next_message(false, now);
        let mut h = self.header;
        h.content = content;
        (h, self.wire.payload(&content).to_vec())
    }

    /// Its local model: `task_dims` rows of `jacobian` (grid steps per grid step) and the
    /// error (grid steps).
    fn with_model(mut self, jacobian: &[[f32; 2]], error: &[f32]) -> Self {
        self.header.flags = ResponseFlags::new(true, true);
        self.header.task_dims = jacobian.len() as u32;
        for (r, row) in jacobian.iter().enumerate() {
            self.header.jacobian[r][..2].copy_from_slice(row);
            self.header.error[r] = error[r];
        }
        self
    }
}

/// The arbiter and a scripted clock (1 ms per tick) and simulator (the joints follow the
/// command at once).
struct Rig {
    arb: Arbiter,
    t0: Instant,
    ticks: u64,
    joints: [f64; 2],
    state_seq: u64,
    /// The simulator's incarnation: a restart gives another and counts states from 1 again.
    sim_origin: u64,
    /// How far a joint moves toward the command per tick (rad; infinite: at once).
    speed: f64,
}

impl Rig {
    fn new() -> Self {
        Self::with(config())
    }

    fn with(cfg: Config) -> Self {
        let t0 = Instant::now();
        Self {
            arb: Arbiter::new(cfg, t0).unwrap(),
            t0,
            ticks: 0,
            joints: [0.5, 0.5],
            state_seq: 0,
            sim_origin: 1,
            speed: f64::INFINITY,
        }
    }

    fn now(&self) -> Instant {
        self.t0 + Duration::from_millis(self.ticks)
    }

    fn join(&mut self, s: &Script) {
        let now = self.now();
        self.arb.on_skill_joined(s.name, now).unwrap();
    }

    /// One tick: a fresh state, then the skills' responses (stamped with that state), then
    /// the tick. The arm takes the command at once.
    fn tick(&mut self, skills: &mut [&mut Script]) -> Option<Command> {
        self.ticks += 1;
        let now = self.now();
        self.state_seq += 1;
        let mut s = State {
            seq: self.state_seq,
            origin: self.sim_origin,
            dof: 2,
            joints: [0.0; MAX_DOF],
            ..State::default()
        };
        s.joints[..2].copy_from_slice(&self.joints);
        self.arb.on_state(s, now);
        for k in skills.iter_mut() {
            k.header.seq += 1;
            k.header.state_seq = self.state_seq;
            k.header.state_origin = self.sim_origin;
            let (h, r) = k.message(now);
            self.arb.on_response(k.name, &h, &r, now);
        }
        let tick = self.arb.on_tick(now).unwrap();
        if let Some(c) = tick.command {
            for (q, c) in self.joints.iter_mut().zip(&c.joints[..2]) {
                *q += (c - *q).clamp(-self.speed, self.speed);
            }
        }
        tick.command
    }

    /// Ticks until a command comes (at most `max` ticks); the tick count and the command.
    fn until_command(&mut self, skills: &mut [&mut Script], max: u64) -> (u64, Command) {
        for k in 1..=max {
            if let Some(c) = self.tick(skills) {
                return (k, c);
            }
        }
        panic!("no command within {max} ticks");
    }

    fn status(&mut self) -> Status {
        let now = self.now();
        self.arb.status(now)
    }
}

fn near(c: &Command, at: [f64; 2], tol: f64) -> bool {
    (c.joints[0] - at[0]).abs() <= tol && (c.joints[1] - at[1]).abs() <= tol
}

const STEP: f64 = 1.0 / 9.0;

#[test]
fn a_selection_is_commanded_only_once_the_peak_has_formed() {
    let mut rig = Rig::new();
    let mut a = Script::new("a", [2.0 * STEP, 6.0 * STEP], 1.0);
    rig.join(&a);
    // Ticks with a peak but no command yet: the readout is still moving or has not stayed
    // put for 20 ticks.
    let mut first_peak = None;
    let mut first_command = None;
    for k in 1..=600u64 {
        let c = rig.tick(&mut [&mut a]);
        if first_peak.is_none() && rig.status().has_solution.get() {
            first_peak = Some(k);
        }
        if let Some(c) = c {
            first_command = Some((k, c));
            break;
        }
    }
    let peak = first_peak.expect("a peak forms");
    let (k, c) = first_command.expect("a command comes");
    assert!(
        k >= peak + 20,
        "the first command (tick {k}) must wait for the peak (tick {peak}) to settle"
    );
    assert!(
        near(&c, [2.0 * STEP, 6.0 * STEP], STEP / 2.0),
        "commanded {:?}",
        &c.joints[..2]
    );
    // The selection published with it names the posture and the peak.
    let (h, out) = rig.arb.selection();
    let out: Vec<Unit> = out.collect();
    assert!(h.has_peak.get());
    assert_eq!(&h.posture[..2], &c.joints[..2]);
    assert!(out.iter().all(|u| u.index < 100 && u.value > 0.0));
    assert!(out.iter().any(|u| u.value > 0.5));
}

#[test]
fn a_skill_joining_or_leaving_reselects() {
    let mut rig = Rig::new();
    let at_a = [2.0 * STEP, 2.0 * STEP];
    let at_b = [7.0 * STEP, 7.0 * STEP];
    let mut a = Script::new("a", at_a, 0.45);
    rig.join(&a);
    let (_, c) = rig.until_command(&mut [&mut a], 600);
    assert!(near(&c, at_a, STEP / 2.0), "{:?}", &c.joints[..2]);

    // B joins with the higher priority (strict): the field re-selects from scratch and B's
    // solution wins, although A's peak was established (the tuned field is hysteretic: without
    // the reset it keeps A here, measured).
    let mut b = Script::new("b", at_b, 0.55);
    rig.join(&b);
    let (_, c) = rig.until_command(&mut [&mut a, &mut b], 600);
    assert!(near(&c, at_b, STEP / 2.0), "{:?}", &c.joints[..2]);
    for _ in 0..50 {
        let c = rig.tick(&mut [&mut a, &mut b]).unwrap();
        assert!(
            near(&c, at_b, STEP / 2.0),
            "stays on B: {:?}",
            &c.joints[..2]
        );
    }
    assert!(!rig.status().weighted.get(), "0.55 over 0.45 is strict");

    // B leaves: back to A.
    rig.arb.on_skill_left("b");
    assert!(!rig.arb.has_skill("b"));
    let (_, c) = rig.until_command(&mut [&mut a], 600);
    assert!(near(&c, at_a, STEP / 2.0), "{:?}", &c.joints[..2]);
}

#[test]
fn a_stale_skill_drops_out_and_then_nothing_is_commanded() {
    let mut rig = Rig::new();
    let mut a = Script::new("a", [0.5, 0.5], 1.0);
    rig.join(&a);
    rig.until_command(&mut [&mut a], 600);
    let st = rig.status();
    assert_eq!(st.skills[0].state.get(), Some(SkillState::Active));
    // A falls silent: it is stale after 200 ms, and the field then falls to rest.
    let mut commands_after_stale = 0;
    for k in 1..=1000u64 {
        let c = rig.tick(&mut []);
        if k > 201 && c.is_some() {
            commands_after_stale += 1;
        }
    }
    let st = rig.status();
    assert_eq!(st.skills[0].state.get(), Some(SkillState::Stale));
    assert!(!st.has_solution.get(), "no solution without input");
    assert!(rig.tick(&mut []).is_none());
    assert!(
        commands_after_stale < 100,
        "the field must fall to rest soon after: {commands_after_stale} commands"
    );
}

#[test]
fn a_skill_on_another_motor_field_is_refused() {
    let mut rig = Rig::new();
    let mut odd = Script::new("odd", [0.5, 0.5], 1.0);
    odd.header.field_hash ^= 1;
    rig.join(&odd);
    for _ in 0..300 {
        assert!(
            rig.tick(&mut [&mut odd]).is_none(),
            "a refused skill drives nothing"
        );
    }
    let st = rig.status();
    assert_eq!(st.skill_count, 1);
    assert_eq!(st.skills[0].state.get(), Some(SkillState::Refused));
    // A matching skill beside it is used.
    let mut good = Script::new("good", [0.5, 0.5], 1.0);
    rig.join(&good);
    rig.until_command(&mut [&mut odd, &mut good], 600);
}

/// Two skills at the same solution with conflicting local models on the same joint (one
/// wants +a, the other -a). Strict priorities (0.6 over 0.4): the lower task acts only in the
/// higher one's null space, so the command moves toward +a by the full capped step. Equal
/// priorities (weighted): the steps cancel.
#[test]
fn strict_priorities_keep_the_higher_task_and_weighted_ones_compromise() {
    let step_of = |p_hi: f32, p_lo: f32| -> (bool, f64) {
        let mut rig = Rig::new();
        let at = [4.0 * STEP, 4.0 * STEP];
        let mut hi = Script::new("hi", at, p_hi).with_model(&[[1.0, 0.0]], &[1.0]);
        let mut lo = Script::new("lo", at, p_lo).with_model(&[[1.0, 0.0]], &[-1.0]);
        rig.join(&hi);
        rig.join(&lo);
        let (_, first) = rig.until_command(&mut [&mut hi, &mut lo], 600);
        // The arm is at the command (the rig moves it at once); the next ticks settle, take
        // models computed since and refine.
        let mut last = first;
        for _ in 0..5 {
            last = rig.tick(&mut [&mut hi, &mut lo]).unwrap();
        }
        let weighted = rig.status().weighted.get();
        (weighted, (last.joints[0] - first.joints[0]) / STEP)
    };
    let (weighted, moved) = step_of(0.6, 0.4);
    assert!(!weighted);
    assert!(
        moved > 0.4,
        "strict: the higher task moves joint a up (by {moved} grid steps)"
    );
    let (weighted, moved) = step_of(0.5, 0.5);
    assert!(weighted);
    assert!(
        moved.abs() < 0.05,
        "weighted: the conflicting steps cancel ({moved} grid steps)"
    );
}

#[test]
fn no_more_than_max_skills_are_taken_in() {
    let mut rig = Rig::new();
    let now = rig.now();
    for k in 0..MAX_SKILLS {
        rig.arb.on_skill_joined(&format!("s{k}"), now).unwrap();
    }
    assert!(rig.arb.on_skill_joined("one_more", now).is_err());
    assert_eq!(rig.arb.skill_names().count(), MAX_SKILLS);
    assert_eq!(rig.status().skill_count as usize, MAX_SKILLS);
}

/// With a lookahead the command is refined while the arm still moves toward it (each model's
/// error carried from where it was computed to the command), so the arm goes straight to where
/// the task is met; without, each step waits for the arm to reach the command.
#[test]
fn a_lookahead_refines_the_command_while_the_arm_moves() {
    // One task: joint a at 0.75 (its Jacobian 1 grid step per grid step, the error observed
    // at the arm's posture); the selection is at a = 4 grid steps (0.44), the arm moves 2 mrad
    // per tick.
    let goal = 0.75;
    let run = |lookahead: Option<f64>| -> (bool, u64, f64) {
        // Returns whether the command moved while the arm was on its way, the ticks from the
        // first command until the arm is within 2 mrad of the goal, and where it ends.
        let mut rig = Rig::with(Config {
            refine: RefineSettings {
                lookahead,
                ..RefineSettings::default()
            },
            ..config()
        });
        rig.speed = 0.002;
        let mut a =
            Script::new("a", [4.0 * STEP, 4.0 * STEP], 1.0).with_model(&[[1.0, 0.0]], &[0.0]);
        rig.join(&a);
        let mut last: Option<f64> = None;
        let mut first_tick = None;
        let mut refined_while_moving = false;
        let mut arrived = None;
        for k in 1..=3000u64 {
            let before = rig.joints[0];
            a.header.error[0] = ((goal - before) / STEP) as f32;
            let Some(c) = rig.tick(&mut [&mut a]) else {
                continue;
            };
            let cmd = c.joints[0];
            first_tick.get_or_insert(k);
            // The command moved while the arm was still on its way to the previous one.
            if let Some(prev) = last
                && (cmd - prev).abs() > 1e-9
                && (before - prev).abs() > 0.01
            {
                refined_while_moving = true;
            }
            last = Some(cmd);
            if arrived.is_none() && (rig.joints[0] - goal).abs() < 0.002 {
                arrived = Some(k);
            }
        }
        let arrived = arrived.expect("the arm reaches the task") - first_tick.unwrap_or(0);
        (refined_while_moving, arrived, rig.joints[0])
    };
    let (moving_without, ticks_without, end_without) = run(None);
    let (moving_with, ticks_with, end_with) = run(Some(1.0));
    assert!(
        !moving_without,
        "without a lookahead the command waits for the arm"
    );
    assert!(
        moving_with,
        "with a lookahead the command moves before the arm arrives"
    );
    assert!((end_with - goal).abs() < 0.002 && (end_without - goal).abs() < 0.002);
    // Straight there in about the minimum time (0.25 rad from the start at 2 mrad per tick:
    // 125 ticks); without, each step waits for the arm to arrive.
    assert!(
        ticks_with <= 130 && ticks_without >= 150,
        "with {ticks_with} ticks, without {ticks_without}"
    );
}

/// A skill's error carried to a command far from the arm is off by its network's error between
/// the two postures. With lead damping the command does not follow that error out and back
/// while the arm is far, so the arm's path is shorter, and the task is still met at the end.
#[test]
fn lead_damping_keeps_a_far_command_from_walking_out_and_back() {
    // One task on joint a with a weak slope (0.2 task grid steps per motor grid step); the
    // skill computes its model at the command, as skill processes do, and its error there is
    // off by `bias(arm) - bias(command)` (zero once the arm is at the command). The selection
    // is at a = 4 grid steps, the arm starts at 0 and moves 2 mrad per tick.
    let (slope, goal) = (0.2f32, 0.75);
    let bias = |a: f64| 0.3 * (25.0 * a).sin();
    let run = |lead_damping: f64| -> (f64, f64) {
        // Returns the length of the arm's path in joint a and where it ends.
        let mut rig = Rig::with(Config {
            refine: RefineSettings {
                lookahead: Some(1.0),
                lead_damping,
                ..RefineSettings::default()
            },
            ..config()
        });
        rig.joints = [0.0, 0.0];
        rig.speed = 0.002;
        let mut a =
            Script::new("a", [4.0 * STEP, 4.0 * STEP], 1.0).with_model(&[[slope, 0.0]], &[0.0]);
        rig.join(&a);
        let mut last: Option<(u64, f64)> = None;
        let mut path = 0.0;
        for _ in 0..5000u64 {
            let arm = rig.joints[0];
            let (seq, at) = last.unwrap_or((0, arm));
            a.header.command_seq = seq;
            a.header.command_origin = rig.arb.origin();
            a.header.error[0] = (slope as f64 * (goal - at) / STEP + bias(arm) - bias(at)) as f32;
            let c = rig.tick(&mut [&mut a]);
            path += (rig.joints[0] - arm).abs();
            if let Some(c) = c {
                last = Some((c.seq, c.joints[0]));
            }
        }
        (path, rig.joints[0])
    };
    let (path_plain, _) = run(0.0);
    let (path_damped, end_damped) = run(0.4);
    // Damped: straight to the goal (0.75 rad from the start) and on it. Undamped, the command
    // follows the carried error's swings faster than the arm can, and the arm goes back and
    // forth (in this toy it is still swinging after 5 s).
    assert!(
        (end_damped - goal).abs() < 0.002 && path_damped < 1.05 * goal,
        "with lead damping the arm ends at {end_damped:.4} (goal {goal}) after {path_damped:.3} rad"
    );
    assert!(
        path_plain > 2.0 * path_damped,
        "the arm's path: {path_plain:.3} rad without lead damping, {path_damped:.3} with"
    );
}

/// A restarted simulator counts its states from 1 again. The refinement must not wait for
/// states newer than the dead simulator's last (which the new one reaches only after as many
/// ticks), nor take a model computed from the dead simulator's state, which can still arrive
/// after the new simulator's first state: every target after the restart is refined onto its
/// goal as before it.
#[test]
fn after_a_simulator_restart_the_command_is_refined_as_before() {
    let mut rig = Rig::with(Config {
        refine: RefineSettings {
            lookahead: Some(1.0),
            ..RefineSettings::default()
        },
        ..config()
    });
    rig.speed = 0.002;
    // A simulator that has run for a minute.
    rig.state_seq = 60_000;
    // Joint a to an off-grid goal (the selection is on the grid), the error observed at the
    // arm; the arm must end within 2 mrad of it.
    let mut a = Script::new("a", [4.0 * STEP, 4.0 * STEP], 1.0).with_model(&[[1.0, 0.0]], &[0.0]);
    rig.join(&a);
    let pursue = |rig: &mut Rig, a: &mut Script, goal: f64| {
        for _ in 0..3000 {
            a.header.error[0] = ((goal - rig.joints[0]) / STEP) as f32;
            rig.tick(&mut [&mut *a]);
        }
        rig.joints[0]
    };
    let goal = 0.47;
    let before = pursue(&mut rig, &mut a, goal);
    assert!(
        (before - goal).abs() < 0.002,
        "before the restart: {before}"
    );

    // The restart: another origin, states from 1. One model computed from the dead
    // simulator's last state arrives after the new simulator's first state.
    let stale = {
        let mut h = a.header;
        h.state_seq = rig.state_seq;
        h.seq += 1;
        h
    };
    rig.sim_origin = 2;
    rig.state_seq = 0;
    rig.tick(&mut []);
    let now = rig.now();
    let (mut h, units) = a.message(now);
    h = ResponseHeader {
        content: h.content,
        ..stale
    };
    rig.arb.on_response("a", &h, &units, now);
    // A new target: another selection, another off-grid goal.
    a.header.targets_seq += 1;
    a.response = motor()
        .encode(&[6.0 * STEP, 4.0 * STEP])
        .unwrap()
        .to_dense(motor().units());
    let goal = 0.71;
    let after = pursue(&mut rig, &mut a, goal);
    assert!(
        (after - goal).abs() < 0.002,
        "after the restart the arm ends at {after:.4}, the goal is {goal} (the grid posture is {:.4})",
        6.0 * STEP
    );
}

/// A skill whose local model is pending (it has just started) holds the refinement: without
/// its model the other tasks would move the command with nothing holding its task.
#[test]
fn a_pending_model_holds_the_refinement() {
    let run = |pending: bool| -> f64 {
        let mut rig = Rig::with(Config {
            refine: RefineSettings {
                lookahead: Some(1.0),
                ..RefineSettings::default()
            },
            ..config()
        });
        // The higher task's skill, its model pending; a lower one that wants joint a higher.
        let mut top = Script::new("top", [4.0 * STEP, 4.0 * STEP], 1.0);
        if pending {
            top.header.flags = top.header.flags.with_model_pending();
        }
        let mut low =
            Script::new("low", [4.0 * STEP, 4.0 * STEP], 0.2).with_model(&[[1.0, 0.0]], &[3.0]);
        rig.join(&top);
        rig.join(&low);
        let (_, first) = rig.until_command(&mut [&mut top, &mut low], 600);
        for _ in 0..500 {
            rig.tick(&mut [&mut top, &mut low]);
        }
        (rig.joints[0] - first.joints[0]).abs()
    };
    assert!(
        run(false) > STEP,
        "without a pending model the lower task moves the command"
    );
    assert!(
        run(true) < 1e-9,
        "a pending model holds it: moved {}",
        run(true)
    );
}

#[test]
fn a_settled_field_on_an_unchanged_input_is_not_stepped_and_a_changed_input_steps_it() {
    let mut rig = Rig::new();
    let mut a = Script::new("a", [3.0 * STEP, 5.0 * STEP], 1.0);
    rig.join(&a);
    rig.until_command(&mut [&mut a], 600);
    // The same response every tick: the field settles, then its steps are skipped while the
    // selection and the command stay.
    for _ in 0..1500 {
        rig.tick(&mut [&mut a]);
    }
    let skipped = rig.arb.settled_ticks();
    assert!(
        skipped > 500,
        "only {skipped} of 1500 ticks skipped the settled field"
    );
    let peak = |out: &mut dyn Iterator<Item = Unit>| {
        out.max_by(|a, b| a.value.total_cmp(&b.value))
            .unwrap()
            .index
    };
    let before = peak(&mut rig.arb.selection().1);
    let c = rig.tick(&mut [&mut a]).unwrap();
    assert_eq!(rig.arb.settled_ticks(), skipped + 1);
    assert!(
        near(&c, [3.0 * STEP, 5.0 * STEP], STEP / 2.0),
        "{:?}",
        &c.joints[..2]
    );
    // A response that moves (a new target nearby): every tick steps again and the peak
    // follows it.
    a.response = motor()
        .encode(&[4.0 * STEP, 5.0 * STEP])
        .unwrap()
        .to_dense(100);
    for _ in 0..20 {
        rig.tick(&mut [&mut a]);
    }
    assert_eq!(
        rig.arb.settled_ticks(),
        skipped + 1,
        "a changed input is stepped"
    );
    for _ in 0..1500 {
        rig.tick(&mut [&mut a]);
    }
    // The field's output (not the latched selection, which moves only past `reselect`).
    let after = peak(&mut rig.arb.selection().1);
    assert_ne!(before, after, "the peak follows the input");
}

/// A refinement that stands still short of its target (a local minimum of one branch: here a
/// Jacobian of zero) asks the field for another solution; on the other branch the task is met
/// and the arbiter stays there.
#[test]
fn a_stalled_refinement_selects_another_solution() {
    let mut rig = Rig::new();
    let at_a = [2.0 * STEP, 2.0 * STEP];
    let at_b = [7.0 * STEP, 6.0 * STEP];
    // A is the stronger branch (selected first), B the one that reaches.
    let mut a = Script::new("a", at_a, 1.0)
        .and(at_b, 0.9)
        .with_model(&[[0.0, 0.0]], &[0.5]);
    rig.join(&a);
    let (_, c) = rig.until_command(&mut [&mut a], 600);
    assert!(near(&c, at_a, STEP / 2.0), "{:?}", &c.joints[..2]);
    rig.tick(&mut [&mut a]);
    assert!(
        rig.status().searching.get(),
        "the error is above the threshold"
    );
    assert_eq!(rig.status().reselections, 0);
    let mut on_b = 0;
    for _ in 0..3000 {
        // The error the skill observes at the arm's posture: met on B only.
        let at_b_now =
            (rig.joints[0] - at_b[0]).abs() < STEP && (rig.joints[1] - at_b[1]).abs() < STEP;
        a.header.error[0] = if at_b_now { 0.0 } else { 0.5 };
        if let Some(c) = rig.tick(&mut [&mut a])
            && near(&c, at_b, STEP / 2.0)
        {
            on_b += 1;
        }
    }
    assert!(on_b > 2000, "ends on B ({on_b} ticks there)");
    let st = rig.status();
    assert_eq!(st.reselections, 1);
    assert!(!st.searching.get(), "the target is met");
    // A new target forgets what was tried: A (the stronger) is selected again.
    a.header.targets_seq += 1;
    a.header.error[0] = 0.0;
    let (_, c) = rig.until_command(&mut [&mut a], 600);
    assert!(near(&c, at_a, STEP / 2.0), "{:?}", &c.joints[..2]);
    assert_eq!(rig.status().reselections, 0);
}

/// When no try reaches the target, the best command tried is taken back and the arbiter no
/// longer searches (a client's settle test may end); with nothing left to select, a
/// re-selection gives up and the field selects on its whole input again.
#[test]
fn after_the_last_try_the_best_command_is_taken_back() {
    let at_a = [2.0 * STEP, 2.0 * STEP];
    let at_b = [7.0 * STEP, 6.0 * STEP];
    for (tries, reselections) in [(1, 1), (3, 2)] {
        let mut rig = Rig::with(Config {
            stall: StallSettings {
                tries,
                ..StallSettings::default()
            },
            ..config()
        });
        let mut a = Script::new("a", at_a, 1.0)
            .and(at_b, 0.9)
            .with_model(&[[0.0, 0.0]], &[0.3]);
        rig.join(&a);
        for _ in 0..4000 {
            // A stalls closer (0.3) than B (0.5).
            let on_a =
                (rig.joints[0] - at_a[0]).abs() < STEP && (rig.joints[1] - at_a[1]).abs() < STEP;
            a.header.error[0] = if on_a { 0.3 } else { 0.5 };
            rig.tick(&mut [&mut a]);
        }
        let st = rig.status();
        assert_eq!(st.reselections, reselections, "tries {tries}");
        assert!(!st.searching.get(), "tries {tries}: gave up");
        assert!(st.has_solution.get());
        assert!(
            near(&rig.tick(&mut [&mut a]).unwrap(), at_a, STEP / 2.0),
            "tries {tries}: back on A, the closer: {:?}",
            rig.joints
        );
    }
}

/// With `prefer_near`, of two equally good solutions the one nearest the arm is selected,
/// whichever side the arm is on (without it the tie is the field's to break: here the same
/// solution from both sides).
#[test]
fn prefer_near_selects_the_solution_nearest_the_arm() {
    let at_a = [2.0 * STEP, 2.0 * STEP];
    let at_b = [7.0 * STEP, 7.0 * STEP];
    let select = |prefer_near: f32, arm: [f64; 2]| {
        let mut rig = Rig::with(Config {
            prefer_near,
            ..config()
        });
        rig.joints = arm;
        let mut s = Script::new("reach", at_a, 1.0).and(at_b, 1.0);
        rig.join(&s);
        let (_, c) = rig.until_command(&mut [&mut s], 2000);
        [c.joints[0], c.joints[1]]
    };
    for (arm, want) in [([0.1, 0.1], at_a), ([0.9, 0.9], at_b)] {
        let c = select(0.1, arm);
        assert!(
            (c[0] - want[0]).abs() <= STEP / 2.0 && (c[1] - want[1]).abs() <= STEP / 2.0,
            "arm at {arm:?}: selected {c:?}, want {want:?}"
        );
    }
    let (a, b) = (select(0.0, [0.1, 0.1]), select(0.0, [0.9, 0.9]));
    assert!(
        (a[0] - b[0]).abs() < STEP / 2.0,
        "untilted: {a:?} and {b:?}"
    );
}
