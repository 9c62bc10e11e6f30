//! The skills the arbiter has discovered: each one's newest response and how it stands.

use crate::rate::RateMeter;
use skillfield_bus::field::{FieldCopy, Update};
use skillfield_bus::{MAX_SKILLS, ResponseHeader, SkillState, SkillStatus, Unit, name};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// One skill's newest response and its bookkeeping.
#[derive(Debug, Clone)]
pub struct Slot {
    /// The newest response as it travelled (its non-zero units), and which content it is: a
    /// skill sends it when it changes and its header alone in between.
    copy: FieldCopy,
    /// Its header; `None` before the first response.
    pub header: Option<ResponseHeader>,
    /// When it arrived.
    pub last_rx: Option<Instant>,
    /// Responses per second.
    pub rate: RateMeter,
    /// Its motor field differs from the arbiter's: not used.
    pub refused: bool,
    /// It has contributed to the superposition (logged once).
    pub contributed: bool,
    /// Counts the changes of what the superposition reads of it (the response's values and
    /// its priority): an unchanged version is an unchanged input.
    pub version: u64,
}

impl Slot {
    /// The newest response's units above zero (ascending; empty before its content came).
    pub fn response(&self) -> &[Unit] {
        self.copy.units().unwrap_or(&[])
    }

    /// The slot holds the content the newest header names (else the skill is not in the
    /// superposition until it comes: at most [`skillfield_bus::field::KEYFRAME`]).
    pub fn has_content(&self) -> bool {
        self.copy.units().is_some()
    }

    fn age(&self, now: Instant) -> Option<Duration> {
        self.last_rx.map(|t| now.duration_since(t))
    }

    /// In the superposition: not refused, fresh, with a task and the content its header
    /// names.
    pub fn is_active(&self, now: Instant, stale: Duration) -> bool {
        !self.refused
            && self.has_content()
            && self.age(now).is_some_and(|a| a <= stale)
            && self.header.is_some_and(|h| h.flags.has_task())
    }

    /// How it stands.
    pub fn state(&self, now: Instant, stale: Duration) -> SkillState {
        let has_task = self.header.is_some_and(|h| h.flags.has_task());
        if self.refused {
            SkillState::Refused
        } else if self.age(now).is_none_or(|a| a > stale) {
            SkillState::Stale
        } else if has_task {
            SkillState::Active
        } else {
            SkillState::Idle
        }
    }
}

/// Why a skill was not taken in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JoinRefusal {
    /// Already [`MAX_SKILLS`] skills.
    Full,
}

/// The skills by name, and the motor field they must share.
#[derive(Debug)]
pub struct Skills {
    slots: BTreeMap<String, Slot>,
    units: usize,
    motor_hash: u64,
    motor_name: String,
}

impl Skills {
    /// No skills yet, for a motor field of `units` units with hash `motor_hash`.
    pub fn new(units: usize, motor_hash: u64, motor_name: &str) -> Self {
        Self {
            slots: BTreeMap::new(),
            units,
            motor_hash,
            motor_name: motor_name.to_string(),
        }
    }

    /// Takes in skill `skill` (before its first response); refused beyond [`MAX_SKILLS`].
    pub fn join(&mut self, skill: &str, now: Instant) -> Result<(), JoinRefusal> {
        if self.slots.contains_key(skill) {
            return Ok(());
        }
        if self.slots.len() >= MAX_SKILLS {
            return Err(JoinRefusal::Full);
        }
        self.slots.insert(
            skill.to_string(),
            Slot {
                copy: FieldCopy::new(),
                header: None,
                last_rx: None,
                rate: RateMeter::new(now),
                refused: false,
                contributed: false,
                version: 0,
            },
        );
        Ok(())
    }

    /// Forgets skill `skill`; false if it was not there.
    pub fn leave(&mut self, skill: &str) -> bool {
        self.slots.remove(skill).is_some()
    }

    /// Whether skill `skill` is known.
    pub fn contains(&self, skill: &str) -> bool {
        self.slots.contains_key(skill)
    }

    /// The skills' names.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.slots.keys().map(String::as_str)
    }

    /// Takes a response of skill `skill` (its header and what it carried: the response's
    /// non-zero units, or nothing if unchanged). A skill whose motor field (hash or size)
    /// differs, or whose units are malformed, is refused, with one log line when that starts.
    /// Unknown skills are ignored.
    pub fn respond(&mut self, skill: &str, h: &ResponseHeader, payload: &[Unit], now: Instant) {
        let Some(slot) = self.slots.get_mut(skill) else {
            return;
        };
        slot.rate.count(now);
        slot.last_rx = Some(now);
        let mismatch = h.field_hash != self.motor_hash || h.content.units as usize != self.units;
        if mismatch && !slot.refused {
            tracing::warn!(
                skill = %skill,
                skill_hash = format!("{:016x}", h.field_hash),
                arbiter_hash = format!("{:016x}", self.motor_hash),
                "refusing skill `{skill}`: its motor field does not match the arbiter's `{}`",
                self.motor_name
            );
        }
        let mut refused = mismatch;
        if !mismatch {
            match slot.copy.apply(&h.content, payload) {
                Ok(Update::Changed) => slot.version += 1,
                Ok(Update::Unchanged | Update::Unknown) => {}
                Err(e) => {
                    if !slot.refused {
                        tracing::warn!(skill = %skill, "refusing skill `{skill}`: its response is malformed: {e}");
                    }
                    refused = true;
                }
            }
            let priority = slot.header.map(|o| o.priority);
            if priority != Some(h.priority) {
                slot.version += 1;
            }
            if !refused && !slot.contributed && h.flags.has_task() {
                slot.contributed = true;
                tracing::info!(skill = %skill, "skill contributes");
            }
        }
        slot.refused = refused;
        slot.header = Some(*h);
    }

    /// The skills in the superposition now.
    pub fn active(&self, now: Instant, stale: Duration) -> impl Iterator<Item = &Slot> {
        self.slots.values().filter(move |s| s.is_active(now, stale))
    }

    /// Every skill's status line.
    pub fn statuses(&self, now: Instant, stale: Duration) -> Vec<SkillStatus> {
        self.slots
            .iter()
            .map(|(n, s)| {
                let h = s.header.unwrap_or_default();
                SkillStatus {
                    name: name(n).unwrap_or_default(),
                    host: h.host,
                    field_hash: h.field_hash,
                    origin: h.origin,
                    priority: h.priority,
                    rate_hz: s.rate.rate(),
                    age_ms: s.age(now).map_or(f32::INFINITY, |a| a.as_secs_f32() * 1e3),
                    state: s.state(now, stale).into(),
                    task_error: h.task_error,
                    model_pending: h.flags.model_pending().into(),
                }
            })
            .collect()
    }
}
