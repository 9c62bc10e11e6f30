//! Parameter exploration (temporary).
use skillfield_dnf::{Dnf, DnfParams};
use std::env;

fn envf(name: &str, d: f32) -> f32 {
    env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(d)
}

fn params() -> DnfParams {
    let mut p = DnfParams::default();
    p.tau = envf("TAU", p.tau);
    p.h = envf("H", p.h);
    p.w_e = envf("WE", p.w_e);
    p.w_i = envf("WI", p.w_i);
    p.sigma_e = envf("SIG", p.sigma_e);
    p.input_gain = envf("G", p.input_gain);
    p.normalize_kernel = envf("NORM", 0.0) > 0.5;
    p.implicit_inhibition = envf("IMP", 0.0) > 0.5;
    p.rest_threshold = envf("RT", p.rest_threshold);
    p
}

fn report(name: &str, dnf: &mut Dnf, input: &[f32], a: &[usize], b: &[usize], steps: usize) {
    let n = dnf.run_until_settled(input, steps, 1e-5).unwrap();
    let out = dnf.output();
    let act = dnf.active_count();
    let on_a = a.iter().filter(|&&i| out[i] > 0.0).count();
    let on_b = b.iter().filter(|&&i| out[i] > 0.0).count();
    let max = dnf.max_output();
    println!(
        "{name}: steps {n} active {act} onA {on_a}/{} onB {on_b}/{} peaks {} max {max:.3} ro {:?}",
        a.len(),
        b.len(),
        dnf.peak_count(),
        dnf.readout_grid().map(|v| v.iter().map(|x| (x * 10.0).round() / 10.0).collect::<Vec<_>>())
    );
    // removal
    let zero = vec![0.0; input.len()];
    let mut k = 0;
    while !dnf.is_at_rest() && k < 2000 {
        dnf.step(&zero).unwrap();
        k += 1;
    }
    println!("   rest after removal: {k} steps (at rest {})", dnf.is_at_rest());
}

fn main() {
    if env::var("EXTRA").is_ok() { extra(); return; }
    if env::var("SUP").is_ok() { sup(); return; }
    let p = params();
    let steps = envf("STEPS", 1000.0) as usize;
    let la = envf("LA", 0.5);
    let lb = envf("LB", 0.4);
    // 1-D
    {
        let mut d = Dnf::new(&[40], p).unwrap();
        let mut inp = vec![0.0; 40];
        let a: Vec<usize> = (25..35).collect();
        let b: Vec<usize> = (5..15).collect();
        for &i in &a { inp[i] = la; }
        for &i in &b { inp[i] = lb; }
        report("1D", &mut d, &inp, &a, &b, steps);
    }
    // 2-D 20x20 lines: A row 5 cols 2..18, B row 14
    {
        let mut d = Dnf::new(&[20, 20], p).unwrap();
        let mut inp = vec![0.0; 400];
        let a: Vec<usize> = (2..18).map(|c| 14 * 20 + c).collect();
        let b: Vec<usize> = (2..18).map(|c| 5 * 20 + c).collect();
        for &i in &a { inp[i] = la; }
        for &i in &b { inp[i] = lb; }
        report("2D lines", &mut d, &inp, &a, &b, steps);
        let mut inp = vec![0.0; 400];
        let a: Vec<usize> = (0..400).filter(|i| (i / 20) >= 12 && (i/20) < 18 && (i % 20) >= 12 && (i%20) < 18).collect();
        let b: Vec<usize> = (0..400).filter(|i| (i / 20) >= 2 && (i/20) < 8 && (i % 20) >= 2 && (i%20) < 8).collect();
        for &i in &a { inp[i] = la; }
        for &i in &b { inp[i] = lb; }
        d.reset();
        report("2D squares", &mut d, &inp, &a, &b, steps);
    }
    // 4-D planes of 100
    {
        let mut d = Dnf::new(&[10, 10, 10, 10], p).unwrap();
        let mut inp = vec![0.0; 10000];
        let a: Vec<usize> = (0..10000).filter(|i| i / 1000 == 7 && (i / 100) % 10 == 7).collect();
        let b: Vec<usize> = (0..10000).filter(|i| i / 1000 == 2 && (i / 100) % 10 == 2).collect();
        for &i in &a { inp[i] = la; }
        for &i in &b { inp[i] = lb; }
        report("4D planes", &mut d, &inp, &a, &b, steps);
        // hyperplane of 1000 alone
        let mut inp = vec![0.0; 10000];
        let a: Vec<usize> = (0..10000).filter(|i| (i / 10) % 10 == 4).collect();
        for &i in &a { inp[i] = lb; }
        d.reset();
        report("4D hyperplane", &mut d, &inp, &a, &[], steps);
    }
}

pub fn extra() {
    use rand::{Rng, SeedableRng, rngs::StdRng};
    let p = params();
    let steps = envf("STEPS", 1000.0) as usize;
    let amp = envf("BUMP", 0.5);
    let speed = envf("SPEED", 0.02);
    let noise = envf("NOISE", 0.05);
    for shape in [vec![40usize], vec![20, 20], vec![10, 10, 10, 10]] {
        let nd = shape.len();
        let mut d = Dnf::new(&shape, p).unwrap();
        let n = d.len();
        let mut inp = vec![0.0f32; n];
        let bump = |inp: &mut [f32], centre: &[f64], d: &Dnf| {
            for i in 0..n {
                let c = d.coords_of(i);
                let r2: f64 = c.iter().zip(centre).map(|(&a, &b)| (a as f64 - b).powi(2)).sum();
                inp[i] = if r2 <= 2.25 { amp } else { 0.0 };
            }
        };
        let start = 2.5f64;
        let mut centre = vec![start; nd];
        bump(&mut inp, &centre, &d);
        d.run_until_settled(&inp, steps, 1e-5).unwrap();
        let mut maxerr = 0.0f64;
        let mut maxpk = 0;
        let nsteps = (4.0 / speed as f64) as usize;
        for s in 0..nsteps {
            centre[0] = start + speed as f64 * s as f64;
            bump(&mut inp, &centre, &d);
            d.step(&inp).unwrap();
            if let Some(r) = d.readout_grid() {
                let e = (r[0] - centre[0]).abs();
                maxerr = maxerr.max(e);
            } else { maxerr = 99.0; }
            maxpk = maxpk.max(d.peak_count());
        }
        println!("move {shape:?}: max lag {maxerr:.2} maxpeaks {maxpk} final ro {:?}", d.readout_grid());
        // noise on two plateaus: A = bump at 0.5 at (7.5..), B bump 0.4 at (2.5..)
        let mut rng = StdRng::seed_from_u64(1);
        let hi = (shape[0] as f64) - 4.0;
        let mut ia = vec![0.0f32; n];
        let mut ib = vec![0.0f32; n];
        bump(&mut ia, &vec![hi; nd], &d);
        bump(&mut ib, &vec![2.0; nd], &d);
        let base: Vec<f32> = ia.iter().zip(&ib).map(|(a, b)| a + 0.8 * b).collect();
        d.reset();
        d.run_until_settled(&base, steps, 1e-5).unwrap();
        let clean = d.readout_grid();
        let mut maxdist = 0.0f64; let mut maxpk = 0; let mut rests = 0;
        let mut noisy = vec![0.0f32; n];
        for _ in 0..500 {
            for (o, &b) in noisy.iter_mut().zip(&base) { *o = b + rng.random_range(-noise..noise); }
            d.step(&noisy).unwrap();
            match (d.readout_grid(), &clean) {
                (Some(r), Some(c)) => { let dd: f64 = r.iter().zip(c).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt(); maxdist = maxdist.max(dd); }
                _ => rests += 1,
            }
            maxpk = maxpk.max(d.peak_count());
        }
        println!("noise {shape:?}: clean {:?} maxdist {maxdist:.2} maxpeaks {maxpk} rests {rests} active {} max {:.2}", clean, d.active_count(), d.max_output());
        // noise alone
        d.reset();
        let mut nact = 0;
        for _ in 0..300 {
            for o in noisy.iter_mut() { *o = rng.random_range(-noise..noise).max(0.0); }
            d.step(&noisy).unwrap();
            if !d.is_at_rest() { nact += 1; }
        }
        println!("noise only {shape:?}: non-rest steps {nact}");
    }
}

pub fn sup() {
    use skillfield_dnf::{superpose, Plateau};
    let p = params();
    let steps = envf("STEPS", 1000.0) as usize;
    // 2-D 20x20 lines
    let row = |r: usize| -> Vec<f32> { (0..400).map(|i| if i / 20 == r { 1.0 } else { 0.0 }).collect() };
    let col = |c: usize, from: usize| -> Vec<f32> { (0..400).map(|i| if i % 20 == c && i / 20 >= from { 1.0 } else { 0.0 }).collect() };
    let cases: Vec<(&str, Vec<(f32, Vec<f32>)>)> = vec![
        ("three-level 0.6/0.4", vec![(0.6, row(5)), (0.4, col(12, 0))]),
        ("disjoint 0.6/0.4", vec![(0.6, row(5)), (0.4, row(14))]),
        ("disjoint 0.4/0.6", vec![(0.4, row(5)), (0.6, row(14))]),
        ("strict .5/.3/.15", vec![(0.5, row(5)), (0.3, col(12, 8)), (0.15, row(15))]),
        ("strict .5/.3/.19", vec![(0.5, row(5)), (0.3, col(12, 8)), (0.19, row(15))]),
        ("weighted .4/.3/.3", vec![(0.4, row(5)), (0.3, col(12, 8)), (0.3, row(15))]),
    ];
    for (name, c) in cases {
        let refs: Vec<(f32, &[f32])> = c.iter().map(|(a, v)| (*a, v.as_slice())).collect();
        let mut s = vec![0.0; 400];
        let reg = superpose(&refs, &Plateau::default(), &mut s).unwrap();
        let mut d = Dnf::new(&[20, 20], p).unwrap();
        let n = d.run_until_settled(&s, steps, 1e-5).unwrap();
        println!("{name} {reg:?}: steps {n} active {} peaks {} ro {:?}", d.active_count(), d.peak_count(), d.readout_grid());
    }
    // 4-D hyperplanes
    let hp = |dim: usize, v: usize| -> Vec<f32> { (0..10000).map(|i| if (i / [1000, 100, 10, 1][dim]) % 10 == v { 1.0 } else { 0.0 }).collect() };
    let cases: Vec<(&str, Vec<(f32, Vec<f32>)>)> = vec![
        ("4D three-level", vec![(0.6, hp(0, 2)), (0.4, hp(1, 7))]),
        ("4D disjoint", vec![(0.4, hp(0, 2)), (0.6, hp(0, 7))]),
        ("4D strict", vec![(0.5, hp(0, 2)), (0.3, hp(0, 7)), (0.15, hp(1, 5))]),
        ("4D weighted", vec![(0.4, hp(0, 2)), (0.3, hp(0, 7)), (0.3, hp(1, 5))]),
    ];
    for (name, c) in cases {
        let refs: Vec<(f32, &[f32])> = c.iter().map(|(a, v)| (*a, v.as_slice())).collect();
        let mut s = vec![0.0; 10000];
        let reg = superpose(&refs, &Plateau::default(), &mut s).unwrap();
        let mut d = Dnf::new(&[10, 10, 10, 10], p).unwrap();
        let n = d.run_until_settled(&s, steps, 1e-5).unwrap();
        println!("{name} {reg:?}: steps {n} active {} peaks {} ro {:?}", d.active_count(), d.peak_count(), d.readout_grid().map(|v| v.iter().map(|x| (x * 10.0).round() / 10.0).collect::<Vec<_>>()));
    }
}
