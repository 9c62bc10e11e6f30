//! Helpers for tests that launch the real binaries: build them once, run them with a hard
//! deadline, and never leave a process behind.
//!
//! `CARGO_BIN_EXE_<name>` only covers binaries of the package under test, and the binaries
//! live in other packages, so [`binary`] builds them once per test process with the same
//! cargo and profile that built the test, then returns their path.
#![allow(clippy::too_many_lines)] // a test or a harness reads as one scenario

pub mod chaos;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The workspace root.
pub fn workspace_root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ lives in the workspace root")
}

/// Path of binary `name` of package `package`, built once per test process.
pub fn binary(package: &str, name: &str) -> PathBuf {
    static BUILT: OnceLock<std::sync::Mutex<Vec<String>>> = OnceLock::new();
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> -> target/<profile>
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("test executable inside target/<profile>/deps")
        .to_path_buf();
    let release = profile_dir.file_name().is_some_and(|n| n == "release");
    let built = BUILT.get_or_init(Default::default);
    let mut built = built.lock().unwrap_or_else(|e| e.into_inner());
    let key = format!("{package}/{name}");
    if !built.contains(&key) {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.current_dir(workspace_root())
            .args(["build", "--quiet", "-p", package, "--bin", name]);
        if release {
            cmd.arg("--release");
        }
        let status = cmd.status().expect("running cargo build");
        assert!(
            status.success(),
            "cargo build -p {package} --bin {name} failed"
        );
        built.push(key);
    }
    profile_dir.join(name)
}

/// The `skillfield` command.
pub fn skillfield() -> Command {
    Command::new(skillfield_bin())
}

/// The path of the `skillfield` binary (for a shell command line).
pub fn skillfield_bin() -> PathBuf {
    binary("skillfield-cli", "skillfield")
}

/// A child process that is killed and reaped when dropped, whatever happens to the test.
pub struct Guard {
    child: Option<Child>,
}

impl Guard {
    /// Spawns `cmd` with piped stdout and stderr.
    pub fn spawn(cmd: &mut Command) -> Self {
        let child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawning child process");
        Self { child: Some(child) }
    }

    /// Waits for the child to exit within `deadline`, killing it if it overruns, and returns
    /// its output. Panics on a timeout (after the kill).
    pub fn wait_with_deadline(mut self, deadline: Duration) -> Output {
        let mut child = self.child.take().expect("child present");
        // Drain the pipes on threads so a chatty child cannot block on a full pipe.
        let mut so = child.stdout.take().expect("piped stdout");
        let mut se = child.stderr.take().expect("piped stderr");
        let out = std::thread::spawn(move || {
            let mut v = Vec::new();
            std::io::Read::read_to_end(&mut so, &mut v).map(|_| v)
        });
        let err = std::thread::spawn(move || {
            let mut v = Vec::new();
            std::io::Read::read_to_end(&mut se, &mut v).map(|_| v)
        });
        let start = Instant::now();
        let status: ExitStatus = loop {
            if let Some(s) = child.try_wait().expect("waiting for child") {
                break s;
            }
            if start.elapsed() > deadline {
                let _ = child.kill();
                let _ = child.wait();
                panic!("child overran its deadline of {deadline:?} and was killed");
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        Output {
            status,
            stdout: out.join().expect("stdout reader").unwrap_or_default(),
            stderr: err.join().expect("stderr reader").unwrap_or_default(),
        }
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Runs `cmd` to completion within `deadline`; returns (status, stdout, stderr).
pub fn run(cmd: &mut Command, deadline: Duration) -> (ExitStatus, String, String) {
    let o = Guard::spawn(cmd).wait_with_deadline(deadline);
    (
        o.status,
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// A fresh directory under the system temp dir, removed when dropped.
pub struct TempDir {
    path: PathBuf,
}

impl TempDir {
    /// Creates `<tmp>/skillfield-<tag>-<pid>-<n>`.
    pub fn new(tag: &str) -> Self {
        static COUNTER: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let path =
            std::env::temp_dir().join(format!("skillfield-{tag}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir_all(&path).expect("creating a temp dir");
        Self { path }
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// A path inside the directory.
    pub fn join(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }

    /// Names of the files in the directory, sorted (to check that nothing partial is left).
    pub fn files(&self) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(&self.path)
            .expect("reading the temp dir")
            .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
            .collect();
        v.sort();
        v
    }
}

impl Drop for TempDir {
    /// Removes the folder, unless `SKILLFIELD_KEEP_TEMP` is set (then it says where it is,
    /// for a look at a run's logs and results).
    fn drop(&mut self) {
        if std::env::var_os("SKILLFIELD_KEEP_TEMP").is_some_and(|v| !v.is_empty()) {
            eprintln!("kept {}", self.path.display());
            return;
        }
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

/// A path in the repository (for config files).
pub fn repo(path: &str) -> PathBuf {
    workspace_root().join(path)
}

/// A namespace unique to this test process and call, removed from `/dev/shm` when dropped
/// (after the processes using it are gone: declare it before the [`Group`]s that use it).
pub struct Namespace {
    name: String,
}

impl Namespace {
    /// `t<pid>_<tag><n>`, valid as a skillfield namespace.
    pub fn new(tag: &str) -> Self {
        static COUNTER: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let tag: String = tag
            .chars()
            .filter(|c| c.is_ascii_alphanumeric())
            .take(16)
            .collect();
        Self {
            name: format!("t{}_{tag}{n}", std::process::id()),
        }
    }

    /// The namespace.
    pub fn name(&self) -> &str {
        &self.name
    }
}

impl Drop for Namespace {
    fn drop(&mut self) {
        let prefix = format!("sf_{}_", self.name);
        for dir in ["/dev/shm", "/tmp/iceoryx2"] {
            if let Ok(rd) = std::fs::read_dir(dir) {
                for e in rd.flatten() {
                    if e.file_name().to_string_lossy().starts_with(&prefix) {
                        let _ = std::fs::remove_file(e.path());
                    }
                }
            }
        }
    }
}

/// A process started in its own process group; the whole group gets SIGTERM, then SIGKILL,
/// and is reaped when dropped, so no grandchild outlives the test.
pub struct Group {
    child: Option<Child>,
}

impl Group {
    /// Spawns `cmd` (stdout and stderr to `log`) as the leader of a new process group.
    pub fn spawn(cmd: &mut Command, log: &Path) -> Self {
        use std::os::unix::process::CommandExt;
        let f = std::fs::File::create(log).expect("creating a log file");
        let child = cmd
            .process_group(0)
            .stdin(Stdio::null())
            .stdout(f.try_clone().expect("cloning a file handle"))
            .stderr(f)
            .spawn()
            .expect("spawning a process group");
        Self { child: Some(child) }
    }

    /// The leader's pid.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, Child::id)
    }

    /// True while the leader runs.
    pub fn running(&mut self) -> bool {
        self.child
            .as_mut()
            .is_some_and(|c| matches!(c.try_wait(), Ok(None)))
    }

    /// Stops the leader alone: SIGTERM to it (not its group), and up to `grace` for it to exit;
    /// its exit status if it did. What it started must then end by itself (the group is
    /// killed only when dropped), so a test can check that nothing outlived it.
    pub fn terminate_leader(&mut self, grace: Duration) -> Option<ExitStatus> {
        let child = self.child.as_mut()?;
        signal(child.id(), nix::sys::signal::Signal::SIGTERM);
        let start = Instant::now();
        while start.elapsed() < grace {
            if let Ok(Some(s)) = child.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }

    /// Stops the group: SIGTERM, up to `grace` for it to exit, then SIGKILL. Returns the
    /// leader's exit status if it exited by itself within the grace period.
    pub fn stop(&mut self, grace: Duration) -> Option<ExitStatus> {
        let mut child = self.child.take()?;
        let pg = nix::unistd::Pid::from_raw(child.id() as i32);
        let _ = nix::sys::signal::killpg(pg, nix::sys::signal::Signal::SIGTERM);
        let start = Instant::now();
        let mut status = None;
        while start.elapsed() < grace {
            if let Ok(Some(s)) = child.try_wait() {
                status = Some(s);
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = nix::sys::signal::killpg(pg, nix::sys::signal::Signal::SIGKILL);
        if status.is_none() {
            let _ = child.kill();
            let _ = child.wait();
        }
        status
    }
}

impl Drop for Group {
    fn drop(&mut self) {
        self.stop(Duration::from_secs(3));
    }
}

/// Kills process `pid` with `signal`.
pub fn signal(pid: u32, signal: nix::sys::signal::Signal) {
    let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid as i32), signal);
}

/// Pids of processes whose command line contains every one of `parts` (reads /proc).
pub fn find_processes(parts: &[&str]) -> Vec<u32> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir("/proc") {
        for e in rd.flatten() {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            if let Ok(cmd) = std::fs::read(e.path().join("cmdline")) {
                let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
                if parts.iter().all(|p| cmd.contains(p)) {
                    out.push(pid);
                }
            }
        }
    }
    out
}

/// Polls `f` every 50 ms until it returns `Some`, or panics after `deadline` with `what`.
pub fn wait_for<T>(deadline: Duration, what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let start = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(
            start.elapsed() < deadline,
            "timed out after {deadline:?} waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Runs `cmd` within `deadline`, asserts that it succeeded, and returns its stdout.
pub fn expect_success(cmd: &mut Command, deadline: Duration) -> String {
    let what = format!("{cmd:?}");
    let (status, out, err) = run(cmd, deadline);
    assert!(status.success(), "{what} failed:\n{err}");
    out
}

/// Runs `cmd` within `deadline`, asserts that it failed cleanly (exit code 1 for a failed
/// command, 2 for arguments the parser refused; never a signal), and returns its stderr.
pub fn expect_failure(cmd: &mut Command, deadline: Duration) -> String {
    let what = format!("{cmd:?}");
    let (status, out, err) = run(cmd, deadline);
    assert!(!status.success(), "{what} should fail; printed {out}");
    assert!(matches!(status.code(), Some(1 | 2)), "{status}: {err}");
    err
}

/// Babbles a grid of `grid` postures per joint of the iCub's right arm into `dir/NAME.csv` and
/// trains the skill `spec` on it into `dir/NAME.skill` (with the real binary); returns the
/// skill file.
pub fn babble_and_train(dir: &TempDir, spec: &Path, name: &str, grid: u32) -> PathBuf {
    let data = dir.join(&format!("{name}.csv"));
    let file = dir.join(&format!("{name}.skill"));
    let deadline = Duration::from_secs(120);
    let robot = repo("config/robots/icub_right_arm.toml");
    expect_success(
        skillfield()
            .args(["babble", "--robot"])
            .arg(&robot)
            .args(["--grid", &grid.to_string(), "--out"])
            .arg(&data),
        deadline,
    );
    expect_success(
        skillfield()
            .args(["train", "--skill"])
            .arg(spec)
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(&file),
        deadline,
    );
    file
}

/// (utime + stime in clock ticks, RSS kB, peak RSS kB) of a process.
pub fn proc_usage(pid: u32) -> Option<(u64, u64, u64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let rest = stat.rsplit(')').next()?;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kb = |key: &str| {
        status
            .lines()
            .find(|l| l.starts_with(key))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0)
    };
    Some((ticks, kb("VmRSS:"), kb("VmHWM:")))
}

/// The benchmarks' system: config/systems/icub_reach.toml with two more skills, shoulder roll
/// (priority 0.5) and joint limits (0.2, task quality = 1), and the simulator and the arbiter
/// under SCHED_FIFO at `realtime`, if given.
pub fn three_skill_system(realtime: Option<i32>) -> skillfield_system::System {
    // The reach system and two more skills: shoulder roll and joint limits.
    let mut system = skillfield_system::System::load(&repo("config/systems/icub_reach.toml"))
        .expect("config/systems/icub_reach.toml loads");
    let mut extra = |name: &str, spec: &str, priority: f32, task: Option<(&str, f64)>| {
        let mut e = system.skills[0].clone();
        e.name = name.into();
        e.spec = Some(repo(spec));
        e.priority = priority;
        e.task.clear();
        if let Some((field, v)) = task {
            e.task
                .insert(field.into(), skillfield_system::TaskDecl::Equal(vec![v]));
        }
        system.skills.push(e);
    };
    extra("roll", "config/skills/icub_shoulder_roll.toml", 0.5, None);
    extra(
        "limits",
        "config/skills/icub_joint_limits.toml",
        0.2,
        Some(("quality", 1.0)),
    );
    system.realtime = realtime.map(|priority| skillfield_system::RealtimeSection { priority });
    system
}

/// The `seq` of a recorded bus message of `topic` (bytes as `skillfield record` stores them):
/// the first field, except in a skill's response, whose header starts with its name.
pub fn recorded_seq(topic: &str, bytes: &[u8]) -> u64 {
    if topic.ends_with("/response") {
        let h = size_of::<skillfield_bus::ResponseHeader>();
        bytemuck::pod_read_unaligned::<skillfield_bus::ResponseHeader>(&bytes[..h]).seq
    } else {
        let mut b = [0u8; 8];
        b.copy_from_slice(&bytes[..8]);
        u64::from_le_bytes(b)
    }
}

/// The value of `key` (`p50_us`, `p99_us`, `max_us`) on the `state->command latency` line
/// that a launched system's simulator logs as it stops; `?` if the log has none.
pub fn logged_latency(log: &str, key: &str) -> String {
    log.lines()
        .find(|l| l.contains("state->command latency"))
        .and_then(|l| l.split(&format!("{key}=")).nth(1))
        .and_then(|s| s.split_whitespace().next())
        .unwrap_or("?")
        .to_string()
}

/// `skillfield ARGS` with the skill cache `cache` and info logs (the benchmarks' runs).
pub fn skillfield_in(cache: &Path, args: &[&str]) -> Command {
    let mut c = skillfield();
    c.env("SKILLFIELD_CACHE", cache)
        .env("RUST_LOG", "info")
        .args(args);
    c
}

/// [`skillfield_in`], asserting success within two minutes; its stdout.
pub fn ok_in(cache: &Path, args: &[&str]) -> String {
    let (s, out, err) = run(&mut skillfield_in(cache, args), Duration::from_secs(120));
    assert!(s.success(), "skillfield {args:?}: {err}");
    out
}

/// Launches system file `system` in `namespace` (logging to `log`), waits until its skills
/// `skills` are listed, gives the benchmarks' tasks (the reach target, the shoulder roll) and
/// lets it settle for two seconds.
pub fn launch_for_bench(
    cache: &Path,
    system: &Path,
    namespace: &str,
    skills: &[&str],
    log: &Path,
) -> Group {
    let sys = system.to_str().expect("a UTF-8 path");
    let group = Group::spawn(
        &mut skillfield_in(cache, &["launch", sys, "--namespace", namespace]),
        log,
    );
    wait_listed(cache, namespace, skills);
    ok_in(
        cache,
        &[
            "task",
            "set",
            "hand=-0.2884,0.2777,0.1888",
            "--namespace",
            namespace,
        ],
    );
    if skills.contains(&"roll") {
        ok_in(
            cache,
            &["task", "set", "shoulder_roll=1.2", "--namespace", namespace],
        );
    }
    std::thread::sleep(Duration::from_secs(2));
    group
}

/// The pid `skill start` names in its output.
pub fn skill_pid(start_output: &str) -> u32 {
    start_output
        .split("pid ")
        .nth(1)
        .and_then(|s| s.split(',').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no pid in `skill start`'s output: {start_output}"))
}

/// SIGKILLs a process when dropped.
pub struct KillOnDrop(pub u32);
impl Drop for KillOnDrop {
    fn drop(&mut self) {
        signal(self.0, nix::sys::signal::Signal::SIGKILL);
    }
}

/// A free TCP port on 127.0.0.1 (bound and released; a bridge binds it right after).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .expect("binding a port on 127.0.0.1")
        .local_addr()
        .expect("the bound address")
        .port()
}

/// Waits (up to 300 s) until the arbiter of `namespace` answers and lists every skill of
/// `skills`.
pub fn wait_listed(cache: &Path, namespace: &str, skills: &[&str]) {
    wait_for(
        Duration::from_secs(300),
        "the system and its skills",
        || {
            let (s, out, _) = run(
                &mut skillfield_in(
                    cache,
                    &["skill", "list", "--json", "--namespace", namespace],
                ),
                Duration::from_secs(30),
            );
            (s.success() && skills.iter().all(|n| out.contains(&format!("\"{n}\"")))).then_some(())
        },
    );
}

/// `skillfield bridge` for `namespace` in `domain`, `flag` (`--listen` or `--connect`)
/// `tcp/127.0.0.1:PORT`, sending as `host`; its output to `log`.
pub fn spawn_bridge(
    cache: &Path,
    namespace: &str,
    domain: &str,
    flag: &str,
    port: u16,
    host: &str,
    log: &Path,
) -> Group {
    let endpoint = format!("tcp/127.0.0.1:{port}");
    Group::spawn(
        &mut skillfield_in(
            cache,
            &[
                "bridge",
                "--namespace",
                namespace,
                "--domain",
                domain,
                flag,
                &endpoint,
                "--host",
                host,
            ],
        ),
        log,
    )
}

/// `skill start FILE --name reach --namespace NAMESPACE` as host `hostB`
/// (`SKILLFIELD_HOST`), the command made by `cli` (here, or on another host); its output and a
/// guard that kills the skill.
pub fn start_remote_reach(
    cli: impl FnOnce(&[&str]) -> Command,
    file: &Path,
    namespace: &str,
) -> (String, KillOnDrop) {
    let file = file.to_str().expect("a UTF-8 path");
    let mut start = cli(&[
        "skill",
        "start",
        file,
        "--name",
        "reach",
        "--namespace",
        namespace,
    ]);
    start.env("SKILLFIELD_HOST", "hostB");
    let out = expect_success(&mut start, Duration::from_secs(120));
    let guard = KillOnDrop(skill_pid(&out));
    (out, guard)
}

/// Runs `task set TASK --namespace NAMESPACE` (made by `cli`) until it is taken: a remote
/// skill's description (its task fields) follows its first responses. Panics with the last
/// error after `deadline`.
pub fn set_task_when_known(
    cli: impl Fn(&[&str]) -> Command,
    namespace: &str,
    task: &str,
    deadline: Duration,
) {
    let t0 = Instant::now();
    loop {
        let (s, out, err) = run(
            &mut cli(&["task", "set", task, "--namespace", namespace]),
            deadline,
        );
        if s.success() {
            return;
        }
        assert!(t0.elapsed() < deadline, "task set {task}: {out}{err}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The environment variable that says every test must run (`.ci/run` sets it): a test that
/// cannot run here fails instead of passing as skipped.
pub const REQUIRE_ALL: &str = "SKILLFIELD_REQUIRE_ALL_TESTS";

/// Skips a test that cannot run here (`why`), or fails it where [`REQUIRE_ALL`] is `1`.
pub fn skip_or_fail(why: &str) {
    if std::env::var(REQUIRE_ALL).is_ok_and(|v| v == "1") {
        panic!("{REQUIRE_ALL}=1 but this test cannot run here: {why}");
    }
    eprintln!("skipped: {why}");
}
