//! Own-arm harness: for each arm of `config/arms/` (made by `skillfield init`), babble and
//! train its skills, reach random reachable targets through the real binary, and report
//! precision, time to the first command, the arbiter's rate and memory.
//!
//! `cargo bench -p skillfield-tests --bench arms` (both arms, 200 targets each);
//! `cargo bench -p skillfield-tests --bench arms -- ur5e 50` for one arm and 50 targets; a
//! name that is not an arm of `config/arms/` names a system of `config/systems/` (e.g.
//! `panda7_reach`).
//! Targets are hand positions of random postures within the learned ranges
//! (`babble --random N --seed 1 --targets`). Prints a table per arm and writes
//! `target/arms-bench.csv`. `ARMS_TIMEOUT=S` gives each target `S` seconds (`reach --timeout`;
//! default 10, the CLI's). A system whose skills are kept as their samples (6-7 learned
//! joints: `config/arms/ur5e6`, `panda7`) is trained in this process as the launcher does on
//! first use. Beside the system's numbers, the repository's oracle (multi-start damped least
//! squares, one solution per target) on the same targets: success and compute time.
#![allow(clippy::unwrap_used)] // a harness: a panic is a failed run
#![allow(clippy::too_many_lines)] // a harness reads as one scenario

use skillfield_tests::{
    Namespace, TempDir, find_processes, ok_in, proc_usage, repo, skillfield_bin, skillfield_in,
};
use std::collections::BTreeMap;
use std::process::Stdio;
use std::time::{Duration, Instant};

/// Nearest-rank quantile of sorted values.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss,
        clippy::cast_precision_loss
    )]
    let k = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[k - 1]
}

fn column(text: &str, name: &str) -> Vec<String> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = header
        .iter()
        .position(|c| *c == name)
        .unwrap_or_else(|| panic!("no column {name}"));
    lines
        .map(|l| l.split(',').nth(k).unwrap().to_string())
        .collect()
}

fn numbers(text: &str, name: &str) -> Vec<f64> {
    let mut v: Vec<f64> = column(text, name)
        .iter()
        .filter_map(|s| s.parse().ok())
        .filter(|x: &f64| x.is_finite())
        .collect();
    v.sort_by(f64::total_cmp);
    v
}

/// Runs `skillfield ARGS` to its end, sampling the peak RSS (kB) of it and of the processes
/// whose command lines contain each of `watch` (label, parts); returns (wall seconds, peaks).
fn run_watched(
    cache: &std::path::Path,
    args: &[&str],
    watch: &[(String, Vec<String>)],
) -> (f64, BTreeMap<String, u64>) {
    let start = Instant::now();
    let mut child = skillfield_in(cache, args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let err = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || std::io::read_to_string(err).unwrap_or_default());
    let mut peaks: BTreeMap<String, u64> = BTreeMap::new();
    let deadline = Duration::from_secs(3600);
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let log = reader.join().unwrap();
            assert!(status.success(), "skillfield {args:?} failed:\n{log}");
            peaks.insert("log".into(), 0);
            std::fs::write(cache.join(format!("{}.log", args[0])), &log).unwrap();
            return (start.elapsed().as_secs_f64(), peaks);
        }
        assert!(
            start.elapsed() < deadline,
            "skillfield {args:?}: past the deadline"
        );
        if let Some((_, _, hwm)) = proc_usage(child.id()) {
            let p = peaks.entry("command".into()).or_default();
            *p = (*p).max(hwm);
        }
        for (label, parts) in watch {
            let parts: Vec<&str> = parts.iter().map(String::as_str).collect();
            for pid in find_processes(&parts) {
                if let Some((_, rss, hwm)) = proc_usage(pid) {
                    let p = peaks.entry(format!("{label}_peak")).or_default();
                    *p = (*p).max(hwm);
                    let s = peaks.entry(format!("{label}_rss")).or_default();
                    *s = (*s).max(rss);
                }
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn arm(name: &str, targets: u32, dir: &TempDir) -> Vec<(String, String)> {
    let cache = dir.join(&format!("{name}-cache"));
    std::fs::create_dir_all(&cache).unwrap();
    // An arm of config/arms/ (its init-made system), or a system of config/systems/.
    let system = match repo(&format!("config/arms/{name}/system.toml")) {
        p if p.exists() => p,
        _ => repo(&format!("config/systems/{name}.toml")),
    };
    let sys = skillfield_system::System::load(&system).unwrap();
    let robot = std::path::absolute(&sys.robot).unwrap();
    let (system, robot) = (system.to_str().unwrap(), robot.to_str().unwrap());
    let mut rows: Vec<(String, String)> = vec![("arm".into(), name.into())];

    // Babble and train each skill as `launch` would on first use (timed, peak memory).
    let mut train_s = 0.0;
    let mut train_peak = 0u64;
    let samples = sys.skills.iter().any(|s| {
        s.spec.as_ref().is_some_and(|p| {
            skillfield_skill::SkillSpec::load(p).unwrap().0.storage
                == skillfield_skill::Storage::Samples
        })
    });
    if samples {
        // A skill kept as its samples (6-7 learned joints) is babbled in memory and stored
        // as the launcher does on first use (a grid of 10^7 postures as a CSV would be
        // gigabytes): here in this process, into the cache the reach run below uses; the
        // peak is this process's high-water mark.
        let t = Instant::now();
        for s in &sys.skills {
            skillfield_launch::ensure_skill_in(
                &cache,
                &sys,
                s,
                &mut std::io::sink(),
                &skillfield_launch::no_progress,
            )
            .unwrap();
        }
        train_s = t.elapsed().as_secs_f64();
        train_peak = proc_usage(std::process::id()).map_or(0, |(_, _, hwm)| hwm);
    }
    for s in sys.skills.iter().filter(|_| !samples) {
        let grid = s
            .babble
            .as_ref()
            .and_then(|b| b.grid)
            .unwrap_or(10)
            .to_string();
        let data = dir.join(&format!("{name}-{}-grid.csv", s.name));
        let spec = s.spec.as_ref().unwrap();
        let t = Instant::now();
        ok_in(
            &cache,
            &[
                "babble",
                "--robot",
                robot,
                "--grid",
                &grid,
                "--out",
                data.to_str().unwrap(),
            ],
        );
        let out = cache.join(format!("{}.skill", s.name));
        let (secs, peaks) = run_watched(
            &cache,
            &[
                "train",
                "--skill",
                spec.to_str().unwrap(),
                "--data",
                data.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            &[],
        );
        train_s += t.elapsed().as_secs_f64().max(secs);
        train_peak = train_peak.max(peaks.get("command").copied().unwrap_or(0));
    }
    rows.push(("babble_train_s".into(), format!("{train_s:.1}")));
    rows.push((
        "train_peak_mb".into(),
        format!("{:.0}", train_peak as f64 / 1024.0),
    ));

    let t_csv = dir.join(&format!("{name}-targets.csv"));
    ok_in(
        &cache,
        &[
            "babble",
            "--robot",
            robot,
            "--random",
            &targets.to_string(),
            "--seed",
            "1",
            "--targets",
            "--out",
            t_csv.to_str().unwrap(),
        ],
    );
    // `ARMS_WITHOUT="posture,limits;limits;"`: one reach run per `;`-separated list of skills
    // left out (`reach --without`), on the same targets and skill files; rows per run are
    // prefixed with its label. Default: one run with every skill.
    let variants: Vec<Vec<String>> = std::env::var("ARMS_WITHOUT").map_or_else(
        |_| vec![Vec::new()],
        |v| {
            v.split(';')
                .map(|l| {
                    l.split(',')
                        .filter(|s| !s.is_empty())
                        .map(str::to_string)
                        .collect()
                })
                .collect()
        },
    );
    let skills: Vec<String> = sys.skills.iter().map(|s| s.name.clone()).collect();
    let mut results = Vec::new();
    for without in &variants {
        let label = match variant_tag(without) {
            _ if variants.len() == 1 => String::new(),
            t if t.is_empty() => "all:".to_string(),
            t => format!("{t}:"),
        };
        let (run_rows, peaks, out) = reach_run(name, system, &t_csv, &cache, dir, &skills, without);
        for (k, v) in run_rows {
            rows.push((format!("{label}{k}"), v));
        }
        for (k, v) in &peaks {
            if k != "log" && k != "command" {
                rows.push((
                    format!("{label}{k}_mb"),
                    format!("{:.0}", *v as f64 / 1024.0),
                ));
            }
        }
        // Each joint task of a skill (a preferred posture): the final joint's distance from
        // its target, over the rows that converged.
        let converged: Vec<skillfield_client::ReachRow> = skillfield_client::read_csv(&out)
            .unwrap()
            .into_iter()
            .filter(|r| r.status == skillfield_client::ReachStatus::Converged)
            .collect();
        for s in &sys.skills {
            if without.contains(&s.name) {
                continue;
            }
            for t in s.targets() {
                let Some(j) = sys.motor.dims().iter().position(|d| d.name == t.field) else {
                    continue;
                };
                let mut off: Vec<f64> = converged
                    .iter()
                    .filter_map(|r| r.joints.get(j).map(|(_, q)| (q - t.values[0]).abs()))
                    .collect();
                off.sort_by(f64::total_cmp);
                if !off.is_empty() {
                    rows.push((
                        format!("{label}{}_off_p50_p95_rad", t.field),
                        format!("{:.3} / {:.3}", quantile(&off, 0.5), quantile(&off, 0.95)),
                    ));
                }
            }
        }
        results.push(out);
    }
    if variants.len() > 1 {
        // Exp. 2's measure per run: the margins against the best possible (the oracle).
        let mut args = vec!["margins".to_string(), "--robot".into(), robot.into()];
        for r in &results {
            args.push("--results".into());
            args.push(r.to_str().unwrap().into());
        }
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = skillfield_in(&cache, &args).output().unwrap();
        assert!(
            out.status.success(),
            "margins: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        println!(
            "\n{name}: skillfield margins\n{}",
            String::from_utf8_lossy(&out.stdout)
        );
    }
    oracle_side_by_side(robot, &t_csv, &mut rows);
    rows
}

/// The name of the run that leaves out `without`: empty for none, else `without_A_B`.
fn variant_tag(without: &[String]) -> String {
    if without.is_empty() {
        String::new()
    } else {
        format!("without_{}", without.join("_"))
    }
}

/// One `reach` run of `system` on the targets `t_csv` with the skills `without` left out:
/// its rows, the watched processes' peaks and the results file.
fn reach_run(
    name: &str,
    system: &str,
    t_csv: &std::path::Path,
    cache: &std::path::Path,
    dir: &TempDir,
    skills: &[String],
    without: &[String],
) -> (
    Vec<(String, String)>,
    BTreeMap<String, u64>,
    std::path::PathBuf,
) {
    let ns = Namespace::new(name);
    let suffix = match variant_tag(without) {
        t if t.is_empty() => t,
        t => format!("-{t}"),
    };
    let out = dir.join(&format!("{name}-results{suffix}.csv"));
    let mut rows: Vec<(String, String)> = Vec::new();
    let mut watch: Vec<(String, Vec<String>)> = skills
        .iter()
        .filter(|k| !without.contains(k))
        .map(|k| {
            (
                format!("{k}_skill"),
                vec![
                    "service skill".to_string(),
                    ns.name().to_string(),
                    k.clone(),
                ],
            )
        })
        .collect();
    watch.push((
        "arbiter".into(),
        vec!["service arbiter".to_string(), ns.name().to_string()],
    ));
    let timeout = std::env::var("ARMS_TIMEOUT").unwrap_or_else(|_| "10".into());
    let (secs, peaks) = run_watched(
        cache,
        &[
            "reach",
            "--system",
            system,
            "--targets",
            t_csv.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--namespace",
            ns.name(),
            "--timeout",
            &timeout,
        ]
        .into_iter()
        .chain(without.iter().flat_map(|w| ["--without", w.as_str()]))
        .collect::<Vec<&str>>(),
        &watch,
    );
    let text = std::fs::read_to_string(&out).unwrap();
    std::fs::copy(&out, repo(&format!("target/arms-bench-{name}{suffix}.csv"))).unwrap();
    let err_mm: Vec<f64> = numbers(&text, "error_m").iter().map(|e| e * 1e3).collect();
    let n = column(&text, "status").len();
    let statuses = column(&text, "status");
    let count = |s: &str| statuses.iter().filter(|x| *x == s).count();
    let within5 = err_mm.iter().filter(|e| **e <= 5.0).count();
    let first = numbers(&text, "first_command_s");
    rows.push(("targets".into(), n.to_string()));
    for s in ["converged", "missed", "timeout", "no-solution"] {
        rows.push((s.into(), count(s).to_string()));
    }
    rows.push(("median_mm".into(), format!("{:.3}", quantile(&err_mm, 0.5))));
    rows.push(("p95_mm".into(), format!("{:.2}", quantile(&err_mm, 0.95))));
    rows.push(("max_mm".into(), format!("{:.1}", quantile(&err_mm, 1.0))));
    rows.push((
        "within_5mm_pct".into(),
        format!("{:.1}", 100.0 * within5 as f64 / n as f64),
    ));
    rows.push((
        "first_command_p50_ms".into(),
        format!("{:.0}", 1e3 * quantile(&first, 0.5)),
    ));
    rows.push((
        "first_command_p95_ms".into(),
        format!("{:.0}", 1e3 * quantile(&first, 0.95)),
    ));
    let seconds = numbers(&text, "seconds");
    rows.push((
        "seconds_per_target_p50_p95".into(),
        format!(
            "{:.2} / {:.2}",
            quantile(&seconds, 0.5),
            quantile(&seconds, 0.95)
        ),
    ));
    let reselected = numbers(&text, "reselections")
        .iter()
        .filter(|r| **r > 0.0)
        .count();
    rows.push(("targets_reselected".into(), reselected.to_string()));
    // The arbiter's and the simulator's own counts, logged at shutdown.
    let log = std::fs::read_to_string(cache.join("reach.log")).unwrap();
    let field = |line: &str, key: &str| -> Option<f64> {
        line.split_whitespace()
            .find_map(|w| w.strip_prefix(&format!("{key}=")))
            .and_then(|v| v.parse().ok())
    };
    // A logged number, NaN when the line lacks it (the row then says so).
    let num = |line: &str, key: &str| field(line, key).unwrap_or(f64::NAN);
    if let Some(l) = log.lines().find(|l| l.contains("state->command latency")) {
        let (c, s) = (
            field(l, "commands").unwrap_or(0.0),
            field(l, "seconds").unwrap_or(1.0),
        );
        rows.push(("commands_per_s".into(), format!("{:.0}", c / s)));
        rows.push((
            "state_to_command_p50_us".into(),
            format!("{:.0}", num(l, "p50_us")),
        ));
        rows.push((
            "state_to_command_p99_us".into(),
            format!("{:.0}", num(l, "p99_us")),
        ));
    }
    if let Some(l) = log.lines().find(|l| l.contains("arbiter stopped")) {
        rows.push((
            "arbiter_ticks_per_s".into(),
            format!("{:.0}", num(l, "rate_hz")),
        ));
        // Where the ticks went: the simulator's states the arbiter never took (it was busy
        // or not scheduled), ticks longer than a period and the longest.
        let states = log
            .lines()
            .find(|l| l.contains(" stopped ticks=") && !l.contains("arbiter stopped"))
            .and_then(|l| field(l, "ticks"));
        if let (Some(missed), Some(states)) = (field(l, "missed_states"), states) {
            rows.push((
                "arbiter_missed_states".into(),
                format!(
                    "{missed:.0} of {states:.0} ({:.1} %)",
                    100.0 * missed / states
                ),
            ));
        }
        rows.push((
            "arbiter_overruns_longest_ms".into(),
            format!(
                "{:.0} / {:.1}",
                num(l, "overruns"),
                num(l, "longest_tick_ms")
            ),
        ));
        // The ticks a stretch more than 10 periods late gave up, and the long ticks by the
        // part of the tick that took the most of each.
        rows.push((
            "arbiter_ticks_given_up".into(),
            format!("{:.0}", num(l, "ticks_given_up")),
        ));
        if let Some(by) = l.split("overruns_by_part=").nth(1) {
            let by = by.split(" ticks_given_up").next().unwrap_or(by);
            rows.push(("arbiter_overruns_by_part".into(), by.trim().to_string()));
        }
    }
    // From the first command on: the loop with its skills answering, without the start.
    if let Some(l) = log
        .lines()
        .find(|l| l.contains("arbiter since its first command"))
    {
        rows.push((
            "arbiter_ticks_per_s_commanding".into(),
            format!(
                "{:.1} ({:.0} given up)",
                num(l, "rate_hz"),
                num(l, "ticks_given_up")
            ),
        ));
    }
    rows.push(("reach_wall_s".into(), format!("{secs:.0}")));
    (rows, peaks, out)
}

/// The repository's oracle on the same targets: multi-start damped least squares inside the
/// learned ranges ([`reach_from`]) from seeded random starts until one reaches (at most 32),
/// one solution per target: its success and compute time per target, beside the system's.
fn oracle_side_by_side(robot: &str, targets: &std::path::Path, rows: &mut Vec<(String, String)>) {
    use rand::{Rng, SeedableRng};
    let robot = skillfield_kinematics::Robot::load(robot).unwrap();
    let ranges = robot.ranges();
    let opts = skillfield_kinematics::OracleOptions::default();
    let text = std::fs::read_to_string(targets).unwrap();
    let axis = |name: &str| -> Vec<f64> {
        column(&text, name)
            .iter()
            .map(|v| v.parse().unwrap())
            .collect()
    };
    let (xs, ys, zs) = (axis("x"), axis("y"), axis("z"));
    let mut rng = rand::rngs::StdRng::seed_from_u64(2);
    let (mut solved, mut ms, mut starts) = (0usize, Vec::new(), Vec::new());
    let total = xs.len();
    for ((&x, &y), &z) in xs.iter().zip(&ys).zip(&zs) {
        let target = [x, y, z];
        let t = Instant::now();
        for k in 1..=32 {
            let start: Vec<f64> = ranges
                .iter()
                .map(|&(lo, hi)| rng.random_range(lo..=hi))
                .collect();
            if skillfield_kinematics::reach_from(&robot, target, &start, &ranges, &opts)
                .unwrap()
                .is_some()
            {
                solved += 1;
                #[allow(clippy::cast_precision_loss)]
                starts.push(k as f64);
                break;
            }
        }
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    ms.sort_by(f64::total_cmp);
    starts.sort_by(f64::total_cmp);
    rows.push((
        "oracle_solved_pct".into(),
        format!("{:.1}", 100.0 * solved as f64 / total.max(1) as f64),
    ));
    rows.push((
        "oracle_ms_per_target_p50_p95".into(),
        format!("{:.2} / {:.2}", quantile(&ms, 0.5), quantile(&ms, 0.95)),
    ));
    rows.push((
        "oracle_starts_p50_p95".into(),
        format!(
            "{:.0} / {:.0}",
            quantile(&starts, 0.5),
            quantile(&starts, 0.95)
        ),
    ));
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let arms: Vec<&str> = args
        .iter()
        .map(String::as_str)
        .filter(|a| a.parse::<u32>().is_err())
        .collect();
    let arms = if arms.is_empty() {
        vec!["ur5e", "panda"]
    } else {
        arms
    };
    let targets = args
        .iter()
        .find_map(|a| a.parse::<u32>().ok())
        .unwrap_or(200);
    // Built (or found current) before anything is timed: the first arm's babble and training
    // would otherwise count the build.
    skillfield_bin();
    let dir = TempDir::new("arms-bench");
    let mut csv = String::from("arm,key,value\n");
    for a in arms {
        let rows = arm(a, targets, &dir);
        println!("\n{a}:");
        for (k, v) in &rows {
            println!("  {k:<28} {v}");
            csv.push_str(&format!("{a},{k},{v}\n"));
        }
    }
    std::fs::write(repo("target/arms-bench.csv"), csv).unwrap();
}
