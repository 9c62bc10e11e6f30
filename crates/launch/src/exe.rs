//! Finding the `skillfield` binary that runs the processes.

use anyhow::{Result, bail};
use std::ffi::OsString;
use std::path::{Path, PathBuf};

/// The `skillfield` binary to start processes with: `$SKILLFIELD_BIN` if set; this process
/// if it is `skillfield`; else a `skillfield` next to this process's executable or one folder
/// up (a test or bench binary of cargo lives in `target/<profile>/deps`); else the first on
/// `PATH`. Never this process blindly: a Python interpreter or a test binary is not
/// `skillfield`.
pub fn skillfield_exe() -> Result<PathBuf> {
    find(
        std::env::var_os("SKILLFIELD_BIN").map(PathBuf::from),
        std::env::current_exe().ok(),
        std::env::var_os("PATH"),
    )
}

/// [`skillfield_exe`] from its inputs: `$SKILLFIELD_BIN`, this process's executable, `PATH`.
fn find(env_bin: Option<PathBuf>, me: Option<PathBuf>, path: Option<OsString>) -> Result<PathBuf> {
    if let Some(p) = env_bin {
        if !is_file(&p) {
            bail!("$SKILLFIELD_BIN is {}, which is not a file", p.display());
        }
        return Ok(p);
    }
    if let Some(me) = &me {
        if me.file_name().is_some_and(|n| n == "skillfield") {
            return Ok(me.clone());
        }
        for dir in me.ancestors().skip(1).take(2) {
            let p = dir.join("skillfield");
            if is_file(&p) {
                return Ok(p);
            }
        }
    }
    if let Some(path) = path {
        for dir in std::env::split_paths(&path) {
            let p = dir.join("skillfield");
            if is_file(&p) {
                return Ok(p);
            }
        }
    }
    bail!(
        "cannot find the `skillfield` binary: not {}, not on PATH; install it (`cargo install --path crates/cli`) or set $SKILLFIELD_BIN",
        me.map_or("next to this program".to_string(), |m| format!(
            "next to {}",
            m.display()
        ))
    )
}

fn is_file(p: &Path) -> bool {
    p.metadata().is_ok_and(|m| m.is_file())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh folder with the given files (empty).
    fn tree(tag: &str, files: &[&str]) -> PathBuf {
        let root = std::env::temp_dir().join(format!("sf-exe-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        for f in files {
            let p = root.join(f);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(&p, b"").unwrap();
        }
        std::fs::create_dir_all(&root).unwrap();
        root
    }

    #[test]
    fn a_program_that_is_not_skillfield_finds_the_one_beside_it_or_on_path() {
        let t = tree(
            "beside",
            &[
                "release/skillfield",
                "release/deps/tests-1a2b",
                "bin/skillfield",
            ],
        );
        let test_binary = t.join("release/deps/tests-1a2b");
        // A cargo test binary: the skillfield one folder up, not itself.
        assert_eq!(
            find(None, Some(test_binary.clone()), None).unwrap(),
            t.join("release/skillfield")
        );
        // A Python interpreter elsewhere: the one on PATH.
        let python = t.join("py/python3");
        let path = std::env::join_paths([t.join("nothing"), t.join("bin")]).unwrap();
        assert_eq!(
            find(None, Some(python.clone()), Some(path)).unwrap(),
            t.join("bin/skillfield")
        );
        // skillfield itself.
        let me = t.join("bin/skillfield");
        assert_eq!(find(None, Some(me.clone()), None).unwrap(), me);
        // Nowhere: an error that says what to do.
        let e = find(None, Some(python), None).unwrap_err().to_string();
        assert!(
            e.contains("cannot find the `skillfield` binary") && e.contains("SKILLFIELD_BIN"),
            "{e}"
        );
    }

    #[test]
    fn skillfield_bin_wins_and_must_be_a_file() {
        let t = tree("env", &["custom/sf", "release/skillfield"]);
        let me = Some(t.join("release/deps/x"));
        assert_eq!(
            find(Some(t.join("custom/sf")), me.clone(), None).unwrap(),
            t.join("custom/sf")
        );
        let e = find(Some(t.join("custom/missing")), me, None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("$SKILLFIELD_BIN") && e.contains("missing"),
            "{e}"
        );
    }
}
