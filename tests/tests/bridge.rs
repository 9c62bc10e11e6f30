//! Two "hosts" on one machine, bridged over zenoh on 127.0.0.1: namespace A runs the
//! simulator and the arbiter, namespace B only a bridge and a skill started there. Each
//! namespace has its own iceoryx2 files (its prefix), so nothing but the bridges connects them.
//!
//! Same rules as the runtime tests: a namespace per host and test, hard deadlines, guards
//! that stop every process, one test at a time.
#![allow(clippy::unwrap_used)]
#![allow(clippy::too_many_lines)] // a test or a harness reads as one scenario // test helpers may unwrap: a panic is a test failure

use skillfield_tests::{
    Group, Namespace, TempDir, babble_and_train, free_port, repo, run, set_task_when_known,
    spawn_bridge, start_remote_reach, wait_for,
};
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

mod common;
use common::*;

/// A bridge of this test binary (its skill cache).
fn bridge(ns: &str, domain: &str, flag: &str, port: u16, host: &str, log: &Path) -> Group {
    spawn_bridge(cache(), ns, domain, flag, port, host, log)
}

/// Host A of a test: the system without its skills (simulator and arbiter) launched on `ns`,
/// its arbiter up.
fn host_without_skills(dir: &TempDir, ns: &str) -> Group {
    let sys = system_with(dir, |s| s.skills.clear());
    let host = Group::spawn(
        &mut sf(&["launch", sys.to_str().unwrap(), "--namespace", ns]),
        &dir.join("launch.log"),
    );
    wait_for(DEADLINE, "host A's arbiter", || status(ns).map(|_| ()));
    host
}

/// The skill list of `ns` as JSON.
fn skills(ns: &str) -> serde_json::Value {
    serde_json::from_str(&ok(&["skill", "list", "--json", "--namespace", ns])).unwrap()
}

#[test]
fn a_skill_on_another_host_joins_reaches_and_drops_out_with_its_link() {
    let _serial = serial();
    let dir = TempDir::new("bridge");
    let (a, b) = (Namespace::new("hostA"), Namespace::new("hostB"));
    let domain = format!("test{}", std::process::id());
    // Host A: simulator and arbiter, no skill.
    let mut host_a = host_without_skills(&dir, a.name());
    let port = free_port();
    let mut bridge_a = bridge(
        a.name(),
        &domain,
        "--listen",
        port,
        "hostA",
        &dir.join("bridgeA.log"),
    );
    let mut bridge_b = bridge(
        b.name(),
        &domain,
        "--connect",
        port,
        "hostB",
        &dir.join("bridgeB.log"),
    );
    // Host B sees host A's arbiter through its bridge.
    wait_for(DEADLINE, "host A's status on host B", || {
        status(b.name()).map(|_| ())
    });

    // A skill started on host B joins host A's system.
    let file = babble_and_train(
        &dir,
        &repo("config/skills/icub_kinematics.toml"),
        "reach",
        10,
    );
    let (out, _skill) = start_remote_reach(sf, &file, b.name());
    assert!(out.contains("skill `reach` joined"), "{out}");
    let k = wait_for(DEADLINE, "the remote skill listed on host A", || {
        listed(&skills(a.name()), "reach").cloned()
    });
    // Both hosts' lists say where it runs.
    assert_eq!(k["host"], "hostB", "{k}");
    let text = ok(&["skill", "list", "--namespace", a.name()]);
    assert!(
        text.contains("host")
            && text
                .lines()
                .any(|l| l.starts_with("reach") && l.ends_with("hostB")),
        "{text}"
    );
    // Its description (the task fields `task set` checks values against) follows within the
    // bridges' scan period.
    let t = targets()[0];
    let task = format!("hand={},{},{}", t[0], t[1], t[2]);
    set_task_when_known(sf, a.name(), &task, DEADLINE);
    // The arm on host A reaches with the remote skill alone.
    reach_target(a.name(), t);
    assert!(dist(state(a.name()).1, t) < 1e-3);

    // Garbage sent to the bridge's port changes nothing.
    {
        let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
        let junk: Vec<u8> = (0..4096u32)
            .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
            .collect();
        let _ = s.write_all(&junk);
    }
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        bridge_a.running() && host_a.running(),
        "bridge A and host A still run"
    );
    assert!(listed(&skills(a.name()), "reach").is_some());

    // Host B's bridge dies: the skill drops out of host A within the stale limit (and the
    // bridge's own 500 ms), and comes back when a bridge returns.
    bridge_b.stop(Duration::from_millis(0));
    let cut = Instant::now();
    wait_for(
        Duration::from_secs(5),
        "the skill to drop out on host A",
        || listed(&skills(a.name()), "reach").is_none().then_some(()),
    );
    let dropped = cut.elapsed();
    assert!(
        dropped < Duration::from_secs(3),
        "dropped after {dropped:?}"
    );
    let _bridge_b2 = bridge(
        b.name(),
        &domain,
        "--connect",
        port,
        "hostB",
        &dir.join("bridgeB2.log"),
    );
    wait_for(DEADLINE, "the skill back on host A", || {
        listed(&skills(a.name()), "reach")
            .filter(|k| k["state"] != "stale")
            .map(|_| ())
    });
    reach_target(a.name(), targets()[1]);

    // `skill stop` on host A reaches the skill on host B: it stops there and leaves host A
    // at once (its bridge says so), not after the stale time.
    let read = |p: &Path| std::fs::read_to_string(p).unwrap_or_default();
    let before = read(&dir.join("bridgeA.log")).len();
    let (status, stop, err) = run(
        &mut sf(&["skill", "stop", "reach", "--namespace", a.name()]),
        DEADLINE,
    );
    if !status.success() {
        panic!(
            "skill stop failed: {err}\nbridge A:\n{}\nbridge B (restarted):\n{}\nskill:\n{}",
            &read(&dir.join("bridgeA.log"))[before..],
            read(&dir.join("bridgeB2.log")),
            read(&skill_log(&out))
        );
    }
    assert!(stop.contains("skill `reach` stopped"), "{stop}");
    wait_for(
        Duration::from_secs(2),
        "the skill gone from host A's list",
        || listed(&skills(a.name()), "reach").is_none().then_some(()),
    );
    let log = read(&skill_log(&out));
    assert!(log.contains("asked to stop over the bus"), "{log}");
    // Withdrawn because its host's bridge said it left, not because it went quiet.
    let log_a = read(&dir.join("bridgeA.log"));
    let log_a = &log_a[before..];
    assert!(
        log_a.contains("the skill stopped on its host")
            && !log_a.contains("no response from the network"),
        "{log_a}"
    );
    host_a.stop(Duration::from_secs(10));
}

/// Two network namespaces ("hosts") joined by a veth pair, made for one test and deleted
/// when it ends (with the veth pair: deleting a namespace deletes its end of it).
struct Hosts {
    names: [String; 2],
}

impl Hosts {
    /// Creates them; `Err` says why this machine may not (not root, no `ip`, a first
    /// namespace refused). Any later step that fails is a test failure.
    fn create(a: &str, b: &str, net: &str) -> Result<Self, String> {
        if !nix::unistd::geteuid().is_root() {
            return Err("not root".into());
        }
        ip(&["netns".into(), "add".into(), a.into()])?;
        let hosts = Self {
            names: [a.into(), b.into()],
        };
        let (va, vb) = (format!("v{a}"), format!("v{b}"));
        let steps: Vec<Vec<String>> = [
            vec!["netns", "add", b],
            vec!["link", "add", &va, "type", "veth", "peer", "name", &vb],
            vec!["link", "set", &va, "netns", a],
            vec!["link", "set", &vb, "netns", b],
            vec!["-n", a, "addr", "add", &format!("{net}.1/24"), "dev", &va],
            vec!["-n", b, "addr", "add", &format!("{net}.2/24"), "dev", &vb],
            vec!["-n", a, "link", "set", &va, "up"],
            vec!["-n", b, "link", "set", &vb, "up"],
            vec!["-n", a, "link", "set", "lo", "up"],
            vec!["-n", b, "link", "set", "lo", "up"],
        ]
        .iter()
        .map(|s| s.iter().map(|x| x.to_string()).collect())
        .collect();
        for s in steps {
            ip(&s).unwrap_or_else(|e| panic!("setting up the hosts: {e}"));
        }
        Ok(hosts)
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for n in &self.names {
            let _ = ip(&["netns".into(), "del".into(), n.clone()]);
            // The veth end, if setting up stopped before moving it.
            let _ = ip(&["link".into(), "del".into(), format!("v{n}")]);
        }
    }
}

/// `ip ARGS`, its stderr as the error.
fn ip(args: &[String]) -> Result<(), String> {
    let out = std::process::Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// `skillfield ARGS` as the first process of a host: in network namespace `netns`, with its
/// own /dev/shm and /tmp/iceoryx2 (`ip netns exec` gives each call its own mount namespace;
/// every process the command starts shares them).
fn on_new_host(netns: &str, args: &[&str]) -> std::process::Command {
    let mut c = std::process::Command::new("ip");
    c.args(["netns", "exec", netns, "sh", "-c"])
        .arg(
            "mount -t tmpfs tmpfs /dev/shm && mkdir -p /tmp/iceoryx2 && \
             mount -t tmpfs tmpfs /tmp/iceoryx2 && exec \"$0\" \"$@\"",
        )
        .arg(skillfield_tests::skillfield_bin())
        .args(args)
        .env("SKILLFIELD_CACHE", cache())
        .env("RUST_LOG", "info");
    c
}

/// Waits until the first process of a host ([`on_new_host`]) runs skillfield: from then on
/// its mounts are in place. (A command entering its namespaces earlier, between the two
/// mounts, would leave half a service there: files in one of the machine's folders and
/// shared memory in the host's.)
fn host_ready(pid: u32) -> u32 {
    let bin = std::fs::canonicalize(skillfield_tests::skillfield_bin()).unwrap();
    wait_for(DEADLINE, "the host's first process to start", || {
        (std::fs::read_link(format!("/proc/{pid}/exe")).ok()? == bin).then_some(pid)
    })
}

/// `skillfield ARGS` on the host of process `pid` (its network and mount namespaces).
fn on_host(pid: u32, args: &[&str]) -> std::process::Command {
    let mut c = std::process::Command::new("nsenter");
    c.args(["-t", &pid.to_string(), "-m", "-n", "--"])
        .arg(skillfield_tests::skillfield_bin())
        .args(args)
        .env("SKILLFIELD_CACHE", cache())
        .env("RUST_LOG", "info");
    c
}

/// `skillfield ARGS --json` on host `pid`, parsed; `None` if it fails.
fn json_on(pid: u32, args: &[&str]) -> Option<serde_json::Value> {
    let (s, out, _) = skillfield_tests::run(&mut on_host(pid, args), DEADLINE);
    s.success()
        .then(|| serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}")))
}

#[test]
fn hosts_in_two_network_namespaces_joined_by_veth() {
    veth(false);
}

#[test]
fn hosts_in_two_network_namespaces_joined_by_veth_over_quic() {
    veth(true);
}

/// Host A (system and bridge) and host B (bridge and skill) in two network namespaces joined
/// by a veth pair, over plain TCP or (`tls`) mutual TLS on zenoh's QUIC link.
fn veth(tls: bool) {
    let _serial = serial();
    let pid = std::process::id();
    let net = format!("10.213.{}", 20 + (pid + u32::from(tls)) % 200);
    let ns = Namespace::new("veth"); // the same name on both hosts: they share nothing
    let tag = if tls { "t" } else { "" };
    let hosts = match Hosts::create(&format!("sfA{pid}{tag}"), &format!("sfB{pid}{tag}"), &net) {
        Ok(h) => h,
        Err(why) => {
            skillfield_tests::skip_or_fail(&format!(
                "cannot create network namespaces here ({why})"
            ));
            return;
        }
    };
    let dir = TempDir::new("veth");
    let endpoint = format!("{}/{net}.1:7447", if tls { "quic" } else { "tcp" });
    let ca = tls.then(|| make_certs(&dir, "ca", &["hostA", "hostB"], 30));
    let file = |h: &str, ext: &str| ca.as_ref().map(|c| c.join(format!("{h}.{ext}")));
    // Host A: simulator, arbiter and a bridge listening on its veth address (over TLS: host
    // B may run skills, set tasks and say a skill stopped or should).
    let sys = system_with(&dir, |s| {
        s.skills.clear();
        s.bridge = Some(skillfield_system::BridgeSection {
            domain: Some("veth".into()),
            listen: vec![endpoint.clone()],
            connect: Vec::new(),
            host: Some("hostA".into()),
            tls_ca: file("ca", "pem"),
            tls_cert: file("hostA", "pem"),
            tls_key: file("hostA", "key"),
            // Plain TCP beyond loopback only when asked for.
            insecure: !tls,
            allow: if tls {
                vec![skillfield_system::BridgeAllow {
                    hosts: vec!["hostB".into()],
                    topics: WORKSTATION.split(',').map(String::from).collect(),
                }]
            } else {
                Vec::new()
            },
            ..Default::default()
        });
    });
    let mut host_a = Group::spawn(
        &mut on_new_host(
            &hosts.names[0],
            &["launch", sys.to_str().unwrap(), "--namespace", ns.name()],
        ),
        &dir.join("hostA.log"),
    );
    let a = host_ready(host_a.pid());
    let status_a = || json_on(a, &["status", "--json", "--namespace", ns.name()]);
    let up = Instant::now();
    while status_a().is_none_or(|d| d["simulator"].is_null()) {
        assert!(
            up.elapsed() < DEADLINE,
            "host A's system did not come up; status: {:?}; its log:\n{}",
            skillfield_tests::run(
                &mut on_host(a, &["status", "--namespace", ns.name()]),
                DEADLINE
            ),
            std::fs::read_to_string(dir.join("hostA.log")).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    // `status` warns of a bridge with `insecure` and no TLS, and only of that one.
    let doc = status_a().unwrap();
    let bridge = doc["launcher"]["processes"]
        .as_array()
        .and_then(|v| v.iter().find(|p| p["kind"] == "bridge"))
        .cloned()
        .unwrap_or_else(|| panic!("no bridge in host A's launcher: {doc}"));
    let (_, text, _) = skillfield_tests::run(
        &mut on_host(a, &["status", "--namespace", ns.name()]),
        DEADLINE,
    );
    if tls {
        assert!(bridge.get("warning").is_none(), "{bridge}");
        assert!(!text.contains("insecure"), "{text}");
    } else {
        assert!(
            bridge["warning"]
                .as_str()
                .is_some_and(|w| w.contains("no TLS")),
            "{bridge}"
        );
        assert!(text.contains("warning: bridge: insecure: no TLS"), "{text}");
    }
    // Its shared memory is its own: the machine's /dev/shm has no such system.
    let (s, _, _) = skillfield_tests::run(
        &mut sf(&["status", "--json", "--namespace", ns.name()]),
        DEADLINE,
    );
    assert!(
        !s.success(),
        "host A's bus is visible outside its mount namespace"
    );

    // Host B: a bridge to A's address, then the skill.
    let mut args_b: Vec<String> = [
        "bridge",
        "--namespace",
        ns.name(),
        "--domain",
        "veth",
        "--connect",
        &endpoint,
        "--host",
        "hostB",
    ]
    .map(String::from)
    .to_vec();
    if let Some(ca) = &ca {
        args_b.extend(tls_flags(ca, ca, "hostB"));
        args_b.push("--allow=hostA=**".into());
    }
    let args_b: Vec<&str> = args_b.iter().map(String::as_str).collect();
    let host_b = Group::spawn(
        &mut on_new_host(&hosts.names[1], &args_b),
        &dir.join("hostB.log"),
    );
    let b = host_ready(host_b.pid());
    let file = babble_and_train(
        &dir,
        &repo("config/skills/icub_kinematics.toml"),
        "reach",
        10,
    );
    let (_, _skill) = start_remote_reach(|args| on_host(b, args), &file, ns.name());
    let skills_a = || json_on(a, &["skill", "list", "--json", "--namespace", ns.name()]).unwrap();
    let k = wait_for(DEADLINE, "the skill of host B listed on host A", || {
        listed(&skills_a(), "reach").cloned()
    });
    assert_eq!(k["host"], "hostB", "{k}");
    let reach_on_a = |t: [f64; 3]| {
        let task = format!("hand={},{},{}", t[0], t[1], t[2]);
        set_task_when_known(|args| on_host(a, args), ns.name(), &task, DEADLINE);
        wait_for(DEADLINE, "the arm on host A to reach", || {
            let d = status_a()?;
            let h = floats(&d["simulator"]["hand"]);
            (dist([h[0], h[1], h[2]], t) < 1e-3).then_some(())
        });
    };
    reach_on_a(targets()[0]);

    // The link breaks: the skill drops out within the stale limit; the link returns: it
    // rejoins and the arm reaches again.
    let vb = format!("v{}", hosts.names[1]);
    ip(&["-n", &hosts.names[1], "link", "set", &vb, "down"].map(String::from)).unwrap();
    let cut = Instant::now();
    wait_for(
        Duration::from_secs(5),
        "the skill to drop out on host A",
        || listed(&skills_a(), "reach").is_none().then_some(()),
    );
    let dropped = cut.elapsed();
    ip(&["-n", &hosts.names[1], "link", "set", &vb, "up"].map(String::from)).unwrap();
    assert!(
        dropped < Duration::from_secs(3),
        "dropped after {dropped:?}"
    );
    wait_for(DEADLINE, "the skill back on host A", || {
        listed(&skills_a(), "reach")
            .filter(|k| k["state"] != "stale")
            .map(|_| ())
    });
    reach_on_a(targets()[1]);

    // Stopped on its host, it drops out of host A's system.
    let (s, out, err) = skillfield_tests::run(
        &mut on_host(b, &["skill", "stop", "reach", "--namespace", ns.name()]),
        DEADLINE,
    );
    assert!(s.success(), "skill stop on host B: {out}{err}");
    wait_for(
        Duration::from_secs(5),
        "the stopped skill gone from host A",
        || listed(&skills_a(), "reach").is_none().then_some(()),
    );
    drop(host_b);
    host_a.stop(Duration::from_secs(10));
}

/// `skillfield certs init` into `dir/NAME`, then a certificate per host in `hosts` (valid
/// for `days`); the CA's folder.
fn make_certs(dir: &TempDir, name: &str, hosts: &[&str], days: i64) -> std::path::PathBuf {
    let ca = dir.join(name);
    let ca_s = ca.to_str().unwrap();
    let out = ok(&["certs", "init", "--out", ca_s]);
    assert!(out.contains("ca.pem") && out.contains("ca.key"), "{out}");
    for h in hosts {
        issue(&ca, h, &ca, days);
    }
    ca
}

/// `skillfield certs issue --ca CA --host HOST --out OUT --days DAYS`.
fn issue(ca: &Path, host: &str, out: &Path, days: i64) {
    ok(&[
        "certs",
        "issue",
        "--ca",
        ca.to_str().unwrap(),
        "--host",
        host,
        "--out",
        out.to_str().unwrap(),
        &format!("--days={days}"),
    ]);
}

/// The TLS flags of host `host` whose files are in `certs` (its CA is `ca`'s `ca.pem`).
fn tls_flags(ca: &Path, certs: &Path, host: &str) -> Vec<String> {
    vec![
        format!("--tls-ca={}", ca.join("ca.pem").display()),
        format!("--tls-cert={}", certs.join(format!("{host}.pem")).display()),
        format!("--tls-key={}", certs.join(format!("{host}.key")).display()),
    ]
}

/// A bridge of namespace `ns` in `domain` with extra flags `flags`, its output in `log`.
fn bridge_with(ns: &str, domain: &str, flags: &[String], log: &Path) -> Group {
    let mut args = vec![
        "bridge".to_string(),
        "--namespace".into(),
        ns.into(),
        "--domain".into(),
        domain.into(),
    ];
    args.extend(flags.iter().cloned());
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    Group::spawn(&mut sf(&args), log)
}

/// `log` without its ANSI colour codes (`ESC [ ... m`), so fields read `peer="hostC"`.
fn plain(log: &str) -> String {
    let mut out = String::with_capacity(log.len());
    let mut esc = false;
    for c in log.chars() {
        match (esc, c) {
            (false, '\u{1b}') => esc = true,
            (true, 'm') => esc = false,
            (true, _) => {}
            (false, c) => out.push(c),
        }
    }
    out
}

/// What a workstation may publish: its skills, tasks and the bridge's stop/left messages;
/// not the state, the commands, the selection or the status.
const WORKSTATION: &str = "skills/**,tasks/request,bridge/**";

/// Over `tls/` (with `--unsound-tls`), only who is admitted: zenoh 1.10's TLS link is unsound
/// under traffic both ways (eclipse-zenoh/zenoh#2557): a bridge on it crashed with a memory
/// error in a benchmark run, and again in one of seven runs of this test's closed loop (which
/// CI met). The closed loop and the per-host table run over QUIC below.
#[test]
fn over_tls_only_hosts_with_the_cas_certificates_join() {
    only_hosts_with_the_cas_certificates("tls", false);
}

#[test]
fn over_quic_only_hosts_with_the_cas_certificates_join_and_each_publishes_what_it_may() {
    only_hosts_with_the_cas_certificates("quic", true);
}

/// Two namespaces as hosts over `link` (`tls` or `quic`) on 127.0.0.1: who is refused at
/// connect and that a host with a valid certificate is admitted; with `closed_loop`, its
/// skill listed as the certificate's host and driving the arm, and the per-host table.
fn only_hosts_with_the_cas_certificates(link: &str, closed_loop: bool) {
    let _serial = serial();
    let dir = TempDir::new(link);
    let a = Namespace::new("tlsA");
    let domain = format!("{link}{}", std::process::id());
    let ca = make_certs(&dir, "ca", &["hostA", "hostB", "hostC"], 30);
    // Peers that must be refused: a certificate for hostB from another CA, an expired one
    // from the right CA.
    let other = make_certs(&dir, "other", &["hostB"], 30);
    let expired = dir.join("expired");
    issue(&ca, "hostB", &expired, -2);

    // Host A: simulator and arbiter, a TLS bridge; hostB and hostC are workstations, hostC
    // may run skills only.
    let mut host_a = host_without_skills(&dir, a.name());
    let port = free_port();
    let endpoint = format!("{link}/127.0.0.1:{port}");
    // A tls/ endpoint only with --unsound-tls (the bridge refuses it otherwise, tested below).
    let unsound: &[String] = if link == "tls" {
        &[String::from("--unsound-tls")]
    } else {
        &[]
    };
    let mut flags_a = tls_flags(&ca, &ca, "hostA");
    flags_a.extend_from_slice(unsound);
    flags_a.extend([
        format!("--listen={endpoint}"),
        format!("--allow=hostB={WORKSTATION}"),
        "--allow=hostC=bridge/**".into(),
    ]);
    let log_a = dir.join("bridgeA.log");
    let mut bridge_a = bridge_with(a.name(), &domain, &flags_a, &log_a);
    let read = |p: &Path| std::fs::read_to_string(p).unwrap_or_default();
    wait_for(DEADLINE, "bridge A to listen", || {
        read(&log_a).contains("bridging").then_some(())
    });
    let file = babble_and_train(
        &dir,
        &repo("config/skills/icub_kinematics.toml"),
        "reach",
        10,
    );
    let start_on = |ns: &str, as_host: &str, timeout: &str| {
        let mut c = sf(&[
            "skill",
            "start",
            file.to_str().unwrap(),
            "--name",
            "reach",
            "--namespace",
            ns,
            "--timeout",
            timeout,
        ]);
        c.env("SKILLFIELD_HOST", as_host);
        run(&mut c, Duration::from_secs(120))
    };

    // Refused at connect: a plain TCP peer (no TLS, no certificate), one with another CA's
    // certificate, one with an expired certificate. Each starts a skill on its host: it never
    // joins (it would see host A's arbiter through a working link), host A never lists it,
    // and neither bridge takes in a message.
    let bad: Vec<(&str, Vec<String>)> = vec![
        (
            "plain",
            vec![
                format!("--connect=tcp/127.0.0.1:{port}"),
                "--host=hostB".into(),
            ],
        ),
        ("other-ca", {
            let mut f = tls_flags(&other, &other, "hostB");
            f.extend_from_slice(unsound);
            f.extend([format!("--connect={endpoint}"), "--allow=hostA=**".into()]);
            f
        }),
        ("expired", {
            let mut f = tls_flags(&ca, &expired, "hostB");
            f.extend_from_slice(unsound);
            f.extend([format!("--connect={endpoint}"), "--allow=hostA=**".into()]);
            f
        }),
    ];
    for (what, flags) in &bad {
        let ns = Namespace::new("tlsBad");
        let log = dir.join(&format!("bridge-{what}.log"));
        let mut b = bridge_with(ns.name(), &domain, flags, &log);
        let (s, out, err) = start_on(ns.name(), "hostB", "4");
        assert!(!s.success(), "{what}: the skill joined: {out}");
        assert!(err.contains("did not join"), "{what}: {err}");
        assert!(
            listed(&skills(a.name()), "reach").is_none(),
            "{what}: host A lists the skill"
        );
        assert!(
            b.running(),
            "{what}: its bridge ended early:\n{}",
            read(&log)
        );
        b.stop(Duration::from_secs(5));
        let log_b = read(&log);
        assert!(log_b.contains(" 0 received"), "{what}: {log_b}");
        let log_a_now = read(&log_a);
        assert!(
            !log_a_now.contains("importing") && !log_a_now.contains("dropped a message"),
            "{what}: host A's bridge took something in:\n{log_a_now}"
        );
    }

    // With valid certificates host B is admitted: host A's status reaches it.
    let b = Namespace::new("tlsB");
    let mut flags_b = tls_flags(&ca, &ca, "hostB");
    flags_b.extend_from_slice(unsound);
    flags_b.extend([format!("--connect={endpoint}"), "--allow=hostA=**".into()]);
    let log_b = dir.join("bridgeB.log");
    let mut bridge_b = bridge_with(b.name(), &domain, &flags_b, &log_b);
    wait_for(DEADLINE, "host A's status on host B", || {
        status(b.name()).map(|_| ())
    });
    if !closed_loop {
        assert!(bridge_b.running(), "bridge B ended:\n{}", read(&log_b));
        assert!(bridge_a.running(), "bridge A ended:\n{}", read(&log_a));
        host_a.stop(Duration::from_secs(10));
        return;
    }
    // Its skill joins, listed as the certificate's host (the skill says it runs on `liar`),
    // and the arm reaches with it alone.
    let (s, out, err) = start_on(b.name(), "liar", "60");
    assert!(s.success(), "{out}{err}\nbridge A:\n{}", read(&log_a));
    let _skill = skillfield_tests::KillOnDrop(skillfield_tests::skill_pid(&out));
    let k = wait_for(DEADLINE, "the remote skill listed on host A", || {
        listed(&skills(a.name()), "reach").cloned()
    });
    assert_eq!(k["host"], "hostB", "{k}");
    let t = targets()[0];
    set_task_when_known(
        sf,
        a.name(),
        &format!("hand={},{},{}", t[0], t[1], t[2]),
        DEADLINE,
    );
    reach_target(a.name(), t);
    assert!(dist(state(a.name()).1, t) < 1e-3);
    // Host C has a valid certificate but may publish only the bridge's own messages:
    // its own system moves its arm to another target (its arbiter commands, its
    // simulator publishes the state), host A's bridge drops those messages with a line
    // naming host and topic, and host A's arm stays where host B's skill put it.
    let c = Namespace::new("tlsC");
    let mut sys_c =
        skillfield_system::System::load(&repo("config/systems/icub_reach.toml")).unwrap();
    sys_c.skills[0].file = Some(file.clone());
    sys_c.skills[0].name = "reachC".into();
    let sys_c_path = dir.join("systemC.toml");
    sys_c.save(&sys_c_path).unwrap();
    let _host_c = Group::spawn(
        &mut sf(&[
            "launch",
            sys_c_path.to_str().unwrap(),
            "--namespace",
            c.name(),
        ]),
        &dir.join("launchC.log"),
    );
    wait_for(DEADLINE, "host C's skill", || {
        listed(&status(c.name())?, "reachC").map(|_| ())
    });
    let t2 = targets()[1];
    reach_target(c.name(), t2);
    let mut flags_c = tls_flags(&ca, &ca, "hostC");
    flags_c.extend([format!("--connect={endpoint}"), "--allow=hostA=**".into()]);
    let log_c = dir.join("bridgeC.log");
    let mut bridge_c = bridge_with(c.name(), &domain, &flags_c, &log_c);
    let dropped_line = |topic: &str| {
        plain(&read(&log_a)).lines().any(|l| {
            l.contains("dropped a message")
                && l.contains("peer=\"hostC\"")
                && l.contains(&format!("topic=\"{topic}\""))
                && l.contains("may not publish")
        })
    };
    let up = Instant::now();
    while !(dropped_line("command") && dropped_line("state")) {
        assert!(
            up.elapsed() < DEADLINE,
            "host A's bridge did not drop host C's commands and states (bridge A running: {}, \
             bridge C running: {});\nbridge A:\n{}\nbridge C:\n{}",
            bridge_a.running(),
            bridge_c.running(),
            read(&log_a),
            read(&log_c)
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(500));
    let log = plain(&read(&log_a));
    assert!(
        !log.lines()
            .any(|l| l.contains("importing") && l.contains("hostC")),
        "host A imported from host C:\n{log}"
    );
    assert!(dist(state(a.name()).1, t) < 1e-3);
    assert!(bridge_a.running(), "bridge A ended:\n{}", read(&log_a));
    host_a.stop(Duration::from_secs(10));
}

#[test]
fn listening_beyond_loopback_without_tls_is_refused_before_anything_binds() {
    let _serial = serial();
    let ns = Namespace::new("insecure");
    let port = free_port();
    let err = fails(&[
        "bridge",
        "--namespace",
        ns.name(),
        "--listen",
        &format!("tcp/0.0.0.0:{port}"),
        "--duration",
        "5",
    ]);
    assert!(
        err.contains(&format!("tcp/0.0.0.0:{port}")) && err.contains("--insecure"),
        "{err}"
    );
    // Nothing bound it, and the namespace was not opened.
    std::net::TcpListener::bind(("0.0.0.0", port)).unwrap();
    let opened = || {
        std::fs::read_dir("/dev/shm").unwrap().flatten().any(|e| {
            e.file_name()
                .to_string_lossy()
                .starts_with(&format!("sf_{}_", ns.name()))
        })
    };
    assert!(!opened(), "the bridge opened its namespace");
    // A tls/ endpoint, with certificates, is refused without --unsound-tls (zenoh's TLS link
    // is unsound), naming the quic/ endpoint to use; nothing binds.
    let dir = TempDir::new("badkey");
    let ca = make_certs(&dir, "ca", &["hostA", "hostB"], 30);
    let mut tls_line = vec![
        "bridge".to_string(),
        "--namespace".into(),
        ns.name().into(),
        "--listen".into(),
        format!("tls/127.0.0.1:{port}"),
        "--allow=hostB=**".into(),
        "--duration=5".into(),
    ];
    tls_line.extend(tls_flags(&ca, &ca, "hostA"));
    let err = fails(&tls_line.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(
        err.contains("zenoh#2557")
            && err.contains(&format!("`quic/127.0.0.1:{port}`"))
            && err.contains("--unsound-tls"),
        "{err}"
    );
    std::net::TcpListener::bind(("127.0.0.1", port)).unwrap();
    assert!(!opened(), "the bridge opened its namespace");
    // A TLS bridge refuses a key that is not its certificate's, naming the file.
    let err = fails(&[
        "bridge",
        "--namespace",
        ns.name(),
        "--listen",
        &format!("quic/127.0.0.1:{port}"),
        &format!("--tls-ca={}", ca.join("ca.pem").display()),
        &format!("--tls-cert={}", ca.join("hostA.pem").display()),
        &format!("--tls-key={}", ca.join("hostB.key").display()),
        "--allow=hostB=**",
    ]);
    assert!(
        err.contains("hostB.key") && err.contains("does not belong"),
        "{err}"
    );
    // `certs init` does not overwrite a CA.
    let err = fails(&["certs", "init", "--out", ca.to_str().unwrap()]);
    assert!(err.contains("already exists"), "{err}");
}
