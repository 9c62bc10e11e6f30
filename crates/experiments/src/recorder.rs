//! A recorder run beside a reach run, as a process of its own.

use anyhow::Result;
use std::path::Path;
use std::process::{Child, Command};

/// A recorder of `namespace` into `file`, run as a process of its own (`reach --record`,
/// `demo --record`): [`Recorder::finish`] stops it with SIGTERM and waits for the file.
pub struct Recorder {
    child: Option<Child>,
    file: std::path::PathBuf,
}

impl Recorder {
    /// Starts `skillfield record --namespace NAMESPACE --out FILE`.
    pub fn start(namespace: &str, file: &Path, system: Option<&Path>) -> Result<Self> {
        let mut c = Command::new(skillfield_launch::skillfield_exe()?);
        c.args(["record", "--namespace", namespace, "--out"])
            .arg(file)
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null());
        if let Some(s) = system {
            c.arg("--system").arg(s);
        }
        let child = c.spawn()?;
        Ok(Self {
            child: Some(child),
            file: file.to_path_buf(),
        })
    }

    /// Stops the recorder (SIGTERM) and waits until it closed the file.
    pub fn finish(mut self) -> Result<std::path::PathBuf> {
        if let Some(mut c) = self.child.take() {
            skillfield_launch::sigterm(c.id());
            let status = c.wait()?;
            anyhow::ensure!(
                status.success(),
                "the recorder of {} ended with {status}",
                self.file.display()
            );
        }
        Ok(self.file.clone())
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            skillfield_launch::sigterm(c.id());
            let _ = c.wait();
        }
    }
}
