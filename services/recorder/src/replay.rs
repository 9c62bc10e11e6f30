//! `skillfield replay`: a recording's bus messages published back onto a namespace at their
//! recorded timing.

use crate::tap::Filter;
use crate::{RAW_ENCODING, RAW_PREFIX};
use anyhow::{Context as _, Result, bail};
use skillfield_bus::raw::{Layout, RawOutbox, layout};
use skillfield_bus::topics::{self, TopicDecl};
use skillfield_bus::{Bus, DEFAULT_NAMESPACE};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Options of `skillfield replay`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReplayArgs {
    /// The MCAP file (written by `skillfield record`).
    pub file: PathBuf,
    /// Namespace to publish into.
    #[arg(long, default_value = DEFAULT_NAMESPACE)]
    pub namespace: String,
    /// Playback speed: 2 plays twice as fast as recorded.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Topics to replay, comma-separated, as for `record` (default: all recorded).
    #[arg(long, value_delimiter = ',')]
    pub topics: Vec<String>,
}

/// What a replay did.
#[derive(Debug, Clone, Default)]
pub struct ReplayReport {
    /// Messages published per bus service.
    pub counts: BTreeMap<String, u64>,
    /// Seconds the replay took.
    pub seconds: f64,
    /// If the file ended early: where, and why (what it held before was replayed).
    pub truncated: Option<String>,
}

impl ReplayReport {
    /// Messages published in all.
    pub fn messages(&self) -> u64 {
        self.counts.values().sum()
    }
}

/// A recorded bus channel this build can publish.
struct Recorded {
    decl: &'static TopicDecl,
    service: String,
    skill: Option<String>,
}

/// Checks a raw channel's schema against this build: its type name with version and its
/// byte layout must be ours.
fn check_channel(ch: &mcap::Channel<'_>) -> Result<Recorded, String> {
    let service = ch.topic.strip_prefix(RAW_PREFIX).unwrap_or(&ch.topic);
    let Some((decl, skill)) = topics::topic_of(service) else {
        return Err(format!("`{}`: no such topic in this build", ch.topic));
    };
    let Some(schema) = &ch.schema else {
        return Err(format!("`{}`: recorded without a schema", ch.topic));
    };
    if schema.name != decl.type_name {
        return Err(format!(
            "`{}`: recorded as {}, this build has {}",
            ch.topic, schema.name, decl.type_name
        ));
    }
    let doc: serde_json::Value = serde_json::from_slice(&schema.data)
        .map_err(|e| format!("`{}`: its schema is not the layout JSON: {e}", ch.topic))?;
    let recorded = match doc["layout"].as_str() {
        Some("fixed") => doc["bytes"].as_u64().map(|b| Layout::Fixed(b as usize)),
        Some("slice") => doc["header_bytes"]
            .as_u64()
            .map(|b| Layout::Slice(b as usize)),
        _ => None,
    };
    let ours = layout(decl);
    if recorded.is_none() || recorded != ours {
        return Err(format!(
            "`{}`: recorded layout {}, this build's {}",
            ch.topic,
            recorded.map_or("unknown".into(), Layout::describe),
            ours.map_or("none".into(), Layout::describe)
        ));
    }
    Ok(Recorded {
        decl,
        service: service.to_string(),
        skill,
    })
}

/// Reads `path`, checking that it is an MCAP file.
fn read_file(path: &Path) -> Result<Vec<u8>> {
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    if !bytes.starts_with(mcap::MAGIC) {
        bail!(
            "{}: not an MCAP file (it does not start with the MCAP magic bytes)",
            path.display()
        );
    }
    Ok(bytes)
}

/// Passes over the messages of `bytes` in file order, calling `f` with each; returns where
/// and why the file ended early, if it did.
fn each_message(
    bytes: &[u8],
    mut f: impl FnMut(&mcap::Message<'_>) -> Result<()>,
) -> Result<Option<String>> {
    let stream = mcap::MessageStream::new(bytes).context("reading the MCAP header")?;
    let mut n = 0u64;
    for m in stream {
        match m {
            Ok(m) => {
                f(&m)?;
                n += 1;
            }
            Err(e) => return Ok(Some(format!("after {n} messages: {e}"))),
        }
    }
    Ok(None)
}

/// `skillfield replay`: checks every recorded bus channel against this build (type names,
/// versions, layouts; a mismatch refuses the file naming them), then publishes the messages
/// in file order at their recorded timing divided by `speed`. A truncated file (a killed
/// recorder's `.part`) replays what it holds and says so in the report.
pub fn replay(args: &ReplayArgs) -> Result<ReplayReport> {
    if !(args.speed.is_finite() && args.speed > 0.0) {
        bail!(
            "--speed {}: give a positive factor (2 plays twice as fast)",
            args.speed
        );
    }
    let filter = Filter::new(&args.topics)?;
    let bytes = read_file(&args.file)?;
    let name = args.file.display().to_string();
    // First pass: the channels, checked before anything is published.
    let mut channels: BTreeMap<u16, Option<Recorded>> = BTreeMap::new();
    let mut refused = Vec::new();
    let mut raw_messages = 0u64;
    let truncated = each_message(&bytes, |m| {
        let ch = &m.channel;
        if ch.message_encoding == RAW_ENCODING {
            raw_messages += 1;
            channels
                .entry(ch.id)
                .or_insert_with(|| match check_channel(ch) {
                    Ok(r) => filter.takes(r.decl, &r.service).then_some(r),
                    Err(e) => {
                        refused.push(e);
                        None
                    }
                });
        }
        Ok(())
    })
    .with_context(|| format!("{name}: not a readable MCAP file"))?;
    if !refused.is_empty() {
        bail!(
            "{name}: recorded by another build: {} (replay it with the skillfield that recorded it)",
            refused.join("; ")
        );
    }
    if raw_messages == 0
        && let Some(why) = &truncated
    {
        bail!("{name}: truncated before its first bus message: it ends {why}");
    }
    if raw_messages == 0 {
        bail!("{name}: holds no skillfield bus messages (channels `{RAW_PREFIX}...`)");
    }
    if channels.values().all(Option::is_none) {
        bail!("{name}: none of the recorded topics is among --topics");
    }
    // Second pass: publish.
    let bus = Bus::open(&args.namespace, "replay")?;
    let mut outs: BTreeMap<u16, RawOutbox<'_>> = BTreeMap::new();
    let mut report = ReplayReport {
        truncated: truncated.clone(),
        ..Default::default()
    };
    let start = Instant::now();
    let mut t0 = None;
    each_message(&bytes, |m| {
        let Some(Some(rec)) = channels.get(&m.channel.id) else {
            return Ok(());
        };
        let t0 = *t0.get_or_insert(m.log_time);
        let due = start
            + Duration::from_secs_f64(m.log_time.saturating_sub(t0) as f64 * 1e-9 / args.speed);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let out = match outs.entry(m.channel.id) {
            std::collections::btree_map::Entry::Occupied(o) => o.into_mut(),
            std::collections::btree_map::Entry::Vacant(v) => {
                v.insert(bus.raw_publisher(rec.decl, rec.skill.as_deref())?)
            }
        };
        out.send(&m.data)
            .with_context(|| format!("{name}: message {} of `{}`", m.sequence, m.channel.topic))?;
        *report.counts.entry(rec.service.clone()).or_default() += 1;
        Ok(())
    })?;
    report.seconds = start.elapsed().as_secs_f64();
    Ok(report)
}
