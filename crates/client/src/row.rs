//! One row per target: how the system pursued it and where the arm ended.
//!
//! The columns, in order (`<joint>` stands for each learned joint's name, in chain order;
//! `<task>` for each further task field the targets file sets):
//!
//! | column | what |
//! |---|---|
//! | `target_x`, `target_y`, `target_z` | the hand target (m) |
//! | `task_<task>` | the target of another task field (e.g. `task_shoulder_roll`, rad) |
//! | `<joint>` | the final posture (rad) |
//! | `hand_x`, `hand_y`, `hand_z` | the hand where it ended, as the simulator reports it (m) |
//! | `error_m` | the hand's distance to the target (m) |
//! | `cycles` | the commands the arbiter issued while the target was pursued (summed over an arbiter's restarts) |
//! | `reselections` | how often the refinement stalled short of the target and the field selected another solution (read as 0 from files written before it) |
//! | `set_unix_s` | when the target was set: wall clock, seconds since the UNIX epoch (the time base of recordings' log times) |
//! | `seconds` | from setting the target until it ended (s; a settled target includes the settle test's window) |
//! | `arrived_s` | when the hand came within 1 mm of where it ended, without that window (s) |
//! | `first_command_s` | from setting the target to the arbiter's first command for it (s; NaN: none) |
//! | `selected_<joint>` | the DNF's selection (the Eq. 17 readout of its peak) when the target ended (rad; NaN: no peak) |
//! | `start_<joint>` | the posture when the target was set (rad): with the final posture, the minimum-time move |
//! | `status` | [`ReachStatus`]: `converged`, `missed`, `timeout` or `no-solution` |
//!
//! Every column name is unique: a joint whose name is taken by another column is refused.

use serde::de::{self, MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::path::{Path, PathBuf};

/// How a target ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReachStatus {
    /// The hand settled within the tolerance of the target.
    Converged,
    /// The hand settled outside the tolerance (e.g. a target the constraints leave out of
    /// reach).
    Missed,
    /// The hand did not settle within the time allowed.
    Timeout,
    /// The field held no peak for a second: no posture answers the tasks.
    NoSolution,
}

impl ReachStatus {
    /// Every status, in the order summaries count them.
    pub const ALL: [ReachStatus; 4] = [
        ReachStatus::Converged,
        ReachStatus::Missed,
        ReachStatus::Timeout,
        ReachStatus::NoSolution,
    ];

    /// Its name in files and summaries.
    pub fn as_str(self) -> &'static str {
        match self {
            ReachStatus::Converged => "converged",
            ReachStatus::Missed => "missed",
            ReachStatus::Timeout => "timeout",
            ReachStatus::NoSolution => "no-solution",
        }
    }

    /// How a settled target counts: converged within `tolerance` (m) of the target, else
    /// missed.
    pub fn settled(error_m: f64, tolerance: f64) -> Self {
        if error_m <= tolerance {
            ReachStatus::Converged
        } else {
            ReachStatus::Missed
        }
    }
}

impl fmt::Display for ReachStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for ReachStatus {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|x| x.as_str() == s)
            .ok_or_else(|| {
                format!(
                    "`{s}` is not a status ({})",
                    Self::ALL.map(Self::as_str).join(", ")
                )
            })
    }
}

/// The result of pursuing one target.
#[derive(Debug, Clone, PartialEq)]
pub struct ReachRow {
    /// The hand target (m).
    pub target: [f64; 3],
    /// Other task fields' targets: field name (without the `task_` of its column) and value.
    pub tasks: Vec<(String, f64)>,
    /// The final posture: joint name and angle (rad), in chain order.
    pub joints: Vec<(String, f64)>,
    /// Where the hand ended (m).
    pub hand: [f64; 3],
    /// The hand's distance to the target (m).
    pub error_m: f64,
    /// How it ended.
    pub status: ReachStatus,
    /// Commands issued while it was pursued.
    pub cycles: u64,
    /// Re-selections on a stalled refinement while it was pursued.
    pub reselections: u64,
    /// When it was set (wall clock, seconds since the UNIX epoch).
    pub set_unix_s: f64,
    /// From setting the target until it ended (s).
    pub seconds: f64,
    /// When the hand came within 1 mm of where it ended (s).
    pub arrived_s: f64,
    /// From setting the target to the first command for it (s); NaN if none came.
    pub first_command_s: f64,
    /// The DNF's selection when the target ended, one per joint (rad; NaN without a peak).
    pub selected: Vec<f64>,
    /// The posture when the target was set, one per joint (rad).
    pub start: Vec<f64>,
}

/// A cell of a row.
#[derive(Debug, Clone, PartialEq)]
enum Cell {
    Num(f64),
    Count(u64),
    Status(ReachStatus),
}

impl Serialize for Cell {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Cell::Num(v) => s.serialize_f64(*v),
            Cell::Count(v) => s.serialize_u64(*v),
            Cell::Status(v) => v.serialize(s),
        }
    }
}

const FIXED: [&str; 12] = [
    "target_x",
    "target_y",
    "target_z",
    "hand_x",
    "hand_y",
    "hand_z",
    "error_m",
    "cycles",
    "set_unix_s",
    "seconds",
    "arrived_s",
    "first_command_s",
];
const STATUS: &str = "status";
/// Optional when read (files written before it have none).
const RESELECTIONS: &str = "reselections";
const TASK: &str = "task_";
const SELECTED: &str = "selected_";
const START: &str = "start_";

/// A count column's value (a whole number >= 0, also when read as a float).
fn count(column: &str, cell: &Cell) -> Result<u64, String> {
    match *cell {
        Cell::Count(v) => Ok(v),
        Cell::Num(v) if v >= 0.0 && v.fract() == 0.0 => Ok(v as u64),
        _ => Err(format!("column `{column}`: {cell:?} is not a count")),
    }
}

/// What is wrong with a results file or a row.
#[derive(Debug, thiserror::Error)]
pub enum RowError {
    /// The file cannot be read or written.
    #[error("{path}: {what}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done.
        what: &'static str,
        /// Why it failed.
        source: std::io::Error,
    },
    /// Its CSV is malformed.
    #[error("{path}: {source}")]
    Csv {
        /// The file.
        path: PathBuf,
        /// What the CSV reader said (with the line).
        source: csv::Error,
    },
    /// A row's content is wrong (a column missing, a value that does not parse).
    #[error("{path}: line {line}: {message}")]
    Content {
        /// The file.
        path: PathBuf,
        /// The line (1 is the header).
        line: u64,
        /// What is wrong, naming the column.
        message: String,
    },
    /// Rows that cannot be one file, or a row whose columns collide.
    #[error("{0}")]
    Shape(String),
}

impl ReachRow {
    /// A row of the given joints and task fields with every value NaN (status `timeout`,
    /// no cycles): its [`ReachRow::columns`] are those of every row of such a run.
    pub fn template(joints: &[String], tasks: &[String]) -> Self {
        let n = joints.len();
        Self {
            target: [f64::NAN; 3],
            tasks: tasks.iter().map(|t| (t.clone(), f64::NAN)).collect(),
            joints: joints.iter().map(|j| (j.clone(), f64::NAN)).collect(),
            hand: [f64::NAN; 3],
            error_m: f64::NAN,
            status: ReachStatus::Timeout,
            cycles: 0,
            reselections: 0,
            set_unix_s: f64::NAN,
            seconds: f64::NAN,
            arrived_s: f64::NAN,
            first_command_s: f64::NAN,
            selected: vec![f64::NAN; n],
            start: vec![f64::NAN; n],
        }
    }

    /// The names of its columns, in order.
    pub fn columns(&self) -> Vec<String> {
        self.cells().into_iter().map(|(c, _)| c).collect()
    }

    fn cells(&self) -> Vec<(String, Cell)> {
        let n = |s: &str, v: f64| (s.to_string(), Cell::Num(v));
        let mut c = vec![
            n("target_x", self.target[0]),
            n("target_y", self.target[1]),
            n("target_z", self.target[2]),
        ];
        c.extend(
            self.tasks
                .iter()
                .map(|(f, v)| (format!("{TASK}{f}"), Cell::Num(*v))),
        );
        c.extend(self.joints.iter().map(|(j, v)| (j.clone(), Cell::Num(*v))));
        c.extend([
            n("hand_x", self.hand[0]),
            n("hand_y", self.hand[1]),
            n("hand_z", self.hand[2]),
            n("error_m", self.error_m),
            ("cycles".into(), Cell::Count(self.cycles)),
            (RESELECTIONS.into(), Cell::Count(self.reselections)),
            n("set_unix_s", self.set_unix_s),
            n("seconds", self.seconds),
            n("arrived_s", self.arrived_s),
            n("first_command_s", self.first_command_s),
        ]);
        let names = || self.joints.iter().map(|(j, _)| j);
        c.extend(
            names()
                .zip(&self.selected)
                .map(|(j, v)| (format!("{SELECTED}{j}"), Cell::Num(*v))),
        );
        c.extend(
            names()
                .zip(&self.start)
                .map(|(j, v)| (format!("{START}{j}"), Cell::Num(*v))),
        );
        c.push((STATUS.into(), Cell::Status(self.status)));
        c
    }

    /// Checks that its columns are unique and that `selected` and `start` have one value per
    /// joint.
    pub fn check(&self) -> Result<(), RowError> {
        let n = self.joints.len();
        if self.selected.len() != n || self.start.len() != n {
            return Err(RowError::Shape(format!(
                "a row with {n} joints has {} selected and {} start values",
                self.selected.len(),
                self.start.len()
            )));
        }
        for (j, _) in &self.joints {
            if [TASK, SELECTED, START].iter().any(|p| j.starts_with(p)) {
                return Err(RowError::Shape(format!(
                    "joint `{j}`: a joint's column may not start with `{TASK}`, `{SELECTED}` or `{START}` (it would read back as another column)"
                )));
            }
        }
        let cols = self.columns();
        for (k, c) in cols.iter().enumerate() {
            if cols[..k].contains(c) {
                return Err(RowError::Shape(format!(
                    "column `{c}` would appear twice (a joint or task named like another column)"
                )));
            }
        }
        Ok(())
    }

    /// The row from `(column, text)` pairs of a CSV record (`reach`'s own format).
    fn from_text(cells: &[(&str, &str)]) -> Result<Self, String> {
        let num = |v: &str| -> Result<f64, String> {
            v.trim()
                .parse::<f64>()
                .map_err(|_| format!("`{v}` is not a number"))
        };
        Self::assemble(cells.iter().map(|(c, v)| {
            let cell = match *c {
                STATUS => v.trim().parse().map(Cell::Status),
                "cycles" | RESELECTIONS => v
                    .trim()
                    .parse()
                    .map(Cell::Count)
                    .map_err(|_| format!("`{v}` is not a count")),
                _ => num(v).map(Cell::Num),
            };
            cell.map(|x| (c.to_string(), x))
                .map_err(|e| format!("column `{c}`: {e}"))
        }))
    }

    /// The row from its cells in column order: fixed columns by name, `task_*`, `selected_*`
    /// and `start_*` by prefix, the rest are joints.
    fn assemble(
        cells: impl Iterator<Item = Result<(String, Cell), String>>,
    ) -> Result<Self, String> {
        let mut fixed = [f64::NAN; FIXED.len()];
        let mut seen = [false; FIXED.len()];
        let (mut cycles, mut status, mut reselections) = (None, None, None);
        let (mut tasks, mut joints) = (Vec::new(), Vec::new());
        let (mut selected, mut start) = (Vec::new(), Vec::new());
        let mut all: Vec<String> = Vec::new();
        for cell in cells {
            let (name, cell) = cell?;
            if all.contains(&name) {
                return Err(format!("column `{name}` appears twice"));
            }
            all.push(name.clone());
            let value = |cell: &Cell| match cell {
                Cell::Num(v) => Ok(*v),
                Cell::Count(v) => Ok(*v as f64),
                Cell::Status(_) => Err(format!("column `{name}`: a status where a number belongs")),
            };
            if let Some(k) = FIXED.iter().position(|f| *f == name) {
                if name == "cycles" {
                    cycles = Some(count(&name, &cell)?);
                } else {
                    fixed[k] = value(&cell)?;
                }
                seen[k] = true;
            } else if name == RESELECTIONS {
                reselections = Some(count(&name, &cell)?);
            } else if name == STATUS {
                status = Some(match cell {
                    Cell::Status(s) => s,
                    _ => return Err("column `status`: not a status".into()),
                });
            } else if let Some(f) = name.strip_prefix(TASK) {
                tasks.push((f.to_string(), value(&cell)?));
            } else if let Some(j) = name.strip_prefix(SELECTED) {
                selected.push((j.to_string(), value(&cell)?));
            } else if let Some(j) = name.strip_prefix(START) {
                start.push((j.to_string(), value(&cell)?));
            } else {
                joints.push((name.clone(), value(&cell)?));
            }
        }
        if let Some(k) = seen.iter().position(|s| !s) {
            return Err(format!(
                "no column `{}` (a results file of `skillfield reach` has it)",
                FIXED[k]
            ));
        }
        let status = status.ok_or("no column `status`")?;
        let per_joint = |prefix: &str, v: Vec<(String, f64)>| -> Result<Vec<f64>, String> {
            let names: Vec<&String> = joints.iter().map(|(j, _)| j).collect();
            let got: Vec<&String> = v.iter().map(|(j, _)| j).collect();
            if names != got {
                return Err(format!(
                    "the `{prefix}*` columns name joints {got:?}, the posture columns {names:?}"
                ));
            }
            Ok(v.into_iter().map(|(_, x)| x).collect())
        };
        let selected = per_joint(SELECTED, selected)?;
        let start = per_joint(START, start)?;
        let f = |name: &str| fixed[FIXED.iter().position(|x| *x == name).unwrap_or(0)];
        Ok(Self {
            target: [f("target_x"), f("target_y"), f("target_z")],
            tasks,
            hand: [f("hand_x"), f("hand_y"), f("hand_z")],
            error_m: f("error_m"),
            status,
            cycles: cycles.unwrap_or(0),
            reselections: reselections.unwrap_or(0),
            set_unix_s: f("set_unix_s"),
            seconds: f("seconds"),
            arrived_s: f("arrived_s"),
            first_command_s: f("first_command_s"),
            joints,
            selected,
            start,
        })
    }

    /// The final posture's angles (rad), in chain order.
    pub fn posture(&self) -> Vec<f64> {
        self.joints.iter().map(|(_, v)| *v).collect()
    }

    /// The target of task field `field`, if the row has one.
    pub fn task(&self, field: &str) -> Option<f64> {
        self.tasks.iter().find(|(f, _)| f == field).map(|(_, v)| *v)
    }

    /// The final angle of joint `joint`, if the robot has one of that name.
    pub fn joint(&self, joint: &str) -> Option<f64> {
        self.joints
            .iter()
            .find(|(j, _)| j == joint)
            .map(|(_, v)| *v)
    }
}

/// A map from the column names to the values (numbers, the status as its name): a row as a
/// program (or `serde_json`) sees it. NaN becomes what the format makes of it (`null` in JSON).
impl Serialize for ReachRow {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let cells = self.cells();
        let mut m = s.serialize_map(Some(cells.len()))?;
        for (c, v) in &cells {
            m.serialize_entry(c, v)?;
        }
        m.end()
    }
}

/// A cell as it comes from a self-describing format: `null` stands for NaN.
#[derive(Deserialize)]
#[serde(untagged)]
enum AnyCell {
    Count(u64),
    Num(f64),
    Text(String),
    Null(()),
}

/// Read from a map in column order (the joints' order is the order of their entries; a
/// format that sorts its maps' keys sorts the joints too).
impl<'de> Deserialize<'de> for ReachRow {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Rows;
        impl<'de> Visitor<'de> for Rows {
            type Value = ReachRow;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a map from `reach`'s column names to values")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<ReachRow, A::Error> {
                let mut cells = Vec::new();
                while let Some((k, v)) = map.next_entry::<String, AnyCell>()? {
                    let cell = match (k.as_str(), v) {
                        (STATUS, AnyCell::Text(t)) => t.parse().map(Cell::Status),
                        ("cycles", AnyCell::Count(n)) => Ok(Cell::Count(n)),
                        (_, AnyCell::Count(n)) => Ok(Cell::Num(n as f64)),
                        (_, AnyCell::Num(x)) => Ok(Cell::Num(x)),
                        (_, AnyCell::Null(())) => Ok(Cell::Num(f64::NAN)),
                        (c, AnyCell::Text(t)) => {
                            Err(format!("column `{c}`: `{t}` is not a number"))
                        }
                    };
                    cells.push(cell.map(|c| (k, c)));
                }
                ReachRow::assemble(cells.into_iter()).map_err(de::Error::custom)
            }
        }
        d.deserialize_map(Rows)
    }
}

/// Writes `rows` as one CSV file (atomically: a temporary file, then a rename). Every row
/// must have the same columns. Numbers are written so that they read back exactly.
pub fn write_csv(path: &Path, rows: &[ReachRow]) -> Result<(), RowError> {
    let Some(first) = rows.first() else {
        return Err(RowError::Shape(format!(
            "{}: no rows to write",
            path.display()
        )));
    };
    let header = first.columns();
    for r in rows {
        r.check()?;
        if r.columns() != header {
            return Err(RowError::Shape(format!(
                "{}: the rows have different columns ({} and {})",
                path.display(),
                header.join(","),
                r.columns().join(",")
            )));
        }
    }
    skillfield_skill::atomic::write_atomic(path, |w| {
        let mut out = csv::Writer::from_writer(w);
        out.write_record(&header)?;
        for r in rows {
            out.write_record(r.cells().iter().map(|(_, c)| match c {
                Cell::Num(v) => format!("{v:?}"),
                Cell::Count(v) => v.to_string(),
                Cell::Status(s) => s.as_str().to_string(),
            }))?;
        }
        out.flush()
    })
    .map_err(|source| RowError::Io {
        path: path.to_path_buf(),
        what: "cannot write",
        source,
    })
}

/// Reads a CSV file that `reach` wrote (or [`write_csv`]), naming the file, line and column
/// of anything wrong.
pub fn read_csv(path: &Path) -> Result<Vec<ReachRow>, RowError> {
    let csv_err = |source| RowError::Csv {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(|source| RowError::Io {
        path: path.to_path_buf(),
        what: "cannot read",
        source,
    })?;
    let mut r = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(file);
    let header: Vec<String> = r
        .headers()
        .map_err(csv_err)?
        .iter()
        .map(String::from)
        .collect();
    let mut rows = Vec::new();
    for rec in r.records() {
        let rec = rec.map_err(csv_err)?;
        let line = rec.position().map_or(0, csv::Position::line);
        let cells: Vec<(&str, &str)> = header.iter().map(String::as_str).zip(rec.iter()).collect();
        let row = ReachRow::from_text(&cells).map_err(|message| RowError::Content {
            path: path.to_path_buf(),
            line,
            message,
        })?;
        rows.push(row);
    }
    if rows.is_empty()
        && let Some(c) = FIXED
            .iter()
            .chain(&[STATUS])
            .find(|c| !header.iter().any(|h| h == *c))
    {
        return Err(RowError::Content {
            path: path.to_path_buf(),
            line: 1,
            message: format!("no column `{c}` (a results file of `skillfield reach` has it)"),
        });
    }
    Ok(rows)
}
