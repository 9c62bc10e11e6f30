//! The `skillfield` command: argument parsing and the subcommands.
//!
//! `main` parses the command line, installs logging and dispatches; each subcommand lives in
//! its own module and returns `anyhow::Result`, so every error reaches the user with its
//! context and a non-zero exit code.

mod certs;
mod demo;
mod init;
mod margins;
mod progress;
mod reach;
mod recording;
mod robot;
mod runtime;
mod skills;
pub use skillfield_bus::view;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Robots that learn sensorimotor skills separately and use them together.
#[derive(Debug, Parser)]
#[command(name = "skillfield", version)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// The paper's experiments end to end: babble through the simulator, train the skills,
    /// then reach random targets, Exp. 1 (shoulder-roll constraint) and Exp. 2 (joint limits)
    /// through the running system; tables as CSV and Markdown. `--core` prints the model-core
    /// tour instead (Fig. 3, a planar arm's two elbows, the DNF selecting one).
    Demo(demo::DemoArgs),
    /// Make a robot file, a reach skill, a joint-limit skill and a system for an arm from its
    /// URDF, sized from its kinematics; then `launch` and `reach` work as for the iCub.
    Init(init::InitArgs),
    /// Forward kinematics of a robot file: joints (CSV or one posture) in, hand position out
    /// (CSV on stdout).
    Fk(robot::FkArgs),
    /// Record a dataset: postures on a grid or at random, with hand position and posture
    /// quality (the robot's true kinematics, offline).
    Babble(robot::BabbleArgs),
    /// Train a skill from a spec and a dataset into a skill file.
    Train(skills::TrainArgs),
    /// Describe a skill file: fields, sizes, weights, hashes, provenance.
    Inspect(skills::InspectArgs),
    /// Query a skill file offline: constrain fields, retrieve another (Eq. 11).
    Query(skills::QueryArgs),
    /// Start a system (simulator, arbiter, skills) and run it until Ctrl-C or SIGTERM.
    Launch(runtime::LaunchArgs),
    /// Start, stop and list skill processes of the running system.
    Skill(runtime::SkillArgs),
    /// Set or clear task targets.
    Task(runtime::TaskArgs),
    /// Show the running system: skills, simulator state, selection.
    Status(runtime::StatusArgs),
    /// Reach the targets of a CSV through the system and record the results.
    Reach(reach::ReachArgs),
    /// Joint-limit margins of reached and selected postures against the limit: the best
    /// margin of any posture that reaches each target (an evaluation on the true kinematics).
    Margins(margins::MarginsArgs),
    /// Record the running system's topics into an MCAP file (Foxglove, Lichtblick and the
    /// `mcap` tools open it) until --duration or Ctrl-C.
    Record(skillfield_recorder::RecordArgs),
    /// Serve the running system live over the Foxglove WebSocket protocol (the arm, the fields,
    /// joint plots, the skill table) for Foxglove or Lichtblick.
    View(skillfield_recorder::ViewArgs),
    /// Publish a recording's bus messages back onto a namespace at their recorded timing.
    Replay(skillfield_recorder::ReplayArgs),
    /// Mirror the namespace's topics to and from other hosts over zenoh (a skill on another
    /// machine joins like a local one).
    Bridge(skillfield_bridge::Args),
    /// Certificates for the bridge's mutual TLS: a small CA (`init`) and a certificate per
    /// host (`issue`), without openssl.
    Certs(certs::CertsArgs),
    /// The running system as a ROS 2 node over zenoh (rmw_zenoh's format, Jazzy):
    /// `/joint_states` and `/skillfield/status` out, `/skillfield/target` and
    /// `/skillfield/task` in.
    Ros2(skillfield_ros2::Args),
    /// Run one process of the system in the foreground (used by launch and skill start).
    #[command(subcommand, hide = true)]
    Service(runtime::Service),
}

/// `s` for a message: at most 60 characters, longer ones cut with their length given (a
/// 10 kB argument is not echoed back in full).
pub fn short(s: &str) -> String {
    skillfield_population::shorten(s, 60)
}

/// `s` seconds as a duration: infinity is the longest one, a negative or NaN value zero
/// (which the options' checks refuse, naming the flag).
pub fn seconds(s: f64) -> std::time::Duration {
    if s == f64::INFINITY {
        return std::time::Duration::MAX;
    }
    std::time::Duration::try_from_secs_f64(s).unwrap_or_default()
}

/// `text` with every '...'-quoted value longer than 60 characters shortened ([`short`]).
fn shorten_quoted(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(i) = rest.find('\'') {
        out.push_str(&rest[..=i]);
        rest = &rest[i + 1..];
        match rest.find('\'') {
            Some(j) => {
                out.push_str(&short(&rest[..j]));
                out.push('\'');
                rest = &rest[j + 1..];
            }
            None => break,
        }
    }
    out.push_str(rest);
    out
}

/// Whether an error is a write to a closed pipe (`skillfield status | head -1`).
fn broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// Entry point of the binary: parse, run, report.
pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion)
                || matches!(
                    e.kind(),
                    ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
                )
            {
                e.exit();
            }
            // clap quotes the offending value in full: shorten long ones.
            eprint!("{}", shorten_quoted(&e.render().to_string()));
            return ExitCode::from(e.exit_code() as u8);
        }
    };
    // A service and the ROS 2 adapter log at info (their own role-tagged subscriber).
    if !matches!(cli.command, Command::Service(_) | Command::Ros2(_)) {
        init_logging();
    }
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        // The reader went away: nothing to report to it.
        Err(e) if broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("skillfield: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// The namespace a command opens, if it opens one.
fn namespace_of(c: &Command) -> Option<&str> {
    Some(match c {
        Command::Launch(a) => &a.ns.namespace,
        Command::Skill(a) => &a.ns.namespace,
        Command::Task(a) => &a.ns.namespace,
        Command::Status(a) => &a.ns.namespace,
        Command::Reach(a) => &a.ns.namespace,
        Command::Record(a) => &a.tap.namespace,
        Command::View(a) => &a.tap.namespace,
        Command::Replay(a) => &a.namespace,
        Command::Bridge(a) => &a.namespace,
        Command::Ros2(a) => &a.namespace,
        Command::Demo(a) => &a.ns.namespace,
        _ => return None,
    })
}

/// Runs one parsed command line. Once it is done, a namespace it opened in which nothing
/// runs any more is left without files (iceoryx2 leaves a node counter behind).
pub fn run(cli: Cli) -> anyhow::Result<()> {
    let ns = namespace_of(&cli.command).map(String::from);
    let r = dispatch(cli);
    if let Some(ns) = ns {
        let _ = skillfield_bus::remove_if_unused(&ns);
    }
    r
}

fn dispatch(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Demo(args) => {
            demo::demo(&args, &mut std::io::stdout().lock(), &mut std::io::stderr())
        }
        Command::Init(args) => init::init(&args, &mut std::io::stdout().lock()),
        Command::Fk(args) => robot::fk(&args, &mut std::io::stdout().lock()),
        Command::Babble(args) => robot::babble(&args, &mut std::io::stderr().lock()),
        Command::Train(args) => skills::train(&args, &mut std::io::stdout().lock()),
        Command::Inspect(args) => skills::inspect(&args, &mut std::io::stdout().lock()),
        Command::Query(args) => skills::query(&args, &mut std::io::stdout().lock()),
        Command::Launch(args) => runtime::launch(&args, &args.ns, &mut std::io::stderr()),
        Command::Skill(a) => runtime::skill(&a.cmd, &a.ns, &mut std::io::stdout().lock()),
        Command::Task(a) => runtime::task(&a.cmd, &a.ns, &mut std::io::stdout().lock()),
        Command::Margins(a) => margins::margins(&a, &mut std::io::stdout().lock()),
        Command::Status(a) => runtime::status(&a, &mut std::io::stdout().lock()),
        Command::Record(a) => recording::record(&a, &mut std::io::stdout().lock()),
        Command::View(a) => recording::view(&a, &mut std::io::stdout().lock()),
        Command::Replay(a) => recording::replay(&a, &mut std::io::stdout().lock()),
        Command::Bridge(a) => {
            let r = skillfield_bridge::run(&a)?;
            eprintln!(
                "bridge stopped: {} messages sent, {} received, {} dropped",
                r.sent.values().sum::<u64>(),
                r.received.values().sum::<u64>(),
                r.dropped
            );
            Ok(())
        }
        Command::Certs(a) => certs::certs(&a, &mut std::io::stdout().lock()),
        Command::Ros2(a) => {
            skillfield_system::init_logging("ros2");
            ros2(&a)
        }
        Command::Reach(args) => {
            reach::reach(&args, &mut std::io::stdout().lock(), &mut std::io::stderr())
        }
        Command::Service(s) => {
            let role = match &s {
                runtime::Service::Simulator(_) => "simulator",
                runtime::Service::Arbiter(_) => "arbiter",
                runtime::Service::Skill(_) => "skill",
                runtime::Service::Ros2(_) => "ros2",
            };
            skillfield_system::init_logging(role);
            runtime::service(&s)
        }
    }
}

/// `ros2` (and `service ros2`): runs the adapter, then says what it did.
pub(crate) fn ros2(a: &skillfield_ros2::Args) -> anyhow::Result<()> {
    let c = skillfield_ros2::run(a)?;
    eprintln!(
        "ros2 stopped: {} joint states and {} status messages sent, {} targets and tasks taken, {} dropped",
        c.joint_states, c.status, c.taken, c.dropped
    );
    Ok(())
}

fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    // A second initialisation (tests calling `run` twice) is harmless: ignore its error.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}
