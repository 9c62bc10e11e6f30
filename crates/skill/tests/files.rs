//! Skill specs, datasets and skill files: round trips and every kind of bad input.
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

use skillfield_skill::{DataError, Dataset, FileError, SkillError, SkillSpec, file, train};

const SPEC: &str = r#"
name = "planar"
motor = "joints"
[[field]]
name = "joints"
columns = ["q1", "q2"]
units = [15, 15]
sigma = 0.65
cutoff = 0.01
range = [[-1.5, 1.5], [0.0, 2.5]]
[[field]]
name = "hand"
columns = ["x", "y"]
units = [21, 21]
sigma = 0.65
cutoff = 0.01
"#;

/// A planar 2-link arm dataset (the test plays the robot).
fn data() -> Dataset {
    let mut d = Dataset::new(
        ["q1", "q2", "x", "y", "unused"].map(String::from).to_vec(),
        "planar.csv",
    );
    for i in 0..40 {
        for k in 0..40 {
            let q1 = -1.5 + 3.0 * i as f64 / 39.0;
            let q2 = 2.5 * k as f64 / 39.0;
            let x = q1.cos() + 0.8 * (q1 + q2).cos();
            let y = q1.sin() + 0.8 * (q1 + q2).sin();
            d.push_row(&[q1, q2, x, y, 7.0]);
        }
    }
    d
}

fn trained() -> skillfield_skill::Skill {
    let spec = SkillSpec::from_toml_str(SPEC, "planar.toml").unwrap();
    train(&spec, SPEC, "planar.toml", &data(), &|_, _| {})
        .unwrap()
        .0
}

/// The weights of a skill kept as weights.
fn w(skill: &skillfield_skill::Skill) -> &skillfield_sigmapi::Weights {
    skill.net.weights().unwrap().weights()
}

#[test]
fn a_skill_file_round_trips_exactly() {
    let skill = trained();
    assert_eq!(
        skill.net.weights().unwrap().options().row_field,
        1,
        "default index: the first non-motor field"
    );
    let bytes = file::to_bytes(&skill);
    let back = file::from_bytes(&bytes, "mem.skill").unwrap();
    assert_eq!(back.meta, skill.meta);
    assert_eq!(back.net.fields(), skill.net.fields());
    assert_eq!(w(&back), w(&skill));
    assert_eq!(back.meta.samples, 1600);
    assert_eq!(back.meta.data_hash, data().content_hash());
    // Queries by name work on the loaded skill.
    let a = back.query(&[("hand", &[1.0, 0.9])], "joints").unwrap();
    assert!(a.iter().any(|&v| v > 0.5));
}

#[test]
fn csv_round_trips_bit_identical_and_hash_tracks_content() {
    let d = data();
    let mut buf = Vec::new();
    d.write_csv(&mut buf).unwrap();
    let back = Dataset::from_reader(buf.as_slice(), "mem.csv").unwrap();
    assert_eq!(back.columns(), d.columns());
    assert_eq!(back.rows(), d.rows());
    for i in 0..d.rows() {
        assert_eq!(back.row(i), d.row(i));
    }
    assert_eq!(back.content_hash(), d.content_hash());
    let mut other = d.clone();
    other.push_row(&[0.0; 5]);
    assert_ne!(other.content_hash(), d.content_hash());
}

fn bad_file(bytes: &[u8]) -> FileError {
    file::from_bytes(bytes, "x.skill").unwrap_err()
}

#[test]
fn damaged_skill_files_are_refused_with_the_reason() {
    let good = file::to_bytes(&trained());
    let e = bad_file(b"PK\x03\x04 not a skill");
    assert!(matches!(e, FileError::NotASkillFile { .. }), "{e}");
    assert!(e.to_string().contains("x.skill"));

    let e = bad_file(&good[..good.len() - 100]);
    assert!(matches!(e, FileError::Truncated { .. }), "{e}");
    assert!(e.to_string().contains("truncated"));
    let e = bad_file(&good[..15]);
    assert!(matches!(e, FileError::Truncated { .. }), "{e}");

    let mut flipped = good.clone();
    let mid = good.len() / 2;
    flipped[mid] ^= 0x40;
    let e = bad_file(&flipped);
    assert!(matches!(e, FileError::Checksum { .. }), "{e}");
    assert!(e.to_string().contains("corrupted"));

    let mut newer = good.clone();
    newer[8..12].copy_from_slice(&(file::FORMAT_VERSION + 1).to_le_bytes());
    let e = bad_file(&newer);
    assert!(
        matches!(e, FileError::NewerVersion { version, supported, .. } if version == file::FORMAT_VERSION + 1 && supported == file::FORMAT_VERSION),
        "{e}"
    );
}

#[test]
fn bad_specs_name_the_file_and_the_problem() {
    let cases = [
        (
            SPEC.replace("motor = \"joints\"", "motor = \"arm\""),
            "motor field `arm`",
        ),
        (
            SPEC.replace("units = [21, 21]", "units = [21]"),
            "2 columns but 1 unit counts",
        ),
        (
            SPEC.replace("name = \"hand\"", "name = \"joints\""),
            "two fields are named `joints`",
        ),
        (
            SPEC.replacen("cutoff = 0.01\n", "", 1),
            "missing field `cutoff`",
        ),
        (format!("{SPEC}\nbogus = 1\n"), "unknown field `bogus`"),
        (
            SPEC.replace("[[field]]\nname = \"hand\"", "[field]\nname = \"hand\""),
            "TOML parse error",
        ),
    ];
    for (text, want) in cases {
        match SkillSpec::from_toml_str(&text, "spec.toml") {
            Ok(_) => panic!("accepted a spec with: {want}"),
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.starts_with("spec.toml"), "{msg}");
                assert!(msg.contains(want), "expected `{want}` in: {msg}");
            }
        }
    }
}

#[test]
fn a_spec_naming_a_column_the_data_lacks_is_refused() {
    let text = SPEC.replace("\"x\", \"y\"", "\"x\", \"hand_y\"");
    let spec = SkillSpec::from_toml_str(&text, "planar.toml").unwrap();
    let e = train(&spec, &text, "planar.toml", &data(), &|_, _| {}).unwrap_err();
    assert!(matches!(e, SkillError::SpecVsData { .. }), "{e}");
    let msg = e.to_string();
    for part in ["planar.toml", "`hand`", "`hand_y`", "planar.csv"] {
        assert!(msg.contains(part), "{part} missing in: {msg}");
    }
    // A constant column cannot give a range.
    let text = SPEC.replace("\"x\", \"y\"", "\"x\", \"unused\"");
    let spec = SkillSpec::from_toml_str(&text, "planar.toml").unwrap();
    let e = train(&spec, &text, "planar.toml", &data(), &|_, _| {}).unwrap_err();
    assert!(e.to_string().contains("constant"), "{e}");
}

fn read(text: &str) -> DataError {
    Dataset::from_reader(text.as_bytes(), "d.csv").unwrap_err()
}

#[test]
fn bad_csv_names_the_line() {
    let e = read("a,b\n1,2\n3\n");
    assert!(matches!(e, DataError::RowLength { line: 3, .. }), "{e}");
    assert!(e.to_string().starts_with("d.csv: line 3"), "{e}");
    let e = read("a,b\n1,2\n3,x\n");
    assert!(
        e.to_string()
            .contains("line 3, column `b`: `x` is not a number"),
        "{e}"
    );
    let e = read("a,b\n1,nan\n");
    assert!(
        e.to_string()
            .contains("line 2, column `b`: NaN is not finite"),
        "{e}"
    );
    let e = read("a,b\n1,inf\n");
    assert!(matches!(e, DataError::NotFinite { line: 2, .. }), "{e}");
    let e = read("a,a\n1,2\n");
    assert!(matches!(e, DataError::DuplicateColumn { .. }), "{e}");
    let e = read("a,,b\n1,2,3\n");
    assert!(matches!(e, DataError::BadHeader { .. }), "{e}");
}

/// A version-1 file (bincode throughout; `tests/data/planar_v1.skill`, written by the version-1
/// writer from this file's `SPEC` and `data()`) still reads, to the same network; the current
/// version writes the weights as raw arrays and reads them back exactly.
#[test]
fn a_version_1_file_still_reads_to_the_same_network() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/planar_v1.skill");
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(
        &bytes[8..12],
        &1u32.to_le_bytes(),
        "the fixture is version 1"
    );
    let old = file::load(&path).unwrap();
    let new = trained();
    assert_eq!(old.net.fields(), new.net.fields());
    assert_eq!(w(&old), w(&new));
    let again = file::from_bytes(&file::to_bytes(&old), "v2.skill").unwrap();
    assert_eq!(w(&again), w(&new));
    assert_eq!(again.meta, old.meta);
}

/// Sizes in a version-2 payload that do not add up are refused before anything is allocated
/// from them (a corrupted size is caught by the checksum).
#[test]
fn a_damaged_size_is_refused_without_allocating() {
    let good = file::to_bytes(&trained());
    assert_eq!(
        &good[8..12],
        &2u32.to_le_bytes(),
        "weights are written as version 2"
    );
    // The `nnz` size (the fourth u64 of the payload) made huge.
    let mut bad = good.clone();
    bad[24 + 24..24 + 32].copy_from_slice(&u64::MAX.to_le_bytes());
    let e = bad_file(&bad);
    assert!(matches!(e, FileError::Checksum { .. }), "{e}");
}

/// A skill kept as its samples (`storage = "samples"`): trained, written as version 3, read
/// back to the same samples and the same answers; its payload damaged or cut is refused naming
/// the file.
#[test]
fn a_skill_kept_as_samples_round_trips_and_answers_as_the_weights() {
    let text = SPEC.replace(
        "motor = \"joints\"",
        "motor = \"joints\"\nstorage = \"samples\"",
    );
    let spec = SkillSpec::from_toml_str(&text, "planar_samples.toml").unwrap();
    assert_eq!(spec.storage, skillfield_skill::Storage::Samples);
    let (skill, report) = train(&spec, &text, "planar_samples.toml", &data(), &|_, _| {}).unwrap();
    assert_eq!(report.samples, 1600);
    let store = skill.net.sample_store().unwrap();
    assert_eq!(store.samples(), 1600);
    let bytes = file::to_bytes(&skill);
    assert_eq!(&bytes[8..12], &3u32.to_le_bytes(), "written as version 3");
    let back = file::from_bytes(&bytes, "mem.skill").unwrap();
    assert_eq!(back.meta, skill.meta);
    assert_eq!(back.net.fields(), skill.net.fields());
    assert_eq!(back.net.sample_store().unwrap().values(), store.values());
    // Nearly the answers of the weights trained on the f64 data (the store keeps f32; bit for
    // bit equality with weights trained on the stored samples is sigmapi's test).
    let weights = trained();
    for target in [[1.0, 0.9], [0.2, 1.5], [-0.5, 1.1]] {
        let a = back.query(&[("hand", &target)], "joints").unwrap();
        let b = weights.query(&[("hand", &target)], "joints").unwrap();
        assert!(a.iter().any(|&v| v > 0.5), "{target:?} answered");
        let differ = a
            .iter()
            .zip(&b)
            .filter(|(x, y)| (*x - *y).abs() > 1e-6)
            .count();
        assert!(differ * 100 <= a.len(), "{target:?}: {differ} units differ");
    }
    // Cut short, or a size changed: refused, naming the file.
    let e = file::from_bytes(&bytes[..bytes.len() - 4], "cut.skill").unwrap_err();
    assert!(matches!(e, FileError::Truncated { .. }), "{e}");
    let mut bad = bytes.clone();
    bad[24 + 8] ^= 1; // the count of sample values
    let e = file::from_bytes(&bad, "sizes.skill").unwrap_err();
    assert!(e.to_string().contains("sizes.skill"), "{e}");
    // Samples need exactly two fields.
    let three = format!(
        "{text}\n[[field]]\nname = \"u\"\ncolumns = [\"unused\"]\nunits = [3]\nsigma = 0.65\ncutoff = 0.01\n"
    );
    let e = SkillSpec::from_toml_str(&three, "three.toml").unwrap_err();
    assert!(e.to_string().contains("exactly 2 fields"), "{e}");
}
