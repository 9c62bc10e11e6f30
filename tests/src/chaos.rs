//! A chaos run: a launched system of three skills and a recorder pursues random reachable
//! targets (`reach --attach`) while a process chosen at random from the simulator, the
//! arbiter and the skills is killed with SIGKILL every few seconds, within the launcher's
//! restart budget. A monitor on the bus (the status at 100 Hz, every state at 1 kHz) measures
//! when the system commands again after each kill and how far the joints jump when a
//! simulator restarts. The chaos test asserts on its report; the chaos bench prints it.

use crate::{Group, find_processes, repo, run, skillfield_bin};
use rand::{Rng, SeedableRng};
use skillfield_bus::{Bus, State, Status, name_str};
use skillfield_client::ReachRow;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The processes a chaos run kills: the simulator, the arbiter and the three skills.
pub const VICTIMS: [&str; 5] = ["simulator", "arbiter", "reach", "limits", "roll"];

/// Kills of one process within a minute that the run allows: the launcher gives up after the
/// sixth failure within a minute ([`skillfield_launch::MAX_RESTARTS`] = 5).
const BUDGET: usize = 4;

/// What a chaos run does.
#[derive(Debug, Clone)]
pub struct ChaosOptions {
    /// Random reachable targets to pursue.
    pub targets: usize,
    /// Time between two kills (zero: none, a control run).
    pub period: Duration,
    /// Seed of the targets and of the victims.
    pub seed: u64,
    /// A hard deadline for the whole run.
    pub deadline: Duration,
    /// The run's folder (system file, targets, results, recording, logs).
    pub dir: PathBuf,
    /// The skill cache (the skills are trained there on first use).
    pub cache: PathBuf,
    /// The namespace.
    pub namespace: String,
    /// The joint-limit skill has its task (`quality>=0.2`); else it runs idle.
    pub limits_task: bool,
}

/// One kill.
#[derive(Debug, Clone)]
pub struct Kill {
    /// Which process ([`VICTIMS`]).
    pub victim: &'static str,
    /// Its pid.
    pub pid: u32,
    /// When (wall clock, s since the UNIX epoch).
    pub at_unix_s: f64,
    /// How long after the kill the system commanded again with the process restarted (the
    /// first status naming its new incarnation, with a solution and commands issued since the
    /// status before); `None` if that was not seen.
    pub restored_s: Option<f64>,
}

/// What a chaos run measured.
#[derive(Debug)]
pub struct ChaosReport {
    /// One row per target.
    pub rows: Vec<ReachRow>,
    /// The kills, in order.
    pub kills: Vec<Kill>,
    /// The largest joint jump (rad) from the last state of a simulator to the first of the
    /// one that replaced it, per simulator restart.
    pub jumps: Vec<f64>,
    /// The launcher's exit on SIGTERM (to it alone) at the end.
    pub launcher_ok: bool,
    /// `reach`'s exit and its log.
    pub reach_ok: bool,
    /// `reach`'s stderr.
    pub reach_log: String,
    /// The recording of the whole run.
    pub recording: PathBuf,
    /// Processes of the namespace still running after the launcher alone was stopped (with
    /// SIGTERM: they must end by themselves).
    pub leftover_processes: Vec<u32>,
    /// Files of the namespace left in /dev/shm and /tmp/iceoryx2 after the stop.
    pub leftover_files: Vec<String>,
}

impl ChaosReport {
    /// The rows of the targets set at least `gap` s after every restoration of a kill made
    /// before them (a kill whose restoration was not seen rules out every later target):
    /// those a restart must not have cost precision.
    pub fn set_after_restarts(&self, gap: f64) -> Vec<&ReachRow> {
        self.rows
            .iter()
            .filter(|r| {
                self.kills
                    .iter()
                    .filter(|k| k.at_unix_s <= r.set_unix_s)
                    .all(|k| {
                        k.restored_s
                            .is_some_and(|d| r.set_unix_s >= k.at_unix_s + d + gap)
                    })
            })
            .collect()
    }
}

/// The chaos system: `config/systems/icub_reach.toml` (the reach skill at 1.0) with the
/// joint-limit skill (0.3, `quality>=0.2`: met by most postures, it keeps the arm off the
/// limits where the reach leaves room) and the shoulder-roll skill (0.1, no task: it runs and
/// is listed but contributes nothing). Strict priorities: the reach is met exactly.
/// With `limits_task` false the joint-limit skill runs without a task too (idle, like the
/// roll skill): the reach alone then decides every target.
pub fn chaos_system(limits_task: bool) -> skillfield_system::System {
    let mut system = skillfield_system::System::load(&repo("config/systems/icub_reach.toml"))
        .expect("config/systems/icub_reach.toml loads");
    let mut extra = |name: &str, spec: &str, priority: f32, at_least: Option<f64>| {
        let mut e = system.skills[0].clone();
        e.name = name.into();
        e.spec = Some(repo(spec));
        e.priority = priority;
        e.task.clear();
        if let Some(v) = at_least {
            e.task.insert(
                "quality".into(),
                skillfield_system::TaskDecl::AtLeast { at_least: vec![v] },
            );
        }
        system.skills.push(e);
    };
    extra(
        "limits",
        "config/skills/icub_joint_limits.toml",
        0.3,
        limits_task.then_some(0.2),
    );
    extra("roll", "config/skills/icub_shoulder_roll.toml", 0.1, None);
    system
}

/// The bus as the monitor saw it: every status (compact) and the joint jumps.
#[derive(Debug, Default)]
struct Seen {
    statuses: Vec<Snapshot>,
    jumps: Vec<f64>,
}

/// The parts of a status a kill's restoration is read from.
#[derive(Debug, Clone)]
struct Snapshot {
    sent_ns: u64,
    origin: u64,
    state_origin: u64,
    solution: bool,
    commands: u64,
    skills: Vec<(String, u64)>,
}

impl Snapshot {
    /// The incarnation of process `victim` this status names (0: none).
    fn incarnation(&self, victim: &str) -> u64 {
        match victim {
            "simulator" => self.state_origin,
            "arbiter" => self.origin,
            skill => self
                .skills
                .iter()
                .find(|(n, _)| n == skill)
                .map_or(0, |(_, o)| *o),
        }
    }
}

/// Reads the status and every state of `namespace` until stopped.
struct Monitor {
    seen: Arc<Mutex<Seen>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Monitor {
    fn start(namespace: &str) -> Self {
        let seen = Arc::new(Mutex::new(Seen::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let (s, st, ns) = (seen.clone(), stop.clone(), namespace.to_string());
        let thread = std::thread::spawn(move || {
            let bus = Bus::open(&ns, "chaos-monitor").expect("the monitor opens the namespace");
            let open = |service: &str| {
                let live = bus
                    .topic(service)
                    .expect("listing topics")
                    .unwrap_or_else(|| panic!("no topic `{service}` in namespace `{ns}`"));
                bus.raw_subscriber(&live).expect("a raw subscriber")
            };
            let (states, statuses) = (open("state"), open("status"));
            let mut last: Option<State> = None;
            while !st.load(Ordering::Relaxed) {
                while let Ok(Some(m)) = states.next() {
                    let s1: State = bytemuck::pod_read_unaligned(&m.bytes);
                    if let Some(s0) = last
                        && s0.origin != s1.origin
                        && s0.dof == s1.dof
                    {
                        let dof = s1.dof as usize;
                        let jump = (0..dof)
                            .map(|k| (s1.joints[k] - s0.joints[k]).abs())
                            .fold(0.0, f64::max);
                        s.lock().expect("monitor lock").jumps.push(jump);
                    }
                    last = Some(s1);
                }
                while let Ok(Some(m)) = statuses.next() {
                    let x: Status = bytemuck::pod_read_unaligned(&m.bytes);
                    let snap = Snapshot {
                        sent_ns: x.sent_ns,
                        origin: x.origin,
                        state_origin: x.state.origin,
                        solution: x.has_solution.get(),
                        commands: x.commands,
                        skills: x.skills[..x.skill_count as usize]
                            .iter()
                            .map(|k| (name_str(&k.name), k.origin))
                            .collect(),
                    };
                    s.lock().expect("monitor lock").statuses.push(snap);
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        });
        Self {
            seen,
            stop,
            thread: Some(thread),
        }
    }

    fn finish(mut self) -> Seen {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.join().expect("the monitor thread");
        }
        std::mem::take(&mut *self.seen.lock().expect("monitor lock"))
    }
}

impl Drop for Monitor {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// When the system commanded again after killing `victim` at `at_ns`: the first status after
/// the kill that names another incarnation of it than the last status before, has a solution
/// and shows commands issued since the status before it (by the same arbiter).
fn restored(statuses: &[Snapshot], victim: &str, at_ns: u64) -> Option<f64> {
    let before = statuses.iter().rev().find(|s| s.sent_ns < at_ns)?;
    let old = before.incarnation(victim);
    let after: Vec<&Snapshot> = statuses.iter().filter(|s| s.sent_ns > at_ns).collect();
    after.windows(2).find_map(|w| {
        let (p, s) = (w[0], w[1]);
        let new = s.incarnation(victim);
        let commanding = s.solution && s.origin == p.origin && s.commands > p.commands;
        (new != 0 && new != old && commanding).then(|| (s.sent_ns - at_ns) as f64 * 1e-9)
    })
}

fn now_unix_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

fn sf(cache: &Path, args: &[&str]) -> Command {
    let mut c = Command::new(skillfield_bin());
    c.env("SKILLFIELD_CACHE", cache)
        .env("RUST_LOG", "info")
        .args(args);
    c
}

/// The pid of process `victim` of `namespace`, if one runs.
fn pid_of(namespace: &str, victim: &str) -> Option<u32> {
    let ns = format!("--namespace {namespace} ");
    let parts: Vec<String> = match victim {
        "simulator" | "arbiter" => vec!["service".into(), victim.into(), ns],
        skill => vec![
            "service".into(),
            "skill".into(),
            ns,
            format!("--name {skill} "),
        ],
    };
    let parts: Vec<&str> = parts.iter().map(String::as_str).collect();
    find_processes(&parts).into_iter().next()
}

/// The files of `namespace` in /dev/shm and /tmp/iceoryx2.
pub fn namespace_files(namespace: &str) -> Vec<String> {
    let prefix = format!("sf_{namespace}_");
    let mut v = Vec::new();
    for dir in [
        "/dev/shm",
        "/tmp/iceoryx2",
        "/tmp/iceoryx2/services",
        "/tmp/iceoryx2/nodes",
    ] {
        if let Ok(rd) = std::fs::read_dir(dir) {
            for e in rd.flatten() {
                let n = e.file_name().to_string_lossy().into_owned();
                if n.starts_with(&prefix) {
                    v.push(format!("{dir}/{n}"));
                }
            }
        }
    }
    v
}

/// Runs a chaos run (see the module's doc).
pub fn run_chaos(o: &ChaosOptions) -> ChaosReport {
    let ns = o.namespace.as_str();
    let start = Instant::now();
    let mut sys = chaos_system(o.limits_task);
    let sys_path = o.dir.join("chaos.toml");
    sys.save(&sys_path).expect("saving the chaos system");
    let sys_s = sys_path.to_str().expect("a UTF-8 path").to_string();
    let targets = o.dir.join("targets.csv");
    let babbled = o.dir.join("babbled.csv");
    let robot = repo("config/robots/icub_right_arm.toml");
    let (st, _, err) = run(
        sf(
            &o.cache,
            &["babble", "--robot", robot.to_str().expect("utf-8")],
        )
        .args([
            "--random",
            &o.targets.to_string(),
            "--seed",
            &o.seed.to_string(),
            "--out",
        ])
        .arg(&babbled),
        Duration::from_secs(60),
    );
    assert!(st.success(), "babble: {err}");
    let text = std::fs::read_to_string(&babbled).expect("the babbled postures");
    let mut csv = String::from("x,y,z\n");
    for line in text.lines().skip(1) {
        let v: Vec<&str> = line.split(',').collect();
        csv.push_str(&format!("{},{},{}\n", v[4], v[5], v[6]));
    }
    std::fs::write(&targets, csv).expect("writing the targets");

    let mut launcher = Group::spawn(
        &mut sf(&o.cache, &["launch", &sys_s, "--namespace", ns]),
        &o.dir.join("launch.log"),
    );
    // Up: every skill listed (the first launch trains them).
    let up = Instant::now();
    loop {
        let (st, out, _) = run(
            &mut sf(&o.cache, &["skill", "list", "--json", "--namespace", ns]),
            Duration::from_secs(10),
        );
        if st.success()
            && ["reach", "limits", "roll"]
                .iter()
                .all(|n| out.contains(&format!("\"{n}\"")))
        {
            break;
        }
        assert!(
            launcher.running() && up.elapsed() < Duration::from_secs(180),
            "the chaos system did not come up; its log:\n{}",
            std::fs::read_to_string(o.dir.join("launch.log")).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    let recording = o.dir.join("chaos.mcap");
    let mut recorder = Group::spawn(
        sf(&o.cache, &["record", "--namespace", ns, "--out"]).arg(&recording),
        &o.dir.join("record.log"),
    );
    let monitor = Monitor::start(ns);
    let results = o.dir.join("results.csv");
    let reach_log = o.dir.join("reach.log");
    let mut reach = Group::spawn(
        sf(
            &o.cache,
            &[
                "reach",
                "--attach",
                "--system",
                &sys_s,
                "--timeout",
                "20",
                "--namespace",
                ns,
            ],
        )
        .arg("--targets")
        .arg(&targets)
        .arg("--out")
        .arg(&results),
        &reach_log,
    );

    let mut rng = rand::rngs::StdRng::seed_from_u64(o.seed);
    let mut kills: Vec<(Kill, Instant)> = Vec::new();
    // Rounds of every victim once, each round in a random order: every kind is killed.
    let mut round: Vec<&'static str> = Vec::new();
    let mut next = Instant::now() + o.period;
    while reach.running() {
        assert!(
            start.elapsed() < o.deadline,
            "the chaos run overran its deadline of {:?}",
            o.deadline
        );
        if o.period.is_zero() || Instant::now() < next {
            std::thread::sleep(Duration::from_millis(20));
            continue;
        }
        next += o.period;
        let now = Instant::now();
        if round.is_empty() {
            round = VICTIMS.to_vec();
            for k in (1..round.len()).rev() {
                round.swap(k, rng.random_range(0..=k));
            }
        }
        let within_budget = |v: &str| {
            kills
                .iter()
                .filter(|(k, t)| k.victim == v && now.duration_since(*t) < Duration::from_secs(62))
                .count()
                < BUDGET
        };
        let Some(pos) = round.iter().position(|v| within_budget(v)) else {
            continue;
        };
        let victim = round.remove(pos);
        let Some(pid) = pid_of(ns, victim) else {
            // Still restarting from an earlier kill: try another at the next turn.
            continue;
        };
        crate::signal(pid, nix::sys::signal::Signal::SIGKILL);
        kills.push((
            Kill {
                victim,
                pid,
                at_unix_s: now_unix_s(),
                restored_s: None,
            },
            now,
        ));
    }
    let reach_ok = reach
        .stop(Duration::from_secs(1))
        .is_some_and(|s| s.success());
    // A kill just before the end is restored after it: watch a little longer.
    std::thread::sleep(Duration::from_secs(3));
    let seen = monitor.finish();
    recorder.stop(Duration::from_secs(10));
    let launcher_ok = launcher
        .terminate_leader(Duration::from_secs(10))
        .is_some_and(|s| s.success());
    // Whatever the launcher started must have ended with it (before any group kill).
    std::thread::sleep(Duration::from_millis(500));
    let leftover_processes = find_processes(&[&format!("--namespace {ns} ")]);
    launcher.stop(Duration::from_secs(1));
    let kills: Vec<Kill> = kills
        .into_iter()
        .map(|(mut k, _)| {
            k.restored_s = restored(&seen.statuses, k.victim, (k.at_unix_s * 1e9) as u64);
            k
        })
        .collect();
    let rows = skillfield_client::read_csv(&results).unwrap_or_default();
    ChaosReport {
        rows,
        kills,
        jumps: seen.jumps,
        launcher_ok,
        reach_ok,
        reach_log: std::fs::read_to_string(&reach_log).unwrap_or_default(),
        recording,
        leftover_processes,
        leftover_files: namespace_files(ns),
    }
}

pub use skillfield_client::quantile;
