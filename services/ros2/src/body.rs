//! A ROS 2 robot as the body: the adapter takes the simulator's place.
//!
//! It reads the robot's `/joint_states` and publishes the state on the bus as the simulator
//! does (the learned joints by name, the hand and the posture quality from the robot file's
//! kinematics, the moving flag), and sends the arbiter's commands to the robot's forward
//! position controller (`/<controller>/commands`, `std_msgs/msg/Float64MultiArray`, in the
//! controller's joint order, with configured values for the joints the system does not learn).
//!
//! Safety, in this order: no command before the first state; every command is clamped into
//! the joint limits and, from the newest state, to the velocity limit (one state period's
//! worth, at most [`MAX_STEP_PERIOD`]); when the robot's states stop (no state for the stale
//! limit) or name other joints, the adapter stops commanding and says so, and goes on once
//! good states come again; `--dry-run` logs the commands instead of sending them.

use crate::msgs::{Float64MultiArray, JointState, Message};
use skillfield_bus::{Command, MAX_DOF, SparseLog, State, now_ns};
use skillfield_kinematics::{PostureError, Robot};
use std::time::{Duration, Instant};

/// The longest state period a command step is sized for: after a gap the robot gets no
/// bigger step than this much motion at the velocity limit.
pub const MAX_STEP_PERIOD: Duration = Duration::from_millis(20);

/// How the robot is driven.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyConfig {
    /// The controller's joints, in its order.
    pub controller_joints: Vec<String>,
    /// Values for the controller's joints that the system does not learn.
    pub hold: Vec<(String, f64)>,
    /// Joint speed limit (rad/s).
    pub max_velocity: f64,
    /// States older than this stop the commands.
    pub stale: Duration,
    /// Log the commands instead of sending them.
    pub dry_run: bool,
}

/// Why a robot state was not taken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StateError {
    /// A learned joint is not named.
    #[error("names {got:?}, without the learned joint `{missing}`")]
    OtherJoints {
        /// The joint that is missing.
        missing: String,
        /// The names it has.
        got: Vec<String>,
    },
    /// Not as many positions as names.
    #[error("{names} names and {positions} positions")]
    Lengths {
        /// Names.
        names: usize,
        /// Positions.
        positions: usize,
    },
    /// A position that is NaN or infinite.
    #[error("position of `{joint}` is {value}")]
    NotFinite {
        /// The joint.
        joint: String,
        /// Its value.
        value: f64,
    },
}

/// Why a body cannot be made as configured (each names the flag, as the `[ros2]` section's
/// keys are passed to the adapter as flags).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BodyError {
    /// More learned joints than the bus carries.
    #[error("{0} learned joints; the bus carries at most {MAX_DOF}")]
    TooManyJoints(usize),
    /// A controller joint named twice.
    #[error("--controller-joints names `{0}` twice")]
    RepeatedJoint(String),
    /// A held value given twice.
    #[error("--hold gives `{0}` twice")]
    RepeatedHold(String),
    /// A held value for a learned joint.
    #[error("--hold {0}: a learned joint, commanded by the system (not held)")]
    HeldLearned(String),
    /// A held value for a joint the controller does not have.
    #[error("--hold {0}: not a controller joint")]
    HeldUnknown(String),
    /// A held value that is not finite.
    #[error("--hold {joint}={value}: not finite")]
    HeldNotFinite {
        /// The joint.
        joint: String,
        /// Its value.
        value: f64,
    },
    /// The controller lacks a learned joint.
    #[error("--controller-joints lacks the learned joint `{0}`")]
    MissingLearned(String),
    /// A controller joint that is neither learned nor held.
    #[error("controller joint `{0}` is not learned: give its value with --hold {0}=VALUE")]
    NotHeld(String),
    /// A speed limit that is not positive.
    #[error("max velocity {0}: must be > 0")]
    Velocity(f64),
    /// A state's posture the robot file's kinematics cannot evaluate.
    #[error("the robot's posture: {0}")]
    Posture(#[from] PostureError),
}

/// Halting and going on again are each said at most once a second; a robot whose states
/// flip between good and bad hundreds of times a second gets one line a second, with the
/// count of the others.
const SAY_EVERY: Duration = Duration::from_secs(1);

/// The body: the robot's kinematics, the mapping of names, what was seen and sent.
pub struct Body {
    robot: Robot,
    cfg: BodyConfig,
    /// For each learned joint, its index among the controller's joints.
    learned_in_controller: Vec<usize>,
    /// The controller's vector with the held values in place.
    template: Vec<f64>,
    limits: Vec<(f64, f64)>,
    origin: u64,
    start: Instant,
    seq: u64,
    /// The newest good state: joints and when it came.
    last: Option<(Vec<f64>, Instant)>,
    /// The state period, as measured between the last two states.
    period: Duration,
    /// The newest command: (origin, seq, state_sent_ns, joints).
    target: Option<(u64, u64, u64, Vec<f64>)>,
    /// Whether commanding is held back (stale or foreign states), and why.
    halted: Option<String>,
    /// The log lines of halting and of going on again.
    said_halt: SparseLog,
    said_resume: SparseLog,
    /// Commands sent (or logged in a dry run).
    pub commands: u64,
    said_dry: SparseLog,
}

impl Body {
    /// A body for `robot`, driven as `cfg` says; refuses a controller that lacks a learned
    /// joint or holds a joint with no value.
    pub fn new(robot: Robot, cfg: BodyConfig) -> Result<Self, BodyError> {
        let names: Vec<String> = robot.joint_names().iter().map(|s| s.to_string()).collect();
        if names.len() > MAX_DOF {
            return Err(BodyError::TooManyJoints(names.len()));
        }
        for (k, c) in cfg.controller_joints.iter().enumerate() {
            if cfg.controller_joints[..k].contains(c) {
                return Err(BodyError::RepeatedJoint(c.clone()));
            }
        }
        for (k, (n, _)) in cfg.hold.iter().enumerate() {
            if cfg.hold[..k].iter().any(|(m, _)| m == n) {
                return Err(BodyError::RepeatedHold(n.clone()));
            }
            if names.contains(n) {
                return Err(BodyError::HeldLearned(n.clone()));
            }
        }
        let mut learned_in_controller = Vec::new();
        for n in &names {
            let k = cfg
                .controller_joints
                .iter()
                .position(|c| c == n)
                .ok_or_else(|| BodyError::MissingLearned(n.clone()))?;
            learned_in_controller.push(k);
        }
        let mut template = vec![f64::NAN; cfg.controller_joints.len()];
        for (k, c) in cfg.controller_joints.iter().enumerate() {
            if names.contains(c) {
                continue;
            }
            let v = cfg
                .hold
                .iter()
                .find(|(n, _)| n == c)
                .map(|(_, v)| *v)
                .ok_or_else(|| BodyError::NotHeld(c.clone()))?;
            if !v.is_finite() {
                return Err(BodyError::HeldNotFinite {
                    joint: c.clone(),
                    value: v,
                });
            }
            template[k] = v;
        }
        if let Some((n, _)) = cfg
            .hold
            .iter()
            .find(|(n, _)| !cfg.controller_joints.contains(n))
        {
            return Err(BodyError::HeldUnknown(n.clone()));
        }
        if !(cfg.max_velocity.is_finite() && cfg.max_velocity > 0.0) {
            return Err(BodyError::Velocity(cfg.max_velocity));
        }
        Ok(Self {
            limits: robot.limits(),
            robot,
            cfg,
            learned_in_controller,
            template,
            origin: skillfield_bus::incarnation(),
            start: Instant::now(),
            seq: 0,
            last: None,
            period: Duration::from_millis(2),
            target: None,
            halted: None,
            said_halt: SparseLog::default(),
            said_resume: SparseLog::default(),
            commands: 0,
            said_dry: SparseLog::default(),
        })
    }

    /// The learned joints' positions of a robot state, in the robot file's order.
    pub fn positions(&self, js: &JointState) -> Result<Vec<f64>, StateError> {
        if js.name.len() != js.position.len() {
            return Err(StateError::Lengths {
                names: js.name.len(),
                positions: js.position.len(),
            });
        }
        let mut q = Vec::with_capacity(self.robot.dof());
        for n in self.robot.joint_names() {
            let Some(k) = js.name.iter().position(|m| m == n) else {
                return Err(StateError::OtherJoints {
                    missing: n.to_string(),
                    got: js.name.clone(),
                });
            };
            let v = js.position[k];
            if !v.is_finite() {
                return Err(StateError::NotFinite {
                    joint: n.to_string(),
                    value: v,
                });
            }
            q.push(v);
        }
        Ok(q)
    }

    /// Halts commanding, naming why (at most one line a second: see [`SAY_EVERY`]).
    fn halt(&mut self, why: String) {
        if self.halted.is_none()
            && let Some(n) = self.said_halt.say(SAY_EVERY)
        {
            let more = if n == 0 {
                String::new()
            } else {
                format!(" (halted {n} more times in the last second or more, not logged)")
            };
            tracing::warn!("not commanding the robot: {why}{more}");
        }
        self.halted = Some(why);
    }

    /// Whether commanding is held back.
    pub fn halted(&self) -> bool {
        self.halted.is_some()
    }

    /// Takes a robot state that failed its checks: commanding stops until good ones come.
    pub fn refuse(&mut self, e: &StateError) {
        self.halt(format!("its joint states {e}"));
    }

    /// Takes a good robot state (`q` from [`Body::positions`]); returns the bus state.
    pub fn take(&mut self, q: Vec<f64>) -> Result<State, BodyError> {
        let now = Instant::now();
        if let Some((_, at)) = &self.last {
            self.period = now.duration_since(*at);
        }
        let moving = self
            .last
            .as_ref()
            .is_some_and(|(p, _)| p.iter().zip(&q).any(|(a, b)| (a - b).abs() > 1e-9));
        if let Some(why) = self.halted.take()
            && let Some(n) = self.said_resume.say(SAY_EVERY)
        {
            let more = if n == 0 {
                String::new()
            } else {
                format!(" (went on {n} more times, not logged)")
            };
            tracing::info!(
                "the robot's joint states are good again ({why} no more): commanding{more}"
            );
        }
        self.seq += 1;
        let dof = q.len();
        let (command_origin, command_seq, command_state_sent_ns) =
            self.target.as_ref().map_or((0, 0, 0), |t| (t.0, t.1, t.2));
        let mut s = State {
            seq: self.seq,
            origin: self.origin,
            time_ns: self.start.elapsed().as_nanos() as u64,
            sent_ns: 0,
            dof: dof as u32,
            moving: moving.into(),
            joints: [0.0; MAX_DOF],
            hand: self.robot.hand_position(&q)?,
            quality: self.robot.quality(&q)?,
            command_seq,
            command_origin,
            command_state_sent_ns,
        };
        s.joints[..dof].copy_from_slice(&q);
        s.sent_ns = now_ns();
        self.last = Some((q, now));
        Ok(s)
    }

    /// Takes an arbiter command (a malformed one is logged and ignored).
    pub fn command(&mut self, c: &Command) {
        let dof = self.robot.dof();
        if c.dof as usize != dof || !c.joints[..dof].iter().all(|v| v.is_finite()) {
            tracing::warn!(seq = c.seq, dof = c.dof, "ignoring a malformed command");
            return;
        }
        self.target = Some((c.origin, c.seq, c.state_sent_ns, c.joints[..dof].to_vec()));
    }

    /// Whether the newest state is too old (and says so once).
    pub fn check_stale(&mut self) {
        if let Some((_, at)) = &self.last
            && at.elapsed() > self.cfg.stale
        {
            let ms = self.cfg.stale.as_millis();
            self.halt(format!("its joint states stopped (none for {ms} ms)"));
        }
    }

    /// The controller command for the newest state, if one may be sent: the target clamped
    /// into the limits and to one state period's motion at the velocity limit.
    pub fn next_command(&mut self) -> Option<Float64MultiArray> {
        if self.halted.is_some() {
            return None;
        }
        let (q, _) = self.last.as_ref()?;
        let (_, _, _, target) = self.target.as_ref()?;
        let dt = self.period.min(MAX_STEP_PERIOD).as_secs_f64();
        let step = self.cfg.max_velocity * dt;
        let mut data = self.template.clone();
        for (i, ((t, q), (lo, hi))) in target.iter().zip(q).zip(&self.limits).enumerate() {
            // The target inside the limits, approached by at most one step: a robot that
            // reads outside its limits (a continuous joint past pi, an offset that differs
            // from the robot file's) is brought back at the velocity limit, never in a jump.
            let t = t.clamp(*lo, *hi);
            data[self.learned_in_controller[i]] = q + (t - q).clamp(-step, step);
        }
        // Every value is finite by construction (`Body::new` refuses a joint named twice and
        // a held value that is not finite; states and commands are checked as they come);
        // a command that is not is never sent.
        if data.iter().any(|v| !v.is_finite()) {
            return None;
        }
        self.commands += 1;
        Some(Float64MultiArray {
            dims: Vec::new(),
            data_offset: 0,
            data,
        })
    }

    /// A dry run's log line for a command (at most 10 a second).
    pub fn log_dry(&mut self, m: &Float64MultiArray, topic: &str) {
        if self.said_dry.say(Duration::from_millis(100)).is_some() {
            tracing::info!(topic, commands = self.commands, data = ?m.data, "dry run: not sent");
        }
    }

    /// Whether commands are logged rather than sent.
    pub fn dry_run(&self) -> bool {
        self.cfg.dry_run
    }

    /// The CDR of a command.
    pub fn encode(m: &Float64MultiArray) -> Vec<u8> {
        m.encode()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn planar() -> Robot {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/robots");
        Robot::load(dir.join("planar_2link.toml")).unwrap()
    }

    fn cfg(joints: &[&str]) -> BodyConfig {
        BodyConfig {
            controller_joints: joints.iter().map(|s| s.to_string()).collect(),
            hold: vec![],
            max_velocity: 1.0,
            stale: Duration::from_millis(50),
            dry_run: false,
        }
    }

    fn js(names: &[&str], q: &[f64]) -> JointState {
        JointState {
            name: names.iter().map(|s| s.to_string()).collect(),
            position: q.to_vec(),
            ..Default::default()
        }
    }

    fn command(q: &[f64]) -> Command {
        let mut c = Command {
            seq: 1,
            origin: 9,
            dof: q.len() as u32,
            ..Default::default()
        };
        c.joints[..q.len()].copy_from_slice(q);
        c
    }

    #[test]
    fn no_command_before_a_state_then_clamped_to_the_velocity_and_the_limits() {
        let r = planar();
        let names: Vec<String> = r.joint_names().iter().map(|s| s.to_string()).collect();
        let n: Vec<&str> = names.iter().map(String::as_str).collect();
        let (lo, hi) = r.limits()[0];
        let e = Body::new(r, cfg(&["extra", n[1], n[0]])).err().unwrap();
        assert!(e.to_string().contains("--hold extra=VALUE"), "{e}");
        let mut c = cfg(&["extra", n[1], n[0]]);
        c.hold = vec![("extra".into(), 0.25)];
        let mut body = Body::new(planar(), c).unwrap();
        body.command(&command(&[hi + 5.0, 0.0]));
        assert!(
            body.next_command().is_none(),
            "a command before the first state"
        );
        // Names in another order, and one more: taken by name.
        let q = body
            .positions(&js(&[n[1], "other", n[0]], &[0.1, 7.0, 0.2]))
            .unwrap();
        assert_eq!(q, vec![0.2, 0.1]);
        body.take(q).unwrap();
        let m = body.next_command().unwrap();
        // [extra, joint 1, joint 0]: held value, joint 1 toward 0, joint 0 toward the limit
        // by at most one period's step (the first period is 2 ms at 1 rad/s).
        assert_eq!(m.data[0], 0.25);
        assert!((m.data[2] - (0.2 + 0.002)).abs() < 1e-12, "{:?}", m.data);
        assert!((m.data[1] - (0.1 - 0.002)).abs() < 1e-12, "{:?}", m.data);
        assert!(m.data[2] <= hi && m.data[2] >= lo);
    }

    /// A robot that reads outside its limits is brought back at the velocity limit, not in
    /// one jump to the limit; a target beyond the limit stops at it.
    #[test]
    fn a_robot_outside_its_limits_is_brought_back_at_the_velocity_limit() {
        let r = planar();
        let names: Vec<String> = r.joint_names().iter().map(|s| s.to_string()).collect();
        let n: Vec<&str> = names.iter().map(String::as_str).collect();
        let (_, hi) = r.limits()[0];
        let mut body = Body::new(planar(), cfg(&[n[0], n[1]])).unwrap();
        body.command(&command(&[0.0, 0.0]));
        body.take(vec![hi + 0.3, 0.0]).unwrap();
        let m = body.next_command().unwrap();
        assert!(
            (m.data[0] - (hi + 0.3 - 0.002)).abs() < 1e-12,
            "one 2 ms step at 1 rad/s back from {}: {:?}",
            hi + 0.3,
            m.data
        );
        // Near the limit with a target beyond it: the command stops at the limit.
        let mut body = Body::new(planar(), cfg(&[n[0], n[1]])).unwrap();
        body.command(&command(&[hi + 5.0, 0.0]));
        body.take(vec![hi - 0.001, 0.0]).unwrap();
        let m = body.next_command().unwrap();
        assert!((m.data[0] - hi).abs() < 1e-12, "{:?}", m.data);
    }

    /// A controller joint named twice, a held value given twice or for a learned joint are
    /// refused (a repeated joint would be sent NaN).
    #[test]
    fn repeated_controller_joints_and_held_learned_joints_are_refused() {
        let r = planar();
        let names: Vec<String> = r.joint_names().iter().map(|s| s.to_string()).collect();
        let n: Vec<&str> = names.iter().map(String::as_str).collect();
        let e = Body::new(planar(), cfg(&[n[0], n[1], n[0]])).err().unwrap();
        assert_eq!(e, BodyError::RepeatedJoint(n[0].into()));
        let mut c = cfg(&["extra", n[0], n[1]]);
        c.hold = vec![("extra".into(), 0.1), ("extra".into(), 0.2)];
        let e = Body::new(planar(), c).err().unwrap();
        assert!(e.to_string().contains("--hold gives `extra` twice"), "{e}");
        let mut c = cfg(&[n[0], n[1]]);
        c.hold = vec![(n[0].into(), 0.1)];
        let e = Body::new(planar(), c).err().unwrap();
        assert!(e.to_string().contains("a learned joint"), "{e}");
    }

    #[test]
    fn foreign_joints_nan_and_staleness_stop_the_commands_until_good_states_come() {
        let r = planar();
        let names: Vec<String> = r.joint_names().iter().map(|s| s.to_string()).collect();
        let n: Vec<&str> = names.iter().map(String::as_str).collect();
        let mut body = Body::new(r, cfg(&n)).unwrap();
        let good = js(&n, &[0.0, 0.0]);
        body.take(body.positions(&good).unwrap()).unwrap();
        body.command(&command(&[0.5, 0.5]));
        assert!(body.next_command().is_some());
        let e = body.positions(&js(&["a", "b"], &[0.0, 0.0])).unwrap_err();
        assert!(matches!(e, StateError::OtherJoints { .. }), "{e}");
        body.refuse(&e);
        assert!(body.next_command().is_none());
        let e = body.positions(&js(&n, &[0.0, f64::NAN])).unwrap_err();
        assert!(e.to_string().contains("is NaN"), "{e}");
        assert!(matches!(
            body.positions(&js(&n, &[0.0])),
            Err(StateError::Lengths { .. })
        ));
        body.take(body.positions(&good).unwrap()).unwrap();
        assert!(body.next_command().is_some());
        std::thread::sleep(Duration::from_millis(60));
        body.check_stale();
        assert!(body.next_command().is_none(), "stale states");
        body.take(body.positions(&good).unwrap()).unwrap();
        assert!(body.next_command().is_some());
    }

    /// A log writer the test reads back.
    #[derive(Clone, Default)]
    struct Lines(std::sync::Arc<std::sync::Mutex<Vec<u8>>>);

    impl std::io::Write for Lines {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    /// States that flip between good and bad 200 times give one halting line and one
    /// going-on line (the rest are counted), and commanding follows each flip.
    #[test]
    fn flapping_states_are_said_once_a_second_and_followed_each_time() {
        let lines = Lines::default();
        let w = lines.clone();
        let sub = tracing_subscriber::fmt()
            .with_writer(move || w.clone())
            .with_ansi(false)
            .finish();
        let r = planar();
        let names: Vec<String> = r.joint_names().iter().map(|s| s.to_string()).collect();
        let n: Vec<&str> = names.iter().map(String::as_str).collect();
        tracing::subscriber::with_default(sub, || {
            let mut body = Body::new(r, cfg(&n)).unwrap();
            body.command(&command(&[0.5, 0.5]));
            let good = js(&n, &[0.0, 0.0]);
            let bad = js(&n, &[0.0, f64::NAN]);
            for _ in 0..200 {
                body.take(body.positions(&good).unwrap()).unwrap();
                assert!(body.next_command().is_some());
                body.refuse(&body.positions(&bad).unwrap_err());
                assert!(body.next_command().is_none());
                assert!(body.halted());
            }
            // A second later, the next flip is said again, with the count left out.
            body.said_halt.backdate(SAY_EVERY);
            body.take(body.positions(&good).unwrap()).unwrap();
            body.refuse(&body.positions(&bad).unwrap_err());
        });
        let text = String::from_utf8(lines.0.lock().unwrap().clone()).unwrap();
        let halts: Vec<&str> = text
            .lines()
            .filter(|l| l.contains("not commanding the robot"))
            .collect();
        assert_eq!(halts.len(), 2, "{text}");
        assert!(
            halts[1].contains("halted 199 more times"),
            "the left-out count: {}",
            halts[1]
        );
        assert_eq!(text.matches("good again").count(), 1, "{text}");
    }
}
