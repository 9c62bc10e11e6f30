//! The multi-process system through the real binaries: launch, reach, skills joining and
//! leaving at run time, crashes, mismatched skills, and refused task values.
//!
//! Every test uses its own namespace, a hard deadline on every wait, and guards that stop
//! and reap every process it started. The tests run one at a time (a lock): each starts
//! several 1 kHz processes and the machine has 2 cores.
#![allow(clippy::unwrap_used)]
#![allow(clippy::too_many_lines)] // a test or a harness reads as one scenario // test helpers may unwrap: a panic is a test failure

use skillfield_client::ReachStatus;
use skillfield_system::System;
use skillfield_tests::{
    Group, Namespace, TempDir, babble_and_train, find_processes, repo, run, signal, wait_for,
};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

mod common;
use common::*;

#[test]
fn reach_targets_through_the_whole_loop() {
    let _serial = serial();
    let dir = TempDir::new("reach");
    let ns = Namespace::new("reach");
    let t = targets();
    let csv = dir.join("targets.csv");
    std::fs::write(
        &csv,
        format!(
            "x,y,z\n{},{},{}\n{},{},{}\n",
            t[0][0], t[0][1], t[0][2], t[1][0], t[1][1], t[1][2]
        ),
    )
    .unwrap();
    let out = dir.join("results.csv");
    let sys = system_with(&dir, |_| {});
    ok(&[
        "reach",
        "--system",
        sys.to_str().unwrap(),
        "--targets",
        csv.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--namespace",
        ns.name(),
    ]);
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(
        text.lines().next().unwrap(),
        "target_x,target_y,target_z,shoulder_pitch,shoulder_roll,shoulder_yaw,elbow,hand_x,hand_y,hand_z,error_m,cycles,reselections,set_unix_s,seconds,arrived_s,first_command_s,selected_shoulder_pitch,selected_shoulder_roll,selected_shoulder_yaw,selected_elbow,start_shoulder_pitch,start_shoulder_roll,start_shoulder_yaw,start_elbow,status"
    );
    let rows = skillfield_client::read_csv(&out).unwrap();
    let mut previous_end: Option<Vec<f64>> = None;
    assert_eq!(rows.len(), t.len(), "one row per target:\n{text}");
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r.status, ReachStatus::Converged, "{r:?}");
        // The DNF's selection is recorded: a posture (finite, and within 1.5 rad of the
        // reached one in every joint: the refinement corrects the selection, it does not
        // replace it).
        let reached = r.posture();
        for (s, q) in r.selected.iter().zip(&reached) {
            assert!(s.is_finite() && (s - q).abs() < 1.5, "selection: {r:?}");
        }
        // The hand the simulator reports ends within 1 mm of the target.
        assert!(r.error_m < 1e-3, "target {k}: error {} m", r.error_m);
        assert!(dist(r.hand, t[k]) < 1e-3);
        assert!(r.cycles > 0, "commands were issued");
        // The first command comes before the hand arrives, which comes before the settle
        // test saw it settled; the arm starts each target where it ended the one before.
        assert!(
            r.first_command_s > 0.0 && r.first_command_s < r.arrived_s && r.arrived_s < r.seconds,
            "first command {} s, arrived {} s of {} s: {r:?}",
            r.first_command_s,
            r.arrived_s,
            r.seconds
        );
        if let Some(end) = &previous_end {
            for (s, e) in r.start.iter().zip(end) {
                assert!((s - e).abs() < 0.01, "start {:?} after {end:?}", r.start);
            }
        }
        previous_end = Some(reached);
    }
    // reach stopped every process it started.
    assert!(find_processes(&["--namespace", ns.name()]).is_empty());
}

#[test]
fn skills_join_steer_and_leave_at_run_time() {
    let _serial = serial();
    let dir = TempDir::new("join");
    let ns = Namespace::new("join");
    let mut sys = launch(&ns, &dir);
    let t = targets()[0];
    reach_target(&sys.ns, t);
    let roll_before = state(&sys.ns).0[1];

    // A new skill, trained inside the test, plugged in while everything runs: hold the
    // shoulder roll well away from where it is, with a higher priority than reaching.
    let roll_file = babble_and_train(
        &dir,
        &repo("config/skills/icub_shoulder_roll.toml"),
        "roll",
        10,
    );
    let target_roll = if roll_before > 1.4 {
        roll_before - 0.5
    } else {
        roll_before + 0.5
    };
    let out = ok(&[
        "skill",
        "start",
        roll_file.to_str().unwrap(),
        "--name",
        "roll",
        "--priority",
        "2",
        "--task",
        &format!("shoulder_roll={target_roll}"),
        "--namespace",
        &sys.ns,
    ]);
    assert!(out.contains("skill `roll` joined"), "{out}");
    let pid = skill_pid(&out);
    let roll_log = skill_log(&out);
    let _kill_roll = KillOnDrop(pid);
    let list: serde_json::Value =
        serde_json::from_str(&ok(&["skill", "list", "--json", "--namespace", &sys.ns])).unwrap();
    assert_eq!(listed(&list, "roll").unwrap()["state"], "active", "{list}");
    // The text view says the same.
    let text = ok(&["skill", "list", "--namespace", &sys.ns]);
    assert!(text.contains("roll") && text.contains("active"), "{text}");
    // The selected posture moves toward the new task: the shoulder roll approaches its target.
    wait_for(
        DEADLINE,
        "the shoulder roll to follow the new skill",
        || {
            let roll = state(&sys.ns).0[1];
            ((roll - target_roll).abs() < 0.5 * (roll_before - target_roll).abs()).then_some(())
        },
    );

    // Stop it: it drops out, reaching goes on.
    let out = stop_skill(&sys.ns, "roll", &roll_log);
    assert!(out.contains("stopped"), "{out}");
    wait_for(Duration::from_secs(5), "roll to leave the status", || {
        listed(&status(&sys.ns)?, "roll").is_none().then_some(())
    });
    assert!(
        find_processes(&["--name", "roll", ns.name()]).is_empty(),
        "the process exited"
    );
    wait_for(DEADLINE, "reaching to go on without it", || {
        (dist(state(&sys.ns).1, t) < 2e-3).then_some(())
    });
    assert!(sys.group.running(), "launch still runs");
    let status = sys.group.stop(Duration::from_secs(10));
    assert!(
        status.is_some_and(|s| s.success()),
        "launch exits cleanly on SIGTERM"
    );
    let log = std::fs::read_to_string(&sys.log).unwrap();
    assert!(
        log.contains("skill joined") && log.contains("skill left"),
        "{log}"
    );
}

/// A skill started with `--restart never` that is killed drops out, the arbiter goes on with
/// the rest, and its name is free again.
#[test]
fn a_killed_skill_drops_out_and_the_arbiter_goes_on() {
    let _serial = serial();
    let dir = TempDir::new("kill");
    let ns = Namespace::new("kill");
    let sys = launch(&ns, &dir);
    let limits = babble_and_train(
        &dir,
        &repo("config/skills/icub_joint_limits.toml"),
        "limits",
        10,
    );
    let out = ok(&[
        "skill",
        "start",
        limits.to_str().unwrap(),
        "--name",
        "limits",
        "--priority",
        "0.3",
        "--task",
        "quality>=0.4",
        // Not started again by the launcher (the default, on-failure, would restart it).
        "--restart",
        "never",
        "--namespace",
        &sys.ns,
    ]);
    let pid = skill_pid(&out);
    let _guard = KillOnDrop(pid);
    assert!(listed(&status(&sys.ns).unwrap(), "limits").is_some());
    signal(pid, nix::sys::signal::Signal::SIGKILL);
    let killed = Instant::now();
    wait_for(
        Duration::from_secs(5),
        "the killed skill to drop out",
        || listed(&status(&sys.ns)?, "limits").is_none().then_some(()),
    );
    eprintln!(
        "killed skill gone from the status after {:?}",
        killed.elapsed()
    );
    // The arbiter goes on with the rest: the reach skill still steers the arm.
    let t = targets()[1];
    reach_target(&sys.ns, t);
    let log = std::fs::read_to_string(&sys.log).unwrap();
    assert!(log.contains("skill left"), "{log}");
    // Its resources were cleaned up: the name is free again (its response service allows one
    // publisher, so a stale one would refuse the newcomer).
    let out = ok(&[
        "skill",
        "start",
        limits.to_str().unwrap(),
        "--name",
        "limits",
        "--priority",
        "0.3",
        "--namespace",
        &sys.ns,
    ]);
    let _guard2 = KillOnDrop(skill_pid(&out));
    assert!(out.contains("skill `limits` joined"), "{out}");
}

/// iceoryx2's handler records more signals than SIGINT and SIGTERM; those others (a SIGCONT
/// after Ctrl-Z, SIGUSR1, SIGURG) interrupt the wait but must not end a process.
#[test]
fn signals_other_than_sigint_and_sigterm_stop_nothing() {
    use nix::sys::signal::Signal;
    let _serial = serial();
    let dir = TempDir::new("signals");
    let ns = Namespace::new("signals");
    let mut sys = launch(&ns, &dir);
    let services = find_processes(&["service", ns.name()]);
    assert_eq!(services.len(), 3, "simulator, arbiter, reach: {services:?}");
    for _ in 0..3 {
        for &pid in services.iter().chain([sys.group.pid()].iter()) {
            for s in [Signal::SIGCONT, Signal::SIGUSR1, Signal::SIGURG] {
                signal(pid, s);
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_millis(300));
    assert!(sys.group.running(), "launch still runs");
    assert_eq!(
        find_processes(&["service", ns.name()]),
        services,
        "every service still runs"
    );
    // And the loop still works.
    reach_target(&sys.ns, targets()[1]);
    let status = sys.group.stop(Duration::from_secs(10));
    assert!(
        status.is_some_and(|s| s.success()),
        "SIGTERM still stops launch cleanly"
    );
    assert!(find_processes(&["--namespace", ns.name()]).is_empty());
}

#[test]
fn without_the_simulator_the_arbiter_issues_no_commands() {
    let _serial = serial();
    let dir = TempDir::new("nosim");
    let ns = Namespace::new("nosim");
    // Not restarted: what the arbiter does without a simulator.
    let sys = launch_with(&ns, &dir, |s| {
        s.simulator.restart = skillfield_system::Restart::Never;
    });
    let t = targets()[0];
    ok(&[
        "task",
        "set",
        &format!("hand={},{},{}", t[0], t[1], t[2]),
        "--namespace",
        &sys.ns,
    ]);
    wait_for(DEADLINE, "commands", || {
        (commands(&sys.ns) > 100).then_some(())
    });
    let sims = find_processes(&["service", "simulator", ns.name()]);
    assert_eq!(sims.len(), 1, "one simulator: {sims:?}");
    signal(sims[0], nix::sys::signal::Signal::SIGKILL);
    wait_for(
        Duration::from_secs(5),
        "the arbiter to stop commanding",
        || {
            let doc = status(&sys.ns)?;
            (doc["arbiter"]["solution"] == false).then_some(())
        },
    );
    let c1 = commands(&sys.ns);
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(commands(&sys.ns), c1, "no command without a simulator");
    let log = std::fs::read_to_string(&sys.log).unwrap();
    assert!(
        log.contains("simulator exited"),
        "launch reports the dead child: {log}"
    );
    assert!(
        log.contains("no fresh simulator state: no command"),
        "{log}"
    );
}

#[test]
fn a_skill_with_another_motor_field_is_refused_and_the_others_go_on() {
    let _serial = serial();
    let dir = TempDir::new("mismatch");
    let ns = Namespace::new("mismatch");
    let sys = launch(&ns, &dir);
    // The same skill, but its joint field has 9 units per joint: another motor field.
    let spec = dir.join("odd.toml");
    std::fs::write(
        &spec,
        std::fs::read_to_string(repo("config/skills/icub_shoulder_roll.toml"))
            .unwrap()
            .replace("units = [10, 10, 10, 10]", "units = [9, 9, 9, 9]")
            .replace("name = \"icub_shoulder_roll\"", "name = \"odd\""),
    )
    .unwrap();
    let odd = babble_and_train(&dir, &spec, "odd", 10);
    // Started into the launched system: its launcher refuses it before starting anything,
    // naming both fields' hashes.
    let err = fails(&[
        "skill",
        "start",
        odd.to_str().unwrap(),
        "--task",
        "shoulder_roll=1.0",
        "--namespace",
        &sys.ns,
    ]);
    assert!(
        err.contains("the launcher") && err.contains("refused") && err.contains("skill `odd`"),
        "{err}"
    );
    assert!(err.contains("motor field") && err.contains("hash"), "{err}");
    assert!(find_processes(&["--name", "odd", ns.name()]).is_empty());
    // Run by hand (as a skill on another host would come): the arbiter refuses it.
    let mut odd_proc = Group::spawn(
        &mut sf(&[
            "service",
            "skill",
            odd.to_str().unwrap(),
            "--name",
            "odd",
            "--task",
            "shoulder_roll=1.0",
            "--namespace",
            &sys.ns,
        ]),
        &dir.join("odd.log"),
    );
    wait_for(DEADLINE, "the arbiter to refuse the skill", || {
        (listed(&status(&sys.ns)?, "odd")?["state"] == "refused").then_some(())
    });
    odd_proc.stop(Duration::from_secs(5));
    wait_for(
        Duration::from_secs(5),
        "the refused skill to be gone",
        || listed(&status(&sys.ns)?, "odd").is_none().then_some(()),
    );
    let log = std::fs::read_to_string(&sys.log).unwrap();
    assert!(
        log.contains("refusing skill `odd`"),
        "the arbiter logs the refusal: {log}"
    );
    // The others go on.
    let t = targets()[0];
    reach_target(&sys.ns, t);
}

#[test]
fn bad_task_values_are_refused_by_the_cli() {
    let _serial = serial();
    let dir = TempDir::new("badtask");
    let ns = Namespace::new("badtask");
    let sys = launch(&ns, &dir);
    let n = sys.ns.as_str();
    let err = fails(&["task", "set", "hand=0.1,nan,0.2", "--namespace", n]);
    assert!(err.contains("not finite"), "{err}");
    let err = fails(&["task", "set", "hand=5,0.1,0.2", "--namespace", n]);
    assert!(err.contains("outside the field's range"), "{err}");
    let err = fails(&["task", "set", "hand=0.1,0.2", "--namespace", n]);
    assert!(err.contains("2 values for a 3-D field"), "{err}");
    let err = fails(&["task", "set", "elbow_height=1", "--namespace", n]);
    assert!(
        err.contains("no running skill has a task field `elbow_height`"),
        "{err}"
    );
    // Nothing reached the arbiter: no command was ever issued.
    assert_eq!(commands(n), 0);
    // And a namespace without a system says so.
    let other = Namespace::new("empty");
    let err = fails(&["status", "--namespace", other.name()]);
    assert!(err.contains("no arbiter is running"), "{err}");

    // Each bad input is refused at once by the CLI, naming it, briefly.
    let quick = |args: &[&str]| {
        let t = Instant::now();
        let err = fails(args);
        assert!(
            t.elapsed() < Duration::from_secs(5),
            "{args:?} took {:?}",
            t.elapsed()
        );
        err
    };
    let err = quick(&["task", "clear", "", "--namespace", n]);
    assert!(err.contains("field name is empty"), "{err}");
    ok(&[
        "task",
        "set",
        "hand=-0.2884,0.2777,0.1888",
        "--namespace",
        n,
    ]);
    let err = quick(&["task", "clear", "nosuch", "--namespace", n]);
    assert!(
        err.contains("no task is set on field `nosuch`") && err.contains("tasks set: hand"),
        "{err}"
    );
    let kin = cache()
        .read_dir()
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.to_string_lossy().contains("icub_kinematics"))
        .unwrap();
    let err = quick(&[
        "skill",
        "start",
        kin.to_str().unwrap(),
        "--name",
        "neg",
        "--priority=-1",
        "--namespace",
        n,
    ]);
    assert!(err.contains("--priority -1: a priority must be"), "{err}");
    assert!(find_processes(&["--name neg", n]).is_empty());
    let long = format!("hand={}", "1".repeat(10_000));
    let err = quick(&["task", "set", &long, "--namespace", n]);
    assert!(err.len() < 1000 && err.contains("(10005 bytes)"), "{err}");
    let err = quick(&["skill", "stop", &"x".repeat(10_000), "--namespace", n]);
    assert!(err.len() < 1000, "{err}");
    let err = quick(&[
        "reach",
        "--attach",
        "--system",
        repo("config/systems/icub_reach.toml").to_str().unwrap(),
        "--targets",
        repo("tests/data/README.md").to_str().unwrap(),
        "--out",
        dir.join("r.csv").to_str().unwrap(),
        "--namespace",
        other.name(),
    ]);
    assert!(
        err.contains("README.md"),
        "a file that is no targets CSV is named: {err}"
    );
    let header_only = dir.join("header.csv");
    std::fs::write(&header_only, "x,y,z\n").unwrap();
    let err = quick(&[
        "reach",
        "--attach",
        "--system",
        repo("config/systems/icub_reach.toml").to_str().unwrap(),
        "--targets",
        header_only.to_str().unwrap(),
        "--out",
        dir.join("r.csv").to_str().unwrap(),
        "--namespace",
        n,
    ]);
    assert!(err.contains("no targets"), "{err}");
    let targets = dir.join("one.csv");
    std::fs::write(&targets, "x,y,z\n-0.2884,0.2777,0.1888\n").unwrap();
    let err = quick(&[
        "reach",
        "--attach",
        "--system",
        repo("config/systems/icub_reach.toml").to_str().unwrap(),
        "--targets",
        targets.to_str().unwrap(),
        "--out",
        dir.join("r.csv").to_str().unwrap(),
        "--namespace",
        other.name(),
    ]);
    assert!(err.contains("--attach: no arbiter is running"), "{err}");
    // A reader that goes away is no error: stdout is a pipe whose reading end is closed.
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let mut c = sf(&["status", "--namespace", n]);
    c.stdout(writer);
    let (status, _, err) = run(&mut c, DEADLINE);
    assert!(status.success() && err.is_empty(), "{status}: {err}");
}

/// A system at the limit: the reach skill and MAX_SKILLS - 1 = 15 more run at once, all
/// listed; one more is refused by `skill start` with an error naming the limit, and nothing
/// of the running system changes.
#[test]
fn a_system_runs_at_max_skills_and_refuses_one_more() {
    use skillfield_bus::MAX_SKILLS;
    let _serial = serial();
    let dir = TempDir::new("full");
    let ns = Namespace::new("full");
    let sys = launch(&ns, &dir);
    let roll = babble_and_train(
        &dir,
        &repo("config/skills/icub_shoulder_roll.toml"),
        "roll",
        10,
    );
    let mut guards = Vec::new();
    for k in 1..MAX_SKILLS {
        let out = ok(&[
            "skill",
            "start",
            roll.to_str().unwrap(),
            "--name",
            &format!("roll{k}"),
            "--priority",
            "0.01",
            "--namespace",
            &sys.ns,
        ]);
        guards.push(KillOnDrop(skill_pid(&out)));
    }
    let doc = status(&sys.ns).unwrap();
    let names: Vec<&str> = doc["skills"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| k["name"].as_str().unwrap())
        .collect();
    assert_eq!(names.len(), MAX_SKILLS, "{names:?}");
    assert!(
        names.contains(&"reach") && names.contains(&"roll15"),
        "{names:?}"
    );
    let err = fails(&[
        "skill",
        "start",
        roll.to_str().unwrap(),
        "--name",
        "one_more",
        "--namespace",
        &sys.ns,
    ]);
    assert!(
        err.contains(&format!("{MAX_SKILLS} skills")) && err.contains("MAX_SKILLS"),
        "{err}"
    );
    assert!(
        find_processes(&["--name one_more", ns.name()]).is_empty(),
        "no process left of the refused skill"
    );
    // The system still reaches with all of them running.
    reach_target(&sys.ns, targets()[1]);
    assert_eq!(
        status(&sys.ns).unwrap()["skills"].as_array().unwrap().len(),
        MAX_SKILLS
    );
}

/// The launcher's report in `status --json`: the process named `name`.
fn process<'a>(doc: &'a serde_json::Value, name: &str) -> Option<&'a serde_json::Value> {
    doc["launcher"]["processes"]
        .as_array()?
        .iter()
        .find(|p| p["name"] == name)
}

/// The pid of the one process whose command line holds every part.
fn only_process(parts: &[&str]) -> u32 {
    let pids = find_processes(parts);
    assert_eq!(pids.len(), 1, "{parts:?}: {pids:?}");
    pids[0]
}

/// One system per namespace: a second launch, a lone arbiter and a lone simulator are refused
/// naming the namespace and who runs there, and the running system's task is intact.
#[test]
fn a_second_system_in_a_namespace_is_refused_and_changes_nothing() {
    let _serial = serial();
    let dir = TempDir::new("dup");
    let ns = Namespace::new("dup");
    let sys = launch(&ns, &dir);
    let t = targets()[0];
    reach_target(&sys.ns, t);
    let launcher = sys.group.pid();
    let system = system_with(&dir, |_| {});
    let err = fails(&["launch", system.to_str().unwrap(), "--namespace", &sys.ns]);
    assert!(
        err.contains(&format!("namespace `{}` already has a launcher", sys.ns))
            && err.contains(&format!("pid {launcher}"))
            && err.contains("system `icub_reach`"),
        "{err}"
    );
    let err = fails(&[
        "service",
        "arbiter",
        "--system",
        system.to_str().unwrap(),
        "--namespace",
        &sys.ns,
    ]);
    assert!(err.contains("already has an arbiter"), "{err}");
    let err = fails(&[
        "service",
        "simulator",
        "--robot",
        repo("config/robots/icub_right_arm.toml").to_str().unwrap(),
        "--namespace",
        &sys.ns,
    ]);
    assert!(err.contains("already has a simulator"), "{err}");
    // The running system still holds its task: the hand stays on the target, and a new target
    // is reached as before.
    let (_, hand) = state(&sys.ns);
    assert!(dist(hand, t) < 2e-3, "{hand:?}");
    reach_target(&sys.ns, targets()[1]);
    let doc = status(&sys.ns).unwrap();
    assert_eq!(doc["launcher"]["pid"], launcher, "{doc}");
    assert_eq!(process(&doc, "arbiter").unwrap()["restarts"], 0);
}

/// kill -9 of the arbiter and then of the simulator: each is started again, the arbiter gets
/// the task back, the simulator goes on from the last joint state, and the arm reaches the
/// target with no user command.
#[test]
fn a_killed_arbiter_or_simulator_is_restarted_and_the_reach_goes_on() {
    let _serial = serial();
    let dir = TempDir::new("restart");
    let ns = Namespace::new("restart");
    let sys = launch(&ns, &dir);
    let t = targets()[0];
    reach_target(&sys.ns, t);

    // The arbiter: commands resume within a second and the arm reaches a new target set
    // before the kill (the restarted arbiter must have got it back from the launcher).
    let t2 = targets()[1];
    ok(&[
        "task",
        "set",
        &format!("hand={},{},{}", t2[0], t2[1], t2[2]),
        "--namespace",
        &sys.ns,
    ]);
    let arbiter = only_process(&["service", "arbiter", ns.name()]);
    signal(arbiter, nix::sys::signal::Signal::SIGKILL);
    let killed = Instant::now();
    wait_for(Duration::from_secs(10), "a new arbiter", || {
        let doc = status(&sys.ns)?;
        let p = process(&doc, "arbiter")?;
        (p["restarts"] == 1 && p["pid"] != arbiter && doc["arbiter"]["solution"] == true)
            .then_some(())
    });
    eprintln!(
        "arbiter: commanding again {:?} after the kill",
        killed.elapsed()
    );
    wait_for(DEADLINE, "the hand on the target", || {
        (dist(state(&sys.ns).1, t2) < 1e-3).then_some(())
    });

    // The simulator, with the arm still (no task: no command): the restarted one starts
    // where the arm was.
    ok(&["task", "clear", "hand", "--namespace", &sys.ns]);
    std::thread::sleep(Duration::from_millis(300));
    let (before, _) = state(&sys.ns);
    let sim = only_process(&["service", "simulator", ns.name()]);
    signal(sim, nix::sys::signal::Signal::SIGKILL);
    wait_for(Duration::from_secs(10), "a new simulator", || {
        let doc = status(&sys.ns)?;
        let p = process(&doc, "simulator")?;
        (p["restarts"] == 1 && p["pid"] != sim && !doc["simulator"].is_null()).then_some(())
    });
    let (after, _) = state(&sys.ns);
    let jump = before
        .iter()
        .zip(&after)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    eprintln!("simulator restarted: the joints moved by {jump:.2e} rad");
    assert!(
        jump <= 0.01,
        "the joints jumped by {jump} rad: {before:?} -> {after:?}"
    );
    // And killed while the arm moves: the reach resumes and ends on the target.
    ok(&[
        "task",
        "set",
        &format!("hand={},{},{}", t[0], t[1], t[2]),
        "--namespace",
        &sys.ns,
    ]);
    std::thread::sleep(Duration::from_millis(150));
    let sim = only_process(&["service", "simulator", ns.name()]);
    signal(sim, nix::sys::signal::Signal::SIGKILL);
    wait_for(DEADLINE, "the hand on the target", || {
        (dist(state(&sys.ns).1, t) < 1e-3).then_some(())
    });
    let doc = status(&sys.ns).unwrap();
    assert_eq!(process(&doc, "simulator").unwrap()["restarts"], 2, "{doc}");
    let log = std::fs::read_to_string(&sys.log).unwrap();
    assert!(log.contains("restarting the arbiter"), "{log}");
    assert!(
        log.contains("the restarted arbiter has its tasks back (1)"),
        "{log}"
    );
}

/// kill -9 of the launcher: every process of the namespace, a skill added with `skill start`
/// among them, ends within about a second; a new launch there starts.
#[test]
fn nothing_outlives_its_launcher() {
    let _serial = serial();
    let dir = TempDir::new("orphans");
    let ns = Namespace::new("orphans");
    let mut sys = launch(&ns, &dir);
    let roll = babble_and_train(
        &dir,
        &repo("config/skills/icub_shoulder_roll.toml"),
        "roll",
        10,
    );
    let out = ok(&[
        "skill",
        "start",
        roll.to_str().unwrap(),
        "--name",
        "roll",
        "--namespace",
        &sys.ns,
    ]);
    assert!(out.contains("it stops with the launcher"), "{out}");
    let _kill_roll = KillOnDrop(skill_pid(&out));
    assert!(find_processes(&["service", ns.name()]).len() >= 4);
    signal(sys.group.pid(), nix::sys::signal::Signal::SIGKILL);
    let killed = Instant::now();
    wait_for(Duration::from_secs(5), "every process to end", || {
        find_processes(&["service", ns.name()])
            .is_empty()
            .then_some(())
    });
    let took = killed.elapsed();
    eprintln!("all processes gone {took:?} after the launcher's kill -9");
    assert!(took < Duration::from_millis(1500), "{took:?}");
    let _ = sys.group.stop(Duration::from_millis(100));
    // The namespace is free again.
    let again = launch(&ns, &dir);
    reach_target(&again.ns, targets()[0]);
}

/// A process that keeps failing: after the fifth restart within a minute the launcher stops
/// the system with an error naming the process and its log.
#[test]
fn a_process_that_keeps_failing_stops_the_system() {
    let _serial = serial();
    let dir = TempDir::new("flaky");
    let ns = Namespace::new("flaky");
    let mut sys = launch(&ns, &dir);
    let deadline = Instant::now() + DEADLINE;
    let mut kills = 0;
    while sys.group.running() {
        assert!(Instant::now() < deadline, "the launcher did not give up");
        if let [pid] = find_processes(&["service", "skill", "--name reach", ns.name()])[..] {
            signal(pid, nix::sys::signal::Signal::SIGKILL);
            kills += 1;
            // Wait for the next one (or the end).
            let t = Instant::now();
            while t.elapsed() < Duration::from_secs(8)
                && find_processes(&["service", "skill", "--name reach", ns.name()]) == [pid]
            {
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let status = sys.group.stop(Duration::from_secs(1));
    let log = std::fs::read_to_string(&sys.log).unwrap();
    assert_eq!(kills, 6, "{log}");
    assert!(
        log.contains("the skill `reach` failed 6 times within 60 s; stopping the system")
            && log.contains(&format!("{}-reach.log", ns.name())),
        "{log}"
    );
    assert!(status.is_none_or(|s| !s.success()), "{status:?}");
    assert!(find_processes(&["service", ns.name()]).is_empty());
}

/// A system whose `[motor]` differs from a skill's motor field is refused before anything
/// starts, naming the skill and both hashes.
#[test]
fn launch_refuses_a_skill_on_another_motor_field() {
    let _serial = serial();
    let dir = TempDir::new("motor");
    let ns = Namespace::new("motor");
    let system = system_with(&dir, |s| {
        // The system's motor field with 9 units per joint; the kinematics skill has 10.
        let mut text = s.to_toml().unwrap();
        assert!(text.contains("units = [10, 10, 10, 10]"), "{text}");
        text = text.replace("units = [10, 10, 10, 10]", "units = [9, 9, 9, 9]");
        let p = dir.join("base.toml");
        std::fs::write(&p, text).unwrap();
        *s = System::load(&p).unwrap();
    });
    let err = fails(&["launch", system.to_str().unwrap(), "--namespace", ns.name()]);
    assert!(
        err.contains("skill `reach`") && err.contains("hash") && err.contains("[motor]"),
        "{err}"
    );
    assert!(find_processes(&["service", ns.name()]).is_empty());
}

/// Another local user can neither stop nor lock out a running system: the namespace's files
/// are the owner's only, every command of the other user is refused with "permission denied"
/// naming the owner's uid, and a clean stop leaves no file of the namespace behind. Runs the
/// other user's commands as `nobody` through setpriv; skipped where the test may not.
#[test]
fn another_user_can_neither_stop_nor_lock_out_a_running_system() {
    let _serial = serial();
    let root = nix::unistd::getuid().is_root();
    let setpriv = Path::new("/usr/bin/setpriv");
    if !root || !setpriv.exists() {
        skillfield_tests::skip_or_fail(
            "needs root and /usr/bin/setpriv to run commands as `nobody`",
        );
        return;
    }
    let dir = TempDir::new("users");
    let ns = Namespace::new("users");
    let mut sys = launch(&ns, &dir);
    let t = targets()[0];
    reach_target(&sys.ns, t);
    let as_nobody = |args: &[&str]| -> (bool, String) {
        let mut c = Command::new(setpriv);
        c.args(["--reuid=nobody", "--regid=nogroup", "--clear-groups"])
            .arg(skillfield_tests::skillfield_bin())
            .args(args)
            .env("HOME", "/nonexistent")
            .env("SKILLFIELD_CACHE", "/tmp/skillfield-nobody-cache");
        let (s, _, err) = run(&mut c, DEADLINE);
        (s.success(), err)
    };
    for args in [
        vec!["status", "--namespace", &sys.ns],
        vec!["skill", "stop", "reach", "--namespace", &sys.ns],
        vec!["task", "set", "hand=0.0,0.1,0.2", "--namespace", &sys.ns],
        vec!["task", "clear", "hand", "--namespace", &sys.ns],
    ] {
        let (ok, err) = as_nobody(&args);
        assert!(!ok, "{args:?} succeeded as nobody");
        assert!(
            err.contains("permission denied") && err.contains("uid 0"),
            "{args:?}: {err}"
        );
    }
    // The node counter cannot be written by others.
    for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        if n.starts_with(&format!("sf_{}_", sys.ns)) {
            use std::os::unix::fs::PermissionsExt;
            let mode = e.metadata().unwrap().permissions().mode();
            assert_eq!(mode & 0o077, 0, "{n} is {mode:o}");
        }
    }
    // Nothing changed for the owner.
    let (_, hand) = state(&sys.ns);
    assert!(dist(hand, t) < 2e-3, "{hand:?}");
    reach_target(&sys.ns, targets()[1]);
    // A clean stop leaves no file of the namespace.
    let status = sys.group.stop(Duration::from_secs(10));
    assert!(status.is_some_and(|s| s.success()), "{status:?}");
    let left: Vec<String> = ["/dev/shm", "/tmp/iceoryx2"]
        .iter()
        .flat_map(|d| std::fs::read_dir(d).into_iter().flatten().flatten())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&format!("sf_{}_", sys.ns)))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
    let locks = skillfield_bus::process::runtime_dir().unwrap();
    let locks: Vec<String> = std::fs::read_dir(locks)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&format!("{}.", sys.ns)))
        .collect();
    assert!(locks.is_empty(), "lock files left: {locks:?}");
}

/// `[realtime]` runs the simulator, the arbiter and the ROS 2 adapter under SCHED_FIFO where
/// the OS allows it, and falls back with one warning each where it does not; the skills keep
/// normal scheduling.
#[test]
fn realtime_scheduling_where_the_os_allows_it() {
    let _serial = serial();
    let dir = TempDir::new("rt");
    let ns = Namespace::new("rt");
    let sys = launch_with(&ns, &dir, |s| {
        s.realtime = Some(skillfield_system::RealtimeSection { priority: 10 });
        s.ros2 = Some(skillfield_system::Ros2Section {
            listen: vec![format!("tcp/127.0.0.1:{}", skillfield_tests::free_port())],
            ..Default::default()
        });
    });
    reach_target(&sys.ns, targets()[0]);
    // Field 41 of /proc/<pid>/stat is the scheduling policy (1: SCHED_FIFO), 40 the
    // real-time priority (counted from the state, field 3, after the command).
    let policy = |pid: u32| -> (u32, u32) {
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
        let f: Vec<&str> = stat
            .rsplit_once(')')
            .unwrap()
            .1
            .split_whitespace()
            .collect();
        (f[38].parse().unwrap(), f[37].parse().unwrap())
    };
    let log = std::fs::read_to_string(&sys.log).unwrap();
    for (who, parts) in [
        ("simulator", ["service", "simulator"]),
        ("arbiter", ["service", "arbiter"]),
        ("ros2 adapter", ["ros2", "--system"]),
    ] {
        let pid = only_process(&[parts[0], parts[1], ns.name()]);
        let (pol, prio) = policy(pid);
        if log.contains(&format!("{who}: real-time scheduling (SCHED_FIFO)")) {
            assert_eq!((pol, prio), (1, 10), "{who}");
        } else {
            assert!(
                log.contains(&format!("{who}: SCHED_FIFO priority 10 refused")),
                "{who}: neither granted nor refused: {log}"
            );
            assert_eq!(pol, 0, "{who}");
            eprintln!("{who}: SCHED_FIFO not permitted here");
        }
    }
    let reach = only_process(&["service", "skill", "--name reach", ns.name()]);
    assert_eq!(policy(reach).0, 0, "skills keep normal scheduling");
}

/// `skill start` into a launched system asks its launcher: the skill is supervised like the
/// system's own (kill -9: started again under its name, with its task; `skill stop`: ended
/// and not started again).
#[test]
fn a_skill_started_into_a_launched_system_is_supervised_like_its_own() {
    let _serial = serial();
    let dir = TempDir::new("supervised");
    let ns = Namespace::new("supervised");
    let sys = launch(&ns, &dir);
    let roll = babble_and_train(
        &dir,
        &repo("config/skills/icub_shoulder_roll.toml"),
        "roll",
        10,
    );
    let out = ok(&[
        "skill",
        "start",
        roll.to_str().unwrap(),
        "--name",
        "roll",
        "--priority",
        "2",
        "--task",
        "shoulder_roll=1.0",
        "--namespace",
        &sys.ns,
    ]);
    assert!(
        out.contains("supervised by the launcher") && out.contains("restart on-failure"),
        "{out}"
    );
    let pid = skill_pid(&out);
    let in_report = |doc: &serde_json::Value| process(doc, "roll").cloned();
    let p = in_report(&status(&sys.ns).unwrap()).expect("the launcher lists the skill");
    assert_eq!(p["pid"], pid, "{p}");
    signal(pid, nix::sys::signal::Signal::SIGKILL);
    let again = wait_for(DEADLINE, "the skill started again", || {
        let doc = status(&sys.ns)?;
        let p = in_report(&doc)?;
        let k = listed(&doc, "roll")?;
        (p["restarts"] == 1 && p["pid"] != pid && k["state"] == "active").then(|| p["pid"].clone())
    });
    assert!(
        find_processes(&["--name", "roll", ns.name()]).len() == 1,
        "one roll process (pid {again})"
    );
    // Its task came back with it: the roll is held at 1.0.
    wait_for(DEADLINE, "the roll held again", || {
        ((state(&sys.ns).0[1] - 1.0).abs() < 0.01).then_some(())
    });
    // Stopped: gone, and not started again.
    let out = ok(&["skill", "stop", "roll", "--namespace", &sys.ns]);
    assert!(out.contains("skill `roll` stopped"), "{out}");
    std::thread::sleep(Duration::from_millis(500));
    let doc = status(&sys.ns).unwrap();
    assert!(
        listed(&doc, "roll").is_none() && in_report(&doc).is_none(),
        "{doc}"
    );
    assert!(find_processes(&["--name", "roll", ns.name()]).is_empty());
}

/// `reach --attach` pursues the targets with the skills that run: a skill the system file
/// names that does not run is named at once, and the run goes on (here the reach skill runs
/// under another name).
#[test]
fn reach_attach_names_a_missing_skill_and_goes_on() {
    let _serial = serial();
    let dir = TempDir::new("attach");
    let ns = Namespace::new("attach");
    let sys = launch(&ns, &dir);
    let file = std::fs::read_dir(cache())
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("icub_kinematics-"))
        })
        .expect("the cached reach skill");
    ok(&["skill", "stop", "reach", "--namespace", &sys.ns]);
    ok(&[
        "skill",
        "start",
        file.to_str().unwrap(),
        "--name",
        "reach2",
        "--namespace",
        &sys.ns,
    ]);
    let t = targets()[0];
    let csv = dir.join("targets.csv");
    std::fs::write(&csv, format!("x,y,z\n{},{},{}\n", t[0], t[1], t[2])).unwrap();
    let out = dir.join("results.csv");
    let started = Instant::now();
    let (st, _, err) = run(
        &mut sf(&[
            "reach",
            "--attach",
            "--system",
            dir.join("system.toml").to_str().unwrap(),
            "--targets",
            csv.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--namespace",
            &sys.ns,
        ]),
        DEADLINE,
    );
    assert!(st.success(), "{err}");
    assert!(
        err.contains("names skill `reach` that is not running") && err.contains("reach2"),
        "{err}"
    );
    let rows = skillfield_client::read_csv(&out).unwrap();
    assert_eq!(rows[0].status, ReachStatus::Converged, "{rows:?}");
    assert!(
        started.elapsed() < Duration::from_secs(30),
        "{:?}",
        started.elapsed()
    );
}
