//! Two "hosts" on one machine, bridged over zenoh on 127.0.0.1: namespace A runs the
//! simulator and the arbiter, namespace B only a bridge and a skill started there. Each
//! namespace has its own iceoryx2 files (its prefix), so nothing but the bridges connects them.
//!
//! Same rules as the runtime tests: a namespace per host and test, hard deadlines, guards
//! that stop every process, one test at a time.
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

use skillfield_tests::{Group, Namespace, TempDir, babble_and_train, repo, wait_for};
use std::io::Write;
use std::time::{Duration, Instant};

mod common;
use common::*;

/// A free TCP port on 127.0.0.1 (bound and released; zenoh binds it right after).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn bridge(
    ns: &str,
    domain: &str,
    flag: &str,
    port: u16,
    host: &str,
    log: &std::path::Path,
) -> Group {
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut c = sf(&[
        "bridge",
        "--namespace",
        ns,
        "--domain",
        domain,
        flag,
        &endpoint,
        "--host",
        host,
    ]);
    c.env("RUST_LOG", "info");
    Group::spawn(&mut c, log)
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
    let sys = system_with(&dir, |s| s.skills.clear());
    let mut host_a = Group::spawn(
        &mut sf(&["launch", sys.to_str().unwrap(), "--namespace", a.name()]),
        &dir.join("launch.log"),
    );
    wait_for(DEADLINE, "host A's arbiter", || {
        status(a.name()).map(|_| ())
    });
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
    let mut start = sf(&[
        "skill",
        "start",
        file.to_str().unwrap(),
        "--name",
        "reach",
        "--namespace",
        b.name(),
    ]);
    start.env("SKILLFIELD_HOST", "hostB");
    let out = skillfield_tests::expect_success(&mut start, DEADLINE);
    assert!(out.contains("skill `reach` joined"), "{out}");
    let _skill = KillOnDrop(skill_pid(&out));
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
    wait_for(DEADLINE, "host A to know the skill's task fields", || {
        let (s, _, _) = skillfield_tests::run(
            &mut sf(&["task", "set", &task, "--namespace", a.name()]),
            DEADLINE,
        );
        s.success().then_some(())
    });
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
    host_a.stop(Duration::from_secs(10));
}
