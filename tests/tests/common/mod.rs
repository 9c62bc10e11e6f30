//! Helpers of the multi-process tests: the serial lock, the skill cache, the CLI, a launched
//! system and reading its status.
#![allow(dead_code)] // each test binary uses some of them
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

use skillfield_system::System;
use skillfield_tests::{
    Group, Namespace, TempDir, expect_failure, expect_success, repo, run, skillfield, wait_for,
};
#[allow(unused_imports)] // each test binary uses some of them
pub use skillfield_tests::{KillOnDrop, skill_pid};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Mutex, OnceLock};
use std::time::Duration;

pub const DEADLINE: Duration = Duration::from_secs(60);

pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// One cache of trained skills (and the skills' logs) for the whole test binary, emptied
/// when the binary starts; it lives in cargo's target directory, so no run leaves one in /tmp.
pub fn cache() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        // One per test binary (each empties its own when it starts).
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
            .join(concat!(env!("CARGO_CRATE_NAME"), "-cache"));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    })
}

/// `skill stop NAME`; if it fails, the panic shows the skill's log (the path `skill start`
/// printed).
pub fn stop_skill(ns: &str, name: &str, log: &Path) -> String {
    let (status, out, err) = run(
        &mut sf(&["skill", "stop", name, "--namespace", ns]),
        DEADLINE,
    );
    assert!(
        status.success(),
        "skill stop {name}: {err}\nthe skill's log ({}):\n{}",
        log.display(),
        std::fs::read_to_string(log).unwrap_or_default()
    );
    out
}

pub fn sf(args: &[&str]) -> Command {
    let mut c = skillfield();
    c.env("SKILLFIELD_CACHE", cache())
        .env("RUST_LOG", "info")
        .args(args);
    c
}

pub fn ok(args: &[&str]) -> String {
    expect_success(&mut sf(args), DEADLINE)
}

pub fn fails(args: &[&str]) -> String {
    expect_failure(&mut sf(args), DEADLINE)
}

/// config/systems/icub_reach.toml, changed by `change`, saved into the test's folder (its
/// paths made absolute).
pub fn system_with(dir: &TempDir, change: impl FnOnce(&mut System)) -> PathBuf {
    let mut sys = System::load(&repo("config/systems/icub_reach.toml")).unwrap();
    change(&mut sys);
    let p = dir.join("system.toml");
    sys.save(&p).unwrap();
    p
}

/// The running system of one test.
pub struct Running {
    pub group: Group,
    pub ns: String,
    pub log: PathBuf,
}

/// Launches the system and waits until the reach skill has joined.
pub fn launch(ns: &Namespace, dir: &TempDir) -> Running {
    launch_with(ns, dir, |_| {})
}

/// Launches the system changed by `change` and waits until the reach skill has joined.
pub fn launch_with(ns: &Namespace, dir: &TempDir, change: impl FnOnce(&mut System)) -> Running {
    let log = dir.join("launch.log");
    let sys = system_with(dir, change);
    let group = Group::spawn(
        &mut sf(&["launch", sys.to_str().unwrap(), "--namespace", ns.name()]),
        &log,
    );
    let r = Running {
        group,
        ns: ns.name().to_string(),
        log,
    };
    wait_for(DEADLINE, "the system to come up", || {
        let doc = status(&r.ns)?;
        (listed(&doc, "reach").is_some() && !doc["simulator"].is_null()).then_some(())
    });
    r
}

/// `skillfield status --json`, parsed; `None` if the command fails (no arbiter yet).
pub fn status(ns: &str) -> Option<serde_json::Value> {
    let (s, out, _) = run(&mut sf(&["status", "--json", "--namespace", ns]), DEADLINE);
    s.success()
        .then(|| serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}")))
}

/// The skill named `name` in a status or skill list document.
pub fn listed<'a>(doc: &'a serde_json::Value, name: &str) -> Option<&'a serde_json::Value> {
    doc["skills"]
        .as_array()
        .unwrap()
        .iter()
        .find(|k| k["name"] == name)
}

pub fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// Joint values and hand position from `skillfield status --json`.
pub fn state(ns: &str) -> (Vec<f64>, [f64; 3]) {
    let doc = status(ns).expect("status");
    let sim = &doc["simulator"];
    let h = floats(&sim["hand"]);
    (floats(&sim["joints"]), [h[0], h[1], h[2]])
}

pub fn commands(ns: &str) -> u64 {
    status(ns).expect("status")["arbiter"]["commands"]
        .as_u64()
        .unwrap()
}

/// Sets the hand task and waits until the simulator's hand is within 2 mm of it.
pub fn reach_target(ns: &str, t: [f64; 3]) {
    ok(&[
        "task",
        "set",
        &format!("hand={},{},{}", t[0], t[1], t[2]),
        "--namespace",
        ns,
    ]);
    wait_for(DEADLINE, "the hand to reach the target", || {
        (dist(state(ns).1, t) < 2e-3).then_some(())
    });
}

pub fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
}

/// Hand positions of two postures inside the limits (the test plays the robot with fk).
pub fn targets() -> Vec<[f64; 3]> {
    let out = ok(&[
        "fk",
        "--robot",
        repo("config/robots/icub_right_arm.toml").to_str().unwrap(),
        "--joints",
        "-0.8,1.2,0.5,1.0",
    ]);
    let out2 = ok(&[
        "fk",
        "--robot",
        repo("config/robots/icub_right_arm.toml").to_str().unwrap(),
        "--joints",
        "-0.5,0.6,0.9,1.3",
    ]);
    [out, out2]
        .iter()
        .map(|o| {
            let v: Vec<f64> = o
                .lines()
                .nth(1)
                .unwrap()
                .split(',')
                .map(|x| x.parse().unwrap())
                .collect();
            [v[4], v[5], v[6]]
        })
        .collect()
}

/// The log file `skill start` names in its output ("...; log: PATH").
pub fn skill_log(start_output: &str) -> PathBuf {
    PathBuf::from(start_output.rsplit("log: ").next().unwrap().trim())
}
