//! Chaos: a system of three skills and a recorder pursues 40 random reachable targets while a
//! process chosen at random from the simulator, the arbiter and the skills is killed with
//! SIGKILL every four seconds (at most four kills of one process a minute: the launcher's
//! budget is five). Every target set at least a second after the last restart ends within
//! 1 mm, nothing hangs (a hard deadline), and after the stop no process and no file of the
//! namespace is left; the recording of the whole run reads back and replays.
#![allow(clippy::unwrap_used)]
#![allow(clippy::too_many_lines)] // a test or a harness reads as one scenario // test helpers may unwrap: a panic is a test failure

use skillfield_client::ReachStatus;
use skillfield_tests::chaos::{ChaosOptions, run_chaos};
use skillfield_tests::{Namespace, TempDir, run, skillfield};
use std::time::Duration;

#[test]
fn random_kills_cost_no_precision_and_leave_nothing_behind() {
    let dir = TempDir::new("chaos");
    let ns = Namespace::new("chaos");
    let cache = dir.join("cache");
    std::fs::create_dir_all(&cache).unwrap();
    let report = run_chaos(&ChaosOptions {
        targets: 40,
        period: Duration::from_secs(4),
        seed: 20,
        deadline: Duration::from_secs(420),
        dir: dir.path().to_path_buf(),
        cache: cache.clone(),
        namespace: ns.name().to_string(),
        limits_task: true,
    });
    let kills: Vec<String> = report
        .kills
        .iter()
        .map(|k| format!("{} ({:?})", k.victim, k.restored_s))
        .collect();
    eprintln!("kills: {}", kills.join(", "));
    assert!(report.reach_ok, "reach failed:\n{}", report.reach_log);
    assert_eq!(
        report.rows.len(),
        40,
        "one row per target:\n{}",
        report.reach_log
    );
    for v in skillfield_tests::chaos::VICTIMS {
        assert!(
            report.kills.iter().any(|k| k.victim == v),
            "the {v} was never killed: {kills:?}"
        );
    }
    let sim_kills = report
        .kills
        .iter()
        .filter(|k| k.victim == "simulator")
        .count();
    assert_eq!(
        report.jumps.len(),
        sim_kills,
        "every simulator restart is seen on the bus"
    );
    for k in &report.kills {
        assert!(
            k.restored_s.is_some(),
            "the system did not command again after the kill of the {}",
            k.victim
        );
    }
    let clean = report.set_after_restarts(1.0);
    assert!(
        clean.len() >= 20,
        "only {} targets were set a second or more after a restart",
        clean.len()
    );
    for r in &clean {
        assert!(
            r.status == ReachStatus::Converged && r.error_m <= 1e-3,
            "a target set after the restarts ended {:.2} mm off ({}): {r:?}\nkills: {kills:?}",
            r.error_m * 1e3,
            r.status
        );
    }
    for j in &report.jumps {
        assert!(
            *j <= 1e-9,
            "a restarted simulator's joints jumped by {j} rad"
        );
    }
    assert!(
        report.launcher_ok,
        "the launcher did not stop cleanly on SIGTERM"
    );
    assert!(
        report.leftover_processes.is_empty(),
        "processes left: {:?}",
        report.leftover_processes
    );
    assert!(
        report.leftover_files.is_empty(),
        "files left: {:?}",
        report.leftover_files
    );
    // The recording reads back and replays (fast) into another namespace.
    let replay_ns = Namespace::new("chaosreplay");
    let (st, out, err) = run(
        skillfield()
            .env("SKILLFIELD_CACHE", &cache)
            .args(["replay"])
            .arg(&report.recording)
            .args(["--speed", "50", "--namespace", replay_ns.name()]),
        Duration::from_secs(120),
    );
    assert!(st.success(), "replay: {err}");
    assert!(out.contains("replayed"), "{out}");
}
