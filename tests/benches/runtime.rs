//! Runtime benchmark harness: the whole system with 3 skills, through the real binaries.
//!
//! `cargo bench -p skillfield-tests --bench runtime` launches the simulator and the arbiter
//! (1 kHz) and three skills (reach, shoulder roll, joint limits; each publishes at its default
//! 100 Hz), gives them tasks, and measures over a window: the achieved control rate, the
//! state -> command latency (the simulator logs its distribution at shutdown), CPU and
//! memory per process (/proc), how long a SIGKILLed skill takes to leave the superposition,
//! and how long a newly started skill takes to contribute. Prints a table and writes
//! `target/runtime-bench.csv`.
#![allow(clippy::unwrap_used)]
#![allow(clippy::too_many_lines)] // a test or a harness reads as one scenario // a harness: a panic is a failed run

use skillfield_tests::{
    Namespace, TempDir, find_processes, launch_for_bench, logged_latency, ok_in, proc_usage, repo,
    run, signal, skillfield_in, three_skill_system,
};
use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

const WINDOW: Duration = Duration::from_secs(10);

/// Seconds since the epoch of the timestamp a tracing log line starts with
/// (`2026-12-14T16:16:44.745039Z`, RFC 3339 in UTC).
fn log_time(line: &str) -> Option<f64> {
    let ts = humantime::parse_rfc3339(line.split_whitespace().next()?).ok()?;
    Some(ts.duration_since(UNIX_EPOCH).ok()?.as_secs_f64())
}

fn find_log(log: &str, needle: &str) -> Option<f64> {
    log.lines().find(|l| l.contains(needle)).and_then(log_time)
}

fn now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

/// One run of the system (with the simulator and the arbiter under SCHED_FIFO at `realtime`,
/// if given): the measured rows.
fn measure(dir: &TempDir, realtime: Option<i32>) -> Vec<(String, String)> {
    let cache = dir.join("cache");
    let ns = Namespace::new("bench");
    let mut system = three_skill_system(realtime);
    let sys = dir.join("system.toml");
    system.save(&sys).unwrap();
    let log_path = dir.join("launch.log");
    let mut group = launch_for_bench(
        &cache,
        &sys,
        ns.name(),
        &["reach", "roll", "limits"],
        &log_path,
    );
    let status = |c: &Path| -> Option<serde_json::Value> {
        let (s, out, _) = run(
            &mut skillfield_in(c, &["status", "--json", "--namespace", ns.name()]),
            Duration::from_secs(30),
        );
        s.success().then(|| serde_json::from_str(&out).unwrap())
    };

    let roles: BTreeMap<&str, Vec<&str>> = BTreeMap::from([
        ("simulator", vec!["service", "simulator", ns.name()]),
        ("arbiter", vec!["service", "arbiter", ns.name()]),
        (
            "skill reach",
            vec!["service", "skill", "--name reach", ns.name()],
        ),
        (
            "skill roll",
            vec!["service", "skill", "--name roll", ns.name()],
        ),
        (
            "skill limits",
            vec!["service", "skill", "--name limits", ns.name()],
        ),
    ]);
    let pids: BTreeMap<&str, u32> = roles
        .iter()
        .map(|(r, parts)| (*r, *find_processes(parts).first().unwrap_or(&0)))
        .collect();
    let commands =
        |c: &Path| -> u64 { status(c).unwrap()["arbiter"]["commands"].as_u64().unwrap() };
    let before: BTreeMap<&str, (u64, u64, u64)> = pids
        .iter()
        .map(|(r, p)| (*r, proc_usage(*p).unwrap_or_default()))
        .collect();
    let c0 = commands(&cache);
    let t0 = Instant::now();
    std::thread::sleep(WINDOW);
    let dt = t0.elapsed().as_secs_f64();
    let c1 = commands(&cache);
    let after: BTreeMap<&str, (u64, u64, u64)> = pids
        .iter()
        .map(|(r, p)| (*r, proc_usage(*p).unwrap_or_default()))
        .collect();
    let hz = 100.0; // USER_HZ on Linux
    let final_status = status(&cache).unwrap();

    // A SIGKILLed skill leaving the superposition.
    let killed_at = now_s();
    signal(pids["skill limits"], nix::sys::signal::Signal::SIGKILL);
    std::thread::sleep(Duration::from_millis(600));
    // A new skill contributing.
    let limits_file = std::fs::read_dir(&cache)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.to_string_lossy().contains("icub_joint_limits"))
        .unwrap();
    ok_in(
        &cache,
        &[
            "skill",
            "start",
            limits_file.to_str().unwrap(),
            "--name",
            "limits2",
            "--priority",
            "0.2",
            "--task",
            "quality=1",
            "--namespace",
            ns.name(),
        ],
    );
    std::thread::sleep(Duration::from_millis(300));
    let new_pid = *find_processes(&["--name limits2", ns.name()])
        .first()
        .unwrap_or(&0);
    let new_usage = proc_usage(new_pid);
    signal(new_pid, nix::sys::signal::Signal::SIGTERM);
    std::thread::sleep(Duration::from_millis(300));
    group.stop(Duration::from_secs(10));
    let log = std::fs::read_to_string(&log_path).unwrap();
    let skill_log = std::fs::read_to_string(
        cache
            .join("logs")
            .join(format!("{}-limits2.log", ns.name())),
    )
    .unwrap_or_default();
    let left = find_log(&log, "skill left skill=limits\n").or_else(|| {
        log.lines()
            .filter(|l| {
                l.contains("skill left") && l.contains("skill=limits") && !l.contains("limits2")
            })
            .find_map(log_time)
    });
    let joined_running = find_log(&skill_log, " running ");
    let contributes = log
        .lines()
        .filter(|l| l.contains("skill contributes") && l.contains("limits2"))
        .find_map(log_time);
    let field = |k: &str| logged_latency(&log, k);

    let mut rows: Vec<(String, String)> = Vec::new();
    let granted = |who: &str| {
        if log.contains(&format!("{who}: real-time scheduling (SCHED_FIFO)")) {
            "SCHED_FIFO"
        } else if log.contains(&format!("{who}: SCHED_FIFO priority")) {
            "refused: normal"
        } else {
            "normal"
        }
    };
    rows.push((
        "scheduling: simulator / arbiter".into(),
        format!("{} / {}", granted("simulator"), granted("arbiter")),
    ));
    rows.push((
        "control rate (commands/s)".into(),
        format!("{:.0}", (c1 - c0) as f64 / dt),
    ));
    rows.push((
        "arbiter ticks/s (its status)".into(),
        format!(
            "{:.0}",
            final_status["arbiter"]["rate_hz"]
                .as_f64()
                .unwrap_or(f64::NAN)
        ),
    ));
    rows.push(("state->command latency p50 (us)".into(), field("p50_us")));
    rows.push(("state->command latency p99 (us)".into(), field("p99_us")));
    rows.push(("state->command latency max (us)".into(), field("max_us")));
    for (r, (t1, rss, hwm)) in &after {
        let (t0, _, _) = before[r];
        rows.push((
            format!("{r}: CPU % / RSS MB / peak RSS MB"),
            format!(
                "{:.1} / {:.1} / {:.1}",
                100.0 * (t1 - t0) as f64 / hz / dt,
                *rss as f64 / 1024.0,
                *hwm as f64 / 1024.0
            ),
        ));
    }
    if let Some((_, rss, hwm)) = new_usage {
        rows.push((
            "started skill: RSS MB / peak".into(),
            format!("{:.1} / {:.1}", rss as f64 / 1024.0, hwm as f64 / 1024.0),
        ));
    }
    rows.push((
        "SIGKILLed skill gone from the superposition (ms)".into(),
        left.map_or("?".into(), |t| format!("{:.0}", (t - killed_at) * 1e3)),
    ));
    rows.push((
        "new skill: running -> contributing (ms)".into(),
        match (joined_running, contributes) {
            (Some(a), Some(b)) => format!("{:.0}", (b - a) * 1e3),
            _ => "?".into(),
        },
    ));
    rows
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return; // `cargo bench -- --list` and test discovery
    }
    let dir = TempDir::new("runtime-bench");
    // A/B in one run: normal scheduling, then the simulator and the arbiter under SCHED_FIFO.
    let runs = [
        ("normal", measure(&dir, None)),
        ("SCHED_FIFO 50", measure(&dir, Some(50))),
    ];
    println!(
        "runtime benchmark: 3 skills, simulator and arbiter at 1 kHz, {WINDOW:?} window, normal scheduling against SCHED_FIFO"
    );
    println!("  {:<52} {:>16} {:>16}", "", runs[0].0, runs[1].0);
    let mut csv = format!("metric,{},{}\n", runs[0].0, runs[1].0);
    for (k, (name, v)) in runs[0].1.iter().enumerate() {
        let w = runs[1].1.get(k).map_or("?", |r| r.1.as_str());
        println!("  {name:<52} {v:>16} {w:>16}");
        csv.push_str(&format!("\"{name}\",{v},{w}\n"));
    }
    let out = repo("target/runtime-bench.csv");
    let _ = std::fs::create_dir_all(out.parent().unwrap());
    let _ = std::fs::write(&out, csv);
    println!("wrote {}", out.display());
}
