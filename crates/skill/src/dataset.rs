//! Datasets: numeric CSV tables with a header row (babbling output, joint tables).

use crate::atomic::write_atomic;
use crate::error::DataError;
use std::io::{Read, Write};
use std::path::Path;

/// A table of finite numbers with named columns, stored row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    columns: Vec<String>,
    values: Vec<f64>,
    source: String,
}

impl Dataset {
    /// An empty dataset with `columns`; `source` names it in errors.
    pub fn new(columns: Vec<String>, source: impl Into<String>) -> Self {
        Self {
            columns,
            values: Vec::new(),
            source: source.into(),
        }
    }

    /// Reads a CSV file: a header of column names, then one row of numbers per line.
    pub fn read_csv(path: &Path) -> Result<Self, DataError> {
        let file = path.display().to_string();
        let f = std::fs::File::open(path).map_err(|source| DataError::Read {
            file: file.clone(),
            source,
        })?;
        Self::from_reader(std::io::BufReader::new(f), &file)
    }

    /// Reads CSV from `reader`; `source` names it in errors (a file name, or "stdin").
    pub fn from_reader(reader: impl Read, source: &str) -> Result<Self, DataError> {
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .trim(csv::Trim::All)
            .comment(Some(b'#'))
            .from_reader(reader);
        let csv_err = |e: csv::Error| DataError::Csv {
            file: source.to_string(),
            line: e.position().map_or(0, |p| p.line()),
            message: e.to_string(),
        };
        let header = rdr.headers().map_err(csv_err)?.clone();
        let columns: Vec<String> = header.iter().map(str::to_string).collect();
        if columns.is_empty() || columns.iter().any(String::is_empty) {
            return Err(DataError::BadHeader {
                file: source.to_string(),
                header: columns.join(","),
            });
        }
        for (k, c) in columns.iter().enumerate() {
            if columns[..k].contains(c) {
                return Err(DataError::DuplicateColumn {
                    file: source.to_string(),
                    column: c.clone(),
                });
            }
        }
        let mut data = Self::new(columns, source);
        let mut record = csv::StringRecord::new();
        loop {
            match rdr.read_record(&mut record) {
                Ok(false) => break,
                Ok(true) => {}
                Err(e) => {
                    // csv reports a row of the wrong length as an error with its line.
                    return Err(match e.kind() {
                        csv::ErrorKind::UnequalLengths {
                            pos,
                            expected_len,
                            len,
                            ..
                        } => DataError::RowLength {
                            file: source.to_string(),
                            line: pos.as_ref().map_or(0, |p| p.line()),
                            expected: *expected_len as usize,
                            got: *len as usize,
                        },
                        _ => csv_err(e),
                    });
                }
            }
            let line = record.position().map_or(0, |p| p.line());
            for (text, column) in record.iter().zip(&data.columns) {
                let v: f64 = text.parse().map_err(|_| DataError::NotANumber {
                    file: source.to_string(),
                    line,
                    column: column.clone(),
                    text: text.to_string(),
                })?;
                if !v.is_finite() {
                    return Err(DataError::NotFinite {
                        file: source.to_string(),
                        line,
                        column: column.clone(),
                        value: v,
                    });
                }
                data.values.push(v);
            }
        }
        Ok(data)
    }

    /// Where the data came from (for errors).
    pub fn source(&self) -> &str {
        &self.source
    }
    /// Column names.
    pub fn columns(&self) -> &[String] {
        &self.columns
    }
    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.values.len() / self.columns.len().max(1)
    }
    /// Row `i`.
    pub fn row(&self, i: usize) -> &[f64] {
        let n = self.columns.len();
        &self.values[i * n..(i + 1) * n]
    }
    /// Index of column `name`.
    pub fn column_index(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }
    /// Index of column `name`, or an error naming the data and the column.
    pub fn require_column(&self, name: &str) -> Result<usize, DataError> {
        self.column_index(name)
            .ok_or_else(|| DataError::MissingColumn {
                file: self.source.clone(),
                column: name.to_string(),
                have: self.columns.join(","),
            })
    }
    /// Smallest and largest value of column `k`.
    pub fn column_range(&self, k: usize) -> Option<(f64, f64)> {
        (0..self.rows())
            .map(|i| self.row(i)[k])
            .fold(None, |acc, v| {
                Some(acc.map_or((v, v), |(lo, hi): (f64, f64)| (lo.min(v), hi.max(v))))
            })
    }
    /// Appends a row (one value per column).
    pub fn push_row(&mut self, row: &[f64]) {
        assert_eq!(row.len(), self.columns.len(), "row length");
        self.values.extend_from_slice(row);
    }

    /// Writes the table as CSV; numbers in Rust's shortest exact form (they read back
    /// bit-identical).
    pub fn write_csv(&self, mut w: impl Write) -> std::io::Result<()> {
        writeln!(w, "{}", self.columns.join(","))?;
        let mut line = String::new();
        for i in 0..self.rows() {
            line.clear();
            for (k, v) in self.row(i).iter().enumerate() {
                if k > 0 {
                    line.push(',');
                }
                line.push_str(&format!("{v:?}"));
            }
            writeln!(w, "{line}")?;
        }
        Ok(())
    }

    /// Writes the CSV to `path` atomically: a temporary file, then a rename.
    pub fn write_csv_atomic(&self, path: &Path) -> Result<(), DataError> {
        write_atomic(path, |w| self.write_csv(w)).map_err(|source| DataError::Write {
            file: path.display().to_string(),
            source,
        })
    }

    /// A stable 64-bit content hash (FNV-1a over the columns and the values' bits): equal
    /// data gives equal hashes in every build, so a trained skill can tell its data changed.
    pub fn content_hash(&self) -> u64 {
        let mut h: u64 = crate::FNV_OFFSET;
        let mut eat = |bytes: &[u8]| h = crate::fnv1a(bytes, h);
        for c in &self.columns {
            eat(&(c.len() as u64).to_le_bytes());
            eat(c.as_bytes());
        }
        for v in &self.values {
            eat(&v.to_bits().to_le_bytes());
        }
        h
    }
}
