//! The bridge: a namespace's topics mirrored to and from other hosts over zenoh, so a skill on
//! a workstation joins the system on the robot's computer like a local one.
//!
//! Each bridge reads every topic of its namespace (raw bytes, [`skillfield_bus::raw`]) and
//! puts each message under the key `skillfield/<domain>/<host>/<service>`; it subscribes to
//! `skillfield/<domain>/**` from remote peers and publishes what arrives into its namespace
//! through the typed ports (with their wake-up and announce events, so the arbiter discovers a
//! remote skill as it discovers a local one). It leaves out what it published itself (every
//! bus message names its publisher), so messages never echo between hosts, and a bridge
//! passes on only its own host's messages: in a star of peers around one host, the others
//! see that host's topics, not each other's.
//!
//! Not mirrored: `system` (the launcher's pids mean nothing on another host; a skill started
//! there would take the remote launcher for dead), `launcher/request` and `launcher/reply`
//! (each host's launcher starts its own host's processes) and the event services. Two of their uses
//! cross hosts as bridge messages of their own (`skillfield/<domain>/bridge/<verb>/<skill>`):
//! for each remote skill the bridge listens on that skill's control service here, so
//! `skill stop` on any host reaches it (`stop`), and a bridge whose local skill stopped says
//! so (`left`), so it leaves the other hosts at once. A per-skill topic that has heard nothing
//! from the network for `--stale-ms` loses its publisher here, so a skill whose host died or
//! whose link broke leaves the system; its next message brings it back.
//!
//! What arrives is checked before it is published: the key must name a declared topic, the
//! frame must carry this build's type name and version for it, the size must be the type's
//! layout, and the floats must be finite. Anything else is dropped with a log line naming the
//! sending host and the topic.
//!
//! The sending host is the host segment of the key. Over TLS ([`trust`]) it is the common name
//! of the certificate of the link the message came over (zenoh's access control lets a peer
//! put only under its own certificate's host), and a skill's responses are published here with
//! that host, so `skill list` shows the certificate's host; `--allow` says which host may
//! publish which topics, and a message from a host that may not is dropped with a log line.
//! Over plain TCP the host is what the peer says.

use anyhow::{Context as _, Result, bail};
use skillfield_bus::raw::{RawInbox, RawOutbox};
use skillfield_bus::topics::{self, TopicDecl};
use skillfield_bus::{Bus, DEFAULT_NAMESPACE, Notification, Wake, wait_once};
use std::collections::{BTreeMap, HashSet};
use std::time::{Duration, Instant};
use zenoh::Wait;

pub mod certs;
mod frame;
pub mod trust;
pub use frame::{Frame, FrameError};
use std::path::PathBuf;

/// Options of `skillfield bridge`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Namespace to mirror.
    #[arg(long, default_value = DEFAULT_NAMESPACE)]
    pub namespace: String,
    /// The network key space shared by the bridged hosts (default: the namespace's name).
    #[arg(long)]
    pub domain: Option<String>,
    /// Accept peers on this zenoh endpoint (`quic/0.0.0.0:7447`, `tls/...`; `tcp/` only on
    /// loopback or with `--insecure`); repeatable.
    #[arg(long)]
    pub listen: Vec<String>,
    /// Connect to a peer at this zenoh endpoint (`tcp/robot.local:7447`); repeatable.
    #[arg(long)]
    pub connect: Vec<String>,
    /// This host's name in the frames it sends (default: the common name of `--tls-cert`,
    /// else `$SKILLFIELD_HOST`, else the hostname). With TLS it must be the certificate's.
    #[arg(long)]
    pub host: Option<String>,
    /// Mutual TLS: the CA (PEM) a peer's certificate must be signed by; with `--tls-cert` and
    /// `--tls-key`, every endpoint is `quic/ADDR:PORT` or `tls/ADDR:PORT` (see `skillfield
    /// certs`).
    #[arg(long, value_name = "FILE")]
    pub tls_ca: Option<PathBuf>,
    /// Mutual TLS: this host's certificate (PEM); its common name is this host's name.
    #[arg(long, value_name = "FILE")]
    pub tls_cert: Option<PathBuf>,
    /// Mutual TLS: the key of `--tls-cert` (PEM).
    #[arg(long, value_name = "FILE")]
    pub tls_key: Option<PathBuf>,
    /// Host HOST may publish the topics matching the patterns (`ws-1=skills/**,tasks/request`;
    /// `*` one segment, `**` any); repeatable. Without any, every host may publish every
    /// topic (plain TCP only: with TLS, name the hosts).
    #[arg(long, value_name = "HOST=TOPIC,...")]
    pub allow: Vec<trust::Allow>,
    /// Listen beyond loopback without TLS (anyone who reaches the port can read every topic
    /// and publish commands).
    #[arg(long)]
    pub insecure: bool,
    /// Allow `tls/` endpoints, whose zenoh link is unsound (eclipse-zenoh/zenoh#2557: a
    /// bridge on it can crash with a memory error). Use `quic/` instead.
    #[arg(long)]
    pub unsound_tls: bool,
    /// A remote skill's topics lose their publisher here after this long without a message
    /// (ms).
    #[arg(long, default_value_t = 500)]
    pub stale_ms: u64,
    /// Stop after this many seconds (default: at SIGINT or SIGTERM).
    #[arg(long)]
    pub duration: Option<f64>,
    /// The launcher that started this process (PID:START): the bridge stops when it is gone.
    #[arg(long, hide = true)]
    pub launcher: Option<skillfield_bus::process::ProcessId>,
}

/// The key of `service` sent by `host` in `domain`.
pub fn key(domain: &str, host: &str, service: &str) -> String {
    format!("skillfield/{domain}/{host}/{service}")
}

/// The key of a bridge message (`stop`, `left`) about skill `skill` sent by `host`.
fn bridge_key(domain: &str, host: &str, verb: &str, skill: &str) -> String {
    format!("skillfield/{domain}/{host}/bridge/{verb}/{skill}")
}

/// `map`'s entry (by service) for skill `skill`'s response (none for a name that is none).
fn response_of<'m, V>(map: &'m BTreeMap<String, V>, skill: &str) -> Option<&'m V> {
    topics::RESPONSE
        .service(Some(skill))
        .ok()
        .and_then(|s| map.get(&s))
}

/// Whether a topic is mirrored.
fn mirrored(t: &TopicDecl) -> bool {
    ![
        topics::SYSTEM.pattern,
        topics::LAUNCH_REQUEST.pattern,
        topics::LAUNCH_REPLY.pattern,
    ]
    .contains(&t.pattern)
}

/// A zenoh configuration: peer mode, no multicast scouting, the given endpoints; with TLS,
/// mutual TLS and the access control that binds each host to its certificate
/// ([`trust::acl_json`]).
fn config(
    args: &Args,
    tls: Option<&trust::Tls>,
    domain: &str,
    perms: &trust::Permissions,
) -> Result<zenoh::Config> {
    if args.listen.is_empty() && args.connect.is_empty() {
        bail!("give at least one --listen or --connect endpoint (tcp/ADDR:PORT)");
    }
    let mut c = zenoh::Config::default();
    let json = |v: &[String]| serde_json::to_string(v).expect("strings serialise");
    let set = |c: &mut zenoh::Config, k: &str, v: &str| {
        c.insert_json5(k, v)
            .map_err(|e| anyhow::anyhow!("zenoh configuration {k} = {v}: {e}"))
    };
    set(&mut c, "mode", "\"peer\"")?;
    set(&mut c, "scouting/multicast/enabled", "false")?;
    set(&mut c, "listen/endpoints", &json(&args.listen))?;
    set(&mut c, "connect/endpoints", &json(&args.connect))?;
    // Keep trying a peer that is not up yet or went away.
    set(&mut c, "connect/timeout_ms", "-1")?;
    set(&mut c, "connect/exit_on_failure", "false")?;
    if let Some(t) = tls {
        let path = |p: &std::path::Path| {
            serde_json::to_string(&p.display().to_string()).expect("strings serialise")
        };
        let l = "transport/link/tls";
        set(&mut c, &format!("{l}/root_ca_certificate"), &path(&t.ca))?;
        set(&mut c, &format!("{l}/listen_certificate"), &path(&t.cert))?;
        set(&mut c, &format!("{l}/listen_private_key"), &path(&t.key))?;
        set(&mut c, &format!("{l}/connect_certificate"), &path(&t.cert))?;
        set(&mut c, &format!("{l}/connect_private_key"), &path(&t.key))?;
        set(&mut c, &format!("{l}/enable_mtls"), "true")?;
        // A host is who its CA-signed certificate names, whatever address it is reached at
        // (lab hosts often have no DNS names): names are not checked against addresses.
        set(&mut c, &format!("{l}/verify_name_on_connect"), "false")?;
        set(&mut c, &format!("{l}/close_link_on_expiration"), "true")?;
        set(
            &mut c,
            "access_control",
            &trust::acl_json(domain, &perms.hosts()),
        )?;
    }
    Ok(c)
}

/// A local topic read and put on the network.
struct Export {
    inbox: RawInbox,
    publisher: zenoh::pubsub::Publisher<'static>,
    /// For a topic with history: its last frame and when it went out.
    last: Option<(zenoh::bytes::ZBytes, Instant)>,
    /// Whether a process of this host published on it (not only this bridge's imports): a
    /// skill is this host's when its response export is.
    local: bool,
}

/// A topic with history that has been quiet this long has its last message put again, so a
/// peer that connected (or reconnected) since gets it: a skill's description is published
/// once, the task table only when it changes. Receivers take it as what it is, the newest
/// message of that topic.
const REPEAT_QUIET: Duration = Duration::from_secs(1);

/// A remote topic published here.
struct Import<'b> {
    outbox: RawOutbox<'b>,
    last: Instant,
    /// The skill, for a per-skill topic.
    skill: Option<String>,
}

impl Import<'_> {
    fn is_response(&self) -> bool {
        self.outbox.topic().pattern == topics::RESPONSE.pattern
    }
}

/// Remote skills gone quiet: no response for `stale` (for one with no response here, none
/// of its topics for that long).
fn quiet(imports: &BTreeMap<String, Import<'_>>, stale: Duration) -> Vec<String> {
    let mut heard: BTreeMap<&str, (Instant, bool)> = BTreeMap::new();
    for i in imports.values() {
        let Some(skill) = i.skill.as_deref() else {
            continue;
        };
        let e = heard.entry(skill).or_insert((i.last, i.is_response()));
        if i.is_response() {
            *e = (i.last, true);
        } else if !e.1 {
            e.0 = e.0.max(i.last);
        }
    }
    heard
        .into_iter()
        .filter(|(_, (last, _))| last.elapsed() > stale)
        .map(|(skill, _)| skill.to_string())
        .collect()
}

/// Counts a message from the network that is not published here and says why, naming the
/// sending host and the topic (or key): the same host, topic and reason at most once a
/// second, with the count of the ones not logged (a host that may not publish the state
/// sends a thousand a second).
fn dropped(report: &mut Report, peer: &str, topic: &str, why: impl std::fmt::Display) {
    report.dropped += 1;
    let why = why.to_string();
    let key = format!("{peer}\u{0}{topic}\u{0}{why}");
    // Reasons that carry numbers could make many keys: forget them all now and then.
    if report.said.len() > 1024 {
        report.said.clear();
    }
    let Some(n) = report.said.entry(key).or_default().say(DROP_LOG_EVERY) else {
        return;
    };
    let more = if n == 0 {
        String::new()
    } else {
        format!(" ({n} more since the last line, not logged)")
    };
    tracing::warn!(peer, topic, "dropped a message: {why}{more}");
}

/// A dropped message's log line is said at most this often per host, topic and reason.
const DROP_LOG_EVERY: Duration = Duration::from_secs(1);

/// Counters of one run.
#[derive(Debug, Clone, Default)]
pub struct Report {
    /// Messages put on the network, per service.
    pub sent: BTreeMap<String, u64>,
    /// Messages published here from the network, per service.
    pub received: BTreeMap<String, u64>,
    /// Messages from the network dropped (malformed, or from a host that may not publish
    /// them).
    pub dropped: u64,
    /// The log line of a drop, by host, topic and reason.
    said: BTreeMap<String, skillfield_bus::SparseLog>,
}

/// `skillfield bridge`: runs until `--duration` or SIGINT/SIGTERM.
pub fn run(args: &Args) -> Result<Report> {
    let domain = args
        .domain
        .clone()
        .unwrap_or_else(|| args.namespace.clone());
    if domain.is_empty() || domain.contains(['*', '$', '?', '#']) || domain.starts_with('/') {
        bail!("--domain `{domain}`: use a plain key segment (letters, digits, -, _)");
    }
    let tls = trust::Tls::from_args(
        args.tls_ca.as_deref(),
        args.tls_cert.as_deref(),
        args.tls_key.as_deref(),
    )?;
    trust::check_endpoints(&args.listen, &args.connect, tls.is_some(), args.insecure)?;
    let unsound = trust::check_tls_link(&args.listen, &args.connect, args.unsound_tls)?;
    let host = match (&tls, &args.host) {
        (Some(t), h) => {
            let cn = t.host()?;
            if let Some(h) = h
                && *h != cn
            {
                bail!(
                    "--host {h}: with TLS this host is its certificate's ({cn} in {})",
                    t.cert.display()
                );
            }
            cn
        }
        (None, Some(h)) => h.clone(),
        (None, None) => skillfield_bus::name_str(&skillfield_bus::host_name()),
    };
    certs::check_host(&host)?;
    let perms = trust::Permissions((!args.allow.is_empty()).then(|| args.allow.clone()));
    if tls.is_some() && perms.0.is_none() {
        bail!(
            "with TLS, name the hosts that may publish and what: --allow HOST=TOPIC,... \
             (`--allow robot=**` lets host robot publish everything)"
        );
    }
    if let Some(e) = unsound {
        tracing::warn!(
            endpoint = e,
            "--unsound-tls: zenoh 1.10's tls/ link drives one rustls connection from its \
             reading and its writing task at once (eclipse-zenoh/zenoh#2557, open); with traffic \
             both ways this bridge can crash with a memory error. Use quic/ (the same \
             certificates; docs/tls.md)"
        );
    }
    if args.insecure {
        tracing::warn!(
            listen = ?args.listen,
            "--{}",
            skillfield_bus::view::INSECURE_WARNING
        );
    }
    let bus = Bus::open(&args.namespace, "bridge")?;
    let session = zenoh::open(config(args, tls.as_ref(), &domain, &perms)?)
        .wait()
        .map_err(|e| anyhow::anyhow!("opening the zenoh session: {e}"))?;
    let remote = session
        .declare_subscriber(format!("skillfield/{domain}/**"))
        .allowed_origin(zenoh::sample::Locality::Remote)
        .wait()
        .map_err(|e| anyhow::anyhow!("subscribing to skillfield/{domain}/**: {e}"))?;
    tracing::info!(
        namespace = args.namespace,
        domain,
        host,
        listen = ?args.listen,
        connect = ?args.connect,
        tls = tls.is_some(),
        allow = ?args.allow.iter().map(ToString::to_string).collect::<Vec<_>>(),
        "bridging"
    );
    let announce = bus.listener(&topics::ANNOUNCE)?;
    let ws = bus.wait_set()?;
    let _guard = ws
        .attach_notification(&announce)
        .context("attaching the announce listener")?;
    // A local message wakes the bridge at once (the topics' wake-up events); messages from
    // the network are looked for at least every millisecond.
    let wakers = [
        &topics::STATE_WAKE,
        &topics::COMMAND_WAKE,
        &topics::TASKS_WAKE,
        &topics::ARBITER_WAKE,
    ]
    .into_iter()
    .map(|e| bus.listener(e))
    .collect::<Result<Vec<_>, _>>()?;
    let _wake_guards = wakers
        .iter()
        .map(|l| ws.attach_notification(l))
        .collect::<Result<Vec<_>, _>>()
        .context("attaching the wake-up listeners")?;
    let start = Instant::now();
    let until = args
        .duration
        .map(|d| start + Duration::from_secs_f64(d.max(0.0)));
    let stale = Duration::from_millis(args.stale_ms);
    let prefix = format!("skillfield/{domain}/");
    let mut exports: BTreeMap<String, Export> = BTreeMap::new();
    let mut imports: BTreeMap<String, Import<'_>> = BTreeMap::new();
    let mut own: HashSet<u128> = HashSet::new();
    // Remote skills' control services here (`skill stop` on this host), by skill.
    let mut controls: BTreeMap<String, skillfield_bus::EventListener> = BTreeMap::new();
    let mut report = Report::default();
    let mut last_scan: Option<Instant> = None;
    let mut last_connect = Instant::now();
    let mut watch = skillfield_bus::process::LauncherWatch::new(args.launcher);
    loop {
        // Local topics that appeared: read them.
        let announced = skillfield_bus::drain_for(&announce, Notification::NotifierCreated);
        // Often: a skill creates its info topic just after the response that announced it.
        if announced || last_scan.is_none_or(|t| t.elapsed() >= Duration::from_millis(200)) {
            last_scan = Some(Instant::now());
            for t in bus.topics()? {
                if !mirrored(t.topic) || exports.contains_key(&t.service) {
                    continue;
                }
                if t.type_name != t.topic.type_name {
                    tracing::warn!(
                        service = t.service,
                        found = t.type_name,
                        "a topic of another build: not bridged"
                    );
                    continue;
                }
                let inbox = match bus.raw_subscriber(&t) {
                    Ok(i) => i,
                    Err(e) if e.is_missing() => continue,
                    Err(e) => return Err(e.into()),
                };
                let publisher = session
                    .declare_publisher(key(&domain, &host, &t.service))
                    // Sent at once, not batched with what follows.
                    .express(true)
                    .wait()
                    .map_err(|e| anyhow::anyhow!("declaring {}: {e}", t.service))?;
                exports.insert(
                    t.service.clone(),
                    Export {
                        inbox,
                        publisher,
                        last: None,
                        local: false,
                    },
                );
            }
        }
        // Local messages out (not those this bridge published).
        let mut gone = Vec::new();
        for (service, e) in &mut exports {
            let latched = e.inbox.topic().qos.history > 0;
            while let Some(m) = e.inbox.next()? {
                if own.contains(&m.publisher) {
                    continue;
                }
                let frame = zenoh::bytes::ZBytes::from(Frame::encode(
                    &host,
                    e.inbox.topic().type_name,
                    &m.bytes,
                ));
                if let Err(err) = e.publisher.put(frame.clone()).wait() {
                    tracing::warn!(service, "putting a message: {err}");
                }
                if latched {
                    e.last = Some((frame, Instant::now()));
                }
                e.local = true;
                *report.sent.entry(service.clone()).or_default() += 1;
            }
            // A topic whose publisher is gone (an arbiter that died) is not repeated.
            if !e.inbox.has_publisher() {
                e.last = None;
            }
            if let Some((frame, at)) = &mut e.last
                && at.elapsed() >= REPEAT_QUIET
            {
                let _ = e.publisher.put(frame.clone()).wait();
                *at = Instant::now();
            }
            if e.inbox.topic().per_skill() && !e.inbox.has_publisher() {
                gone.push(service.clone());
            }
        }
        // A bridge message is a frame with the verb as its type and nothing in it.
        let say = |verb: &str, skill: &str| {
            if let Err(err) = session
                .put(
                    bridge_key(&domain, &host, verb, skill),
                    Frame::encode(&host, verb, &[]),
                )
                .wait()
            {
                tracing::warn!(skill, verb, "putting a bridge message: {err}");
            }
        };
        for s in gone {
            // A local skill stopped: the other hosts withdraw it now, not after the stale time.
            if let Some(e) = exports.remove(&s)
                && e.local
                && let Some(Some(skill)) = topics::RESPONSE.instance_of(&s)
            {
                say("left", &skill);
            }
        }
        // `skill stop` here for a remote skill: ask its host.
        for (skill, l) in &controls {
            if skillfield_bus::stop_requested(l) {
                tracing::info!(skill, "stop requested here: forwarded to the skill's host");
                say("stop", skill);
            }
        }
        let mut withdraw: Vec<String> = Vec::new();
        // Remote messages in.
        while let Ok(Some(sample)) = remote.try_recv() {
            let k = sample.key_expr().as_str();
            let bytes = sample.payload().to_bytes();
            // The sender: the key's host segment (over TLS, its certificate's: see `trust`).
            let Some((peer, service)) = k.strip_prefix(&prefix).and_then(|r| r.split_once('/'))
            else {
                continue;
            };
            if !perms.may(peer, service) {
                dropped(&mut report, peer, service, "this host may not publish it");
                continue;
            }
            if let Some(rest) = service.strip_prefix("bridge/") {
                match rest.split_once('/') {
                    // Only the skill's own host acts on a stop (a bridge that mirrors the
                    // skill has its export too, but never published on it itself).
                    Some(("stop", skill))
                        if response_of(&exports, skill).is_some_and(|e| e.local) =>
                    {
                        tracing::info!(skill, peer, "stop request from the network");
                        if let Err(err) = bus.stop_skill(skill) {
                            tracing::warn!(skill, "stopping: {err}");
                        }
                    }
                    Some(("left", skill)) if response_of(&imports, skill).is_some() => {
                        tracing::info!(skill, peer, "the skill stopped on its host");
                        withdraw.push(skill.to_string());
                    }
                    Some(("stop" | "left", _)) => {}
                    _ => dropped(&mut report, peer, k, "an unknown bridge message"),
                }
                continue;
            }
            let (decl, skill) = match topics::topic_of(service) {
                Some(x) if mirrored(x.0) => x,
                _ => {
                    dropped(&mut report, peer, k, "no such topic in this build");
                    continue;
                }
            };
            let frame = match Frame::decode(&bytes, decl) {
                Ok(f) => f,
                Err(err) => {
                    dropped(&mut report, peer, service, err);
                    continue;
                }
            };
            let import = match imports.entry(service.to_string()) {
                std::collections::btree_map::Entry::Occupied(o) => o.into_mut(),
                std::collections::btree_map::Entry::Vacant(v) => {
                    // What the network sends never ends the bridge: a topic that cannot be
                    // published here (no room for another publisher, a skill of that name
                    // with other settings) is dropped like a malformed message.
                    let outbox = match bus.raw_publisher(decl, skill.as_deref()) {
                        Ok(o) => o,
                        Err(err) => {
                            dropped(
                                &mut report,
                                peer,
                                service,
                                format_args!("cannot publish it here: {err}"),
                            );
                            continue;
                        }
                    };
                    tracing::info!(peer, topic = service, "importing");
                    if decl.pattern == topics::RESPONSE.pattern
                        && let Some(skill) = skill.as_deref()
                    {
                        match bus.listener_of(&topics::CONTROL, skill) {
                            Ok(l) => {
                                controls.insert(skill.to_string(), l);
                            }
                            Err(err) => {
                                tracing::warn!(skill, "`skill stop` here will not reach it: {err}")
                            }
                        }
                    }
                    v.insert(Import {
                        outbox,
                        last: Instant::now(),
                        skill,
                    })
                }
            };
            import.last = Instant::now();
            let payload = with_host(decl, frame.payload, peer);
            if let Err(err) = import.outbox.send(&payload) {
                dropped(&mut report, peer, service, err);
                continue;
            }
            if let Some(id) = import.outbox.publisher_id() {
                own.insert(id);
            }
            *report.received.entry(service.to_string()).or_default() += 1;
        }
        // Now and then: remote skills gone quiet (no response for the stale time) lose all
        // their topics here, so they leave as a stopped local skill does; readers that
        // appeared late get the history of the rarely published topics.
        let periodic = last_connect.elapsed() >= Duration::from_millis(100);
        if periodic {
            last_connect = Instant::now();
            for skill in quiet(&imports, stale) {
                tracing::info!(
                    skill,
                    "no response from the network for {} ms: withdrawn",
                    args.stale_ms
                );
                withdraw.push(skill);
            }
        }
        for skill in withdraw {
            controls.remove(&skill);
            imports.retain(|_, i| {
                let theirs = i.skill.as_deref() == Some(skill.as_str());
                if theirs && let Some(id) = i.outbox.publisher_id() {
                    own.remove(&id);
                }
                !theirs
            });
        }
        if periodic {
            for i in imports.values() {
                i.outbox.update_connections()?;
            }
        }
        if until.is_some_and(|u| Instant::now() >= u) {
            break;
        }
        if watch.gone(Instant::now()) {
            tracing::info!("the launcher is gone: stopping");
            break;
        }
        if wait_once(&ws, Duration::from_millis(1), |_| {})? == Wake::Stop {
            break;
        }
        for l in &wakers {
            skillfield_bus::drain(l);
        }
    }
    drop(remote);
    let _ = session.close().wait();
    Ok(report)
}

/// A skill's response says which host the skill runs on: here, the host it came from (over
/// TLS, its certificate's), whatever the sender wrote. Other messages as they are; a
/// response copied only when the two differ.
fn with_host<'p>(decl: &TopicDecl, payload: &'p [u8], host: &str) -> std::borrow::Cow<'p, [u8]> {
    use std::borrow::Cow;
    const AT: usize = std::mem::offset_of!(skillfield_bus::ResponseHeader, host);
    let Some(name) = skillfield_bus::name(host) else {
        return Cow::Borrowed(payload);
    };
    if decl.pattern != topics::RESPONSE.pattern
        || payload.len() < AT + name.len()
        || payload[AT..AT + name.len()] == name[..]
    {
        return Cow::Borrowed(payload);
    }
    let mut p = payload.to_vec();
    p[AT..AT + name.len()].copy_from_slice(&name);
    Cow::Owned(p)
}

/// Checks that the floats of a message of `decl` are finite and a field's units well-formed
/// (the checked layout given); else says which value or unit is bad, e.g. `joints[2] is
/// NaN`.
pub(crate) fn check_values(decl: &TopicDecl, bytes: &[u8]) -> Result<(), String> {
    use skillfield_bus::{Command, ResponseHeader, SelectionHeader, State, Task};
    fn read<T: bytemuck::Pod>(b: &[u8]) -> T {
        bytemuck::pod_read_unaligned(&b[..size_of::<T>()])
    }
    /// The first value of `v` that is NaN or infinite, named `name[i]`.
    fn all<T: Copy + Into<f64>>(name: &str, v: &[T]) -> Result<(), String> {
        match v
            .iter()
            .map(|&x| x.into())
            .enumerate()
            .find(|(_, x)| !x.is_finite())
        {
            Some((i, x)) => Err(format!("{name}[{i}] is {x}")),
            None => Ok(()),
        }
    }
    fn one<T: Copy + Into<f64>>(name: &str, x: T) -> Result<(), String> {
        let x: f64 = x.into();
        if x.is_finite() {
            Ok(())
        } else {
            Err(format!("{name} is {x}"))
        }
    }
    // A field's units: well-formed (ascending, inside the field, finite and non-zero).
    fn units<H: skillfield_bus::SliceHeader>(bytes: &[u8]) -> Result<(), String> {
        let (h, units) = skillfield_bus::raw::slice_parts::<H>(bytes)
            .ok_or_else(|| "units: the payload is not whole units".to_string())?;
        skillfield_bus::field::check_units(h.content().units, &units)
            .map_err(|e| format!("units: {e}"))
    }
    let p = decl.pattern;
    if p == topics::STATE.pattern {
        let s: State = read(bytes);
        all("joints", &s.joints)?;
        all("hand", &s.hand)?;
        one("quality", s.quality)
    } else if p == topics::COMMAND.pattern {
        all("joints", &read::<Command>(bytes).joints)
    } else if p == topics::TASK_REQUEST.pattern {
        all("values", &read::<Task>(bytes).values)
    } else if p == topics::SELECTION.pattern {
        let h: SelectionHeader = read(bytes);
        all("posture", &h.posture)?;
        all("command", &h.command)?;
        units::<SelectionHeader>(bytes)
    } else if p == topics::RESPONSE.pattern {
        let h: ResponseHeader = read(bytes);
        one("priority", h.priority)?;
        one("task_error", h.task_error)?;
        let bad = h.jacobian.iter().enumerate().find_map(|(r, row)| {
            let c = row.iter().position(|x| !x.is_finite())?;
            Some(format!("jacobian[{r}][{c}] is {}", row[c]))
        });
        if let Some(bad) = bad {
            return Err(bad);
        }
        all("error", &h.error)?;
        units::<ResponseHeader>(bytes)
    } else if p == topics::DNF_INPUT.pattern {
        units::<skillfield_bus::DnfInputHeader>(bytes)
    } else {
        Ok(())
    }
}

#[cfg(test)]
mod section_tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    #[test]
    fn a_bridge_section_survives_its_command_line() {
        let full = skillfield_system::BridgeSection {
            domain: Some("lab-1".into()),
            host: Some("-robot".into()),
            listen: vec!["tcp/127.0.0.1:7447".into(), "tcp/[::1]:7448".into()],
            connect: vec!["tcp/10.0.0.2:7447".into()],
            tls_ca: Some("/c/ca.pem".into()),
            tls_cert: Some("-c/robot.pem".into()),
            tls_key: Some("c/robot.key".into()),
            insecure: true,
            unsound_tls: true,
            allow: vec![skillfield_system::BridgeAllow {
                hosts: vec!["ws-1".into(), "ws-2".into()],
                topics: vec!["skills/**".into(), "tasks/request".into()],
            }],
            ..Default::default()
        };
        for b in [skillfield_system::BridgeSection::default(), full] {
            let mut line: Vec<std::ffi::OsString> =
                vec!["bridge".into(), "--namespace".into(), "x".into()];
            line.extend(b.to_args());
            let a = Cli::try_parse_from(line).unwrap().args;
            assert_eq!(a.namespace, "x");
            assert_eq!((a.domain, a.host), (b.domain, b.host));
            assert_eq!((a.listen, a.connect), (b.listen, b.connect));
            assert_eq!(
                (a.tls_ca, a.tls_cert, a.tls_key),
                (b.tls_ca, b.tls_cert, b.tls_key)
            );
            assert_eq!((a.insecure, a.unsound_tls), (b.insecure, b.unsound_tls));
            let allow: Vec<String> = a.allow.iter().map(ToString::to_string).collect();
            let want: Vec<String> = b
                .allow
                .iter()
                .flat_map(|r| {
                    r.hosts
                        .iter()
                        .map(|h| format!("{h}={}", r.topics.join(",")))
                })
                .collect();
            assert_eq!(allow, want);
        }
    }

    /// The same drop (host, topic, reason) 100 times in a row is counted 100 times and
    /// logged once; a second later the next one is logged again with the count of the others;
    /// another topic has its own line.
    #[test]
    fn repeated_drops_are_counted_and_said_once_a_second() {
        let mut r = Report::default();
        for _ in 0..100 {
            dropped(&mut r, "hostC", "state", "this host may not publish it");
        }
        dropped(&mut r, "hostC", "command", "this host may not publish it");
        assert_eq!(r.dropped, 101);
        let key = "hostC\u{0}state\u{0}this host may not publish it";
        assert_eq!(r.said[key].left_out(), 99, "left out since the first line");
        assert_eq!(r.said.len(), 2);
        r.said.get_mut(key).unwrap().backdate(DROP_LOG_EVERY);
        dropped(&mut r, "hostC", "state", "this host may not publish it");
        assert_eq!(r.said[key].left_out(), 0, "said again, the count reset");
    }
}
