//! Stopping a child process: SIGTERM, a grace period, SIGKILL, reaped.

use std::process::Child;
use std::time::{Duration, Instant};

/// Sends SIGTERM to process `pid` (errors, e.g. a process already gone, are ignored).
pub fn sigterm(pid: u32) {
    let pid = nix::unistd::Pid::from_raw(pid as i32);
    let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM);
}

/// SIGTERM, then SIGKILL if the child has not exited within `grace`; reaps it. Returns
/// whether it exited by itself.
pub fn terminate(child: &mut Child, grace: Duration) -> bool {
    if let Ok(Some(_)) = child.try_wait() {
        return true;
    }
    sigterm(child.id());
    let deadline = Instant::now() + grace;
    while Instant::now() < deadline {
        if let Ok(Some(_)) = child.try_wait() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let _ = child.kill();
    let _ = child.wait();
    false
}
