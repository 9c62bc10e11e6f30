//! The simulator process: the only process that knows the robot's true kinematics.
//!
//! Every tick (default 1 kHz) it takes the newest command, moves the joints toward it with a
//! velocity limit, clamps them into the joint limits, and publishes the state: joints, hand
//! position, posture quality, sequence number and time. Without commands it holds still.

use anyhow::{Context, Result, bail};
use skillfield_bus::process::{LauncherWatch, ProcessId, RoleLock};
use skillfield_bus::{Bus, Command, MAX_DOF, State, Wake, now_ns, wait_once};
use skillfield_kinematics::Robot;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Options of the simulator process.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Namespace of the run (all processes of one system share it).
    #[arg(long, default_value = skillfield_bus::DEFAULT_NAMESPACE)]
    pub namespace: String,
    /// Robot file (TOML).
    #[arg(long)]
    pub robot: PathBuf,
    /// Ticks per second.
    #[arg(long, default_value_t = 1000.0)]
    pub rate: f64,
    /// Joint speed limit (rad/s).
    #[arg(long, default_value_t = 1.5)]
    pub max_velocity: f64,
    /// Initial posture, "v1,v2,..." (rad); default: the middle of the joint ranges.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub initial: Option<Vec<f64>>,
    /// Run under SCHED_FIFO at this priority (1-99; needs root or CAP_SYS_NICE, else one
    /// warning and normal scheduling).
    #[arg(long)]
    pub realtime: Option<i32>,
    /// The launcher that started this process (PID:START): the process stops when it is gone.
    #[arg(long, hide = true)]
    pub launcher: Option<ProcessId>,
}

/// What the simulator runs with: the typed form of [`Args`], built from a system file
/// ([`Config::from_system`]) or by hand (the demo's babbler), and turned into the process's
/// command line by [`Config::to_args`].
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// Robot file.
    pub robot: PathBuf,
    /// Ticks per second.
    pub rate: f64,
    /// Joint speed limit (rad/s).
    pub max_velocity: f64,
    /// Initial posture (rad); `None`: the middle of the joint ranges.
    pub initial: Option<Vec<f64>>,
    /// `SCHED_FIFO` priority; `None`: normal scheduling.
    pub realtime: Option<i32>,
}

impl Config {
    /// The simulator of a system: its robot, control rate and `[simulator]` section.
    pub fn from_system(sys: &skillfield_system::System) -> Self {
        Self {
            robot: sys.robot.clone(),
            rate: sys.rate_hz,
            max_velocity: sys.simulator.max_velocity,
            initial: sys.simulator.initial.clone(),
            realtime: sys.realtime.map(|r| r.priority),
        }
    }

    /// The arguments of the simulator process (after `--namespace NS`) that run this
    /// configuration.
    pub fn to_args(&self) -> Vec<std::ffi::OsString> {
        let mut a: Vec<std::ffi::OsString> = vec![
            "--robot".into(),
            self.robot.clone().into(),
            "--rate".into(),
            self.rate.to_string().into(),
            "--max-velocity".into(),
            self.max_velocity.to_string().into(),
        ];
        if let Some(q) = &self.initial {
            let q: Vec<String> = q.iter().map(|v| v.to_string()).collect();
            a.push(format!("--initial={}", q.join(",")).into());
        }
        if let Some(p) = self.realtime {
            a.push(format!("--realtime={p}").into());
        }
        a
    }
}

impl Args {
    /// The configuration these arguments give.
    pub fn config(&self) -> Config {
        Config {
            robot: self.robot.clone(),
            rate: self.rate,
            max_velocity: self.max_velocity,
            initial: self.initial.clone(),
            realtime: self.realtime,
        }
    }
}

/// One integration step: move `q` toward `target` by at most `max_step` per joint, then clamp
/// into the limits. Returns true if any joint moved.
pub fn integrate(q: &mut [f64], target: &[f64], max_step: f64, limits: &[(f64, f64)]) -> bool {
    let mut moved = false;
    for ((v, t), (lo, hi)) in q.iter_mut().zip(target).zip(limits) {
        let t = t.clamp(*lo, *hi);
        let d = (t - *v).clamp(-max_step, max_step);
        if d != 0.0 {
            moved = true;
        }
        *v = (*v + d).clamp(*lo, *hi);
    }
    moved
}

/// Runs the simulator until SIGINT or SIGTERM.
pub fn run(args: &Args) -> Result<()> {
    simulate(&args.namespace, &args.config(), args.launcher)
}

/// The commands the simulator takes.
#[derive(Default)]
struct Intake {
    /// The posture commanded last.
    target: Option<Vec<f64>>,
    /// The last command applied: (origin, seq, state_sent_ns).
    applied: (u64, u64, u64),
    /// The last command seen, (origin, seq): a restarted arbiter counts from 1 again.
    last_command: (u64, u64),
    /// State -> command latency: from publishing a state to receiving the command computed
    /// from it (wall clock, microseconds), for the log line at shutdown.
    latencies_us: Vec<u32>,
}

impl Intake {
    /// Takes a command for an arm of `dof` joints (a malformed one is logged and ignored).
    fn take(&mut self, c: &Command, dof: usize) {
        if c.dof as usize == dof && c.joints[..dof].iter().all(|v| v.is_finite()) {
            if (c.origin, c.seq) != self.last_command
                && c.state_sent_ns > 0
                && self.latencies_us.len() < 10_000_000
            {
                let lat = now_ns().saturating_sub(c.state_sent_ns) / 1000;
                self.latencies_us.push(lat.min(u32::MAX as u64) as u32);
            }
            self.last_command = (c.origin, c.seq);
            self.target = Some(c.joints[..dof].to_vec());
            self.applied = (c.origin, c.seq, c.state_sent_ns);
        } else {
            tracing::warn!(seq = c.seq, dof = c.dof, "ignoring a malformed command");
        }
    }

    /// The state -> command latency's log line at shutdown (over `seconds` of running).
    fn log_latencies(&mut self, seconds: f64) {
        if !self.latencies_us.is_empty() {
            self.latencies_us.sort_unstable();
            let p = |q: f64| {
                self.latencies_us[((self.latencies_us.len() - 1) as f64 * q).round() as usize]
            };
            tracing::info!(
                commands = self.latencies_us.len(),
                p50_us = p(0.5),
                p99_us = p(0.99),
                max_us = p(1.0),
                seconds,
                "state->command latency"
            );
        }
    }
}

/// The posture the simulator starts from: `cfg.initial` inside the limits, or the middle of
/// the learned ranges; the rate and speed checked.
fn initial_posture(robot: &Robot, cfg: &Config) -> Result<Vec<f64>> {
    let dof = robot.dof();
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if !positive(cfg.rate) || !positive(cfg.max_velocity) {
        bail!("--rate and --max-velocity must be > 0");
    }
    let ranges = robot.ranges();
    Ok(match &cfg.initial {
        Some(v) if v.len() == dof => robot.clamp(v),
        Some(v) => bail!(
            "--initial: {} values, the robot has {dof} learned joints",
            v.len()
        ),
        None => ranges.iter().map(|(lo, hi)| (lo + hi) / 2.0).collect(),
    })
}

/// Runs the simulator of `cfg` in `namespace` until SIGINT or SIGTERM, or until `launcher`
/// (the process that started it) is gone. A namespace has one simulator: a second is refused.
pub fn simulate(namespace: &str, cfg: &Config, launcher: Option<ProcessId>) -> Result<()> {
    let robot = Robot::load(&cfg.robot)?;
    let dof = robot.dof();
    if dof > MAX_DOF {
        bail!(
            "{}: {dof} learned joints; the bus carries at most {MAX_DOF}",
            cfg.robot.display()
        );
    }
    let limits = robot.limits();
    let mut q = initial_posture(&robot, cfg)?;
    let _role = RoleLock::acquire(
        namespace,
        "simulator",
        &format!("the simulator of {}", cfg.robot.display()),
    )?;
    let mut watch = LauncherWatch::new(launcher);
    let bus = Bus::open(namespace, "simulator")?;
    let state_out = bus.publisher::<State>()?;
    let commands = bus.subscriber::<Command>()?;
    let command_wake = bus.waker::<Command>()?;
    let ws = bus.wait_set()?;
    let on_command = ws
        .attach_notification(&command_wake)
        .context("attaching the command listener")?;
    let period = Duration::from_secs_f64(1.0 / cfg.rate);
    let dt = period.as_secs_f64();
    let max_step = cfg.max_velocity * dt;
    let start = Instant::now();
    let mut intake = Intake::default();
    let origin = skillfield_bus::incarnation();
    let mut seq = 0u64;
    tracing::info!(robot = robot.name(), dof, rate = cfg.rate, initial = ?q, "simulating");
    // The state at tick `seq` of posture `q`.
    let state = |seq: u64, q: &[f64], moving: bool, applied: (u64, u64, u64)| -> Result<State> {
        let mut s = State {
            seq,
            origin,
            time_ns: start.elapsed().as_nanos() as u64,
            sent_ns: 0,
            dof: dof as u32,
            moving: moving.into(),
            joints: [0.0; MAX_DOF],
            hand: robot.hand_position(q)?,
            quality: robot.quality(q)?,
            command_seq: applied.1,
            command_origin: applied.0,
            command_state_sent_ns: applied.2,
        };
        s.joints[..dof].copy_from_slice(q);
        s.sent_ns = now_ns();
        Ok(s)
    };
    // State 1 is the posture it starts from, before any command moves it (a restarted
    // simulator's first state is where the one before it stopped).
    seq += 1;
    state_out.send(state(seq, &q, false, intake.applied)?)?;
    skillfield_bus::process::realtime_or_warn(cfg.realtime, "simulator");
    // Ticks on absolute deadlines, so the rate holds whatever a tick costs; commands are taken
    // as they arrive (woken by the command event) and applied at the next tick.
    let mut next_tick = Instant::now() + period;
    // The wait set's timed wait does not resolve periods below a millisecond (measured: a
    // babbling posture took 1.7 ms through a 20 kHz simulator, 0.12 ms with this sleep).
    // Faster than 1 kHz (babbling), the tick sleeps on the clock and then takes whatever
    // arrived; at 1 kHz and below the wait set wakes on each command as it arrives.
    let fine = period < Duration::from_millis(1);
    loop {
        let mut timeout = next_tick.saturating_duration_since(Instant::now());
        if fine {
            std::thread::sleep(timeout);
            timeout = Duration::ZERO;
        }
        let mut commanded = false;
        if wait_once(&ws, timeout, |id| {
            if id.has_event_from(&on_command) {
                commanded = true;
            }
        })? == Wake::Stop
        {
            break;
        }
        if commanded {
            skillfield_bus::drain(&command_wake);
        }
        while let Some(c) = commands.next()? {
            intake.take(&c, dof);
        }
        let now = Instant::now();
        if watch.gone(now) {
            tracing::info!("the launcher is gone: stopping");
            break;
        }
        if now < next_tick {
            continue;
        }
        next_tick += period;
        if now > next_tick + period * 10 {
            // Far behind (the machine stalled): skip the missed ticks instead of bursting.
            next_tick = now + period;
        }
        let moving = match &intake.target {
            Some(t) => integrate(&mut q, t, max_step, &limits),
            None => false,
        };
        seq += 1;
        state_out.send(state(seq, &q, moving, intake.applied)?)?;
    }
    intake.log_latencies(start.elapsed().as_secs_f64());
    tracing::info!(ticks = seq, "stopped");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    #[test]
    fn a_config_survives_its_command_line() {
        for initial in [None, Some(vec![-0.5, 0.25, 1e-3, 1.5795])] {
            let cfg = Config {
                robot: PathBuf::from("/a b/robot.toml"),
                rate: 20_000.0,
                max_velocity: 0.1 + 0.2,
                realtime: initial.as_ref().map(|_| 42),
                initial,
            };
            let mut line: Vec<std::ffi::OsString> =
                vec!["sim".into(), "--namespace".into(), "x".into()];
            line.extend(cfg.to_args());
            let back = Cli::try_parse_from(line).unwrap();
            assert_eq!(back.args.namespace, "x");
            assert_eq!(back.args.config(), cfg);
        }
    }
}
