//! `record`, `view` and `replay`: the running system in MCAP files and live over the Foxglove
//! WebSocket protocol (the work is done by `skillfield-recorder`).

use anyhow::Result;
use skillfield_recorder::{RecordArgs, ReplayArgs, ViewArgs};
use std::io::Write;
use std::path::Path;
use std::process::{Child, Command};

/// `skillfield record`.
pub fn record(args: &RecordArgs, out: &mut dyn Write) -> Result<()> {
    let r = skillfield_recorder::record(args)?;
    let messages: u64 = r.counts.values().sum();
    let mb = r.bytes as f64 / 1e6;
    writeln!(
        out,
        "recorded {messages} messages on {} topics in {:.1} s into {} ({mb:.1} MB, {:.1} MB per minute)",
        r.counts.len(),
        r.seconds,
        r.path.display(),
        if r.seconds > 0.0 {
            mb * 60.0 / r.seconds
        } else {
            0.0
        },
    )?;
    for (service, n) in &r.counts {
        writeln!(out, "  {service}: {n}")?;
    }
    Ok(())
}

/// `skillfield view`.
pub fn view(args: &ViewArgs, out: &mut dyn Write) -> Result<()> {
    let mut shown = Ok(());
    skillfield_recorder::view(args, |url| {
        shown = writeln!(
            out,
            "serving namespace `{}` at {url}\n\
             open it in Foxglove (Open connection > Foxglove WebSocket) or Lichtblick, with the layout config/foxglove/skillfield.json;\n\
             Foxglove in a browser: https://app.foxglove.dev/view?ds=foxglove-websocket&ds.url={url}\n\
             Ctrl-C stops",
            args.tap.namespace
        )
        .and_then(|()| out.flush());
    })?;
    Ok(shown?)
}

/// `skillfield replay`.
pub fn replay(args: &ReplayArgs, out: &mut dyn Write) -> Result<()> {
    let r = skillfield_recorder::replay(args)?;
    writeln!(
        out,
        "replayed {} messages on {} topics from {} into namespace `{}` in {:.1} s",
        r.messages(),
        r.counts.len(),
        args.file.display(),
        args.namespace,
        r.seconds
    )?;
    if let Some(why) = &r.truncated {
        writeln!(
            out,
            "{}: the file is truncated (a recorder that was killed?): replayed what it holds; it ends {why}",
            args.file.display()
        )?;
    }
    Ok(())
}

/// A recorder of `namespace` into `file`, run as a process of its own (`reach --record`,
/// `demo --record`): [`Recorder::finish`] stops it with SIGTERM and waits for the file.
pub(crate) struct Recorder {
    child: Option<Child>,
    file: std::path::PathBuf,
}

impl Recorder {
    /// Starts `skillfield record --namespace NAMESPACE --out FILE`.
    pub(crate) fn start(namespace: &str, file: &Path, system: Option<&Path>) -> Result<Self> {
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
    pub(crate) fn finish(mut self) -> Result<std::path::PathBuf> {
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
