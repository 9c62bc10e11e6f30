//! Asking the namespace's launcher to start or stop a skill.

use anyhow::{Context, Result, bail};
use skillfield_bus::process::ProcessId;
use skillfield_bus::{Bus, LaunchAction, LaunchReply, LaunchRequest, SystemInfo, name};
use skillfield_system::SkillEntry;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The report of the launcher of the namespace, if one runs (it publishes every 100 ms with
/// history 1; a report of a launcher that is gone does not count).
pub fn launcher_info(bus: &Bus) -> Result<Option<SystemInfo>> {
    let sub = bus.subscriber::<SystemInfo>()?;
    let deadline = Instant::now() + Duration::from_millis(300);
    while Instant::now() < deadline {
        if let Some(i) = sub.latest()? {
            let l = ProcessId {
                pid: i.launcher_pid,
                start: i.launcher_start,
            };
            return Ok(l.alive().then_some(i));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(None)
}

/// A skill the launcher started.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Started {
    /// Its pid.
    pub pid: u32,
    /// The launcher's pid.
    pub launcher_pid: u32,
    /// Its log file.
    pub log: PathBuf,
}

fn request(
    bus: &Bus,
    action: LaunchAction,
    skill: &str,
    text: &str,
    timeout: Duration,
) -> Result<LaunchReply> {
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    let id = (u64::from(std::process::id()) << 32)
        | COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let mut req = LaunchRequest {
        request: id,
        action: action.into(),
        name: name(skill).with_context(|| format!("skill name `{skill}` is too long"))?,
        ..LaunchRequest::default()
    };
    if !req.set_text(text) {
        bail!(
            "the request for skill `{skill}` is {} bytes, more than a request holds ({})",
            text.len(),
            skillfield_bus::REQUEST_TEXT_LEN
        );
    }
    let out = bus.publisher::<LaunchRequest>()?;
    let replies = bus.subscriber::<LaunchReply>()?;
    let deadline = Instant::now() + timeout;
    let mut sent = false;
    while Instant::now() < deadline {
        // Connections are made lazily: send until the launcher is connected.
        if !sent || out.subscribers() == 0 {
            sent = out.send(req)? > 0;
        }
        while let Some(r) = replies.next()? {
            if r.request == id {
                return Ok(r);
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    bail!(
        "the launcher did not answer within {} s",
        timeout.as_secs_f64()
    )
}

/// Asks the launcher to start `entry` (its `file` must name a trained skill file; a relative
/// path counts from this process's folder) and supervise it like the system's own skills.
/// An error carries the launcher's reason.
pub fn request_start(bus: &Bus, entry: &SkillEntry, timeout: Duration) -> Result<Started> {
    let mut e = entry.clone();
    e.file = e.file.map(|f| std::path::absolute(&f).unwrap_or(f));
    let text = e.to_toml().context("writing the skill as TOML")?;
    let r = request(bus, LaunchAction::Start, &e.name, &text, timeout)?;
    let msg = r.text().unwrap_or_default().to_string();
    if !r.ok.get() {
        bail!("the launcher (pid {}) refused: {msg}", r.launcher_pid);
    }
    Ok(Started {
        pid: r.pid,
        launcher_pid: r.launcher_pid,
        log: PathBuf::from(msg),
    })
}

/// Asks the launcher to stop skill `skill` and not start it again: `Ok(true)` if it
/// supervises that skill (it is then sent SIGTERM), `Ok(false)` if it does not (e.g. a skill
/// on another host, or started without the launcher).
pub fn request_stop(bus: &Bus, skill: &str, timeout: Duration) -> Result<bool> {
    let r = request(bus, LaunchAction::Stop, skill, "", timeout)?;
    Ok(r.ok.get())
}
