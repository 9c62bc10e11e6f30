//! The result row: unique columns, exact round trips through CSV and serde, errors that name
//! the file, line and column.
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

use proptest::prelude::*;
use skillfield_client::{ReachRow, ReachStatus, read_csv, write_csv};

fn row(status: ReachStatus, x: f64) -> ReachRow {
    let joints = ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow"];
    ReachRow {
        target: [-0.28, 0.27, x],
        tasks: vec![("shoulder_roll".into(), 1.2)],
        joints: joints.iter().map(|j| (j.to_string(), 0.1 * x)).collect(),
        hand: [-0.28, 0.27, x + 1e-4],
        error_m: 1e-4,
        status,
        cycles: 1234,
        reselections: 2,
        set_unix_s: 1.8e9 + 0.25,
        seconds: 1.5,
        arrived_s: 1.1,
        first_command_s: f64::NAN,
        selected: vec![f64::NAN; 4],
        start: vec![0.0, 1.0, 0.5, 1.5],
    }
}

/// A folder of one test's own (the tests run in parallel and two write `old.csv`), removed
/// when dropped.
struct TempDir(std::path::PathBuf);

impl TempDir {
    fn new(test: &str) -> Self {
        let dir =
            std::env::temp_dir().join(format!("skillfield-rows-{}-{test}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }

    fn file(&self, name: &str) -> std::path::PathBuf {
        self.0.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn same(a: &ReachRow, b: &ReachRow) -> bool {
    // NaN == NaN for the comparison: the debug text of the rows.
    format!("{a:?}") == format!("{b:?}")
}

#[test]
fn a_task_on_a_joint_and_the_joint_have_their_own_columns() {
    let dir = TempDir::new("a_task_on_a_joint_and_the_joint_have_their_own_columns");
    let r = row(ReachStatus::Converged, 0.2);
    let cols = r.columns();
    assert!(cols.contains(&"task_shoulder_roll".to_string()));
    assert!(cols.contains(&"shoulder_roll".to_string()));
    assert_eq!(cols.last().unwrap(), "status");
    for (k, c) in cols.iter().enumerate() {
        assert!(!cols[..k].contains(c), "`{c}` twice in {cols:?}");
    }
    // A joint named like a fixed column is refused, also when writing.
    let mut bad = r.clone();
    bad.joints[0].0 = "seconds".into();
    let e = bad.check().unwrap_err().to_string();
    assert!(e.contains("`seconds` would appear twice"), "{e}");
    let e = write_csv(&dir.file("bad.csv"), &[bad])
        .unwrap_err()
        .to_string();
    assert!(e.contains("seconds"), "{e}");
    // A joint whose column would read back as another kind of column.
    for name in ["task_x", "start_y", "selected_z"] {
        let mut bad = r.clone();
        bad.joints[1].0 = name.into();
        let e = bad.check().unwrap_err().to_string();
        assert!(e.contains(&format!("joint `{name}`")), "{e}");
    }
    // The template of a run has a run's columns.
    let names: Vec<String> = r.joints.iter().map(|(j, _)| j.clone()).collect();
    assert_eq!(
        ReachRow::template(&names, &["shoulder_roll".into()]).columns(),
        cols
    );
    assert!(!dir.file("bad.csv").exists(), "no file for a refused write");
}

#[test]
fn csv_and_json_read_back_what_was_written() {
    let dir = TempDir::new("csv_and_json_read_back_what_was_written");
    let rows: Vec<ReachRow> = ReachStatus::ALL
        .iter()
        .enumerate()
        .map(|(k, s)| row(*s, 0.1 + 0.01 * k as f64))
        .collect();
    let p = dir.file("round.csv");
    write_csv(&p, &rows).unwrap();
    let text = std::fs::read_to_string(&p).unwrap();
    assert!(
        text.lines()
            .next()
            .unwrap()
            .starts_with("target_x,target_y,target_z,task_shoulder_roll,shoulder_pitch")
    );
    assert!(
        text.contains(",no-solution\n") && text.contains(",missed\n"),
        "{text}"
    );
    let back = read_csv(&p).unwrap();
    assert_eq!(back.len(), rows.len());
    for (a, b) in rows.iter().zip(&back) {
        assert!(same(a, b), "{a:?}\n{b:?}");
    }
    let json = serde_json::to_value(&rows[0]).unwrap();
    assert_eq!(json["status"], "converged");
    assert_eq!(json["cycles"], 1234);
    assert_eq!(json["reselections"], 2);
    assert_eq!(json["task_shoulder_roll"], 1.2);
    assert!(json["first_command_s"].is_null(), "NaN is null in JSON");
    // Read in document order (the joints' order is their columns' order).
    let again: ReachRow = serde_json::from_str(&serde_json::to_string(&rows[0]).unwrap()).unwrap();
    // serde_json reads floats to within an ulp or so (without its `float_roundtrip`).
    assert_eq!(again.columns(), rows[0].columns());
    assert_eq!(
        (again.status, again.cycles),
        (rows[0].status, rows[0].cycles)
    );
    assert!(again.first_command_s.is_nan() && again.selected.iter().all(|v| v.is_nan()));
    assert!((again.hand[2] - rows[0].hand[2]).abs() < 1e-15, "{again:?}");
}

#[test]
fn a_file_from_before_the_reselections_column_reads_with_none() {
    let dir = TempDir::new("a_file_from_before_the_reselections_column_reads_with_none");
    let r = row(ReachStatus::Converged, 0.3);
    let p = dir.file("old.csv");
    write_csv(&p, std::slice::from_ref(&r)).unwrap();
    let text = std::fs::read_to_string(&p).unwrap();
    let lines: Vec<Vec<&str>> = text.lines().map(|l| l.split(',').collect()).collect();
    let k = lines[0].iter().position(|c| *c == "reselections").unwrap();
    let old: String = lines
        .iter()
        .map(|l| {
            let mut l = l.clone();
            l.remove(k);
            l.join(",") + "\n"
        })
        .collect();
    std::fs::write(&p, old).unwrap();
    let back = read_csv(&p).unwrap();
    assert_eq!(back[0].reselections, 0);
    assert_eq!(back[0].cycles, r.cycles);
    // A value that is not a count is refused, naming the column.
    let bad = text.replacen(",2,", ",2.5,", 1);
    std::fs::write(&p, bad).unwrap();
    let e = read_csv(&p).unwrap_err().to_string();
    assert!(e.contains("column `reselections`"), "{e}");
}

#[test]
fn bad_files_are_refused_naming_the_line_and_the_column() {
    let dir = TempDir::new("bad_files_are_refused_naming_the_line_and_the_column");
    let p = dir.file("bad_cell.csv");
    write_csv(
        &p,
        &[
            row(ReachStatus::Converged, 0.2),
            row(ReachStatus::Missed, 0.3),
        ],
    )
    .unwrap();
    let text = std::fs::read_to_string(&p).unwrap();
    let broken = text.replacen(",missed", ",lost", 1);
    std::fs::write(&p, broken).unwrap();
    let e = read_csv(&p).unwrap_err().to_string();
    assert!(
        e.contains("bad_cell.csv: line 3: column `status`: `lost` is not a status"),
        "{e}"
    );

    let old = dir.file("old.csv");
    std::fs::write(
        &old,
        "target_x,target_y,target_z,error_m,status\n0,0,0,0,converged\n",
    )
    .unwrap();
    let e = read_csv(&old).unwrap_err().to_string();
    assert!(e.contains("old.csv: line 2: no column `hand_x`"), "{e}");

    let twice = dir.file("twice.csv");
    let t = text.replacen("task_shoulder_roll", "shoulder_roll", 1);
    std::fs::write(&twice, t).unwrap();
    let e = read_csv(&twice).unwrap_err().to_string();
    assert!(e.contains("column `shoulder_roll` appears twice"), "{e}");
}

proptest! {
    #[test]
    fn any_numbers_read_back_exactly(
        x in proptest::num::f64::ANY,
        e in 0.0f64..10.0,
        cycles in any::<u64>(),
    ) {
        let dir = TempDir::new("any_numbers_read_back_exactly");
        let mut r = row(ReachStatus::Timeout, x);
        r.error_m = e;
        r.cycles = cycles;
        let p = dir.file("prop.csv");
        write_csv(&p, std::slice::from_ref(&r)).unwrap();
        let back = read_csv(&p).unwrap();
        prop_assert!(same(&r, &back[0]), "{:?}\n{:?}", r, back[0]);
    }
}
