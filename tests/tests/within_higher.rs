//! A lower-priority skill that answers only on the units of the skill above it
//! (`within_higher`), through the real binaries: the iCub's Exp. 2 system with its joint-limit
//! skill so. The arm still reaches, and each of the skill's answers lies within the reach
//! skill's units (its log says how many of them it answered).
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

use skillfield_tests::{Namespace, TempDir, expect_failure, repo, run, skillfield};
use std::time::Duration;

/// `config/systems/icub_exp2.toml` with its paths made absolute and `extra` after the
/// joint-limit skill's `climb = true`, written into `dir`.
fn exp2_system(dir: &TempDir, extra: &str, priorities: Option<(&str, &str)>) -> std::path::PathBuf {
    let config = repo("config");
    let mut text = std::fs::read_to_string(repo("config/systems/icub_exp2.toml"))
        .unwrap()
        .replace("\"../", &format!("\"{}/", config.display()))
        .replace("climb = true", &format!("climb = true\n{extra}"));
    if let Some((a, b)) = priorities {
        text = text
            .replace("priority = 0.7", &format!("priority = {a}"))
            .replace("priority = 0.3", &format!("priority = {b}"));
    }
    let path = dir.join("system.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// The numbers `key=N` of every log line holding `what`.
fn logged(log: &str, what: &str, key: &str) -> Vec<f64> {
    log.lines()
        .filter(|l| l.contains(what))
        .filter_map(|l| {
            l.split_whitespace()
                .find_map(|w| w.strip_prefix(&format!("{key}=")))
                .and_then(|v| v.parse().ok())
        })
        .collect()
}

#[test]
fn a_skill_within_the_higher_ones_answers_only_on_their_units_and_the_arm_reaches() {
    let dir = TempDir::new("within-higher");
    let system = exp2_system(&dir, "within_higher = true", None);
    let targets = dir.join("targets.csv");
    let (status, _, err) = run(
        skillfield()
            .args(["babble", "--robot"])
            .arg(repo("config/robots/icub_right_arm.toml"))
            .args(["--random", "4", "--seed", "5", "--targets", "--out"])
            .arg(&targets),
        Duration::from_secs(60),
    );
    assert!(status.success(), "{err}");
    let results = dir.join("results.csv");
    let ns = Namespace::new("within");
    let (status, out, log) = run(
        skillfield()
            .env("SKILLFIELD_CACHE", dir.join("cache"))
            .arg("reach")
            .arg("--system")
            .arg(&system)
            .arg("--targets")
            .arg(&targets)
            .arg("--out")
            .arg(&results)
            .args(["--namespace", ns.name(), "--timeout", "20"]),
        Duration::from_secs(600),
    );
    assert!(status.success(), "{out}\n{log}");
    let rows = skillfield_client::read_csv(&results).unwrap();
    assert_eq!(rows.len(), 4);
    for r in &rows {
        assert_eq!(
            r.status,
            skillfield_client::ReachStatus::Converged,
            "{r:?}\n{out}"
        );
    }
    // One answer per target at least, each within the reach skill's units, and not empty:
    // the limits skill took part.
    let line = "answered on the higher skill's units";
    let within = logged(&log, line, "within");
    let answered = logged(&log, line, "answered");
    assert!(within.len() >= 4, "{within:?}\n{log}");
    assert_eq!(within.len(), answered.len());
    for (w, a) in within.iter().zip(&answered) {
        assert!(a <= w, "answered {a} of {w} units");
    }
    assert!(answered.iter().any(|a| *a > 0.0), "{answered:?}");
    // Its targets were taken (a refused one would answer nothing).
    assert!(
        !log.contains("task refused"),
        "no target of the limits skill was refused:\n{log}"
    );
}

/// Under weighted priorities a skill within the higher ones would drop units that can win:
/// the system file is refused at load, naming the skill and the option.
#[test]
fn within_higher_under_weighted_priorities_is_refused_naming_the_skill() {
    let dir = TempDir::new("within-weighted");
    let system = exp2_system(&dir, "within_higher = true", Some(("0.5", "0.5")));
    let err = expect_failure(
        skillfield()
            .env("SKILLFIELD_CACHE", dir.join("cache"))
            .arg("launch")
            .arg(&system)
            .args(["--namespace", Namespace::new("within-w").name()]),
        Duration::from_secs(60),
    );
    assert!(
        err.contains("skill `limits`") && err.contains("within_higher") && err.contains("strict"),
        "{err}"
    );
}
