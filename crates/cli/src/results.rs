//! CSV files read back as text cells: `reach`'s results (which hold a status column) and
//! targets, with errors naming the file, line and column.

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// A CSV with a header (a results CSV written by `reach`, a targets CSV), read as text.
pub(crate) struct Results {
    pub(crate) path: PathBuf,
    pub(crate) header: Vec<String>,
    pub(crate) rows: Vec<Vec<String>>,
}

impl Results {
    pub(crate) fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        let mut lines = text.lines();
        let header: Vec<String> = lines
            .next()
            .with_context(|| format!("{}: empty", path.display()))?
            .split(',')
            .map(String::from)
            .collect();
        let rows = lines
            .map(|l| l.split(',').map(String::from).collect())
            .collect();
        Ok(Self {
            path: path.to_path_buf(),
            header,
            rows,
        })
    }
    pub(crate) fn col(&self, name: &str) -> Result<usize> {
        self.header
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("{}: no column `{name}`", self.path.display()))
    }
    /// The text of column `col` in data row `row` (line `row + 2` of the file).
    pub(crate) fn cell(&self, row: usize, col: usize) -> Result<&str> {
        self.rows[row]
            .get(col)
            .map(String::as_str)
            .with_context(|| {
                format!(
                    "{}: line {} has no column {}",
                    self.path.display(),
                    row + 2,
                    col + 1
                )
            })
    }
    pub(crate) fn num_at(&self, row: usize, col: usize) -> Result<f64> {
        let v = self.cell(row, col)?;
        v.parse().with_context(|| {
            format!(
                "{}: line {}: `{}` ({v}) is not a number",
                self.path.display(),
                row + 2,
                self.header[col]
            )
        })
    }
    pub(crate) fn num(&self, row: usize, name: &str) -> Result<f64> {
        self.num_at(row, self.col(name)?)
    }
}

impl Results {
    /// The value of the last column named `name` in data row `row`: in `reach`'s results a
    /// task column (Exp. 1's `shoulder_roll` target) comes before the reached joint of the
    /// same name.
    pub(crate) fn num_last(&self, row: usize, name: &str) -> Result<f64> {
        let col = self
            .header
            .iter()
            .rposition(|h| h == name)
            .with_context(|| format!("{}: no column `{name}`", self.path.display()))?;
        self.num_at(row, col)
    }

    /// Whether the file has column `name`.
    pub(crate) fn has(&self, name: &str) -> bool {
        self.header.iter().any(|h| h == name)
    }
}
