//! The task table the arbiter owns: requests are checked and applied here.

use skillfield_bus::{MAX_TASKS, Task, TaskTable, name_str};

/// Why a task request was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum TaskRefusal {
    /// `len` exceeds the values a task holds.
    #[error("more values than a task holds")]
    TooManyValues,
    /// A value is NaN or infinite.
    #[error("a value is not finite")]
    NotFinite,
    /// A relation code this build does not know.
    #[error("unknown relation code")]
    UnknownRelation,
    /// An empty field name.
    #[error("no field name")]
    NoField,
    /// Every slot of the table is taken.
    #[error("the task table is full ({MAX_TASKS} tasks)")]
    Full,
}

/// The current tasks and whether they changed since they were last published.
#[derive(Debug, Clone)]
pub struct TaskBook {
    table: TaskTable,
    changed: bool,
}

impl Default for TaskBook {
    fn default() -> Self {
        Self::new()
    }
}

impl TaskBook {
    /// An empty table, to be published (as sequence number 1).
    pub fn new() -> Self {
        Self::with_origin(skillfield_bus::incarnation())
    }

    /// An empty table published under `origin` (the arbiter's incarnation).
    pub fn with_origin(origin: u64) -> Self {
        Self {
            table: TaskTable {
                origin,
                ..TaskTable::default()
            },
            changed: true,
        }
    }

    /// Checks and applies one request (set or clear the task on a field).
    pub fn apply(&mut self, req: &Task) -> Result<(), TaskRefusal> {
        let len = req.len as usize;
        if len > req.values.len() {
            return Err(TaskRefusal::TooManyValues);
        }
        if !req.values[..len].iter().all(|v| v.is_finite()) {
            return Err(TaskRefusal::NotFinite);
        }
        if req.relation.get().is_none() {
            return Err(TaskRefusal::UnknownRelation);
        }
        if name_str(&req.field).is_empty() {
            return Err(TaskRefusal::NoField);
        }
        let t = &mut self.table;
        let n = t.count as usize;
        let pos = t.tasks[..n].iter().position(|x| x.field == req.field);
        match (req.clear.get(), pos) {
            (true, Some(p)) => {
                t.tasks.copy_within(p + 1..n, p);
                t.tasks[n - 1] = Task::default();
                t.count -= 1;
            }
            (true, None) => {}
            (false, Some(p)) => t.tasks[p] = *req,
            (false, None) if n < MAX_TASKS => {
                t.tasks[n] = *req;
                t.count += 1;
            }
            (false, None) => return Err(TaskRefusal::Full),
        }
        // The id of the request just applied (ids of different requesters do not compare:
        // each is its pid and a counter, and pids wrap).
        t.last_request = req.request;
        self.changed = true;
        Ok(())
    }

    /// The table to publish if it changed since the last call (its sequence number counts
    /// the changes).
    pub fn take_update(&mut self) -> Option<TaskTable> {
        if !std::mem::take(&mut self.changed) {
            return None;
        }
        self.table.seq += 1;
        Some(self.table)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use skillfield_bus::{Relation, name};

    fn set(field: &str, v: &[f64], request: u64) -> Task {
        let mut t = Task {
            field: name(field).unwrap(),
            len: v.len() as u32,
            relation: Relation::Equal.into(),
            request,
            ..Task::default()
        };
        t.values[..v.len()].copy_from_slice(v);
        t
    }

    #[test]
    fn sets_replaces_clears_and_refuses() {
        let mut b = TaskBook::new();
        assert_eq!(
            b.take_update().unwrap().seq,
            1,
            "the empty table is published first"
        );
        assert!(b.take_update().is_none());
        b.apply(&set("hand", &[0.1, 0.2, 0.3], 5)).unwrap();
        b.apply(&set("roll", &[1.0], 6)).unwrap();
        b.apply(&set("hand", &[0.0, 0.0, 0.1], 7)).unwrap();
        let t = b.take_update().unwrap();
        assert_eq!((t.seq, t.count, t.last_request), (2, 2, 7));
        assert_eq!(t.task("hand").unwrap().values[2], 0.1);
        let clear = Task {
            clear: true.into(),
            ..set("hand", &[], 8)
        };
        b.apply(&clear).unwrap();
        let t = b.take_update().unwrap();
        assert_eq!((t.seq, t.count), (3, 1));
        assert!(t.task("hand").is_none() && t.task("roll").is_some());

        assert_eq!(b.apply(&set("", &[1.0], 9)), Err(TaskRefusal::NoField));
        assert_eq!(
            b.apply(&set("x", &[f64::NAN], 9)),
            Err(TaskRefusal::NotFinite)
        );
        let mut long = set("x", &[1.0], 9);
        long.len = 99;
        assert_eq!(b.apply(&long), Err(TaskRefusal::TooManyValues));
        for k in 0..MAX_TASKS - 1 {
            b.apply(&set(&format!("f{k}"), &[1.0], 10)).unwrap();
        }
        assert_eq!(
            b.apply(&set("one_more", &[1.0], 11)),
            Err(TaskRefusal::Full)
        );
        assert!(b.take_update().is_some());
        assert!(b.take_update().is_none(), "refusals change nothing");
    }
}
