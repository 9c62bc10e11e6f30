//! Start/stop harness: `cargo bench -p skillfield-tests --bench cycles` launches the reach
//! system, then starts and stops a skill (`skill start` / `skill stop`) 100 times and reports
//! failures, the time per cycle, the arbiter's memory before and after, and the files of the
//! namespace that the cycles left behind (in /dev/shm and iceoryx2's /tmp/iceoryx2).
#![allow(clippy::unwrap_used)]
#![allow(clippy::too_many_lines)] // a test or a harness reads as one scenario // a harness: a panic is a failed run

use skillfield_tests::{
    Group, Namespace, TempDir, babble_and_train, find_processes, repo, run, skillfield,
};
use std::path::Path;
use std::time::{Duration, Instant};

const CYCLES: usize = 100;

fn sf(cache: &Path, args: &[&str]) -> std::process::Command {
    let mut c = skillfield();
    c.env("SKILLFIELD_CACHE", cache).args(args);
    c
}

/// RSS of a process (kB).
fn rss_kb(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

/// The namespace's files.
fn files(ns: &str) -> Vec<String> {
    let mut v: Vec<String> = ["/dev/shm", "/tmp/iceoryx2", "/tmp/iceoryx2/services"]
        .iter()
        .flat_map(|d| std::fs::read_dir(d).into_iter().flatten().flatten())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&format!("sf_{ns}_")))
        .collect();
    v.sort();
    v
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let dir = TempDir::new("cycles-bench");
    let cache = dir.join("cache");
    let ns = Namespace::new("cycles");
    let mut system =
        skillfield_system::System::load(&repo("config/systems/icub_reach.toml")).unwrap();
    let sys = dir.join("system.toml");
    system.save(&sys).unwrap();
    // The skill to cycle: the shoulder-roll skill, trained once.
    let roll = babble_and_train(
        &dir,
        &repo("config/skills/icub_shoulder_roll.toml"),
        "roll",
        10,
    );
    let mut group = Group::spawn(
        &mut sf(
            &cache,
            &["launch", sys.to_str().unwrap(), "--namespace", ns.name()],
        ),
        &dir.join("launch.log"),
    );
    let deadline = Instant::now() + Duration::from_secs(120);
    let arbiter = loop {
        let (s, out, _) = run(
            &mut sf(&cache, &["status", "--json", "--namespace", ns.name()]),
            Duration::from_secs(30),
        );
        let listed = s.success()
            && serde_json::from_str::<serde_json::Value>(&out).is_ok_and(|d| {
                d["skills"]
                    .as_array()
                    .is_some_and(|a| a.iter().any(|k| k["name"] == "reach"))
            });
        if listed {
            break find_processes(&["service", "arbiter", ns.name()])[0];
        }
        assert!(Instant::now() < deadline, "the system did not come up");
        std::thread::sleep(Duration::from_millis(200));
    };
    let (s, _, e) = run(
        &mut sf(
            &cache,
            &[
                "task",
                "set",
                "hand=-0.2884,0.2777,0.1888",
                "--namespace",
                ns.name(),
            ],
        ),
        Duration::from_secs(30),
    );
    assert!(s.success(), "{e}");
    std::thread::sleep(Duration::from_secs(2));
    let files_before = files(ns.name());
    let rss_before = rss_kb(arbiter);
    let mut failures = Vec::new();
    let mut series = Vec::new();
    let t0 = Instant::now();
    for k in 0..CYCLES {
        if k % 10 == 0 {
            series.push(rss_kb(arbiter));
        }
        for args in [
            vec![
                "skill",
                "start",
                roll.to_str().unwrap(),
                "--name",
                "cycled",
                "--priority",
                "0.2",
                "--task",
                "shoulder_roll=1.0",
                "--namespace",
                ns.name(),
            ],
            vec!["skill", "stop", "cycled", "--namespace", ns.name()],
        ] {
            let (s, _, e) = run(&mut sf(&cache, &args), Duration::from_secs(60));
            if !s.success() {
                failures.push(format!("cycle {k}: {} {}: {}", args[0], args[1], e.trim()));
            }
        }
    }
    let per_cycle = t0.elapsed().as_secs_f64() / CYCLES as f64;
    std::thread::sleep(Duration::from_secs(2));
    let rss_after = rss_kb(arbiter);
    let files_after = files(ns.name());
    let new: Vec<&String> = files_after
        .iter()
        .filter(|f| !files_before.contains(f))
        .collect();
    let stopped = group.stop(Duration::from_secs(10));
    println!(
        "start/stop harness: {CYCLES} cycles of `skill start` + `skill stop` beside the running reach system"
    );
    println!(
        "  failures                                  {}",
        failures.len()
    );
    for f in failures.iter().take(5) {
        println!("    {f}");
    }
    println!("  time per cycle (s)                        {per_cycle:.2}");
    println!(
        "  arbiter RSS before / after / growth (MB)  {:.1} / {:.1} / {:.2}",
        rss_before as f64 / 1024.0,
        rss_after as f64 / 1024.0,
        (rss_after as f64 - rss_before as f64) / 1024.0
    );
    println!(
        "  arbiter RSS every 10 cycles (MB)          {}",
        series
            .iter()
            .map(|r| format!("{:.2}", *r as f64 / 1024.0))
            .collect::<Vec<_>>()
            .join(" ")
    );
    println!(
        "  files of the namespace before / after     {} / {} ({} new: {:?})",
        files_before.len(),
        files_after.len(),
        new.len(),
        new
    );
    println!(
        "  after the clean stop: {} files left; launch exited {:?}",
        files(ns.name()).len(),
        stopped
    );
}
