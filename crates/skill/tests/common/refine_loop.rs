//! The closed loop of the refinement tests and the refinement bench: the iCub arm, the Exp. 1
//! skill trained once, seeded targets, the DNF's start and a reach where the caller plays the
//! simulator (true forward kinematics).
#![allow(dead_code)] // each user takes what it needs
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a failure

use rand::{Rng, SeedableRng, rngs::StdRng};
use skillfield_dnf::{Dnf, DnfParams, Plateau, superpose};
use skillfield_kinematics::Robot;
use skillfield_skill::refine::{RefineOptions, step};
use skillfield_skill::{Dataset, Skill, SkillSpec, train};
use std::path::PathBuf;
use std::sync::OnceLock;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

pub struct World {
    pub robot: Robot,
    pub skill: Skill,
    pub hand: usize,
}

/// The iCub arm, and the Exp. 1 skill trained on the 10-per-joint babbling grid (limits
/// included), with the transposed copy for fast forward queries. Trained once per binary.
pub fn world() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| build_world(false))
}

/// The same skill kept as its samples (`storage = "samples"`): local models fitted to them.
pub fn samples_world() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| build_world(true))
}

fn build_world(samples: bool) -> World {
    {
        let robot = Robot::load(root().join("config/robots/icub_right_arm.toml")).unwrap();
        let mut data = Dataset::new(
            [
                "shoulder_pitch",
                "shoulder_roll",
                "shoulder_yaw",
                "elbow",
                "x",
                "y",
                "z",
                "quality",
            ]
            .map(String::from)
            .to_vec(),
            "grid babbling",
        );
        let lim = robot.limits();
        for i in 0..10_000usize {
            let idx = [i / 1000, (i / 100) % 10, (i / 10) % 10, i % 10];
            let q: Vec<f64> = idx
                .iter()
                .zip(&lim)
                .map(|(&k, &(lo, hi))| lo + (hi - lo) * k as f64 / 9.0)
                .collect();
            let p = robot.hand_position(&q).unwrap();
            let quality = robot.quality(&q).unwrap();
            data.push_row(&[q[0], q[1], q[2], q[3], p[0], p[1], p[2], quality]);
        }
        let file = root().join("config/skills/icub_kinematics.toml");
        let (_, mut text) = SkillSpec::load(&file).unwrap();
        if samples {
            text = text.replace(
                "motor = \"joints\"",
                "motor = \"joints\"\nstorage = \"samples\"",
            );
        }
        let spec = SkillSpec::from_toml_str(&text, "icub_kinematics.toml").unwrap();
        let (skill, _) = train(&spec, &text, "icub_kinematics.toml", &data, &|_, _| {}).unwrap();
        let skill = skill.with_transpose().unwrap();
        let hand = skill.field("hand").unwrap().0;
        World { robot, skill, hand }
    }
}

/// Seeded reachable targets: hand positions of random postures inside the limits.
pub fn targets(n: usize, seed: u64) -> Vec<[f64; 3]> {
    let w = world();
    let mut rng = StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let q: Vec<f64> = w
                .robot
                .limits()
                .iter()
                .map(|&(lo, hi)| rng.random_range(lo..=hi))
                .collect();
            w.robot.hand_position(&q).unwrap()
        })
        .collect()
}

/// The DNF-selected posture for a hand target: inverse query (Eq. 11), plateau (Eq. 19,
/// priority 1), selective DNF (Eq. 12-14), readout (Eq. 17). `None` if no peak forms.
pub fn dnf_start(target: &[f64; 3]) -> Option<Vec<f64>> {
    dnf_start_in(world(), target)
}

/// [`dnf_start`] with the skill of `w`.
pub fn dnf_start_in(w: &World, target: &[f64; 3]) -> Option<Vec<f64>> {
    let joints = w.skill.motor();
    let resp = w.skill.query(&[("hand", &target[..])], "joints").unwrap();
    let mut input = vec![0.0; resp.len()];
    superpose(&[(1.0, &resp)], &Plateau::default(), &mut input).unwrap();
    let mut dnf = Dnf::new(&joints.shape(), DnfParams::selective()).unwrap();
    dnf.run_until_settled(&input, 2000, 1e-5).unwrap();
    Some(joints.grid_to_value(&dnf.readout_grid()?))
}

pub fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// One closed-loop reach.
pub struct Reach {
    /// Hand error at the DNF readout (m).
    pub start: f64,
    /// Hand error after the last step (m).
    pub last: f64,
    /// First step after which the error was <= `tol` (None: never).
    pub converged_at: Option<usize>,
}

/// Plays the simulator: observe the true hand, step, clamp into the limits; `steps` times.
pub fn reach(target: &[f64; 3], steps: usize, tol: f64, opts: &RefineOptions) -> Option<Reach> {
    reach_in(world(), target, steps, tol, opts)
}

/// [`reach`] with the skill of `w`.
pub fn reach_in(
    w: &World,
    target: &[f64; 3],
    steps: usize,
    tol: f64,
    opts: &RefineOptions,
) -> Option<Reach> {
    let mut q = dnf_start_in(w, target)?;
    let start = dist(&w.robot.hand_position(&q).unwrap(), target);
    let mut converged_at = (start <= tol).then_some(0);
    let mut last = start;
    for k in 1..=steps {
        let hand = w.robot.hand_position(&q).unwrap();
        let dq = step(&w.skill, w.hand, target, &hand, &q, opts).unwrap();
        let next: Vec<f64> = q.iter().zip(&dq).map(|(a, b)| a + b).collect();
        q = w.robot.clamp(&next);
        last = dist(&w.robot.hand_position(&q).unwrap(), target);
        if converged_at.is_none() && last <= tol {
            converged_at = Some(k);
        }
    }
    Some(Reach {
        start,
        last,
        converged_at,
    })
}

/// Distribution of a batch of reaches.
#[derive(Debug)]
pub struct Summary {
    pub start_median: f64,
    pub median: f64,
    pub p95: f64,
    pub max: f64,
    pub converged: f64,
    pub steps_median: Option<usize>,
    pub steps_max: Option<usize>,
    pub no_peak: usize,
}

pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    // Nearest rank.
    let k = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[k - 1]
}

pub fn summarize(reaches: &[Reach]) -> Summary {
    let mut last: Vec<f64> = reaches.iter().map(|r| r.last).collect();
    last.sort_by(f64::total_cmp);
    let mut start: Vec<f64> = reaches.iter().map(|r| r.start).collect();
    start.sort_by(f64::total_cmp);
    let mut steps: Vec<usize> = reaches.iter().filter_map(|r| r.converged_at).collect();
    steps.sort_unstable();
    Summary {
        start_median: quantile(&start, 0.5),
        median: quantile(&last, 0.5),
        p95: quantile(&last, 0.95),
        max: *last.last().unwrap(),
        converged: steps.len() as f64 / reaches.len() as f64,
        steps_median: (!steps.is_empty()).then(|| steps[(steps.len() - 1) / 2]),
        steps_max: steps.last().copied(),
        no_peak: 0,
    }
}

/// Reaches `n` seeded targets; targets for which the DNF forms no peak (the field rests:
/// no command) are counted in `no_peak` and left out of the distribution.
pub fn run(n: usize, seed: u64, steps: usize, tol: f64, opts: &RefineOptions) -> Summary {
    let ts = targets(n, seed);
    let reaches: Vec<Reach> = ts
        .iter()
        .filter_map(|t| reach(t, steps, tol, opts))
        .collect();
    let mut s = summarize(&reaches);
    s.no_peak = n - reaches.len();
    s
}

/// The closed loop's tolerance (m).
pub const TOL: f64 = 1e-3;
