//! The responses of the skills above a skill's priority, for a skill that answers only on
//! their units (`skill --within-higher`).
//!
//! Under strict priorities (Eq. 19: every priority above the sum of the lower ones) a unit
//! on the highest skill's answer always has a higher input than a unit off it, so the
//! selection lies on that answer and a lower skill's units elsewhere cannot change it. A
//! lower skill whose answer is most of the field (joint limits or a preferred posture on a
//! 7-joint arm: millions of units) then needs to compute and send only its answer on the
//! higher skills' units. This reader follows the other skills' responses on the bus (as the
//! arbiter does, one observer place on each) and reports the units of the highest-priority one
//! above the skill's own whenever they change.

use skillfield_bus::field::{FieldCopy, Update};
use skillfield_bus::{Bus, ResponseHeader, SliceInbox};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// How often the skills on the bus are listed again.
const LIST_EVERY: Duration = Duration::from_secs(1);
/// A skill whose last response is older than this does not count.
pub const STALE: Duration = Duration::from_millis(500);

/// One other skill's newest response.
struct Peer {
    inbox: SliceInbox<ResponseHeader>,
    copy: FieldCopy,
    header: Option<ResponseHeader>,
    last_rx: Option<Instant>,
    /// Counts the changes of its units and priority.
    version: u64,
}

/// What this skill is: only skills on the same motor field above its priority count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Own {
    /// Its id (its own responses are not read).
    pub skill_id: u64,
    /// Its priority `a_k`.
    pub priority: f32,
    /// Its motor field's hash.
    pub field_hash: u64,
}

/// The other skills' responses and the union of the higher ones' units.
pub struct Higher {
    name: String,
    peers: BTreeMap<String, Peer>,
    /// Skills that could not be read (no observer place left): not tried again until they
    /// leave the listing.
    turned_away: Vec<String>,
    listed_at: Option<Instant>,
    /// `(skill_id, origin, version)` of the skills in the last union, sorted.
    key: Option<Vec<(u64, u64, u64)>>,
}

impl Higher {
    /// A reader for the skill named `name`.
    pub fn new(name: &str) -> Self {
        Self {
            name: name.to_string(),
            peers: BTreeMap::new(),
            turned_away: Vec::new(),
            listed_at: None,
            key: None,
        }
    }

    /// Reads what arrived; lists the skills again when due. The units of the highest-priority
    /// fresh skill above `own`'s priority that has a task (ascending, the union where several
    /// share that priority; `None`: none), when they changed since the last call that
    /// returned them.
    pub fn poll(&mut self, bus: &Bus, own: Own, now: Instant) -> Option<Option<Vec<u32>>> {
        if self
            .listed_at
            .is_none_or(|t| now.duration_since(t) >= LIST_EVERY)
        {
            self.listed_at = Some(now);
            self.list(bus);
        }
        for (name, p) in &mut self.peers {
            match p.inbox.latest_into(&mut p.copy) {
                Ok(Some((h, update))) => {
                    if matches!(update, Ok(Update::Changed))
                        || p.header.is_none_or(|o| o.priority != h.priority)
                    {
                        p.version += 1;
                    }
                    p.header = Some(h);
                    p.last_rx = Some(now);
                }
                Ok(None) => {}
                Err(e) => {
                    tracing::debug!(skill = %name, error = %e, "reading a higher skill's response");
                }
            }
        }
        // The fresh skills above this one with a task, and the highest of them: under strict
        // priorities the selection lies on its answer (the ones between add only units on it).
        let above: Vec<(&Peer, &ResponseHeader)> = self
            .peers
            .values()
            .filter_map(|p| {
                p.header
                    .as_ref()
                    .filter(|h| {
                        h.skill_id != own.skill_id
                            && h.priority > own.priority
                            && h.field_hash == own.field_hash
                            && h.flags.has_task()
                            && p.copy.units().is_some()
                            && p.last_rx.is_some_and(|t| now.duration_since(t) <= STALE)
                    })
                    .map(|h| (p, h))
            })
            .collect();
        let top = above.iter().map(|(_, h)| h.priority).reduce(f32::max);
        let highest: Vec<&(&Peer, &ResponseHeader)> = above
            .iter()
            .filter(|(_, h)| Some(h.priority) == top)
            .collect();
        let mut key: Vec<(u64, u64, u64)> = highest
            .iter()
            .map(|(p, h)| (h.skill_id, h.origin, p.version))
            .collect();
        key.sort_unstable();
        if self.key.as_ref() == Some(&key) {
            return None;
        }
        let units = (!key.is_empty()).then(|| {
            let mut units: Vec<u32> = highest
                .iter()
                .flat_map(|(p, _)| p.copy.units().unwrap_or(&[]).iter().map(|u| u.index))
                .collect();
            units.sort_unstable();
            units.dedup();
            units
        });
        self.key = Some(key);
        Some(units)
    }

    /// Follows the skills now on the bus (other than this one) and forgets those gone.
    fn list(&mut self, bus: &Bus) {
        let listed = match bus.list_skills() {
            Ok(l) => l,
            Err(e) => {
                tracing::debug!(error = %e, "listing the skills");
                return;
            }
        };
        self.peers
            .retain(|n, p| listed.contains(n) && p.inbox.has_publisher());
        self.turned_away.retain(|n| listed.contains(n));
        for skill in listed {
            if skill == self.name
                || self.peers.contains_key(&skill)
                || self.turned_away.contains(&skill)
            {
                continue;
            }
            match bus.slice_subscriber_of::<ResponseHeader>(&skill) {
                Ok(inbox) if inbox.has_publisher() => {
                    self.peers.insert(
                        skill,
                        Peer {
                            inbox,
                            copy: FieldCopy::new(),
                            header: None,
                            last_rx: None,
                            version: 0,
                        },
                    );
                }
                Ok(_) => {}
                Err(e) if e.is_full() => {
                    tracing::warn!(
                        skill = %skill,
                        "cannot read skill `{skill}`'s response (no observer place left): its units do not count as a higher skill's"
                    );
                    self.turned_away.push(skill);
                }
                Err(e) => {
                    tracing::debug!(skill = %skill, error = %e, "not ready yet");
                }
            }
        }
    }
}
