//! The `heldt` scenarios (`assets/scenarios/`, group "Posture") against their
//! "what to look for" and CLINICAL.md's ranges (head-up tilt 70–80°, healthy:
//! HR +10–20 bpm, SV −20–40 %, MAP within ±10 mmHg of supine; orthostatic
//! hypotension: within 3 min SBP falls ≥ 20 or DBP ≥ 10 mmHg).
//!
//! Each scenario starts supine, as in the app, and the test does what its
//! text asks the lecturer to do live: settle the scenario (the app opens on
//! its steady state), apply the stress of [`STRESS`] (tilt to 75° or LBNP
//! 40 mmHg, ramped over 2 s), run 3 minutes (the clinical window), then go
//! back (tilt to 0°, LBNP off) for 1 minute. Gauss–Seidel at the app's dt
//! 1e-4 s; every run once, on its own thread, shared by the tests
//! ([`OnceLock`]). Core only:
//! `cargo test --no-default-features --test all heldt_scenarios:: -- --nocapture`
//! (prints the numbers).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::sync::OnceLock;

use haemolab::sim::{Scheme, Simulation, presets};

const MODEL: &str = "heldt";
const DT: f64 = 1e-4;
/// The clinical window of a tilt test \[s\].
const HOLD_S: f64 = 180.0;
/// Time after going back \[s\].
const BACK_S: f64 = 60.0;

/// (scenario, the stress its text asks for, value applied, value to go back to).
const STRESS: &[(&str, &str, f64, f64)] = &[
    ("head-up-tilt", "tilt.angle", 75.0, 0.0),
    ("orthostatic-hypotension", "tilt.angle", 75.0, 0.0),
    ("lbnp-40", "lbnp.pressure", 40.0, 0.0),
    ("hypovolaemia-tilt", "tilt.angle", 75.0, 0.0),
    ("autonomic-failure", "tilt.angle", 75.0, 0.0),
];

/// One beat's read-outs.
#[derive(Clone, Copy, Debug, Default)]
struct Beat {
    hr: f64,
    sbp: f64,
    dbp: f64,
    map: f64,
    sv: f64,
    rap: f64,
}

impl Beat {
    fn of(m: &BTreeMap<String, Option<f64>>) -> Self {
        let g = |k: &str| m.get(k).copied().flatten().unwrap_or(f64::NAN);
        Self {
            hr: g("hr_bpm"),
            sbp: g("sbp_mmhg"),
            dbp: g("dbp_mmhg"),
            map: g("map_mmhg"),
            sv: g("sv_ml"),
            rap: g("junction_p_mean_mmhg"),
        }
    }
}

/// A scenario's run: supine (settled), every beat under the stress and after
/// going back (time from the stress's start).
#[derive(Debug)]
struct Course {
    supine: Beat,
    stressed: Vec<(f64, Beat)>,
    back: Vec<(f64, Beat)>,
    sequestered_ml: f64,
}

impl Course {
    /// The mean of the beats ending in `[t0, t1]` s after the stress began.
    fn mean(&self, t0: f64, t1: f64) -> Beat {
        mean(&self.stressed, t0, t1)
    }
    /// 3 minutes: the last 30 s of the hold.
    fn at_3_min(&self) -> Beat {
        self.mean(HOLD_S - 30.0, HOLD_S)
    }
    fn at_1_min(&self) -> Beat {
        self.mean(50.0, 70.0)
    }
    /// The lowest beat MAP under the stress.
    fn nadir_map(&self) -> f64 {
        self.stressed.iter().map(|b| b.1.map).fold(f64::INFINITY, f64::min)
    }
    /// The last 10 s after going back.
    fn back(&self) -> Beat {
        mean(&self.back, BACK_S - 10.0, BACK_S)
    }
}

fn mean(beats: &[(f64, Beat)], t0: f64, t1: f64) -> Beat {
    let sel: Vec<&Beat> = beats.iter().filter(|b| b.0 >= t0 && b.0 <= t1).map(|b| &b.1).collect();
    assert!(!sel.is_empty(), "no beats in [{t0}, {t1}] s");
    let n = sel.len() as f64;
    let avg = |f: fn(&Beat) -> f64| sel.iter().map(|b| f(b)).sum::<f64>() / n;
    Beat {
        hr: avg(|b| b.hr),
        sbp: avg(|b| b.sbp),
        dbp: avg(|b| b.dbp),
        map: avg(|b| b.map),
        sv: avg(|b| b.sv),
        rap: avg(|b| b.rap),
    }
}

fn run_for(sim: &mut Simulation, seconds: f64, out: &mut Vec<(f64, Beat)>, t_offset: f64) {
    let t0 = sim.state().time;
    while sim.state().time - t0 < seconds {
        if let Some(b) = sim.step().cloned() {
            out.push((sim.state().time - t0 + t_offset, Beat::of(&b.metrics(sim.network()))));
        }
        assert!(sim.instability().is_none(), "{:?}", sim.instability());
    }
}

fn course(scenario: &str) -> Course {
    let &(_, path, value, back) = STRESS.iter().find(|s| s.0 == scenario).expect("listed");
    let netlist = presets::model_with_scenario(MODEL, Some(scenario)).expect("scenario");
    let mut sim = Simulation::new(netlist, Scheme::GaussSeidel, DT).expect("simulation");
    sim.settle(2000).expect("settles");
    let supine = Beat::of(&sim.last_beat().expect("a beat").metrics(sim.network()));
    sim.set_param(path, value).expect("stress");
    let mut stressed = Vec::new();
    run_for(&mut sim, HOLD_S, &mut stressed, 0.0);
    let sequestered_ml = sim.state().sequestered_ml;
    sim.set_param(path, back).expect("back");
    let mut back_beats = Vec::new();
    run_for(&mut sim, BACK_S, &mut back_beats, 0.0);
    Course { supine, stressed, back: back_beats, sequestered_ml }
}

fn courses() -> &'static BTreeMap<&'static str, Course> {
    static ALL: OnceLock<BTreeMap<&'static str, Course>> = OnceLock::new();
    ALL.get_or_init(|| {
        let handles: Vec<_> = STRESS.iter().map(|s| (s.0, std::thread::spawn(move || course(s.0)))).collect();
        let all: BTreeMap<&str, Course> = handles.into_iter().map(|(n, h)| (n, h.join().expect("run"))).collect();
        for (n, c) in &all {
            let (s, one, three, b) = (c.supine, c.at_1_min(), c.at_3_min(), c.back());
            println!(
                "{n:24} supine HR {:.1} SBP/DBP {:.1}/{:.1} MAP {:.1} SV {:.1} RAP {:.2} | 1 min HR {:.1} MAP {:.1} \
                 | 3 min HR {:.1} SBP/DBP {:.1}/{:.1} MAP {:.1} SV {:.1} RAP {:.2} | nadir MAP {:.1} | seq {:.0} ml \
                 | back HR {:.1} MAP {:.1} SV {:.1}",
                s.hr,
                s.sbp,
                s.dbp,
                s.map,
                s.sv,
                s.rap,
                one.hr,
                one.map,
                three.hr,
                three.sbp,
                three.dbp,
                three.map,
                three.sv,
                three.rap,
                c.nadir_map(),
                c.sequestered_ml,
                b.hr,
                b.map,
                b.sv
            );
        }
        all
    })
}

fn get(name: &str) -> &'static Course {
    courses().get(name).expect("run")
}

#[test]
fn every_posture_scenario_is_tested_here_and_starts_supine() {
    let listed: Vec<&str> = STRESS.iter().map(|s| s.0).collect();
    for s in presets::scenarios_for(MODEL) {
        assert!(listed.contains(&s.name.as_str()), "{} has no test of its look-for", s.name);
        assert!(s.look_for.len() >= 4 && !s.description.is_empty(), "{}", s.name);
        let netlist = presets::model_with_scenario(MODEL, Some(&s.name)).expect("scenario");
        let posture = netlist.posture.expect("heldt has a posture");
        // Supine and without suction: the lecturer applies the stress live.
        assert_eq!((posture.angle_deg, posture.lbnp_mmhg), (0.0, 0.0), "{}", s.name);
    }
    assert_eq!(listed.len(), presets::scenarios_for(MODEL).len());
}

#[test]
fn head_up_tilt_with_reflexes_is_compensated() {
    let c = get("head-up-tilt");
    let (s, t) = (c.supine, c.at_3_min());
    // CLINICAL.md: HR +10–20 bpm, SV −20–40 %, MAP within ±10 mmHg.
    let dhr = t.hr - s.hr;
    assert!((10.0..=20.0).contains(&dhr), "HR {:.1} → {:.1}", s.hr, t.hr);
    let dsv = (t.sv - s.sv) / s.sv;
    assert!((-0.40..=-0.20).contains(&dsv), "SV {:.1} → {:.1} ({:.0} %)", s.sv, t.sv, 100.0 * dsv);
    assert!((t.map - s.map).abs() <= 5.0, "MAP {:.1} → {:.1}: within a few mmHg", s.map, t.map);
    // The dip before the reflexes answer, then the recovery.
    assert!(c.nadir_map() < s.map - 5.0, "nadir {:.1}", c.nadir_map());
    assert!(t.rap < s.rap - 1.0, "RAP {:.2} → {:.2}", s.rap, t.rap);
    // Not orthostatic hypotension.
    assert!(t.sbp > s.sbp - 20.0 && t.dbp > s.dbp - 10.0, "SBP/DBP {:.1}/{:.1}", t.sbp, t.dbp);
    // Back to supine: HR and SV return (less the plasma still in the tissues).
    let b = c.back();
    assert!((b.hr - s.hr).abs() < 3.0, "HR back {:.1} vs {:.1}", b.hr, s.hr);
    assert!((b.sv - s.sv).abs() / s.sv < 0.08, "SV back {:.1} vs {:.1}", b.sv, s.sv);
}

#[test]
fn tilt_with_the_reflexes_off_is_orthostatic_hypotension() {
    let c = get("orthostatic-hypotension");
    let (s, t) = (c.supine, c.at_3_min());
    assert!(t.map < s.map - 20.0, "MAP {:.1} → {:.1}", s.map, t.map);
    assert!(c.at_1_min().map < s.map - 20.0, "already at 1 min: {:.1}", c.at_1_min().map);
    assert!(t.sbp <= s.sbp - 20.0, "SBP {:.1} → {:.1}", s.sbp, t.sbp);
    assert!((t.hr - s.hr).abs() < 0.5, "HR {:.1} → {:.1}", s.hr, t.hr);
    assert!(t.sv < 0.6 * s.sv, "SV {:.1} → {:.1}", s.sv, t.sv);
    // The same supine state as the healthy subject (frozen at its values).
    let h = get("head-up-tilt").supine;
    assert!((s.map - h.map).abs() < 0.5 && (s.hr - h.hr).abs() < 0.5, "{s:?} vs {h:?}");
}

#[test]
fn lbnp_40_pools_blood_and_is_compensated() {
    let c = get("lbnp-40");
    let (s, t) = (c.supine, c.at_3_min());
    assert!(t.hr > s.hr + 2.0, "HR {:.1} → {:.1}", s.hr, t.hr);
    let dsv = (t.sv - s.sv) / s.sv;
    assert!((-0.30..=-0.10).contains(&dsv), "SV {:.1} → {:.1} ({:.0} %)", s.sv, t.sv, 100.0 * dsv);
    assert!(t.rap < s.rap - 0.5, "RAP {:.2} → {:.2}", s.rap, t.rap);
    assert!((t.map - s.map).abs() <= 10.0, "MAP {:.1} → {:.1}", s.map, t.map);
    assert!(c.sequestered_ml > 50.0, "sequestered {:.0} ml", c.sequestered_ml);
}

#[test]
fn hypovolaemia_and_tilt_decompensate_to_presyncope() {
    let c = get("hypovolaemia-tilt");
    let healthy = get("head-up-tilt");
    let (s, t) = (c.supine, c.at_3_min());
    // Compensated supine: pressure near the healthy subject's, HR a little up.
    assert!((s.map - healthy.supine.map).abs() < 10.0, "supine MAP {:.1}", s.map);
    assert!(s.hr > healthy.supine.hr, "supine HR {:.1}", s.hr);
    let dhr = t.hr - s.hr;
    assert!(dhr > 20.0 && dhr > healthy.at_3_min().hr - healthy.supine.hr + 5.0, "HR {:.1} → {:.1}", s.hr, t.hr);
    assert!(t.sbp < 90.0 && t.map < s.map - 10.0, "SBP {:.1} → {:.1}, MAP {:.1} → {:.1}", s.sbp, t.sbp, s.map, t.map);
    assert!(t.sv < 0.6 * s.sv, "SV {:.1} → {:.1}", s.sv, t.sv);
    // Tilting back restores the pressure.
    let b = c.back();
    assert!(b.map > s.map - 5.0, "MAP back {:.1} vs {:.1}", b.map, s.map);
}

#[test]
fn autonomic_failure_falls_without_a_heart_rate_rise() {
    let c = get("autonomic-failure");
    let healthy = get("head-up-tilt");
    let (s, one, t) = (c.supine, c.at_1_min(), c.at_3_min());
    assert!(t.sbp <= s.sbp - 20.0, "SBP {:.1} → {:.1}", s.sbp, t.sbp);
    assert!((t.hr - s.hr).abs() < 2.0, "HR {:.1} → {:.1}", s.hr, t.hr);
    assert!(t.map < one.map - 1.0, "MAP keeps falling: 1 min {:.1}, 3 min {:.1}", one.map, t.map);
    assert!(s.map < healthy.supine.map, "supine MAP {:.1} vs healthy {:.1}", s.map, healthy.supine.map);
    assert!(c.sequestered_ml > 100.0, "sequestered {:.0} ml", c.sequestered_ml);
}
