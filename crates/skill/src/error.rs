use thiserror::Error;

/// A dataset that cannot be read or written. Every variant names the file; row errors name
/// the line (1-based, the header is line 1).
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum DataError {
    /// The file cannot be opened or read.
    #[error("{file}: cannot read")]
    Read {
        /// The file.
        file: String,
        /// Why.
        source: std::io::Error,
    },
    /// Malformed CSV.
    #[error("{file}: line {line}: malformed CSV: {message}")]
    Csv {
        /// The file.
        file: String,
        /// Line number.
        line: u64,
        /// The parser's message.
        message: String,
    },
    /// A missing or empty header.
    #[error("{file}: line 1: bad header `{header}`: every column needs a name")]
    BadHeader {
        /// The file.
        file: String,
        /// The header as read.
        header: String,
    },
    /// Two columns with one name.
    #[error("{file}: line 1: column `{column}` appears twice")]
    DuplicateColumn {
        /// The file.
        file: String,
        /// The column.
        column: String,
    },
    /// A row with the wrong number of values.
    #[error("{file}: line {line}: {got} values, the header has {expected} columns")]
    RowLength {
        /// The file.
        file: String,
        /// Line number.
        line: u64,
        /// Columns in the header.
        expected: usize,
        /// Values in the row.
        got: usize,
    },
    /// A value that is not a number.
    #[error("{file}: line {line}, column `{column}`: `{text}` is not a number")]
    NotANumber {
        /// The file.
        file: String,
        /// Line number.
        line: u64,
        /// The column.
        column: String,
        /// The text found.
        text: String,
    },
    /// NaN or infinite.
    #[error("{file}: line {line}, column `{column}`: {value} is not finite")]
    NotFinite {
        /// The file.
        file: String,
        /// Line number.
        line: u64,
        /// The column.
        column: String,
        /// The value.
        value: f64,
    },
    /// A column that is needed but absent.
    #[error("{file}: no column `{column}` (the columns are {have})")]
    MissingColumn {
        /// The file.
        file: String,
        /// The missing column.
        column: String,
        /// The columns present.
        have: String,
    },
    /// The output cannot be written.
    #[error("{file}: cannot write")]
    Write {
        /// The file.
        file: String,
        /// Why.
        source: std::io::Error,
    },
}

/// A skill spec (TOML) that cannot be read or does not describe a skill. Every variant names
/// the spec file.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum SpecError {
    /// The file cannot be read.
    #[error("{file}: cannot read")]
    Read {
        /// The file.
        file: String,
        /// Why.
        source: std::io::Error,
    },
    /// The TOML does not parse or does not match the spec format (with line and column).
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: String,
        /// The parser's message.
        message: String,
    },
    /// Parsed, but not a usable skill.
    #[error("{file}: {what}")]
    Invalid {
        /// The file.
        file: String,
        /// What is wrong.
        what: String,
    },
}

/// Training or querying a skill failed.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum SkillError {
    /// The spec does not fit the data (a column it names is missing, a range cannot be
    /// taken from the data, ...).
    #[error("{spec}: field `{field}`: {what}")]
    SpecVsData {
        /// The spec file.
        spec: String,
        /// The field.
        field: String,
        /// What is wrong.
        what: String,
    },
    /// A field spec is invalid (bad range, too few units, ...).
    #[error("{spec}")]
    Field {
        /// The spec file.
        spec: String,
        /// Why.
        source: skillfield_population::SpecError,
    },
    /// The dataset is unusable.
    #[error(transparent)]
    Data(#[from] DataError),
    /// The network refused the request.
    #[error("skill `{skill}`")]
    Net {
        /// The skill.
        skill: String,
        /// Why.
        source: skillfield_sigmapi::NetError,
    },
    /// A query names a field the skill does not have.
    #[error("skill `{skill}` has no field `{field}` (its fields are {have})")]
    NoSuchField {
        /// The skill.
        skill: String,
        /// The name given.
        field: String,
        /// The fields it has.
        have: String,
    },
    /// A value that cannot be encoded on its field.
    #[error("skill `{skill}`")]
    Encode {
        /// The skill.
        skill: String,
        /// Why.
        source: skillfield_population::EncodeError,
    },
    /// A value given to [`crate::refine::step`] has the wrong length or is not finite.
    #[error("skill `{skill}`: refine: `{argument}`")]
    RefineInput {
        /// The skill.
        skill: String,
        /// Which argument (`target`, `observed` or `posture`).
        argument: &'static str,
        /// Why.
        source: skillfield_population::EncodeError,
    },
    /// [`crate::refine::RefineOptions`] that cannot be used.
    #[error("refine options: {what}")]
    RefineOptions {
        /// What is wrong.
        what: String,
    },
    /// A task field index that is out of range or names the motor field.
    #[error("skill `{skill}`: task field {index}: {why}")]
    TaskField {
        /// The skill.
        skill: String,
        /// The index given.
        index: usize,
        /// Why it cannot be used.
        why: String,
    },
}

/// A skill file that cannot be read or written. Every variant names the file.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum FileError {
    /// The file cannot be read.
    #[error("{file}: cannot read")]
    Read {
        /// The file.
        file: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file cannot be written.
    #[error("{file}: cannot write")]
    Write {
        /// The file.
        file: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file does not start with the skill-file magic number.
    #[error("{file}: not a skillfield skill file (bad magic number)")]
    NotASkillFile {
        /// The file.
        file: String,
    },
    /// Written by a newer skillfield.
    #[error(
        "{file}: skill-file format version {version} is newer than this build reads (up to {supported}); use a newer skillfield or retrain"
    )]
    NewerVersion {
        /// The file.
        file: String,
        /// Version in the file.
        version: u32,
        /// Newest version this build reads.
        supported: u32,
    },
    /// Shorter (or longer) than its header says.
    #[error("{file}: truncated or padded: the header announces {expected} bytes, {got} follow")]
    Truncated {
        /// The file.
        file: String,
        /// Bytes announced.
        expected: u64,
        /// Bytes present.
        got: u64,
    },
    /// The checksum does not match: the file is corrupted.
    #[error("{file}: corrupted: checksum {found:08x} does not match the stored {stored:08x}")]
    Checksum {
        /// The file.
        file: String,
        /// Checksum stored in the header.
        stored: u32,
        /// Checksum of the bytes found.
        found: u32,
    },
    /// The payload does not decode, or decodes to an inconsistent skill.
    #[error("{file}: invalid skill data: {message}")]
    Invalid {
        /// The file.
        file: String,
        /// What is wrong.
        message: String,
    },
}
