//! The arbiter process: combines the skills' responses and drives the joints.
//!
//! Each tick (default 1 kHz) it takes every live skill's newest fresh response, superposes
//! them with their priorities (Eq. 19), steps the dynamic neural field (Eq. 12-14), reads out
//! the selected posture (Eq. 17) and refines it with the skills' gradient contributions
//! (Eq. 18, applied once per response while the arm has reached the command), then publishes
//! the command and its selection. Skills are discovered while running: one that stops, dies
//! or goes stale drops out, a new one joins, nothing restarts. With no peak in the field it
//! issues no command and says so in its status. A skill whose motor field differs from the
//! arbiter's (field-spec hash) is refused with a log line naming it.

mod compose;
mod refiner;

pub use compose::{ComposeOptions, TaskModel, compose};
use refiner::Refiner;

use anyhow::{Context, Result};
use skillfield_bus::{
    Bus, MAX_DOF, MAX_SKILLS, MAX_TASKS, ResponseHeader, ResponseInbox, SelectionHeader,
    SkillStatus, State, Status, Task, TaskTable, Wake, drain, flags, name, name_str, now_ns,
    skill_state, wait_once,
};
use skillfield_dnf::{Dnf, Regime, superpose};
use skillfield_skill::Relation;
use skillfield_system::System;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// A selection counts as formed when the DNF readout has moved by at most this (grid steps,
/// in every joint) per tick ...
const SETTLED_READOUT_STEP: f64 = 0.01;
/// ... for this many ticks in a row (20 ms at 1 kHz).
const SETTLED_TICKS: u32 = 20;
/// A selection is commanded after this many ticks with a peak even if it still moves.
const MAX_FORMING_TICKS: u32 = 500;

/// Whether the DNF's peak has formed: a selection is commanded only then (the first readouts
/// after the field leaves rest are the centroid of everything on the highest plateaus, not
/// one solution).
#[derive(Default)]
struct Forming {
    /// The previous tick's readout (grid coordinates).
    last: Option<Vec<f64>>,
    /// Ticks in a row the readout has stayed put.
    still: u32,
    /// Ticks with a peak.
    ticks: u32,
}

impl Forming {
    /// Takes this tick's readout (grid coordinates); true once the readout has stayed put
    /// for [`SETTLED_TICKS`], or after [`MAX_FORMING_TICKS`] with a peak (a peak that keeps
    /// wandering on a flat plateau is taken as it is).
    fn formed(&mut self, readout: Vec<f64>) -> bool {
        let still = self.last.as_ref().is_some_and(|l| {
            l.iter()
                .zip(&readout)
                .all(|(a, b)| (a - b).abs() <= SETTLED_READOUT_STEP)
        });
        self.still = if still { self.still + 1 } else { 0 };
        self.ticks += 1;
        self.last = Some(readout);
        self.still >= SETTLED_TICKS || self.ticks >= MAX_FORMING_TICKS
    }
}

/// Options of the arbiter process.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Namespace of the run.
    #[arg(long, default_value = skillfield_bus::DEFAULT_NAMESPACE)]
    pub namespace: String,
    /// System file: motor field, DNF parameters, rate, staleness limit.
    #[arg(long)]
    pub system: PathBuf,
    /// Ticks per second (default: the system's rate).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Fraction of the composed refinement step taken per update.
    #[arg(long, default_value_t = 0.7)]
    pub gain: f64,
    /// The DNF selection counts as a new solution (the command restarts from its readout)
    /// when it moves by more than this many grid steps in some joint; smaller moves are the
    /// peak wandering on its plateau, and refinement goes on.
    #[arg(long, default_value_t = 1.5)]
    pub reselect: f64,
    /// The arm counts as having reached the command when every joint is within this (rad).
    #[arg(long, default_value_t = 0.002)]
    pub settle: f64,
}

struct Slot {
    inbox: ResponseInbox,
    response: Vec<f32>,
    header: Option<ResponseHeader>,
    last_rx: Option<Instant>,
    rate_hz: f32,
    received: u64,
    window_received: u64,
    window_start: Instant,
    refused: bool,
    contributed: bool,
}

/// Applies one task request to the table; false if the table is full.
fn apply_task(table: &mut TaskTable, req: &Task) -> bool {
    let n = table.count as usize;
    let pos = table.tasks[..n].iter().position(|t| t.field == req.field);
    match (req.clear != 0, pos) {
        (true, Some(p)) => {
            table.tasks.copy_within(p + 1..n, p);
            table.count -= 1;
        }
        (true, None) => {}
        (false, Some(p)) => table.tasks[p] = *req,
        (false, None) if n < MAX_TASKS => {
            table.tasks[n] = *req;
            table.count += 1;
        }
        (false, None) => return false,
    }
    true
}

/// Runs the arbiter until SIGINT or SIGTERM.
pub fn run(args: &Args) -> Result<()> {
    let sys = System::load(&args.system)?;
    let motor = sys.motor.clone();
    let motor_hash = motor.stable_hash();
    let units = motor.units();
    let dof = motor.ndim();
    anyhow::ensure!(
        dof <= MAX_DOF,
        "{}: the motor field has {dof} dimensions; at most {MAX_DOF}",
        args.system.display()
    );
    let rate = args.rate.unwrap_or(sys.rate_hz);
    anyhow::ensure!(rate.is_finite() && rate > 0.0, "--rate must be > 0");
    let stale = Duration::from_secs_f64(sys.stale_ms / 1e3);
    let spacing: Vec<f64> = motor.dims().iter().map(|d| d.spacing()).collect();
    let mut dnf = Dnf::new(&motor.shape(), sys.dnf)?;

    let bus = Bus::open(&args.namespace, "arbiter")?;
    let command_out = bus.command_publisher()?;
    let selection_out = bus.selection_publisher(units)?;
    let status_out = bus.status_publisher()?;
    let table_out = bus.task_table_publisher()?;
    let requests = bus.task_request_subscriber()?;
    let state_in = bus.state_subscriber()?;
    let announce = bus.announce_listener()?;
    let wake = bus.wake_listener()?;
    let state_wake = bus.state_listener()?;
    let ws = bus.wait_set()?;
    let period = Duration::from_secs_f64(1.0 / rate);
    let on_state = ws
        .attach_notification(&state_wake)
        .context("attaching state")?;
    let on_announce = ws
        .attach_notification(&announce)
        .context("attaching announce")?;
    let on_wake = ws.attach_notification(&wake).context("attaching wake")?;
    tracing::info!(
        system = %sys.name,
        motor = motor.name(),
        units,
        hash = format!("{motor_hash:016x}"),
        rate,
        "arbitrating"
    );

    // Housekeeping off the control loop: a thread sweeps dead nodes and lists the skills every
    // 100 ms, or at once when a skill announces itself, and sends what it found.
    let (rescan_tx, rescan_rx) = std::sync::mpsc::channel::<()>();
    let (found_tx, found_rx) = std::sync::mpsc::channel::<(usize, Vec<String>)>();
    let keeper = bus.housekeeper();
    let housekeeping = std::thread::spawn(move || {
        while !matches!(
            rescan_rx.recv_timeout(Duration::from_millis(100)),
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected)
        ) {
            while rescan_rx.try_recv().is_ok() {}
            let cleaned = keeper.sweep_dead_nodes();
            let listed = keeper.list_skills().unwrap_or_default();
            if found_tx.send((cleaned, listed)).is_err() {
                break;
            }
        }
    });
    let mut table = TaskTable {
        seq: 1,
        ..TaskTable::default()
    };
    table_out.send(table)?;
    let mut slots: BTreeMap<String, Slot> = BTreeMap::new();
    let mut state: Option<(State, Instant)> = None;
    let mut input = vec![0f32; units];
    let mut command: Option<Vec<f64>> = None;
    let mut selected_ref: Option<Vec<f64>> = None;
    let mut forming = Forming::default();
    let mut command_seq = 0u64;
    let mut commands = 0u64;
    let mut ticks = 0u64;
    let mut window_ticks = 0u64;
    let mut tick_rate = 0f32;
    let mut last_tick = Instant::now();
    let mut last_sweep = Instant::now() - Duration::from_secs(1);
    let mut last_status = Instant::now() - Duration::from_secs(1);
    let mut selection_seq = 0u64;
    let mut status_seq = 0u64;
    let mut regime = Regime::Strict;
    let mut had_solution = false;
    let mut last_signature: Vec<(u64, u64)> = Vec::new();
    let mut refiner = Refiner::new(
        &motor,
        ComposeOptions {
            gain: args.gain,
            ..ComposeOptions::default()
        },
        args.settle,
    );
    // A tick runs when a new state arrives (so a command answers the newest state at once),
    // and on its own deadline when no state comes (the field still evolves and status goes on).
    let mut next_tick = Instant::now() + period;
    let mut last_state_event: Option<Instant> = None;
    loop {
        let mut rescan = false;
        let mut got_state = false;
        let before = Instant::now();
        let state_live = last_state_event.is_some_and(|t| before.duration_since(t) < period * 3);
        // With a live simulator wait for its next state (up to one period late); without one
        // tick on the deadline.
        let deadline = if state_live {
            next_tick + period
        } else {
            next_tick
        };
        let timeout = deadline.saturating_duration_since(before);
        if wait_once(&ws, timeout, |id| {
            if id.has_event_from(&on_announce) {
                drain(&announce);
                rescan = true;
            }
            if id.has_event_from(&on_wake) {
                drain(&wake);
            }
            if id.has_event_from(&on_state) {
                drain(&state_wake);
                got_state = true;
            }
        })? == Wake::Stop
        {
            break;
        }
        let now = Instant::now();
        if got_state {
            last_state_event = Some(now);
        }
        // State-driven ticks at most at the rate; deadline ticks when the states stop.
        let min_gap = period.mul_f64(0.5);
        let is_tick = (got_state && now + min_gap >= next_tick) || now >= deadline;
        if is_tick {
            next_tick = if now > next_tick + period * 10 {
                now + period
            } else {
                next_tick + period
            };
        }
        if rescan {
            let _ = rescan_tx.send(());
        }
        if now.duration_since(last_sweep) >= Duration::from_millis(100) {
            last_sweep = now;
            table_out.update_connections()?;
        }
        // Results of the housekeeping thread: dead-node sweeps and discovery.
        while let Ok((cleaned, listed)) = found_rx.try_recv() {
            if cleaned > 0 {
                tracing::info!(cleaned, "removed the resources of dead processes");
            }
            slots.retain(|name, s| {
                let alive = s.inbox.has_publisher();
                if !alive {
                    tracing::info!(skill = %name, "skill left");
                }
                alive
            });
            for skill in listed {
                if slots.contains_key(&skill) {
                    continue;
                }
                match bus.response_subscriber(&skill) {
                    Ok(inbox) if inbox.has_publisher() => {
                        tracing::info!(skill = %skill, "skill joined");
                        slots.insert(
                            skill,
                            Slot {
                                inbox,
                                response: vec![0.0; units],
                                header: None,
                                last_rx: None,
                                rate_hz: 0.0,
                                received: 0,
                                window_received: 0,
                                window_start: Instant::now(),
                                refused: false,
                                contributed: false,
                            },
                        );
                    }
                    Ok(_) => {}
                    Err(e) => tracing::debug!(skill = %skill, error = %e, "not ready yet"),
                }
            }
        }
        // Task requests.
        let mut table_changed = false;
        while let Some(req) = requests.next()? {
            let refused = if req.len as usize > req.values.len() {
                Some("more values than a task holds")
            } else if !req.values[..req.len as usize].iter().all(|v| v.is_finite()) {
                Some("a value is not finite")
            } else if Relation::from_code(req.relation).is_none() {
                Some("unknown relation code")
            } else if name_str(&req.field).is_empty() {
                Some("no field name")
            } else if !apply_task(&mut table, &req) {
                Some("the task table is full")
            } else {
                None
            };
            match refused {
                None => {
                    table.last_request = table.last_request.max(req.request);
                    table_changed = true;
                    tracing::info!(field = %name_str(&req.field), clear = req.clear, relation = req.relation, values = ?&req.values[..req.len as usize], "task");
                }
                Some(why) => {
                    tracing::warn!(field = %name_str(&req.field), why, "task request refused");
                }
            }
        }
        if table_changed {
            table.seq += 1;
            table_out.send(table)?;
        }
        if let Some(s) = state_in.latest()? {
            state = Some((s, now));
        }
        // Responses.
        for (skill, slot) in slots.iter_mut() {
            if let Some(h) = slot.inbox.latest(&mut slot.response)? {
                slot.received += 1;
                let window = now.duration_since(slot.window_start).as_secs_f32();
                if window >= 1.0 {
                    slot.rate_hz = (slot.received - slot.window_received) as f32 / window;
                    slot.window_received = slot.received;
                    slot.window_start = now;
                }
                slot.last_rx = Some(now);
                let mismatch = h.field_hash != motor_hash || h.units as usize != units;
                if mismatch && !slot.refused {
                    tracing::warn!(
                        skill = %skill,
                        skill_hash = format!("{:016x}", h.field_hash),
                        arbiter_hash = format!("{motor_hash:016x}"),
                        "refusing skill `{skill}`: its motor field does not match the arbiter's `{}`",
                        motor.name()
                    );
                }
                slot.refused = mismatch;
                if !mismatch && !slot.contributed && h.flags & flags::HAS_TASK != 0 {
                    slot.contributed = true;
                    tracing::info!(skill = %skill, "skill contributes");
                }
                slot.header = Some(h);
            }
        }
        if !is_tick {
            continue;
        }
        ticks += 1;
        // Ticks per second, counted over windows of about one second.
        let window = now.duration_since(last_tick).as_secs_f32();
        if window >= 1.0 {
            tick_rate = (ticks - window_ticks) as f32 / window;
            window_ticks = ticks;
            last_tick = now;
        }

        // Superposition (Eq. 19) of the active skills, then one DNF step.
        let active: Vec<&Slot> = slots
            .values()
            .filter(|s| {
                !s.refused
                    && s.last_rx.is_some_and(|t| now.duration_since(t) <= stale)
                    && s.header.is_some_and(|h| h.flags & flags::HAS_TASK != 0)
            })
            .collect();
        // Re-select from scratch when the superposition changes discretely (a skill joins or
        // leaves it, or a skill's targets change): an established peak would otherwise hold on
        // against a stronger new plateau (the tuned field is strongly hysteretic). Inputs that
        // move gradually (the same targets) keep the peak, which then follows them.
        let mut signature: Vec<(u64, u64)> = active
            .iter()
            .filter_map(|s| s.header.map(|h| (h.skill_id, h.targets_seq)))
            .collect();
        signature.sort_unstable();
        if signature != last_signature {
            if !last_signature.is_empty() || !signature.is_empty() {
                tracing::info!(
                    skills = signature.len(),
                    "superposition changed: re-selecting"
                );
            }
            dnf.reset();
            refiner.reset();
            command = None;
            selected_ref = None;
            forming = Forming::default();
            last_signature = signature;
        }
        let responses: Vec<(f32, &[f32])> = active
            .iter()
            .map(|s| (s.header.map_or(0.0, |h| h.priority), s.response.as_slice()))
            .collect();
        if responses.is_empty() {
            input.fill(0.0);
        } else {
            regime = superpose(&responses, &sys.plateau, &mut input)?;
        }
        dnf.step(&input)?;

        // A command needs a peak (a solution) and a live simulator (a fresh state).
        let state_fresh = state.is_some_and(|(_, t)| now.duration_since(t) <= stale);
        let solution = !dnf.is_at_rest() && state_fresh;
        if solution {
            let grid = dnf.readout_grid().context("a peak has a readout")?;
            let selected = motor.grid_to_value(&grid);
            let formed = forming.formed(grid);
            let jumped = match &selected_ref {
                Some(r) => selected
                    .iter()
                    .zip(r)
                    .zip(&spacing)
                    .any(|((a, b), s)| (a - b).abs() > args.reselect * s),
                None => true,
            };
            if (jumped || command.is_none()) && formed {
                tracing::debug!(?selected, "new selection: commanding its readout");
                command = Some(selected.clone());
                selected_ref = Some(selected);
            } else if let (Some(cmd), Some((s, _))) = (command.as_mut(), state) {
                refiner.tick(
                    cmd,
                    &s,
                    active.iter().filter_map(|a| a.header.as_ref()),
                    regime == Regime::Strict,
                );
            }
            if let Some(cmd) = &command {
                command_seq += 1;
                commands += 1;
                let mut c = skillfield_bus::Command {
                    seq: command_seq,
                    sent_ns: now_ns(),
                    state_sent_ns: state.map_or(0, |(s, _)| s.sent_ns),
                    dof: dof as u32,
                    ..Default::default()
                };
                c.joints[..dof].copy_from_slice(cmd);
                command_out.send(c)?;
            }
        } else {
            command = None;
            selected_ref = None;
            forming = Forming::default();
        }
        if solution != had_solution {
            if solution {
                tracing::info!("a solution formed: commanding");
            } else if !state_fresh {
                tracing::info!("no fresh simulator state: no command");
            } else {
                tracing::info!("no solution: no command");
            }
            had_solution = solution;
        }
        if ticks.is_multiple_of(10) {
            selection_seq += 1;
            let mut h = SelectionHeader {
                seq: selection_seq,
                sent_ns: now_ns(),
                field_hash: motor_hash,
                has_peak: solution as u32,
                dof: dof as u32,
                ..Default::default()
            };
            if let Some(r) = &selected_ref {
                h.posture[..dof].copy_from_slice(r);
            }
            selection_out.send(&h, dnf.output())?;
        }
        if now.duration_since(last_status) >= Duration::from_millis(10) {
            last_status = now;
            status_seq += 1;
            let mut st = Status {
                seq: status_seq,
                sent_ns: now_ns(),
                field_hash: motor_hash,
                has_solution: solution as u32,
                rate_hz: tick_rate,
                state_age_ms: state
                    .map_or(-1.0, |(_, t)| now.duration_since(t).as_secs_f32() * 1e3),
                dof: dof as u32,
                weighted: (regime == Regime::Weighted) as u32,
                state: state.map(|(s, _)| s).unwrap_or_default(),
                commands,
                ..Default::default()
            };
            if let Some(c) = &command {
                st.command[..dof].copy_from_slice(c);
            }
            for (k, (n, s)) in slots.iter().take(MAX_SKILLS).enumerate() {
                let h = s.header.unwrap_or_default();
                let age = s
                    .last_rx
                    .map_or(f32::INFINITY, |t| now.duration_since(t).as_secs_f32() * 1e3);
                st.skills[k] = SkillStatus {
                    name: name(n).unwrap_or_default(),
                    field_hash: h.field_hash,
                    priority: h.priority,
                    rate_hz: s.rate_hz,
                    age_ms: age,
                    state: if s.refused {
                        skill_state::REFUSED
                    } else if age > stale.as_secs_f32() * 1e3 {
                        skill_state::STALE
                    } else if h.flags & flags::HAS_TASK != 0 {
                        skill_state::ACTIVE
                    } else {
                        skill_state::IDLE
                    },
                    task_error: h.task_error,
                    _pad: 0,
                };
                st.skill_count = (k + 1) as u32;
            }
            status_out.send(st)?;
        }
    }
    drop(rescan_tx);
    let _ = housekeeping.join();
    tracing::info!(ticks, commands, "stopped");
    Ok(())
}
