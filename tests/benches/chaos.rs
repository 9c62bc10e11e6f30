//! The chaos harness: `cargo bench -p skillfield-tests --bench chaos [-- TARGETS PERIOD_S SEED]`
//! (default 200 targets, a kill every 5 s, seed 21; a period of 0 kills nothing: the control;
//! a fourth argument `idle` runs the joint-limit skill without its task, so that the reach
//! alone decides every target). A system of three skills and a recorder
//! pursues random reachable targets while a process chosen at random from the simulator, the
//! arbiter and the skills is killed with SIGKILL every period (see `skillfield_tests::chaos`).
//! Prints: the kills by process; of the targets set at least 1 s after a restart, the fraction
//! that end within 1 mm and the worst error; the time from a kill until the system commands
//! again, per kind of process (p50, max; goal <= 500 ms for every kind); the joint jump at each
//! simulator restart (goal 0); what was left behind.
#![allow(clippy::too_many_lines)] // a test or a harness reads as one scenario

use skillfield_tests::chaos::{ChaosOptions, VICTIMS, quantile, run_chaos};
use skillfield_tests::{Namespace, TempDir};
use std::time::Duration;

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let num = |k: usize, d: f64| args.get(k).and_then(|a| a.parse().ok()).unwrap_or(d);
    let (targets, period, seed) = (num(0, 200.0) as usize, num(1, 5.0), num(2, 21.0) as u64);
    let dir = TempDir::new("chaosbench");
    let ns = Namespace::new("chaosbench");
    let cache = dir.join("cache");
    std::fs::create_dir_all(&cache).expect("a cache folder");
    let r = run_chaos(&ChaosOptions {
        targets,
        period: Duration::from_secs_f64(period),
        seed,
        deadline: Duration::from_secs(3600),
        dir: dir.path().to_path_buf(),
        cache,
        namespace: ns.name().to_string(),
        limits_task: !args.iter().any(|a| a == "idle"),
    });
    println!(
        "chaos: {targets} targets, a kill every {period} s, seed {seed}, joint-limit skill {}",
        if args.iter().any(|a| a == "idle") {
            "idle"
        } else {
            "with quality>=0.2"
        }
    );
    println!("  reach exited ok: {}; rows {}", r.reach_ok, r.rows.len());
    if !r.reach_ok {
        let tail: Vec<&str> = r.reach_log.lines().rev().take(15).collect();
        println!("  reach's log ends:");
        for l in tail.iter().rev() {
            println!("    {l}");
        }
    }
    let clean = r.set_after_restarts(1.0);
    let within = clean.iter().filter(|x| x.error_m <= 1e-3).count();
    let worst = clean.iter().map(|x| x.error_m).fold(0.0, f64::max);
    println!(
        "  targets set >= 1 s after the last restart: {} of {}; within 1 mm: {within} ({:.1} %); worst error {:.3} mm",
        clean.len(),
        r.rows.len(),
        100.0 * within as f64 / clean.len().max(1) as f64,
        worst * 1e3
    );
    let t0 = r.rows.first().map_or(0.0, |x| x.set_unix_s);
    for x in clean.iter().filter(|x| x.error_m > 1e-3) {
        let k = x.set_unix_s - t0;
        let near: Vec<String> = r
            .kills
            .iter()
            .filter(|q| (q.at_unix_s - x.set_unix_s).abs() < 15.0)
            .map(|q| {
                format!(
                    "{} at {:+.2} s (restored after {:?})",
                    q.victim,
                    q.at_unix_s - x.set_unix_s,
                    q.restored_s
                )
            })
            .collect();
        println!(
            "    target ({:.4}, {:.4}, {:.4}) off by {:.3} mm ({}), set at {k:.2} s, took {:.2} s, first command {:.3} s; kills near: {}",
            x.target[0],
            x.target[1],
            x.target[2],
            x.error_m * 1e3,
            x.status,
            x.seconds,
            x.first_command_s,
            near.join(", ")
        );
    }
    let all_worst = r.rows.iter().map(|x| x.error_m).fold(0.0, f64::max);
    let converged = r
        .rows
        .iter()
        .filter(|x| x.status == skillfield_client::ReachStatus::Converged)
        .count();
    println!(
        "  every target: {converged} of {} converged, worst error {:.3} mm",
        r.rows.len(),
        all_worst * 1e3
    );
    println!("  kills: {}", r.kills.len());
    for v in VICTIMS {
        let times: Vec<f64> = r
            .kills
            .iter()
            .filter(|k| k.victim == v)
            .filter_map(|k| k.restored_s)
            .collect();
        let n = r.kills.iter().filter(|k| k.victim == v).count();
        println!(
            "    {v:<10} {n:>3} kills; commanding again after p50 {:.0} ms, max {:.0} ms ({} not seen)",
            quantile(&times, 0.5) * 1e3,
            quantile(&times, 1.0) * 1e3,
            n - times.len()
        );
    }
    let jumps = &r.jumps;
    println!(
        "  simulator restarts seen: {}; joint jump max {:.3e} rad",
        jumps.len(),
        jumps.iter().copied().fold(0.0, f64::max)
    );
    println!(
        "  the launcher stopped cleanly on SIGTERM: {}",
        r.launcher_ok
    );
    println!(
        "  left behind: {} processes, {} files {:?}",
        r.leftover_processes.len(),
        r.leftover_files.len(),
        r.leftover_files
    );
}
