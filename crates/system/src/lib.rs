//! System files (`config/systems/*.toml`) and process set-up shared by the CLI and services.
//!
//! A system names the robot, the motor field every skill must share, the DNF parameters, the
//! control rate and its skills with their priorities:
//!
//! ```toml
//! name = "icub_reach"
//! robot = "../robots/icub_right_arm.toml"   # paths are relative to this file
//! rate_hz = 1000
//! stale_ms = 200
//! [motor]                 # a field declaration as in skill specs; the range is required
//! name = "joints"
//! columns = ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow"]
//! units = [10, 10, 10, 10]
//! sigma = 0.65
//! cutoff = 0.01
//! range = [[-1.667, 0.087], [0.0, 2.806], [-0.646, 1.745], [0.096, 1.850]]
//! [dnf]
//! preset = "selective"    # or "paper"; any DnfParams field may be overridden here
//! # support_floor = 0.3   # optional: the field tracks the units whose input exceeds this
//! #                       # (default -h / input_gain; 0: every unit with input)
//! # edge_floor = 0.001    # optional: lateral pairs weaker than this share of the kernel's
//! #                       # centre are left out (default 0: the whole box; 6-7 joints)
//! [simulator]
//! max_velocity = 1.5      # rad/s
//! restart = "on-failure"  # or "never" (also under [arbiter] and per [[skill]])
//! [realtime]              # optional: simulator, arbiter, ROS 2 adapter: SCHED_FIFO
//! priority = 50
//! [arbiter]
//! lookahead = 1.0         # refine the command while the arm moves (grid steps; 0: off)
//! # lower_step = 0.1      # optional: longest increment of the tasks below the highest
//! # lower_gate = 0.02     # optional: they step only while the highest task's error is below
//! # top_halves_alone = true  # optional: the highest task halves only when the lower ones rest
//! # lead_damping = 0.4    # optional: damping per grid step the command leads the arm
//! # reselect_tries = 3    # optional: other solutions tried when the refinement stalls
//! # stall_error = 0.02    # optional: the highest task's error (grid steps) that counts
//! # prefer_near = 0.1     # optional: the field's input tilted toward the observed posture
//! #                       # (a share of its top; default 0: off; 6-7 joints)
//! [[skill]]
//! name = "reach"
//! spec = "../skills/icub_kinematics.toml"
//! priority = 1.0
//! babble = { grid = 10 }  # training data made on first use if the skill file is missing
//! ```

use serde::{Deserialize, Serialize};
use skillfield_dnf::{DnfParams, Plateau};
use skillfield_population::{Dim, FieldSpec};
use skillfield_skill::{FieldDecl, Relation, Target};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A system file that cannot be used; every variant names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SystemError {
    /// Cannot read the file.
    #[error("{file}: cannot read")]
    Read {
        /// The file.
        file: String,
        /// Why.
        source: std::io::Error,
    },
    /// Cannot write the file.
    #[error("{file}: cannot write")]
    Write {
        /// The file.
        file: String,
        /// Why.
        source: std::io::Error,
    },
    /// Does not parse or has unknown keys (with line and column).
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: String,
        /// The parser's message.
        message: String,
    },
    /// Parsed but unusable.
    #[error("{file}: {what}")]
    Invalid {
        /// The file.
        file: String,
        /// What is wrong.
        what: String,
    },
}

/// DNF settings: a preset plus optional overrides of [`DnfParams`] fields.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct DnfSection {
    /// `"selective"` (default) or `"paper"`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// Time constant.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tau: Option<f32>,
    /// Resting level.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub h: Option<f32>,
    /// Excitation.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub w_e: Option<f32>,
    /// Global inhibition.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub w_i: Option<f32>,
    /// Excitation width (grid units).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sigma_e: Option<f32>,
    /// Input gain.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub input_gain: Option<f32>,
    /// Plateau threshold of Eq. 19's sigma.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plateau_threshold: Option<f32>,
    /// Plateau ramp width.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plateau_width: Option<f32>,
    /// The field tracks the units whose input exceeds this (the DNF restricted to its
    /// input's support, `skillfield_dnf::SparseDnf`); default the input threshold
    /// `-h / input_gain`; 0 tracks every unit with input.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub support_floor: Option<f32>,
    /// Pairs of units whose lateral weight (Eq. 14) is below this share of the kernel's
    /// centre weight are left out of the field's neighbour graph
    /// (`skillfield_dnf::SparseDnf::with_edge_floor`); default 0: the whole box.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub edge_floor: Option<f32>,
}

/// What the launcher does when a process of the system ends.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Restart {
    /// Start it again when it fails (a non-zero exit or a signal such as kill -9), with a
    /// growing delay, at most a few times a minute (then the launcher stops the system).
    #[default]
    OnFailure,
    /// Leave it ended.
    Never,
}

impl Restart {
    /// Its name in system files and on the command line.
    pub fn as_str(&self) -> &'static str {
        match self {
            Restart::OnFailure => "on-failure",
            Restart::Never => "never",
        }
    }
}

impl std::str::FromStr for Restart {
    type Err = String;
    /// The inverse of [`Restart::as_str`] (`skill start --restart`).
    fn from_str(s: &str) -> Result<Self, String> {
        [Restart::OnFailure, Restart::Never]
            .into_iter()
            .find(|r| r.as_str() == s)
            .ok_or_else(|| format!("`{s}`: expected `on-failure` or `never`"))
    }
}

/// Real-time scheduling of the control loop's processes: the simulator, the arbiter and, where a
/// system has one, the ROS 2 adapter (which relays targets, and as the body states and commands).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimeSection {
    /// Their `SCHED_FIFO` priority, 1 to 99 (it needs root or `CAP_SYS_NICE`; without, they
    /// run as usual after one warning).
    pub priority: i32,
}

/// A bridge to other hosts (`skillfield bridge`), started and supervised by `launch`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeSection {
    /// The network key space shared by the bridged hosts (default: the namespace's name).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub domain: Option<String>,
    /// zenoh endpoints to accept peers on (`quic/0.0.0.0:7447`; `tcp/` beyond loopback only
    /// with `insecure`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub listen: Vec<String>,
    /// zenoh endpoints of peers to connect to (`tcp/robot.local:7447`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub connect: Vec<String>,
    /// This host's name in the frames (default: the common name of `tls_cert`, else
    /// `$SKILLFIELD_HOST`, else the hostname).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<String>,
    /// Mutual TLS: the CA a peer's certificate must be signed by (relative to the system
    /// file's folder). With `tls_cert` and `tls_key`; every endpoint is then `quic/...` (or `tls/...`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tls_ca: Option<PathBuf>,
    /// Mutual TLS: this host's certificate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tls_cert: Option<PathBuf>,
    /// Mutual TLS: the key of `tls_cert`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tls_key: Option<PathBuf>,
    /// Listen beyond loopback without TLS.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub insecure: bool,
    /// Allow `tls/` endpoints, whose zenoh link is unsound (eclipse-zenoh/zenoh#2557: the
    /// bridge can crash with a memory error); use `quic/` instead.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub unsound_tls: bool,
    /// Which hosts may publish which topics (`[[bridge.allow]]`; none: every host every
    /// topic, plain TCP only).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub allow: Vec<BridgeAllow>,
    /// What the launcher does when the bridge ends.
    #[serde(default)]
    pub restart: Restart,
}

/// One `[[bridge.allow]]`: these hosts may publish these topics.
#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeAllow {
    /// Host names (certificate common names over TLS).
    pub hosts: Vec<String>,
    /// Topic patterns over the bus's service names (`skills/*/response`, `tasks/request`,
    /// `bridge/**`): `*` is one segment, `**` any number.
    pub topics: Vec<String>,
}

/// Whether `h` can name a host: it is a certificate's common name and a key segment on the
/// network, so letters, digits, `.`, `-` and `_`, 1 to 63 bytes (a bus name holds that much).
pub fn check_host_name(h: &str) -> Result<(), String> {
    let ok = !h.is_empty()
        && h.len() <= 63
        && h.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"._-".contains(&b));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "`{h}`: use letters, digits, `.`, `-` and `_` (1 to 63 bytes)"
        ))
    }
}

/// Whether `p` is a topic pattern over the bus's service names: `/`-separated segments, none
/// empty, each a name (no wildcard, `=` or `,` inside), `*` (one segment) or `**` (any number).
pub fn check_topic_pattern(p: &str) -> Result<(), String> {
    let ok = !p.is_empty()
        && p.split('/').all(|s| {
            !s.is_empty() && (s == "*" || s == "**" || !s.contains(['*', '$', '?', '#', '=', ',']))
        });
    if ok {
        Ok(())
    } else {
        Err(format!(
            "`{p}`: segments separated by `/`, each a name, `*` or `**`"
        ))
    }
}

impl BridgeAllow {
    /// Checks host names and topic patterns; says which is bad.
    fn check(&self) -> Result<(), String> {
        if self.hosts.is_empty() || self.topics.is_empty() {
            return Err("[[bridge.allow]] needs `hosts` and `topics`, neither empty".into());
        }
        for h in &self.hosts {
            check_host_name(h).map_err(|e| format!("[[bridge.allow]] hosts: {e}"))?;
        }
        for t in &self.topics {
            check_topic_pattern(t).map_err(|e| format!("[[bridge.allow]] topics: {e}"))?;
        }
        Ok(())
    }
}

impl BridgeSection {
    /// The arguments of the bridge process (after `--namespace NS`) that run this section
    /// (the bridge's tests parse them back).
    pub fn to_args(&self) -> Vec<std::ffi::OsString> {
        let mut a: Vec<std::ffi::OsString> = Vec::new();
        // `--flag=value`: a value that starts with `-` is not taken for a flag.
        let mut opt = |flag: &str, v: &str| a.push(format!("{flag}={v}").into());
        if let Some(d) = &self.domain {
            opt("--domain", d);
        }
        if let Some(h) = &self.host {
            opt("--host", h);
        }
        for e in &self.listen {
            opt("--listen", e);
        }
        for e in &self.connect {
            opt("--connect", e);
        }
        for (flag, p) in [
            ("--tls-ca", &self.tls_ca),
            ("--tls-cert", &self.tls_cert),
            ("--tls-key", &self.tls_key),
        ] {
            if let Some(p) = p {
                let mut s = std::ffi::OsString::from(format!("{flag}="));
                s.push(p);
                a.push(s);
            }
        }
        for r in &self.allow {
            for h in &r.hosts {
                a.push(format!("--allow={h}={}", r.topics.join(",")).into());
            }
        }
        if self.insecure {
            a.push("--insecure".into());
        }
        if self.unsound_tls {
            a.push("--unsound-tls".into());
        }
        a
    }

    /// Checks the section: the TLS files all three or none, the `allow` entries well-formed,
    /// and with TLS at least one (the hosts that may publish).
    fn check(&self) -> Result<(), String> {
        let n = [&self.tls_ca, &self.tls_cert, &self.tls_key]
            .iter()
            .filter(|p| p.is_some())
            .count();
        if n != 0 && n != 3 {
            return Err("[bridge] TLS needs all of tls_ca, tls_cert and tls_key".into());
        }
        for r in &self.allow {
            r.check()?;
        }
        if n == 3 && self.allow.is_empty() {
            return Err(
                "[bridge] with TLS, say which hosts may publish what: [[bridge.allow]] hosts = \
                 [...], topics = [...]"
                    .into(),
            );
        }
        Ok(())
    }
}

/// The ROS 2 adapter (`skillfield ros2`), started and supervised by `launch`.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Ros2Section {
    /// zenoh endpoints to accept ROS 2 peers on (`tcp/127.0.0.1:7447`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub listen: Vec<String>,
    /// zenoh endpoints to connect to (a `rmw_zenohd` router: `tcp/127.0.0.1:7447`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub connect: Vec<String>,
    /// The ROS domain (default: `$ROS_DOMAIN_ID`, else 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub domain_id: Option<u32>,
    /// The ROS node's name (default `skillfield`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub node_name: Option<String>,
    /// The ROS node's namespace (default `/`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ros_namespace: Option<String>,
    /// `/joint_states` at most this often (Hz; default: every state).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate: Option<f64>,
    /// The robot's base frame's name (default: the URDF root link, else `base_link`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_frame: Option<String>,
    /// A ROS 2 robot is the body: the launcher starts no simulator; the adapter reads the
    /// robot's `/joint_states` and commands its forward position controller.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub body: bool,
    /// Body: the controller's name (default `forward_position_controller`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<String>,
    /// Body: the controller's joints in its order (default: the learned joints).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller_joints: Option<Vec<String>>,
    /// Body: values (rad) of the controller's joints the system does not learn.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub hold: BTreeMap<String, f64>,
    /// Body: no robot state for this long stops the commands (ms; default 100).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stale_ms: Option<u64>,
    /// Body: the commands' joint speed limit (rad/s; default: `[simulator] max_velocity`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_velocity: Option<f64>,
    /// Body: log the commands instead of sending them.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub dry_run: bool,
    /// What the launcher does when the adapter ends.
    #[serde(default)]
    pub restart: Restart,
}

/// Whether `n` is a ROS 2 node name (also one token of a topic name): letters, digits and
/// `_`, not starting with a digit (`rmw_validate_node_name`'s rule).
pub fn check_ros_name(n: &str) -> Result<(), String> {
    if n.is_empty() {
        return Err("is empty".into());
    }
    if n.len() > 255 {
        return Err(format!("`{n}` is longer than 255 characters"));
    }
    if let Some(c) = n
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_'))
    {
        return Err(format!(
            "`{n}` has `{c}`: a ROS name has only letters, digits and `_`"
        ));
    }
    if n.starts_with(|c: char| c.is_ascii_digit()) {
        return Err(format!("`{n}` starts with a digit"));
    }
    Ok(())
}

/// Whether `ns` is an absolute ROS 2 namespace: `/`, or `/` followed by ROS names separated
/// by single `/`, without a trailing one (`rmw_validate_namespace`'s rule).
pub fn check_ros_namespace(ns: &str) -> Result<(), String> {
    if ns == "/" {
        return Ok(());
    }
    let Some(rest) = ns.strip_prefix('/') else {
        return Err(format!("`{ns}` is not absolute (give `/` or `/arm`)"));
    };
    check_ros_tokens(ns, rest)
}

/// Whether `n` is a relative ROS 2 topic name (`forward_position_controller`,
/// `arm/controller`): ROS names separated by single `/`, none at either end.
pub fn check_ros_relative(n: &str) -> Result<(), String> {
    if n.starts_with('/') {
        return Err(format!("`{n}` starts with `/` (give it relative)"));
    }
    check_ros_tokens(n, n)
}

/// Whether `tokens` (the part of name `whole` after any leading `/`) are ROS names separated
/// by single `/`; errors name `whole`.
fn check_ros_tokens(whole: &str, tokens: &str) -> Result<(), String> {
    for token in tokens.split('/') {
        if token.is_empty() {
            return Err(format!(
                "`{whole}` has an empty part (a `//` or a trailing `/`)"
            ));
        }
        check_ros_name(token).map_err(|e| format!("`{whole}`: {e}"))?;
    }
    Ok(())
}

impl Ros2Section {
    /// Checks the values a section gives (the adapter checks its flags with the same
    /// rules); the message names the key.
    pub fn check(&self) -> Result<(), String> {
        if self.listen.is_empty() && self.connect.is_empty() {
            return Err(
                "[ros2] needs `listen` or `connect` endpoints (`tcp/127.0.0.1:7447`)".into(),
            );
        }
        if let Some(n) = &self.node_name {
            check_ros_name(n).map_err(|e| format!("[ros2] node_name {e}"))?;
        }
        if let Some(ns) = &self.ros_namespace {
            check_ros_namespace(ns).map_err(|e| format!("[ros2] ros_namespace {e}"))?;
        }
        if let Some(c) = &self.controller {
            check_ros_relative(c).map_err(|e| format!("[ros2] controller {e}"))?;
        }
        if let Some(r) = self.rate
            && !(r.is_finite() && r > 0.0)
        {
            return Err(format!("[ros2] rate {r} must be > 0 (Hz)"));
        }
        if let Some(f) = &self.base_frame
            && f.trim().is_empty()
        {
            return Err("[ros2] base_frame is empty".into());
        }
        if let Some(j) = &self.controller_joints {
            if j.is_empty() {
                return Err("[ros2] controller_joints is empty".into());
            }
            for (k, n) in j.iter().enumerate() {
                if j[..k].contains(n) {
                    return Err(format!("[ros2] controller_joints names `{n}` twice"));
                }
            }
        }
        if let Some((n, v)) = self.hold.iter().find(|(_, v)| !v.is_finite()) {
            return Err(format!("[ros2] hold {n} = {v} is not finite"));
        }
        if self.stale_ms == Some(0) {
            return Err("[ros2] stale_ms 0 must be > 0".into());
        }
        if let Some(v) = self.max_velocity
            && !(v.is_finite() && v > 0.0)
        {
            return Err(format!("[ros2] max_velocity {v} must be > 0 (rad/s)"));
        }
        Ok(())
    }

    /// The arguments of the adapter (after `--namespace NS`) that run this section.
    pub fn to_args(&self) -> Vec<std::ffi::OsString> {
        let mut a: Vec<std::ffi::OsString> = Vec::new();
        // `--flag=value`: a value that starts with `-` is not taken for a flag.
        let mut opt = |flag: &str, v: &str| a.push(format!("{flag}={v}").into());
        for e in &self.listen {
            opt("--listen", e);
        }
        for e in &self.connect {
            opt("--connect", e);
        }
        if let Some(d) = self.domain_id {
            opt("--domain-id", &d.to_string());
        }
        if let Some(n) = &self.node_name {
            opt("--node-name", n);
        }
        if let Some(n) = &self.ros_namespace {
            opt("--ros-namespace", n);
        }
        if let Some(r) = self.rate {
            opt("--rate", &r.to_string());
        }
        if let Some(f) = &self.base_frame {
            opt("--base-frame", f);
        }
        if let Some(c) = &self.controller {
            opt("--controller", c);
        }
        if let Some(j) = &self.controller_joints {
            opt("--controller-joints", &j.join(","));
        }
        for (n, v) in &self.hold {
            opt("--hold", &format!("{n}={v}"));
        }
        if let Some(ms) = self.stale_ms {
            opt("--stale-ms", &ms.to_string());
        }
        if let Some(v) = self.max_velocity {
            opt("--max-velocity", &v.to_string());
        }
        for (on, flag) in [(self.body, "--body"), (self.dry_run, "--dry-run")] {
            if on {
                a.push(flag.into());
            }
        }
        a
    }
}

/// Simulator settings.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SimulatorSection {
    /// Joint speed limit (rad/s).
    #[serde(default = "default_velocity")]
    pub max_velocity: f64,
    /// Initial posture (rad); default: the middle of the joint ranges.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub initial: Option<Vec<f64>>,
    /// What the launcher does when the simulator ends (a restarted simulator starts from
    /// the last joint state it published).
    #[serde(default)]
    pub restart: Restart,
}

fn default_velocity() -> f64 {
    1.5
}

impl Default for SimulatorSection {
    fn default() -> Self {
        Self {
            max_velocity: default_velocity(),
            initial: None,
            restart: Restart::default(),
        }
    }
}

/// Arbiter settings.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ArbiterSection {
    /// Refine the command while the arm still moves toward it, carrying each skill's local
    /// model (computed at most this many motor grid steps from the command) to the command;
    /// 0: refine only once the arm has reached the command (default 1).
    #[serde(default = "default_lookahead")]
    pub lookahead: f64,
    /// The longest increment (motor grid steps, Euclidean) of each task below the highest in
    /// a refinement step; default: as long as the highest task's (0.5). A climb in the highest
    /// task's null space then walks by at most this per step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower_step: Option<f64>,
    /// With the lookahead: the tasks below the highest take part in a refinement step only
    /// while the highest task's error at the command is at most this (its task grid steps,
    /// Euclidean), so that a climb in its null space waits while it lags; default: always.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower_gate: Option<f64>,
    /// With the lookahead: the highest task halves its steps (on a reversal with the arm at
    /// the command) only in steps where no lower task moved the command (their increments
    /// below 1e-3 grid steps): while a lower task climbs in its null space, the highest task's
    /// corrections reverse with the climb, not because it oscillates (default false).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub top_halves_alone: bool,
    /// With the lookahead: damping (task grid steps) added to the refinement's least squares
    /// per motor grid step the command leads the arm, so that an error carried to a command
    /// far from the arm does not walk it along a direction the arm controls weakly; it falls
    /// to the composition's own damping as the arm arrives (default 0: off).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub lead_damping: f64,
    /// Re-selections when the refinement stalls short of the highest task's target (its
    /// error above `stall_error` with the command and the arm still): the field is asked for
    /// another of its solutions, its input cleared around the ones tried; after the last the
    /// best one tried is commanded again. Default 3; 0: off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reselect_tries: Option<u32>,
    /// The highest task's error (its task grid steps, Euclidean) above which a still
    /// refinement counts as stalled (default 0.02).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stall_error: Option<f64>,
    /// The weakest preference, below every skill: at each new selection the field's input
    /// (Eq. 19's superposition, on its units above zero) is tilted toward the posture
    /// observed then, by up to this share of the input's top (falling linearly with the
    /// distance in grid steps to 0 across the field's diagonal), so that of equally good
    /// solutions the nearest is selected (default 0: off). On a solution manifold of 3-4
    /// dimensions (6-7 learned joints) the untilted field is a flat plateau of 10^4 units
    /// or more whose peak forms slowly and broad; the tilt makes it form in tens of steps.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub prefer_near: f64,
    /// What the launcher does when the arbiter ends.
    #[serde(default)]
    pub restart: Restart,
}

fn default_lookahead() -> f64 {
    1.0
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Default for ArbiterSection {
    fn default() -> Self {
        Self {
            lookahead: default_lookahead(),
            lower_step: None,
            lower_gate: None,
            top_halves_alone: false,
            lead_damping: 0.0,
            reselect_tries: None,
            stall_error: None,
            prefer_near: 0.0,
            restart: Restart::default(),
        }
    }
}

/// How to make training data for a skill whose file is missing.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Babble {
    /// A grid of this many values per joint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grid: Option<u32>,
    /// This many random postures.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub random: Option<u64>,
    /// Seed of the random postures.
    #[serde(default)]
    pub seed: u64,
}

/// Whether `s` can name a skill (the bus's rule: it becomes part of service names).
fn valid_name(s: &str) -> bool {
    (1..=32).contains(&s.len())
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

/// One skill of a system.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SkillEntry {
    /// Process name (unique in the system).
    pub name: String,
    /// Skill spec (TOML); used to train the skill when its file is missing.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spec: Option<PathBuf>,
    /// Skill file; default: a cache file named after the spec and its training data.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub file: Option<PathBuf>,
    /// Priority `a_k` of Eq. 19.
    pub priority: f32,
    /// Training data for a missing skill file (default: the 10-per-joint grid).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub babble: Option<Babble>,
    /// Default task targets of this skill, by field, used while no task for that field is
    /// set: `quality = [1.0]` (the field at these values) or `quality = { at_least = [0.4] }`
    /// (at or above them).
    #[serde(default)]
    pub task: BTreeMap<String, TaskDecl>,
    /// What the launcher does when this skill's process ends.
    #[serde(default)]
    pub restart: Restart,
    /// An at-least target, once met, keeps steering the skill's refinement toward the top of
    /// its field (`skill --climb`): the posture quality of Exp. 2 climbs as far as the
    /// higher tasks let it rather than stopping at the bound (default false).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub climb: bool,
    /// Where a climbing target's slope along the arm's motion comes from
    /// (`skill --climb-slope`): the skill's network (`"learned"`, the default) or the task
    /// value the skill observes on the bus as the arm moves (`"observed"`).
    #[serde(default, skip_serializing_if = "ClimbSlope::is_learned")]
    pub climb_slope: ClimbSlope,
    /// The skill answers only on the units the highest-priority skill above it answers on
    /// (`skill --within-higher`): under strict priorities the only units where its term of
    /// Eq. 19 can decide the selection. For a skill whose answer is most of the field (joint
    /// limits or a preferred posture on a 6- or 7-joint arm). Refused under weighted
    /// priorities, where an intersection of lower skills elsewhere can win (default false).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub within_higher: bool,
}

/// Where a climbing target's slope comes from (see [`SkillEntry::climb_slope`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ClimbSlope {
    /// The slope of the skill's network (its finite-difference Jacobian).
    #[default]
    Learned,
    /// The observed climb: the network's slope, corrected along the arm's motion by the
    /// observed change of the task value (a secant), near the command only.
    Observed,
}

impl ClimbSlope {
    /// Whether this is the default, [`ClimbSlope::Learned`].
    pub fn is_learned(&self) -> bool {
        *self == ClimbSlope::Learned
    }

    /// The value of `skill --climb-slope`.
    pub fn as_str(&self) -> &'static str {
        match self {
            ClimbSlope::Learned => "learned",
            ClimbSlope::Observed => "observed",
        }
    }
}

impl std::str::FromStr for ClimbSlope {
    type Err = String;
    /// The inverse of [`ClimbSlope::as_str`] (`skill --climb-slope`).
    fn from_str(s: &str) -> Result<Self, String> {
        [ClimbSlope::Learned, ClimbSlope::Observed]
            .into_iter()
            .find(|c| c.as_str() == s)
            .ok_or_else(|| format!("`{s}`: expected `learned` or `observed`"))
    }
}

/// A default task target in a system file.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(untagged)]
pub enum TaskDecl {
    /// `[v1, v2, ...]`: the field at these values.
    Equal(Vec<f64>),
    /// `{ at_least = [v1, v2, ...] }`: the field at or above these values.
    AtLeast {
        /// The lower bounds.
        at_least: Vec<f64>,
    },
}

impl SkillEntry {
    /// Checks what a system file or a start request can get wrong about one skill: its
    /// name, priority, file or spec, and default tasks.
    pub fn check(&self) -> Result<(), String> {
        if !valid_name(&self.name) {
            return Err(format!(
                "skill name `{}`: 1 to 32 letters, digits, `-` or `_`",
                self.name
            ));
        }
        if !(self.priority.is_finite() && self.priority >= 0.0) {
            return Err(format!(
                "skill `{}`: priority {} must be finite and >= 0",
                self.name, self.priority
            ));
        }
        if self.spec.is_none() && self.file.is_none() {
            return Err(format!(
                "skill `{}`: give `spec` (trained on first use) or `file`",
                self.name
            ));
        }
        for t in self.targets() {
            if t.values.is_empty() || t.values.iter().any(|v| !v.is_finite()) {
                return Err(format!(
                    "skill `{}`: task `{}`: the values must be finite numbers, at least one",
                    self.name, t.field
                ));
            }
        }
        Ok(())
    }

    /// One `[[skill]]` table of a system file as TOML (what a start request carries).
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }

    /// A skill from the TOML of one `[[skill]]` table (the keys of a system file's skills),
    /// checked; `origin` names it in errors. Paths are taken as they are.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, SystemError> {
        let entry: SkillEntry = toml::from_str(text).map_err(|e| SystemError::Parse {
            file: origin.to_string(),
            message: e.to_string(),
        })?;
        entry.check().map_err(|what| SystemError::Invalid {
            file: origin.to_string(),
            what,
        })?;
        Ok(entry)
    }

    /// Sets the default task targets from [`Target`]s (as `skill start --task` gives them).
    pub fn set_targets(&mut self, targets: &[Target]) {
        self.task = targets
            .iter()
            .map(|t| {
                let decl = match t.relation {
                    Relation::Equal => TaskDecl::Equal(t.values.clone()),
                    Relation::AtLeast => TaskDecl::AtLeast {
                        at_least: t.values.clone(),
                    },
                };
                (t.field.clone(), decl)
            })
            .collect();
    }

    /// The default task targets as [`Target`]s (field order).
    #[must_use]
    pub fn targets(&self) -> Vec<Target> {
        self.task
            .iter()
            .map(|(field, decl)| {
                let (values, relation) = match decl {
                    TaskDecl::Equal(v) => (v.clone(), Relation::Equal),
                    TaskDecl::AtLeast { at_least } => (at_least.clone(), Relation::AtLeast),
                };
                Target {
                    field: field.clone(),
                    values,
                    relation,
                }
            })
            .collect()
    }
}

#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    name: String,
    #[serde(default)]
    description: String,
    robot: PathBuf,
    #[serde(default = "default_rate")]
    rate_hz: f64,
    #[serde(default = "default_stale")]
    stale_ms: f64,
    motor: FieldDecl,
    #[serde(default)]
    dnf: DnfSection,
    #[serde(default)]
    simulator: SimulatorSection,
    #[serde(default)]
    arbiter: ArbiterSection,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    realtime: Option<RealtimeSection>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    bridge: Option<BridgeSection>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    ros2: Option<Ros2Section>,
    #[serde(default, rename = "skill")]
    skills: Vec<SkillEntry>,
}

fn default_rate() -> f64 {
    1000.0
}
fn default_stale() -> f64 {
    200.0
}

/// A loaded, checked system.
#[derive(Debug, Clone)]
pub struct System {
    /// The file it came from.
    pub file: PathBuf,
    /// System name.
    pub name: String,
    /// What it is for.
    pub description: String,
    /// Robot file (resolved).
    pub robot: PathBuf,
    /// Control rate of the simulator and the arbiter (Hz).
    pub rate_hz: f64,
    /// A skill whose newest response is older than this drops out (ms).
    pub stale_ms: f64,
    /// The motor field.
    pub motor: FieldSpec,
    /// DNF parameters.
    pub dnf: DnfParams,
    /// Plateau nonlinearity of Eq. 19.
    pub plateau: Plateau,
    /// The DNF's support floor (`[dnf] support_floor`; `None`: the input threshold).
    pub support_floor: Option<f32>,
    /// The DNF's edge floor (`[dnf] edge_floor`; 0: the whole kernel box).
    pub edge_floor: f32,
    /// Simulator settings.
    pub simulator: SimulatorSection,
    /// Arbiter settings.
    pub arbiter: ArbiterSection,
    /// Real-time scheduling of the simulator, the arbiter and the ROS 2 adapter (`None`:
    /// normal scheduling).
    pub realtime: Option<RealtimeSection>,
    /// A bridge to other hosts, started with the system (`None`: none).
    pub bridge: Option<BridgeSection>,
    /// The ROS 2 adapter, started with the system (`None`: none).
    pub ros2: Option<Ros2Section>,
    /// Skills (paths resolved).
    pub skills: Vec<SkillEntry>,
    /// The motor field and DNF sections as written (for [`System::to_toml`]).
    motor_decl: FieldDecl,
    dnf_section: DnfSection,
}

/// Builds a field spec from a declaration with explicit ranges.
pub fn field_from_decl(d: &FieldDecl) -> Result<FieldSpec, String> {
    let range = d
        .range
        .as_ref()
        .ok_or_else(|| format!("field `{}`: a `range` per column is required here", d.name))?;
    if range.len() != d.columns.len() || d.units.len() != d.columns.len() {
        return Err(format!(
            "field `{}`: columns, units and range must have the same length",
            d.name
        ));
    }
    let dims = d
        .columns
        .iter()
        .zip(&d.units)
        .zip(range)
        .map(|((c, &u), r)| Dim::new(c.clone(), r[0], r[1], u))
        .collect();
    FieldSpec::new(d.name.clone(), dims, d.sigma, d.cutoff).map_err(|e| e.to_string())
}

impl System {
    /// Loads and checks a system file; its relative paths count from its folder.
    pub fn load(path: &Path) -> Result<Self, SystemError> {
        let text = std::fs::read_to_string(path).map_err(|source| SystemError::Read {
            file: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text, path, path.parent().unwrap_or(Path::new(".")))
    }

    /// Parses and checks a system from `text`, named `origin` in errors (and kept as
    /// [`System::file`]); relative paths in it count from `base`.
    pub fn from_toml_str(text: &str, origin: &Path, base: &Path) -> Result<Self, SystemError> {
        let file = origin.display().to_string();
        let raw: Raw = toml::from_str(text).map_err(|e| SystemError::Parse {
            file: file.clone(),
            message: e.to_string(),
        })?;
        let bad = |what: String| SystemError::Invalid {
            file: file.clone(),
            what,
        };
        let dir = base;
        check_numbers(&raw, &bad)?;
        let motor = field_from_decl(&raw.motor).map_err(|e| bad(format!("[motor] {e}")))?;
        let (dnf, plateau) = dnf_of(&raw.dnf, &bad)?;
        if let Some(rt) = raw.realtime
            && !(1..=99).contains(&rt.priority)
        {
            return Err(bad(format!(
                "[realtime] priority {} must lie in 1..=99 (SCHED_FIFO)",
                rt.priority
            )));
        }
        if let Some(r) = &raw.ros2 {
            r.check().map_err(&bad)?;
        }
        let mut bridge = raw.bridge;
        if let Some(b) = &mut bridge {
            b.check().map_err(&bad)?;
            for p in [&mut b.tls_ca, &mut b.tls_cert, &mut b.tls_key] {
                *p = p.as_ref().map(|p| dir.join(p));
            }
        }
        let mut skills = raw.skills;
        for (k, s) in skills.iter().enumerate() {
            if skills[..k].iter().any(|o| o.name == s.name) {
                return Err(bad(format!("two skills are named `{}`", s.name)));
            }
            s.check().map_err(bad)?;
        }
        // A skill answering within the higher skills' units leaves out units that can win
        // only where lower priorities outvote a higher one.
        if let Some(s) = skills.iter().find(|s| s.within_higher) {
            let priorities: Vec<f32> = skills.iter().map(|s| s.priority).collect();
            if skillfield_dnf::regime(&priorities).ok() != Some(skillfield_dnf::Regime::Strict) {
                return Err(bad(format!(
                    "skill `{}`: within_higher needs strict priorities (each above the sum of the lower ones); these {priorities:?} are weighted, where an intersection of lower skills off the higher answers can win",
                    s.name
                )));
            }
        }
        for s in &mut skills {
            s.spec = s.spec.as_ref().map(|p| dir.join(p));
            s.file = s.file.as_ref().map(|p| dir.join(p));
        }
        Ok(Self {
            file: origin.to_path_buf(),
            name: raw.name,
            description: raw.description,
            robot: dir.join(raw.robot),
            rate_hz: raw.rate_hz,
            stale_ms: raw.stale_ms,
            motor,
            dnf,
            plateau,
            support_floor: raw.dnf.support_floor,
            edge_floor: raw.dnf.edge_floor.unwrap_or(0.0),
            simulator: raw.simulator,
            arbiter: raw.arbiter,
            realtime: raw.realtime,
            bridge,
            ros2: raw.ros2,
            skills,
            motor_decl: raw.motor,
            dnf_section: raw.dnf,
        })
    }

    /// The system as a file's text, with every path as resolved and made absolute, so that
    /// the text reads the same from any folder. Changes made to the public fields
    /// (robot, rate, skills, ...) are written; the motor field and DNF sections are written as
    /// they were read.
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        let abs = |p: &PathBuf| std::path::absolute(p).unwrap_or_else(|_| p.clone());
        let mut skills = self.skills.clone();
        for s in &mut skills {
            s.spec = s.spec.as_ref().map(abs);
            s.file = s.file.as_ref().map(abs);
        }
        let raw = Raw {
            name: self.name.clone(),
            description: self.description.clone(),
            robot: abs(&self.robot),
            rate_hz: self.rate_hz,
            stale_ms: self.stale_ms,
            motor: self.motor_decl.clone(),
            dnf: self.dnf_section.clone(),
            simulator: self.simulator.clone(),
            arbiter: self.arbiter.clone(),
            realtime: self.realtime,
            bridge: self.bridge.clone().map(|mut b| {
                for p in [&mut b.tls_ca, &mut b.tls_cert, &mut b.tls_key] {
                    *p = p.as_ref().map(abs);
                }
                b
            }),
            ros2: self.ros2.clone(),
            skills,
        };
        toml::to_string(&raw)
    }

    /// The name of the robot's base frame, the frame its kinematics start from and the ROS 2
    /// adapter's targets are in: `[ros2] base_frame`, else the `root` link of a
    /// `convention = "urdf"` robot file, else `base_link`.
    pub fn base_frame(&self) -> String {
        if let Some(f) = self.ros2.as_ref().and_then(|r| r.base_frame.clone()) {
            return f;
        }
        std::fs::read_to_string(&self.robot)
            .ok()
            .and_then(|t| toml::from_str::<toml::Table>(&t).ok())
            .and_then(|t| t.get("root").and_then(|r| r.as_str().map(String::from)))
            .unwrap_or_else(|| "base_link".into())
    }

    /// Writes [`System::to_toml`] to `path` atomically (no partial file) and makes it this
    /// system's file.
    pub fn save(&mut self, path: &Path) -> Result<(), SystemError> {
        let text = self.to_toml().map_err(|e| SystemError::Invalid {
            file: path.display().to_string(),
            what: format!("cannot be written as TOML: {e}"),
        })?;
        skillfield_skill::atomic::write_atomic(path, |w| {
            std::io::Write::write_all(w, text.as_bytes())
        })
        .map_err(|source| SystemError::Write {
            file: path.display().to_string(),
            source,
        })?;
        self.file = path.to_path_buf();
        Ok(())
    }
}

/// Installs the log subscriber for a process: `RUST_LOG` or `info`, on stderr, each line
/// tagged with the process's role.
pub fn init_logging(role: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .try_init();
    tracing::info!(role, pid = std::process::id(), "started");
}

/// The system's numbers that must be finite and in range: rate, staleness, the simulator's
/// speed, the arbiter's settings.
fn check_numbers(raw: &Raw, bad: &dyn Fn(String) -> SystemError) -> Result<(), SystemError> {
    if !(raw.rate_hz.is_finite() && raw.rate_hz > 0.0 && raw.rate_hz <= 10_000.0) {
        return Err(bad(format!(
            "rate_hz {} must lie in (0, 10000]",
            raw.rate_hz
        )));
    }
    if !(raw.stale_ms.is_finite() && raw.stale_ms > 0.0) {
        return Err(bad(format!("stale_ms {} must be > 0", raw.stale_ms)));
    }
    if !(raw.simulator.max_velocity.is_finite() && raw.simulator.max_velocity > 0.0) {
        return Err(bad(format!(
            "simulator.max_velocity {} must be > 0",
            raw.simulator.max_velocity
        )));
    }
    if !(raw.arbiter.lookahead.is_finite() && raw.arbiter.lookahead >= 0.0) {
        return Err(bad(format!(
            "arbiter.lookahead {} must be >= 0",
            raw.arbiter.lookahead
        )));
    }
    if let Some(l) = raw.arbiter.lower_step
        && !(l.is_finite() && l > 0.0)
    {
        return Err(bad(format!("arbiter.lower_step {l} must be > 0")));
    }
    if let Some(g) = raw.arbiter.lower_gate
        && !(g.is_finite() && g >= 0.0)
    {
        return Err(bad(format!("arbiter.lower_gate {g} must be >= 0")));
    }
    let d = raw.arbiter.lead_damping;
    if !(d.is_finite() && d >= 0.0) {
        return Err(bad(format!("arbiter.lead_damping {d} must be >= 0")));
    }
    let p = raw.arbiter.prefer_near;
    if !(p.is_finite() && (0.0..1.0).contains(&p)) {
        return Err(bad(format!(
            "arbiter.prefer_near {p} must be >= 0 and < 1 (a share of the input's top)"
        )));
    }
    if let Some(e) = raw.arbiter.stall_error
        && !(e.is_finite() && e > 0.0)
    {
        return Err(bad(format!("arbiter.stall_error {e} must be > 0")));
    }
    Ok(())
}

/// The DNF's parameters and plateau of a `[dnf]` section: a preset with overrides, checked.
fn dnf_of(
    d: &DnfSection,
    bad: &dyn Fn(String) -> SystemError,
) -> Result<(DnfParams, Plateau), SystemError> {
    let mut dnf = match d.preset.as_deref() {
        None | Some("selective") => DnfParams::selective(),
        Some("paper") => DnfParams::paper(),
        Some(other) => {
            return Err(bad(format!(
                "[dnf] preset `{other}`: expected \"selective\" or \"paper\""
            )));
        }
    };
    for (slot, v) in [
        (&mut dnf.tau, d.tau),
        (&mut dnf.h, d.h),
        (&mut dnf.w_e, d.w_e),
        (&mut dnf.w_i, d.w_i),
        (&mut dnf.sigma_e, d.sigma_e),
        (&mut dnf.input_gain, d.input_gain),
    ] {
        if let Some(v) = v {
            *slot = v;
        }
    }
    dnf.validate().map_err(|e| bad(format!("[dnf] {e}")))?;
    let mut plateau = Plateau::default();
    if let Some(t) = d.plateau_threshold {
        plateau.threshold = t;
    }
    if let Some(w) = d.plateau_width {
        plateau.width = w;
    }
    plateau.validate().map_err(|e| bad(format!("[dnf] {e}")))?;
    if let Some(f) = d.support_floor
        && !(f.is_finite() && f >= 0.0)
    {
        return Err(bad(format!(
            "[dnf] support_floor {f} must be finite and >= 0"
        )));
    }
    if let Some(f) = d.edge_floor
        && !(f.is_finite() && (0.0..1.0).contains(&f))
    {
        return Err(bad(format!(
            "[dnf] edge_floor {f} must be >= 0 and < 1 (a share of the kernel's centre weight)"
        )));
    }
    Ok((dnf, plateau))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Exp. 2 system with its limits task replaced by `task`, written beside a copy of
    /// nothing else: the robot and spec paths point into the repository.
    fn exp2_with(task: &str, tag: &str) -> Result<System, SystemError> {
        let systems = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/systems");
        let text = std::fs::read_to_string(systems.join("icub_exp2.toml")).unwrap();
        let (head, tail) = text.split_once("task = {").unwrap();
        let tail = tail.split_once('\n').map_or("", |(_, t)| t);
        let origin = PathBuf::from(format!("{tag}/exp2.toml"));
        System::from_toml_str(&format!("{head}{task}\n{tail}"), &origin, &systems)
    }

    #[test]
    fn the_base_frame_is_the_sections_the_urdf_root_or_base_link() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
        let mut sys = System::load(&dir.join("systems/icub_reach.toml")).unwrap();
        assert_eq!(sys.base_frame(), "base_link");
        sys.robot = dir.join("robots/icub_right_arm_urdf.toml");
        assert_eq!(sys.base_frame(), "root_link");
        sys.ros2 = Some(Ros2Section {
            base_frame: Some("world".into()),
            ..Default::default()
        });
        assert_eq!(sys.base_frame(), "world");
    }

    #[test]
    fn a_bridge_section_with_tls_and_permissions_is_checked_at_load() {
        let systems = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/systems");
        let text = std::fs::read_to_string(systems.join("icub_exp2.toml")).unwrap();
        let load = |extra: &str| {
            System::from_toml_str(
                &format!("{text}\n{extra}"),
                Path::new("lab/sys.toml"),
                &systems,
            )
        };
        let tls = "[bridge]\nlisten = [\"tls/0.0.0.0:7447\"]\ntls_ca = \"certs/ca.pem\"\n\
                   tls_cert = \"certs/robot.pem\"\ntls_key = \"certs/robot.key\"\n";
        let allow = "[[bridge.allow]]\nhosts = [\"ws-1\", \"ws-2\"]\n\
                     topics = [\"skills/**\", \"tasks/request\"]\n";
        let sys = load(&format!("{tls}{allow}")).unwrap();
        let b = sys.bridge.unwrap();
        // Relative to the system file's folder.
        assert_eq!(b.tls_ca, Some(systems.join("certs/ca.pem")));
        assert_eq!(b.allow[0].hosts, ["ws-1", "ws-2"]);
        // Each host its own --allow.
        let args: Vec<String> = b
            .to_args()
            .iter()
            .map(|a| a.to_string_lossy().into_owned())
            .collect();
        assert!(
            args.contains(&"--allow=ws-2=skills/**,tasks/request".to_string()),
            "{args:?}"
        );
        let err = |extra: &str| load(extra).unwrap_err().to_string();
        // TLS without the table, half the TLS files, a bad topic or host: named.
        let e = err(tls);
        assert!(
            e.contains("lab/sys.toml") && e.contains("[[bridge.allow]]"),
            "{e}"
        );
        let e = err("[bridge]\ntls_ca = \"ca.pem\"\n");
        assert!(e.contains("tls_ca, tls_cert and tls_key"), "{e}");
        let e = err(&format!(
            "{tls}[[bridge.allow]]\nhosts = [\"ws\"]\ntopics = [\"sk*\"]\n"
        ));
        assert!(e.contains("topics: `sk*`"), "{e}");
        let e = err(&format!(
            "{tls}[[bridge.allow]]\nhosts = [\"a/b\"]\ntopics = [\"**\"]\n"
        ));
        assert!(e.contains("hosts: `a/b`"), "{e}");
        // Without TLS and without a table: as before.
        assert!(load("[bridge]\nlisten = [\"tcp/127.0.0.1:7447\"]\n").is_ok());
    }

    #[test]
    fn a_saved_system_reads_back_the_same_from_anywhere() {
        let systems = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/systems");
        let mut sys = System::load(&systems.join("icub_exp2.toml")).unwrap();
        sys.rate_hz = 500.0;
        sys.skills[0].priority = 0.65;
        sys.bridge = Some(BridgeSection {
            listen: vec!["tcp/0.0.0.0:7447".into()],
            domain: Some("lab".into()),
            restart: Restart::Never,
            ..Default::default()
        });
        sys.ros2 = Some(Ros2Section {
            listen: vec!["tcp/127.0.0.1:7447".into()],
            domain_id: Some(3),
            rate: Some(250.0),
            ..Default::default()
        });
        let dir = std::env::temp_dir().join(format!("skillfield-save-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("copy.toml");
        sys.save(&path).unwrap();
        let back = System::load(&path);
        std::fs::remove_dir_all(&dir).unwrap();
        let back = back.unwrap();
        assert_eq!(back.file, path);
        assert_eq!(back.robot, sys.robot);
        assert!(back.robot.exists(), "{}", back.robot.display());
        assert_eq!((back.rate_hz, back.skills[0].priority), (500.0, 0.65));
        assert_eq!(back.bridge, sys.bridge);
        assert_eq!(back.ros2, sys.ros2);
        assert_eq!(back.arbiter.lead_damping, sys.arbiter.lead_damping);
        assert_eq!(back.motor, sys.motor);
        assert_eq!(back.dnf, sys.dnf);
        assert_eq!(back.skills.len(), sys.skills.len());
        for (a, b) in back.skills.iter().zip(&sys.skills) {
            assert_eq!((&a.name, &a.spec, &a.file), (&b.name, &b.spec, &b.file));
            assert_eq!(a.targets(), b.targets());
        }
        let e = sys.save(Path::new("/no/such/dir/x.toml")).unwrap_err();
        assert!(
            e.to_string().contains("/no/such/dir/x.toml: cannot write"),
            "{e}"
        );
    }

    #[test]
    fn default_tasks_parse_with_their_relation() {
        let sys = exp2_with("task = { quality = { at_least = [0.4] } }", "ok").unwrap();
        let limits = sys.skills.iter().find(|s| s.name == "limits").unwrap();
        let t = &limits.targets()[0];
        assert_eq!(
            (t.field.as_str(), t.relation),
            ("quality", Relation::AtLeast)
        );
        assert_eq!(t.to_string(), "quality>=0.4");
        let sys = exp2_with("task = { quality = [1.0] }", "eq").unwrap();
        let limits = sys.skills.iter().find(|s| s.name == "limits").unwrap();
        assert_eq!(limits.targets()[0].relation, Relation::Equal);
    }

    #[test]
    fn bad_arbiter_options_are_refused_naming_the_field() {
        let systems = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/systems");
        let text = std::fs::read_to_string(systems.join("icub_exp2.toml")).unwrap();
        assert!(text.contains("lead_damping = 0.4"));
        let origin = PathBuf::from("bad/exp2.toml");
        let ok = System::from_toml_str(&text, &origin, &systems).unwrap();
        assert_eq!(ok.arbiter.lead_damping, 0.4);
        assert_eq!((ok.arbiter.prefer_near, ok.edge_floor), (0.0, 0.0));
        let near = text.replace(
            "lead_damping = 0.4",
            "lead_damping = 0.4\nprefer_near = 0.1",
        );
        let near = System::from_toml_str(&near, &origin, &systems).unwrap();
        assert_eq!(near.arbiter.prefer_near, 0.1);
        for (option, says) in [
            (
                "lead_damping = -0.4",
                "arbiter.lead_damping -0.4 must be >= 0",
            ),
            ("lower_step = 0.0", "arbiter.lower_step 0 must be > 0"),
            ("lower_gate = -1.0", "arbiter.lower_gate -1 must be >= 0"),
            ("stall_error = 0.0", "arbiter.stall_error 0 must be > 0"),
            ("reselect_tries = -1", "reselect_tries"),
            (
                "prefer_near = 1.5",
                "arbiter.prefer_near 1.5 must be >= 0 and < 1",
            ),
        ] {
            let bad = text.replace("lead_damping = 0.4", option);
            let e = System::from_toml_str(&bad, &origin, &systems)
                .unwrap_err()
                .to_string();
            assert!(e.contains(says) && e.contains("exp2.toml"), "{option}: {e}");
        }
        let bad = text.replacen("[dnf]", "[dnf]\nedge_floor = -0.1", 1);
        let e = System::from_toml_str(&bad, &origin, &systems)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("[dnf] edge_floor -0.1 must be >= 0 and < 1"),
            "{e}"
        );
    }

    #[test]
    fn bad_ros2_sections_are_refused_naming_the_key() {
        let systems = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/systems");
        let text = std::fs::read_to_string(systems.join("icub_reach.toml")).unwrap();
        let origin = PathBuf::from("bad/reach.toml");
        let with = |section: &str| format!("{text}\n[ros2]\n{section}\n");
        let ok = System::from_toml_str(
            &with("listen = [\"tcp/127.0.0.1:7447\"]\nros_namespace = \"/lab/arm_1\"\ncontroller = \"arm/fpc\""),
            &origin,
            &systems,
        )
        .unwrap();
        assert_eq!(
            ok.ros2.unwrap().ros_namespace.as_deref(),
            Some("/lab/arm_1")
        );
        let l = "listen = [\"tcp/127.0.0.1:7447\"]\n";
        for (section, says) in [
            (
                "body = true".to_string(),
                "[ros2] needs `listen` or `connect`",
            ),
            (
                format!("{l}node_name = \"my node\""),
                "[ros2] node_name `my node` has ` `",
            ),
            (format!("{l}node_name = \"2arm\""), "starts with a digit"),
            (
                format!("{l}ros_namespace = \"arm\""),
                "[ros2] ros_namespace `arm` is not absolute",
            ),
            (format!("{l}ros_namespace = \"/arm/\""), "has an empty part"),
            (format!("{l}ros_namespace = \"/a//b\""), "has an empty part"),
            (format!("{l}ros_namespace = \"/a%b\""), "has `%`"),
            (
                format!("{l}controller = \"/fpc\""),
                "[ros2] controller `/fpc` starts with `/`",
            ),
            (
                format!("{l}controller = \"fpc/\""),
                "[ros2] controller `fpc/` has an empty part",
            ),
            (format!("{l}rate = 0.0"), "[ros2] rate 0 must be > 0"),
            (
                format!("{l}controller_joints = [\"a\", \"b\", \"a\"]"),
                "names `a` twice",
            ),
            (
                format!("{l}hold = {{ a = nan }}"),
                "[ros2] hold a = NaN is not finite",
            ),
            (format!("{l}stale_ms = 0"), "[ros2] stale_ms 0 must be > 0"),
            (
                format!("{l}max_velocity = -1.0"),
                "[ros2] max_velocity -1 must be > 0",
            ),
        ] {
            let e = System::from_toml_str(&with(&section), &origin, &systems)
                .unwrap_err()
                .to_string();
            assert!(
                e.contains(says) && e.contains("reach.toml"),
                "{section}: {e}"
            );
        }
    }

    #[test]
    fn bad_default_tasks_are_refused_naming_the_file() {
        for (task, says) in [
            (
                "task = { quality = { at_leest = [0.4] } }",
                "did not match any variant",
            ),
            (
                "task = { quality = [nan] }",
                "task `quality`: the values must be finite",
            ),
            ("task = { quality = [] }", "at least one"),
        ] {
            let e = exp2_with(task, "bad").unwrap_err().to_string();
            assert!(e.contains(says) && e.contains("exp2.toml"), "{task}: {e}");
        }
    }
}
