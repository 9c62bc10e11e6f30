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

mod arbiter;
mod compose;
mod rate;
mod refiner;
mod skills;
mod stall;
mod tasks;

pub use arbiter::{Arbiter, Config, Tick, TickWork};
pub use compose::{ComposeOptions, TaskModel, compose};
pub use rate::RateMeter;
pub use refiner::RefineSettings;
pub use skills::{JoinRefusal, Skills, Slot};
pub use stall::StallSettings;
pub use tasks::{TaskBook, TaskRefusal};

use anyhow::{Context, Result};
use skillfield_bus::{
    Bus, Notification, ResponseHeader, SelectionHeader, SliceInbox, State, Status, Task, TaskTable,
    Wake, drain, topics, wait_once,
};
use skillfield_system::System;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// What the launcher and tests start an arbiter process with, turned into the process's
/// command line by [`Process::to_args`] (the other options keep their defaults).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Process {
    /// The system file.
    pub system: PathBuf,
}

impl Process {
    /// The arguments of the arbiter process (after `--namespace NS`).
    pub fn to_args(&self) -> Vec<std::ffi::OsString> {
        vec!["--system".into(), self.system.clone().into()]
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
    /// Run under SCHED_FIFO at this priority (default: the system's `[realtime]`; needs root
    /// or CAP_SYS_NICE, else one warning and normal scheduling).
    #[arg(long)]
    pub realtime: Option<i32>,
    /// The launcher that started this process (PID:START): the process stops when it is gone.
    #[arg(long, hide = true)]
    pub launcher: Option<skillfield_bus::process::ProcessId>,
}

/// The housekeeping thread: sweeps dead nodes and lists the skills every 100 ms, or at once
/// when asked (a skill announced itself), and sends what it found.
fn housekeeping(
    keeper: skillfield_bus::Housekeeper,
    rescan: std::sync::mpsc::Receiver<()>,
    found: std::sync::mpsc::Sender<(usize, Vec<String>)>,
) {
    while !matches!(
        rescan.recv_timeout(Duration::from_millis(100)),
        Err(std::sync::mpsc::RecvTimeoutError::Disconnected)
    ) {
        while rescan.try_recv().is_ok() {}
        let cleaned = keeper.sweep_dead_nodes();
        let listed = keeper.list_skills().unwrap_or_default();
        if found.send((cleaned, listed)).is_err() {
            break;
        }
    }
}

/// When the next tick is due: a tick runs when a new state arrives (so a command answers the
/// newest state at once), and on its own deadline when no state comes (the field still
/// evolves and status goes on).
struct Schedule {
    period: Duration,
    next_tick: Instant,
    last_state: Option<Instant>,
    /// Ticks given up: a stretch more than 10 periods late starts the schedule over from
    /// the tick it runs, and the ticks it was behind are not run.
    given_up: u64,
}

impl Schedule {
    fn new(rate: f64, now: Instant) -> Self {
        let period = Duration::from_secs_f64(1.0 / rate);
        Self {
            period,
            next_tick: now + period,
            last_state: None,
            given_up: 0,
        }
    }

    /// The latest the loop may sleep until: with a live simulator its next state (up to one
    /// period late), without one the tick's deadline.
    fn deadline(&self, now: Instant) -> Instant {
        let live = self
            .last_state
            .is_some_and(|t| now.duration_since(t) < self.period * 3);
        if live {
            self.next_tick + self.period
        } else {
            self.next_tick
        }
    }

    /// Whether to tick now (`got_state`: a state woke the loop); schedules the next one.
    /// State-driven ticks run at most at the rate; deadline ticks when the states stop.
    fn is_tick(&mut self, got_state: bool, deadline: Instant, now: Instant) -> bool {
        if got_state {
            self.last_state = Some(now);
        }
        let tick =
            (got_state && now + self.period.mul_f64(0.5) >= self.next_tick) || now >= deadline;
        if tick {
            self.next_tick = if now > self.next_tick + self.period * 10 {
                let behind = (now - self.next_tick).as_nanos() / self.period.as_nanos().max(1);
                self.given_up += u64::try_from(behind).unwrap_or(u64::MAX);
                tracing::debug!(
                    behind_ms = (now - self.next_tick).as_secs_f64() * 1e3,
                    "the schedule was more than 10 periods late: starting it over"
                );
                now + self.period
            } else {
                self.next_tick + self.period
            };
        }
        tick
    }
}

/// Where the control loop's time goes, logged as it stops: what the rate (ticks over the
/// run's seconds) does not say.
#[derive(Debug, Default)]
struct LoopStats {
    /// The last state taken: its origin and sequence number.
    last_state: Option<(u64, u64)>,
    /// States the simulator sent that the loop never took: a newer one replaced each in the
    /// inbox while the loop was busy or not scheduled (on 2 cores beside answering skills,
    /// most likely the latter: docs/seven.md, "Where the arbiter's ticks go").
    missed_states: u64,
    /// Ticks whose work (from the wake to the tick's messages sent) took longer than a
    /// period, and the longest.
    overruns: u64,
    longest: Duration,
    /// The long ticks by the part that took the most of them ([`Part`]).
    overruns_by_part: [u64; Part::ALL.len()],
    /// At the first command: when, the ticks so far, and the ticks given up so far. The rate
    /// from there on is the control loop's with its skills answering, without the start
    /// (skills loading their files beside the loop).
    first_command: Option<(Instant, u64, u64)>,
}

/// The parts of a tick's work, in order (a part's discriminant is its place in
/// [`Part::ALL`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Part {
    /// From the wake to the tick: skills joining and leaving, task requests, the state and
    /// every skill's pending responses.
    Read,
    /// The superposition of a changed input ([`TickWork::superpose`]).
    Superpose,
    /// Setting the field's input ([`TickWork::set_input`]).
    SetInput,
    /// The field's step and readout ([`TickWork::step`]).
    Step,
    /// The rest of the tick: the selection, the refinement and the stall watch.
    Refine,
    /// Sending the command, selection, input and status.
    Publish,
}

impl Part {
    const ALL: [Part; 6] = [
        Part::Read,
        Part::Superpose,
        Part::SetInput,
        Part::Step,
        Part::Refine,
        Part::Publish,
    ];

    fn name(self) -> &'static str {
        match self {
            Part::Read => "read",
            Part::Superpose => "superpose",
            Part::SetInput => "set_input",
            Part::Step => "step",
            Part::Refine => "refine",
            Part::Publish => "publish",
        }
    }
}

/// One tick's work split into its parts (wall time, in [`Part::ALL`]'s order).
#[derive(Debug, Clone, Copy)]
struct TickParts {
    parts: [Duration; Part::ALL.len()],
    work: TickWork,
}

impl TickParts {
    /// From the wake (`woke`), the tick's start (`ticked`), its end (`published_from`) and
    /// the publication's end (`done`), with the arbiter's own account of the field's work.
    fn new(
        woke: Instant,
        ticked: Instant,
        published_from: Instant,
        done: Instant,
        work: TickWork,
    ) -> Self {
        let tick = published_from - ticked;
        let field = work.superpose + work.set_input + work.step;
        Self {
            parts: [
                ticked - woke,
                work.superpose,
                work.set_input,
                work.step,
                tick.saturating_sub(field),
                done - published_from,
            ],
            work,
        }
    }

    fn total(&self) -> Duration {
        self.parts.iter().sum()
    }

    /// The part that took the most (the first of equals).
    fn largest(&self) -> Part {
        let mut best = 0;
        for (k, d) in self.parts.iter().enumerate() {
            if *d > self.parts[best] {
                best = k;
            }
        }
        Part::ALL[best]
    }
}

impl LoopStats {
    /// Counts the state taken, and hands it on.
    fn took_state(&mut self, s: State) -> State {
        if let Some((origin, seq)) = self.last_state
            && origin == s.origin
            && s.seq > seq + 1
        {
            self.missed_states += s.seq - seq - 1;
        }
        self.last_state = Some((s.origin, s.seq));
        s
    }

    fn ticked(&mut self, parts: &TickParts, period: Duration) {
        let work = parts.total();
        if work > period {
            self.overruns += 1;
            let part = parts.largest();
            self.overruns_by_part[part as usize] += 1;
            tracing::debug!(
                work_ms = work.as_secs_f64() * 1e3,
                most = part.name(),
                read_ms = parts.parts[0].as_secs_f64() * 1e3,
                superpose_ms = parts.parts[1].as_secs_f64() * 1e3,
                set_input_ms = parts.parts[2].as_secs_f64() * 1e3,
                step_ms = parts.parts[3].as_secs_f64() * 1e3,
                refine_ms = parts.parts[4].as_secs_f64() * 1e3,
                publish_ms = parts.parts[5].as_secs_f64() * 1e3,
                tracked = parts.work.tracked,
                active = parts.work.active,
                rows = parts.work.rows,
                "a tick longer than its period"
            );
        }
        self.longest = self.longest.max(work);
    }

    /// The long ticks by the part that took the most of each, as `part=count` for the parts
    /// that had any.
    fn overruns_by_part(&self) -> String {
        let parts: Vec<String> = Part::ALL
            .iter()
            .zip(&self.overruns_by_part)
            .filter(|(_, n)| **n > 0)
            .map(|(p, n)| format!("{}={n}", p.name()))
            .collect();
        parts.join(" ")
    }
}

/// What the arbiter publishes each tick.
struct Outs {
    command: skillfield_bus::Outbox<skillfield_bus::Command>,
    selection: skillfield_bus::SliceOutbox<SelectionHeader>,
    input: skillfield_bus::SliceOutbox<skillfield_bus::DnfInputHeader>,
    status: skillfield_bus::Outbox<Status>,
    last_status: Instant,
}

impl Outs {
    fn open(bus: &Bus, units: usize) -> Result<Self> {
        Ok(Outs {
            command: bus.publisher()?,
            selection: bus.slice_publisher(units)?,
            input: bus.slice_publisher(units)?,
            status: bus.publisher()?,
            last_status: Instant::now() - Duration::from_secs(1),
        })
    }

    /// A tick's command, and the selection, DNF input and status where due (the status
    /// every 10 ms).
    fn publish(&mut self, arb: &mut Arbiter, tick: &Tick, now: Instant) -> Result<()> {
        if let Some(c) = tick.command {
            self.command.send(c)?;
        }
        // Both travel as their non-zero units when they changed, else as the header alone.
        if tick.selection_due {
            let (mut h, output) = arb.selection();
            self.selection.publish_units(&mut h, output)?;
        }
        if tick.input_due {
            let (mut h, input) = arb.dnf_input();
            self.input.publish_units(&mut h, input)?;
        }
        if now.duration_since(self.last_status) >= Duration::from_millis(10) {
            self.last_status = now;
            self.status.send(arb.status(now))?;
        }
        Ok(())
    }
}

/// The skills' response inboxes, and the skills refused for want of room.
#[derive(Default)]
struct Inboxes {
    inboxes: BTreeMap<String, SliceInbox<ResponseHeader>>,
    turned_away: std::collections::BTreeSet<String>,
}

impl Inboxes {
    /// Takes a housekeeping report (`cleaned` dead processes' resources, the skills `listed`):
    /// drops the skills that left, opens the ones that joined.
    fn update(
        &mut self,
        arb: &mut Arbiter,
        bus: &Bus,
        cleaned: usize,
        listed: Vec<String>,
        now: Instant,
    ) {
        if cleaned > 0 {
            tracing::info!(cleaned, "removed the resources of dead processes");
        }
        self.inboxes.retain(|skill, inbox| {
            let alive = inbox.has_publisher();
            if !alive {
                arb.on_skill_left(skill);
            }
            alive
        });
        // A skill refused for want of room is not opened again on every report (opening
        // a service maps files on this thread) until it leaves the listing.
        self.turned_away.retain(|s| listed.contains(s));
        for skill in listed {
            if self.inboxes.contains_key(&skill) || self.turned_away.contains(&skill) {
                continue;
            }
            match bus.slice_subscriber_of::<ResponseHeader>(&skill) {
                Ok(inbox) if inbox.has_publisher() => {
                    if arb.on_skill_joined(&skill, now).is_ok() {
                        self.inboxes.insert(skill, inbox);
                    } else {
                        self.turned_away.insert(skill);
                    }
                }
                Ok(_) => {}
                Err(e) if e.is_missing() => {}
                Err(e) => {
                    tracing::debug!(skill = %skill, error = %format!("{:#}", anyhow::Error::from(e)), "not ready yet");
                }
            }
        }
    }
}

/// Applies the task requests, one at a time: the table goes out after each, so that every
/// requester sees its own id (and the very first, empty table goes out at once).
fn serve_tasks(
    arb: &mut Arbiter,
    requests: &skillfield_bus::Inbox<Task>,
    table_out: &skillfield_bus::Outbox<TaskTable>,
) -> Result<()> {
    loop {
        if let Some(table) = arb.take_table_update() {
            table_out.send(table)?;
        }
        match requests.next()? {
            Some(req) => {
                let _ = arb.on_task_request(&req);
            }
            None => break,
        }
    }
    Ok(())
}

/// The system, the arbiter it configures with `args`' options, and the tick rate.
fn configure(args: &Args) -> Result<(System, Arbiter, f64)> {
    let sys = System::load(&args.system)?;
    let rate = args.rate.unwrap_or(sys.rate_hz);
    anyhow::ensure!(rate.is_finite() && rate > 0.0, "--rate must be > 0");
    let mut cfg = Config::from_system(&sys);
    cfg.compose.gain = args.gain;
    cfg.reselect = args.reselect;
    cfg.settle = args.settle;
    let arb =
        Arbiter::new(cfg, Instant::now()).with_context(|| format!("{}", args.system.display()))?;
    Ok((sys, arb, rate))
}

/// Runs the arbiter until SIGINT or SIGTERM: the wait set's loop reads the bus and hands each
/// event to its handler on [`Arbiter`].
pub fn run(args: &Args) -> Result<()> {
    let (sys, mut arb, rate) = configure(args)?;
    let motor_name = sys.motor.name().to_string();

    // One arbiter per namespace: a second would take over the task table.
    let _role = skillfield_bus::process::RoleLock::acquire(
        &args.namespace,
        "arbiter",
        &format!("the arbiter of system `{}`", sys.name),
    )?;
    let mut watch = skillfield_bus::process::LauncherWatch::new(args.launcher);
    let bus = Bus::open(&args.namespace, "arbiter")?;
    let mut outs = Outs::open(&bus, arb.units())?;
    let table_out = bus.publisher::<TaskTable>()?;
    let requests = bus.subscriber::<Task>()?;
    let state_in = bus.subscriber::<State>()?;
    let announce = bus.listener(&topics::ANNOUNCE)?;
    let wake = bus.waker::<ResponseHeader>()?;
    let state_wake = bus.waker::<State>()?;
    let ws = bus.wait_set()?;
    let on_state = ws
        .attach_notification(&state_wake)
        .context("attaching state")?;
    let on_announce = ws
        .attach_notification(&announce)
        .context("attaching announce")?;
    let on_wake = ws.attach_notification(&wake).context("attaching wake")?;
    tracing::info!(
        system = %sys.name,
        motor = %motor_name,
        units = arb.units(),
        hash = format!("{:016x}", arb.motor_hash()),
        rate,
        "arbitrating"
    );

    // Discovery and dead-node sweeps off the control loop.
    let (rescan_tx, rescan_rx) = std::sync::mpsc::channel::<()>();
    let (found_tx, found_rx) = std::sync::mpsc::channel::<(usize, Vec<String>)>();
    let keeper = bus.housekeeper();
    let housekeeper = std::thread::spawn(move || housekeeping(keeper, rescan_rx, found_tx));

    // Only the control loop's thread runs in real time (the housekeeping thread, started
    // above, keeps normal scheduling).
    skillfield_bus::process::realtime_or_warn(
        args.realtime.or(sys.realtime.map(|r| r.priority)),
        "arbiter",
    );
    let mut skills = Inboxes::default();
    let mut receipts = Receipts::default();
    let began = Instant::now();
    let mut schedule = Schedule::new(rate, began);
    let mut last_sweep = Instant::now() - Duration::from_secs(1);
    let mut stats = LoopStats::default();
    loop {
        let mut rescan = false;
        let mut got_state = false;
        let deadline = schedule.deadline(Instant::now());
        let timeout = deadline.saturating_duration_since(Instant::now());
        if wait_once(&ws, timeout, |id| {
            if id.has_event_from(&on_announce) {
                drain(&announce);
                rescan = true;
            }
            if id.has_event_from(&on_wake) {
                drain(&wake);
            }
            if id.has_event_from(&on_state) {
                got_state = skillfield_bus::drain_for(&state_wake, Notification::Wake);
            }
        })? == Wake::Stop
        {
            break;
        }
        let now = Instant::now();
        if watch.gone(now) {
            tracing::info!("the launcher is gone: stopping");
            break;
        }
        let is_tick = schedule.is_tick(got_state, deadline, now);
        if rescan {
            let _ = rescan_tx.send(());
        }
        if now.duration_since(last_sweep) >= Duration::from_millis(100) {
            last_sweep = now;
            table_out.update_connections()?;
        }
        // Skills joining and leaving, from the housekeeping thread's findings.
        while let Ok((cleaned, listed)) = found_rx.try_recv() {
            skills.update(&mut arb, &bus, cleaned, listed, now);
        }
        serve_tasks(&mut arb, &requests, &table_out)?;
        if let Some(s) = state_in.latest()? {
            arb.on_state(stats.took_state(s), now);
        }
        for (skill, inbox) in &skills.inboxes {
            // Every pending sample: one may carry the content the newest only names.
            inbox.each_with(|h, v| receipts.take(&mut arb, skill, h, v, now))?;
        }
        if !is_tick {
            continue;
        }
        tick_and_publish(&mut arb, &mut outs, &mut stats, &schedule, now)?;
    }
    drop(rescan_tx);
    let _ = housekeeper.join();
    log_stopped(&arb, began, &stats, &schedule, &mut receipts);
    Ok(())
}

/// One tick woken at `now` and its messages, counted in `stats` by its parts.
fn tick_and_publish(
    arb: &mut Arbiter,
    outs: &mut Outs,
    stats: &mut LoopStats,
    schedule: &Schedule,
    now: Instant,
) -> Result<()> {
    let ticked = Instant::now();
    let tick = arb.on_tick(now)?;
    let published_from = Instant::now();
    outs.publish(arb, &tick, now)?;
    let parts = TickParts::new(now, ticked, published_from, Instant::now(), arb.tick_work());
    stats.ticked(&parts, schedule.period);
    if tick.command.is_some() && stats.first_command.is_none() {
        stats.first_command = Some((now, arb.ticks(), schedule.given_up));
    }
    Ok(())
}

/// Per skill, the time from each response's `sent_ns` (stamped by the skill as it publishes)
/// to its receipt here, when the loop takes it from the skill's inbox: logged as the arbiter
/// stops (the Python skill harness, `python/bench/skill_latency.py`, reads it).
#[derive(Debug, Default)]
struct Receipts {
    by_skill: BTreeMap<String, Vec<f32>>,
}

impl Receipts {
    /// At most this many per skill (4 MB; 2.9 hours at 100 Hz).
    const CAP: usize = 1 << 20;

    /// Records the receipt of a response of `skill` and hands it to the arbiter.
    fn take(
        &mut self,
        arb: &mut Arbiter,
        skill: &str,
        h: &skillfield_bus::ResponseHeader,
        payload: &[skillfield_bus::Unit],
        now: Instant,
    ) {
        self.record(skill, h.sent_ns);
        arb.on_response(skill, h, payload, now);
    }

    fn record(&mut self, skill: &str, sent_ns: u64) {
        let now = skillfield_bus::now_ns();
        if sent_ns == 0 || now < sent_ns {
            return;
        }
        #[allow(clippy::cast_precision_loss)]
        let us = (now - sent_ns) as f32 * 1e-3;
        match self.by_skill.get_mut(skill) {
            Some(v) if v.len() < Self::CAP => v.push(us),
            Some(_) => {}
            None => {
                self.by_skill.insert(skill.to_string(), vec![us]);
            }
        }
    }

    fn log(&mut self) {
        for (skill, v) in &mut self.by_skill {
            v.sort_by(f32::total_cmp);
            #[allow(
                clippy::cast_possible_truncation,
                clippy::cast_sign_loss,
                clippy::cast_precision_loss
            )]
            let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
            tracing::info!(
                skill = %skill,
                responses = v.len(),
                p50_us = q(0.5),
                p99_us = q(0.99),
                max_us = q(1.0),
                "response latency, sent to received"
            );
        }
    }
}

/// The arbiter's counts since `began`, logged as it stops (the harnesses read them).
fn log_stopped(
    arb: &Arbiter,
    began: Instant,
    stats: &LoopStats,
    schedule: &Schedule,
    receipts: &mut Receipts,
) {
    let seconds = began.elapsed().as_secs_f64();
    #[allow(clippy::cast_precision_loss)]
    let rate_hz = arb.ticks() as f64 / seconds.max(1e-9);
    tracing::info!(
        ticks = arb.ticks(),
        settled_ticks = arb.settled_ticks(),
        seconds,
        rate_hz,
        missed_states = stats.missed_states,
        overruns = stats.overruns,
        longest_tick_ms = stats.longest.as_secs_f64() * 1e3,
        overruns_by_part = %stats.overruns_by_part(),
        ticks_given_up = schedule.given_up,
        "arbiter stopped"
    );
    if let Some((at, ticks, given_up)) = stats.first_command {
        let seconds = at.elapsed().as_secs_f64();
        #[allow(clippy::cast_precision_loss)]
        let rate_hz = (arb.ticks() - ticks) as f64 / seconds.max(1e-9);
        tracing::info!(
            ticks = arb.ticks() - ticks,
            seconds,
            rate_hz,
            ticks_given_up = schedule.given_up - given_up,
            "arbiter since its first command"
        );
    }
    receipts.log();
}

#[cfg(test)]
mod process_tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    /// A tick a few periods late is caught up (the next ticks are due at once); one more
    /// than 10 periods late starts the schedule over and counts the ticks it gave up.
    #[test]
    fn the_schedule_catches_up_a_few_late_ticks_and_counts_the_ticks_it_gives_up() {
        let began = Instant::now();
        let mut s = Schedule::new(1000.0, began);
        let ms = Duration::from_millis;
        // Without a simulator the tick's deadline is its time.
        assert!(!s.is_tick(false, s.deadline(began), began));
        assert!(s.is_tick(false, s.deadline(began), began + ms(1)));
        // 5 ms late: the next ticks are due at once, nothing given up.
        let late = began + ms(7);
        assert!(s.is_tick(false, s.deadline(late), late));
        assert!(s.is_tick(false, s.deadline(late), late));
        assert_eq!(s.given_up, 0);
        // At 30 ms (the next tick was due at 4 ms): 26 periods behind, given up.
        let later = began + ms(30);
        assert!(s.is_tick(false, s.deadline(later), later));
        assert_eq!(s.given_up, 26);
        assert!(
            !s.is_tick(false, s.deadline(later), later),
            "started over: next at 31 ms"
        );
    }

    #[test]
    fn the_loop_counts_the_states_it_never_took_and_its_long_ticks() {
        let mut st = LoopStats::default();
        let state = |origin, seq| State {
            origin,
            seq,
            ..State::default()
        };
        for seq in [1, 2, 5, 6, 6] {
            st.took_state(state(7, seq));
        }
        assert_eq!(st.missed_states, 2, "3 and 4 were never taken");
        // A restarted simulator counts from 1 again: not a gap.
        st.took_state(state(8, 1));
        st.took_state(state(8, 3));
        assert_eq!(st.missed_states, 3);
        let period = Duration::from_millis(1);
        let ms = |m: u64| Duration::from_micros(m * 100);
        let at = Instant::now();
        // A tick of 0.3 ms, then one of 4 ms whose field step took 2.5 ms of it, then one of
        // 1.5 ms that waited 1.2 ms before the tick.
        let step = TickWork {
            step: ms(25),
            ..TickWork::default()
        };
        let short = TickParts::new(at, at + ms(1), at + ms(2), at + ms(3), TickWork::default());
        let stepped = TickParts::new(at, at + ms(5), at + ms(35), at + ms(40), step);
        let waited = TickParts::new(
            at,
            at + ms(12),
            at + ms(14),
            at + ms(15),
            TickWork::default(),
        );
        assert_eq!(stepped.total(), Duration::from_millis(4));
        assert_eq!(
            stepped.parts[4],
            ms(5),
            "the tick's 3 ms less the step's 2.5"
        );
        st.ticked(&short, period);
        st.ticked(&stepped, period);
        assert_eq!((st.overruns, st.longest), (1, Duration::from_millis(4)));
        st.ticked(&waited, period);
        assert_eq!(st.overruns, 2);
        assert_eq!(st.overruns_by_part(), "read=1 step=1");
    }

    #[test]
    fn a_process_survives_its_command_line() {
        let p = Process {
            system: PathBuf::from("/a b/-odd.toml"),
        };
        let mut line: Vec<std::ffi::OsString> =
            vec!["arbiter".into(), "--namespace".into(), "x".into()];
        line.extend(p.to_args());
        let back = Cli::try_parse_from(line).unwrap();
        assert_eq!(back.args.namespace, "x");
        assert_eq!(back.args.system, p.system);
    }
}
