//! Bridge benchmark harness: what a skill on another host costs, through the real
//! `skillfield bridge` binaries and two namespaces bridged over zenoh on 127.0.0.1.
//!
//! `cargo bench -p skillfield-tests --bench bridge` measures, in one session:
//! 1. **Response latency.** Fake skills in namespace A publish a 248 KB response (61 992 `f32`,
//!    the iCub field of the transport bench) at 100 Hz; a reader in A (local iceoryx2) and one
//!    in B (through bridge A -> zenoh -> bridge B) wait on the arbiter's wake-up event, as the
//!    arbiter does, and copy each response out. Latency = the reader's wall clock after the
//!    copy minus the `sent_ns` the publisher stamped just before sending: p50 / p99 / max
//!    side by side, and messages lost.
//! 2. **Bridge CPU per forwarded skill.** Both bridges' CPU (% of one core, from
//!    `/proc/<pid>/stat`) with nothing to forward, with 1 and with 3 such skills at 100 Hz;
//!    per skill = (CPU with N - idle) / N.
//! 3. **The closed loop, remote against local.** The same trained reach skill and the same
//!    random reachable targets (`babble --random`), first in one namespace with the skill
//!    local (`launch`), then with the skill on "host B" (namespace B: a bridge and
//!    `skill start`), the simulator and the arbiter on "host A" (`launch` with a `[bridge]`
//!    section); `reach --attach` on A in both runs: errors, converged, reach time per target
//!    (`arrived_s`, and `seconds` with the settle window) and the ratio remote / local.
//!
//! 4. **Connect time.** Bridge B started while a fake skill publishes in A: the time from
//!    spawning it to the first response read in B (process start, zenoh session, the
//!    handshake, the first scan of topics), the median of 5 starts.
//!
//! Parts 1, 3 and 4 run three times in the same session, over plain TCP, over mutual TLS
//! (`tls/`) and over QUIC (`quic/`, the same certificates, made with `skillfield certs`), and
//! print every row.
//!
//! `SKILLFIELD_BENCH_WINDOW` (s, default 20) is each latency/CPU window; `SKILLFIELD_BENCH_TARGETS`
//! (default 30) the closed loop's target count. Prints a table and writes
//! `target/bridge-bench.csv`.
#![allow(clippy::unwrap_used)]
#![allow(clippy::too_many_lines)] // a test or a harness reads as one scenario // a harness: a panic is a failed run

use skillfield_bus::{Bus, ResponseHeader, Wake, drain, now_ns, topics, wait_once};
use skillfield_client::quantile;
use skillfield_skill::dataset::Dataset;
use skillfield_tests::{
    Group, Namespace, TempDir, babble_and_train, free_port, ok_in, proc_usage, repo,
    set_task_when_known, skillfield_in, spawn_bridge, start_remote_reach, wait_for, wait_listed,
};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Units of the response (248 KB of values).
const UNITS: usize = 61_992;
/// Each fake skill's response rate.
const RATE_HZ: f64 = 100.0;

/// CPU ticks of a process so far.
fn ticks(pid: u32) -> u64 {
    proc_usage(pid).map_or(0, |u| u.0)
}

/// % of one core used by each of `pids` while `f` runs (`/proc` counts in USER_HZ, 100 per
/// second on Linux).
fn cpu_during(pids: &[u32], f: impl FnOnce()) -> Vec<f64> {
    const USER_HZ: f64 = 100.0;
    let before: Vec<u64> = pids.iter().map(|&p| ticks(p)).collect();
    let t0 = Instant::now();
    f();
    let dt = t0.elapsed().as_secs_f64();
    pids.iter()
        .zip(before)
        .map(|(&p, b)| {
            let t = ticks(p);
            assert!(t >= b, "process {p} ended during the measurement");
            100.0 * (t - b) as f64 / USER_HZ / dt
        })
        .collect()
}

/// Publishes `skills` fake responses at [`RATE_HZ`] into `ns` until `stop`; returns how many
/// it sent stamped at or after `from_ns`, over all skills.
fn publish(ns: String, skills: Vec<String>, from_ns: u64, stop: Arc<AtomicBool>) -> usize {
    let bus = Bus::open(&ns, "benchpub").unwrap();
    let outs: Vec<_> = skills
        .iter()
        .map(|s| bus.slice_publisher_of::<ResponseHeader>(s, UNITS).unwrap())
        .collect();
    // The worst case of a field on the wire: nearly every unit non-zero, and a new content in
    // every message (a real skill sends its header alone while its response is unchanged).
    let values: Vec<skillfield_bus::Unit> = (0..UNITS)
        .map(|i| skillfield_bus::Unit {
            index: i as u32,
            value: (1 + i % 97) as f32 / 97.0,
        })
        .collect();
    let period = Duration::from_secs_f64(1.0 / RATE_HZ);
    let mut next = Instant::now();
    let (mut seq, mut counted) = (0, 0);
    while !stop.load(Ordering::Relaxed) {
        seq += 1;
        for (s, out) in skills.iter().zip(&outs) {
            let sent_ns = now_ns();
            counted += usize::from(sent_ns >= from_ns);
            let h = ResponseHeader {
                name: skillfield_bus::name(s).unwrap(),
                host: skillfield_bus::name("benchA").unwrap(),
                seq,
                content: skillfield_bus::Content {
                    seq,
                    origin: 1,
                    units: UNITS as u32,
                    carried: true.into(),
                },
                priority: 1.0,
                sent_ns,
                ..Default::default()
            };
            out.send_raw(&h, &values).unwrap();
        }
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            next = now;
        }
    }
    counted
}

/// Reads every response of `skills` in `ns` on the arbiter's wake-up event (as the arbiter
/// does) until `stop`; returns the latencies (us) of those sent after `from_ns`.
fn read(ns: String, skills: Vec<String>, from_ns: u64, stop: Arc<AtomicBool>) -> Vec<f64> {
    let bus = Bus::open(&ns, "benchrx").unwrap();
    let wake = bus.listener(&topics::ARBITER_WAKE).unwrap();
    let ws = bus.wait_set().unwrap();
    let _g = ws.attach_notification(&wake).unwrap();
    let inboxes: Vec<_> = skills
        .iter()
        .map(|s| {
            wait_for(Duration::from_secs(30), "the response topic", || {
                bus.slice_subscriber_of::<ResponseHeader>(s).ok()
            })
        })
        .collect();
    let mut copy = vec![0f32; UNITS];
    let mut held = skillfield_bus::field::FieldCopy::new();
    let mut lat = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        if wait_once(&ws, Duration::from_millis(50), |_| {}).unwrap() == Wake::Stop {
            break;
        }
        drain(&wake);
        for i in &inboxes {
            while let Some(sent) = i
                .next_with(|h, v, _| {
                    held.apply(&h.content, v).unwrap();
                    skillfield_bus::field::dense_into(v, &mut copy);
                    h.sent_ns
                })
                .unwrap()
            {
                if sent >= from_ns {
                    lat.push(now_ns().saturating_sub(sent) as f64 / 1e3);
                }
            }
        }
    }
    lat
}

/// p50 / p99 / max of `v` (sorted in place).
fn quantiles(v: &mut [f64]) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    (quantile(v, 0.5), quantile(v, 0.99), quantile(v, 1.0))
}

type Rows = Vec<(String, String)>;

/// A run with certificates: the link (`tls` or `quic`) and the CA folder (`ca.pem` and a
/// certificate per host); none for plain TCP.
type Tls<'a> = Option<(&'static str, &'a Path)>;

/// "tcp", "tls" or "quic".
fn mode(tls: Tls<'_>) -> &'static str {
    tls.map_or("tcp", |(m, _)| m)
}

/// `skillfield certs` for hosts A and B into `dir/ca`.
fn make_certs(dir: &TempDir) -> PathBuf {
    let cache = dir.join("cache");
    let ca = dir.join("ca");
    let ca_s = ca.to_str().unwrap();
    ok_in(&cache, &["certs", "init", "--out", ca_s]);
    for h in ["hostA", "hostB"] {
        ok_in(
            &cache,
            &["certs", "issue", "--ca", ca_s, "--host", h, "--out", ca_s],
        );
    }
    ca
}

/// The flags of a TLS bridge of `host` (which lets the other host publish everything).
fn tls_flags(ca: &Path, host: &str) -> Vec<String> {
    let other = if host == "hostA" { "hostB" } else { "hostA" };
    vec![
        format!("--tls-ca={}", ca.join("ca.pem").display()),
        format!("--tls-cert={}", ca.join(format!("{host}.pem")).display()),
        format!("--tls-key={}", ca.join(format!("{host}.key")).display()),
        format!("--allow={other}=**"),
    ]
}

/// A bridge over plain TCP ([`spawn_bridge`]) or over TLS.
#[allow(clippy::too_many_arguments)] // spawn_bridge's arguments and the TLS folder
fn bridge(
    cache: &Path,
    ns: &str,
    domain: &str,
    flag: &str,
    port: u16,
    host: &str,
    log: &Path,
    tls: Tls<'_>,
) -> Group {
    let Some((m, ca)) = tls else {
        return spawn_bridge(cache, ns, domain, flag, port, host, log);
    };
    let mut args: Vec<String> = ["bridge", "--namespace", ns, "--domain", domain]
        .map(String::from)
        .to_vec();
    args.push(format!("{flag}={m}/127.0.0.1:{port}"));
    args.extend(tls_flags(ca, host));
    if m == "tls" {
        // The bench measures the unsound link too (eclipse-zenoh/zenoh#2557; docs/tls.md).
        args.push("--unsound-tls".into());
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    Group::spawn(&mut skillfield_in(cache, &args), log)
}

/// Parts 1 and 2.
fn transport(dir: &TempDir, window: Duration, rows: &mut Rows, tls: Tls<'_>) {
    let m = mode(tls);
    let cache = dir.join("cache");
    let (a, b) = (Namespace::new("brA"), Namespace::new("brB"));
    let domain = format!("bench{}", std::process::id());
    let port = free_port();
    let mut ba = bridge(
        &cache,
        a.name(),
        &domain,
        "--listen",
        port,
        "hostA",
        &dir.join(&format!("bridgeA-{m}.log")),
        tls,
    );
    let mut bb = bridge(
        &cache,
        b.name(),
        &domain,
        "--connect",
        port,
        "hostB",
        &dir.join(&format!("bridgeB-{m}.log")),
        tls,
    );
    let pids = [ba.pid(), bb.pid()];
    std::thread::sleep(Duration::from_secs(2));
    let idle = cpu_during(&pids, || std::thread::sleep(window / 2));
    rows.push((
        format!("{m}: bridge CPU idle, A / B (% of a core)"),
        format!("{:.1} / {:.1}", idle[0], idle[1]),
    ));
    for n in [1usize, 3] {
        let skills: Vec<String> = (0..n).map(|k| format!("fake{n}x{k}")).collect();
        let (stop_pub, stop) = (
            Arc::new(AtomicBool::new(false)),
            Arc::new(AtomicBool::new(false)),
        );
        // Measure from 2 s after the start: the far side's topics exist, connections are made.
        let from = now_ns() + 2_000_000_000;
        let publisher = {
            let (ns, s, stop) = (a.name().to_string(), skills.clone(), stop_pub.clone());
            std::thread::spawn(move || publish(ns, s, from, stop))
        };
        let readers: Vec<_> = [a.name(), b.name()]
            .into_iter()
            .map(|ns| {
                let (ns, s, stop) = (ns.to_string(), skills.clone(), stop.clone());
                std::thread::spawn(move || read(ns, s, from, stop))
            })
            .collect();
        std::thread::sleep(Duration::from_secs(2));
        let cpu = cpu_during(&pids, || std::thread::sleep(window));
        stop_pub.store(true, Ordering::Relaxed);
        let sent = publisher.join().unwrap();
        // What is on its way arrives before the readers stop.
        std::thread::sleep(Duration::from_millis(500));
        stop.store(true, Ordering::Relaxed);
        let mut lat: Vec<Vec<f64>> = readers.into_iter().map(|r| r.join().unwrap()).collect();
        for (where_, l) in ["local iceoryx2 (A)", "over the bridge (B)"]
            .iter()
            .zip(&mut lat)
        {
            let count = l.len();
            let (p50, p99, max) = quantiles(l);
            rows.push((
                format!("{m}: {n} skill(s) x 248 KB at 100 Hz, {where_}: latency p50 / p99 / max (us), received of sent"),
                format!("{p50:.0} / {p99:.0} / {max:.0}, {count} of {sent}"),
            ));
        }
        rows.push((
            format!(
                "{m}: {n} skill(s): bridge CPU A / B (% of a core), per skill (A+B - idle) / {n}"
            ),
            format!(
                "{:.1} / {:.1}, {:.1}",
                cpu[0],
                cpu[1],
                (cpu[0] + cpu[1] - idle[0] - idle[1]) / n as f64
            ),
        ));
        // Let the far side withdraw these skills before the next round.
        std::thread::sleep(Duration::from_secs(1));
    }
    ba.stop(Duration::from_secs(5));
    bb.stop(Duration::from_secs(5));
}

/// Part 4: bridge B's start to the first response read through it, median of 5 starts.
fn connect_time(dir: &TempDir, rows: &mut Rows, tls: Tls<'_>) {
    let m = mode(tls);
    let cache = dir.join("cache");
    let a = Namespace::new("ctA");
    let domain = format!("ct{}{m}", std::process::id());
    let port = free_port();
    let mut ba = bridge(
        &cache,
        a.name(),
        &domain,
        "--listen",
        port,
        "hostA",
        &dir.join(&format!("ct-bridgeA-{m}.log")),
        tls,
    );
    let stop = Arc::new(AtomicBool::new(false));
    let publisher = {
        let (ns, stop) = (a.name().to_string(), stop.clone());
        std::thread::spawn(move || publish(ns, vec!["ct".into()], 0, stop))
    };
    std::thread::sleep(Duration::from_secs(2));
    let mut times = Vec::new();
    for k in 0..5 {
        let b = Namespace::new("ctB");
        let t0 = Instant::now();
        let mut bb = bridge(
            &cache,
            b.name(),
            &domain,
            "--connect",
            port,
            "hostB",
            &dir.join(&format!("ct-bridgeB-{m}-{k}.log")),
            tls,
        );
        let bus = Bus::open(b.name(), "benchct").unwrap();
        let inbox = wait_for(Duration::from_secs(30), "the response topic in B", || {
            bus.slice_subscriber_of::<ResponseHeader>("ct").ok()
        });
        wait_for(Duration::from_secs(30), "a response in B", || {
            inbox.next_with(|h, _, _| h.seq).unwrap()
        });
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        drop(inbox);
        drop(bus);
        bb.stop(Duration::from_secs(5));
        std::thread::sleep(Duration::from_secs(1));
    }
    stop.store(true, Ordering::Relaxed);
    publisher.join().unwrap();
    ba.stop(Duration::from_secs(5));
    let (p50, _, max) = quantiles(&mut times);
    rows.push((
        format!("{m}: bridge B spawned to the first response read in B (ms), median / max of 5"),
        format!("{p50:.0} / {max:.0}"),
    ));
}

/// The targets CSV (x,y,z) of `n` random reachable postures.
fn random_targets(dir: &TempDir, n: usize) -> PathBuf {
    let data = dir.join("random.csv");
    ok_in(
        &dir.join("cache"),
        &[
            "babble",
            "--robot",
            repo("config/robots/icub_right_arm.toml").to_str().unwrap(),
            "--random",
            &n.to_string(),
            "--seed",
            "41",
            "--out",
            data.to_str().unwrap(),
        ],
    );
    let babbled = Dataset::read_csv(&data).unwrap();
    let cols = ["x", "y", "z"].map(|c| babbled.require_column(c).unwrap());
    let mut targets = Dataset::new(vec!["x".into(), "y".into(), "z".into()], "targets");
    for r in 0..babbled.rows() {
        targets.push_row(&cols.map(|c| babbled.row(r)[c]));
    }
    let p = dir.join("targets.csv");
    targets.write_csv_atomic(&p).unwrap();
    p
}

/// Per-target results of `reach --out`: (error m, arrived s, seconds, converged).
fn results(path: &Path) -> Vec<(f64, f64, f64, bool)> {
    skillfield_client::read_csv(path)
        .unwrap()
        .iter()
        .map(|r| {
            (
                r.error_m,
                r.arrived_s,
                r.seconds,
                r.status == skillfield_client::ReachStatus::Converged,
            )
        })
        .collect()
}

/// Part 3: `reach --attach` over the same targets with the skill local, then remote over
/// plain TCP and over TLS (`ca`).
fn closed_loop(dir: &TempDir, n: usize, rows: &mut Rows, ca: &Path) {
    let cache = dir.join("cache");
    let targets = random_targets(dir, n);
    let file = babble_and_train(
        dir,
        &repo("config/skills/icub_kinematics.toml"),
        "reach",
        10,
    );
    let mut sys = skillfield_system::System::load(&repo("config/systems/icub_reach.toml")).unwrap();
    sys.skills[0].file = Some(file.clone());
    let local_sys = dir.join("local.toml");
    sys.save(&local_sys).unwrap();
    let launch = |sys: &Path, ns: &str, log: &Path| {
        Group::spawn(
            &mut skillfield_in(
                &cache,
                &["launch", sys.to_str().unwrap(), "--namespace", ns],
            ),
            log,
        )
    };
    let reach = |sys: &Path, ns: &str, out: &Path| {
        ok_in(
            &cache,
            &[
                "reach",
                "--system",
                sys.to_str().unwrap(),
                "--attach",
                "--namespace",
                ns,
                "--targets",
                targets.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
        );
        results(out)
    };
    // Local.
    let local = {
        let ns = Namespace::new("loopL");
        let mut g = launch(&local_sys, ns.name(), &dir.join("local-launch.log"));
        wait_listed(&cache, ns.name(), &["reach"]);
        let r = reach(&local_sys, ns.name(), &dir.join("local.csv"));
        g.stop(Duration::from_secs(10));
        r
    };
    // Remote: the skill on host B.
    let remote = |tls: Tls<'_>, rows: &mut Rows| {
        let m = mode(tls);
        let (a, b) = (Namespace::new("loopA"), Namespace::new("loopB"));
        let port = free_port();
        let domain = format!("loop{}{m}", std::process::id());
        let mut sys_a = sys.clone();
        sys_a.skills.clear();
        let cert = |h: &str, ext: &str| tls.map(|(_, c)| c.join(format!("{h}.{ext}")));
        sys_a.bridge = Some(skillfield_system::BridgeSection {
            domain: Some(domain.clone()),
            listen: vec![format!("{m}/127.0.0.1:{port}")],
            connect: Vec::new(),
            host: Some("hostA".into()),
            tls_ca: cert("ca", "pem"),
            tls_cert: cert("hostA", "pem"),
            tls_key: cert("hostA", "key"),
            allow: if tls.is_some() {
                vec![skillfield_system::BridgeAllow {
                    hosts: vec!["hostB".into()],
                    topics: vec!["**".into()],
                }]
            } else {
                Vec::new()
            },
            unsound_tls: m == "tls",
            ..Default::default()
        });
        let sys_a_path = dir.join(&format!("hostA-{m}.toml"));
        sys_a.save(&sys_a_path).unwrap();
        let mut ga = launch(
            &sys_a_path,
            a.name(),
            &dir.join(&format!("remote-launch-{m}.log")),
        );
        let mut gb = bridge(
            &cache,
            b.name(),
            &domain,
            "--connect",
            port,
            "hostB",
            &dir.join(&format!("loop-bridgeB-{m}.log")),
            tls,
        );
        let (_, _skill) = start_remote_reach(|args| skillfield_in(&cache, args), &file, b.name());
        wait_listed(&cache, a.name(), &["reach"]);
        set_task_when_known(
            |args| skillfield_in(&cache, args),
            a.name(),
            "hand=-0.2884,0.2777,0.1888",
            Duration::from_secs(30),
        );
        let bridge_a =
            *skillfield_tests::find_processes(&["skillfield bridge --namespace", a.name()])
                .first()
                .unwrap();
        let mut r = Vec::new();
        let cpu = cpu_during(&[bridge_a, gb.pid()], || {
            r = reach(&sys_a_path, a.name(), &dir.join(&format!("remote-{m}.csv")));
        });
        rows.push((
            format!("{m}: closed loop, reach skill remote (10^4-unit responses at 100 Hz, state and command at 1 kHz): bridge CPU A / B (% of a core)"),
            format!("{:.1} / {:.1}", cpu[0], cpu[1]),
        ));
        gb.stop(Duration::from_secs(5));
        ga.stop(Duration::from_secs(10));
        r
    };
    let summary = |r: &[(f64, f64, f64, bool)]| {
        let mut err: Vec<f64> = r.iter().map(|x| x.0 * 1e3).collect();
        let mut arr: Vec<f64> = r.iter().map(|x| x.1).collect();
        let mut sec: Vec<f64> = r.iter().map(|x| x.2).collect();
        let conv = r.iter().filter(|x| x.3).count();
        let e = quantiles(&mut err);
        let p95 = quantile(&err, 0.95);
        let a = quantiles(&mut arr);
        let s = quantiles(&mut sec);
        (
            conv,
            e.0,
            p95,
            e.2,
            a.0,
            s.0,
            arr.iter().sum::<f64>() / arr.len() as f64,
        )
    };
    let remotes: Vec<(&str, _)> = [None, Some(("tls", ca)), Some(("quic", ca))]
        .into_iter()
        .map(|t| (mode(t), remote(t, rows)))
        .collect();
    let mut summaries = vec![("local".to_string(), summary(&local))];
    for (m, r) in &remotes {
        summaries.push((format!("remote ({m})"), summary(r)));
    }
    for (name, s) in summaries {
        rows.push((
            format!("closed loop, reach skill {name}: converged / error median, p95, max (mm) / arrived_s median, mean / seconds median"),
            format!(
                "{}/{n} / {:.3}, {:.3}, {:.3} / {:.3}, {:.3} / {:.3}",
                s.0, s.1, s.2, s.3, s.4, s.6, s.5
            ),
        ));
    }
    // Per target, same target, both converged: remote time over local time.
    for (m, remote) in &remotes {
        let both: Vec<(f64, f64)> = local
            .iter()
            .zip(remote)
            .filter(|(a, b)| a.3 && b.3 && a.1 > 0.0)
            .map(|(a, b)| (a.1, b.1))
            .collect();
        let mut ratio: Vec<f64> = both.iter().map(|(a, b)| b / a).collect();
        let q = quantiles(&mut ratio);
        let sum = |f: fn(&(f64, f64)) -> f64| both.iter().map(f).sum::<f64>();
        rows.push((
            format!(
                "{m}: closed loop, the {} targets both reached: remote / local arrived_s per target (median, max); sum over sum",
                both.len()
            ),
            format!("{:.2}, {:.2}; {:.2}", q.0, q.2, sum(|x| x.1) / sum(|x| x.0)),
        ));
    }
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return; // `cargo bench -- --list` and test discovery
    }
    let env = |k: &str, d: u64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let window = Duration::from_secs(env("SKILLFIELD_BENCH_WINDOW", 20));
    let n = env("SKILLFIELD_BENCH_TARGETS", 30) as usize;
    let dir = TempDir::new("bridge-bench");
    let mut rows = Rows::new();
    let ca = make_certs(&dir);
    for tls in [
        None,
        Some(("tls", ca.as_path())),
        Some(("quic", ca.as_path())),
    ] {
        transport(&dir, window, &mut rows, tls);
        connect_time(&dir, &mut rows, tls);
    }
    closed_loop(&dir, n, &mut rows, &ca);
    println!(
        "bridge benchmark: two namespaces bridged over zenoh on 127.0.0.1, {window:?} windows, {n} targets"
    );
    let mut csv = String::from("metric,value\n");
    for (metric, v) in &rows {
        println!("  {metric:<100} {v}");
        csv.push_str(&format!("\"{metric}\",\"{v}\"\n"));
    }
    let out = repo("target/bridge-bench.csv");
    let _ = std::fs::create_dir_all(out.parent().unwrap());
    let _ = std::fs::write(&out, csv);
    println!("wrote {}", out.display());
}
