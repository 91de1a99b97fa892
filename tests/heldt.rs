//! Heldt (2002) model: volume bookkeeping with tilt, LBNP and sequestration
//! in every scheme, the sequestration's time course (docs/models/heldt.md, "Sequestration"), and no
//! NaN or panic at any tilt angle and LBNP up to 100 mmHg.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use haemolab::sim::{Scheme, Simulation, presets};

fn sim(scheme: Scheme) -> Simulation {
    let dt = if scheme == Scheme::Rk4 { 1e-3 } else { 1e-4 };
    Simulation::new(presets::model("heldt").expect("heldt"), scheme, dt).expect("simulation")
}

fn total(s: &Simulation) -> f64 {
    s.network().total_volume(s.state()) + s.state().sequestered_ml
}

#[test]
fn volume_is_conserved_through_tilt_lbnp_and_sequestration_in_every_scheme() {
    for scheme in Scheme::ALL {
        let mut s = sim(scheme);
        s.set_param("sequestration.enabled", 1.0).expect("seq");
        s.set_param("sequestration.time_constant", 5.0).expect("tau");
        let start = total(&s);
        assert!((start - 5700.0).abs() < 1e-9, "{start}");
        s.run_for(2.0).expect("supine");
        s.set_param("tilt.angle", 75.0).expect("tilt");
        s.set_param("lbnp.pressure", 40.0).expect("lbnp");
        s.run_for(8.0).expect("tilted");
        s.set_param("tilt.angle", 0.0).expect("back");
        s.run_for(4.0).expect("back");
        let seq = s.state().sequestered_ml;
        assert!(seq > 50.0, "{}: sequestered {seq} ml", scheme.name());
        let drift = (total(&s) - start) / start;
        println!("{}: sequestered {seq:.2} ml, relative drift {drift:e}", scheme.name());
        assert!(drift.abs() < 1e-9, "{}: drift {drift:e}", scheme.name());
    }
}

#[test]
fn sequestration_follows_the_thesis_ramp_and_hold_solution() {
    let mut s = sim(Scheme::GaussSeidel);
    s.set_param("sequestration.enabled", 1.0).expect("seq");
    let t0 = s.state().time;
    s.set_param("tilt.angle", 75.0).expect("tilt");
    let vmax = 300.0 * 75f64.to_radians().sin() / 85f64.to_radians().sin();
    let (ramp, tau) = (2.0, 276.0);
    for until in [1.0, 2.0, 30.0, 120.0] {
        s.run_for(until - (s.state().time - t0)).expect("run");
        let t = s.state().time - t0;
        let want = if t <= ramp {
            vmax / ramp * (t - tau * (1.0 - (-t / tau).exp()))
        } else {
            vmax * (1.0 - tau / ramp * (1.0 - (-ramp / tau).exp()) * (-(t - ramp) / tau).exp())
        };
        let got = s.state().sequestered_ml;
        println!("t {t:.3} s: sequestered {got:.4} ml, thesis {want:.4} ml");
        assert!((got - want).abs() < 1e-6 * vmax.max(1.0) + 1e-9, "t {t}: {got} vs {want}");
    }
    // The CLI's `final` reports them (the CLI is native only).
    #[cfg(not(target_arch = "wasm32"))]
    {
        let final_values = haemolab::cli::final_values(s.network(), s.state());
        assert!((final_values["tilt_angle_deg"] - 75.0).abs() < 1e-12);
        assert!((final_values["sequestered_ml"] - s.state().sequestered_ml).abs() < 1e-12);
        // And the reflex's effectors.
        for key in ["heart_period_s", "ces_lv", "ces_rv", "r_sp1_resistance", "sp_v0_ml"] {
            assert!(final_values.get(key).is_some_and(|v| v.is_finite()), "final lacks {key}");
        }
    }
}

/// P_a − (V_a − V0)/C: the external (thoracic) pressure on the arteries now.
fn thoracic_pressure(s: &Simulation) -> f64 {
    let i = s.network().netlist().compartment_index("a").expect("a");
    s.state().pressures[i] - (s.state().volumes[i] - 715.0) / 2.0
}

#[test]
fn thoracic_pressure_falls_with_the_tilt_when_asked() {
    let mut s = sim(Scheme::GaussSeidel);
    s.set_param("reflex.enabled", 0.0).expect("open loop");
    // Default 0: constant −4 mmHg at any angle.
    assert_eq!(s.network().param("tilt.thoracic_drop").expect("a parameter"), 0.0);
    s.set_param("tilt.angle", 75.0).expect("tilt");
    s.run_for(3.0).expect("run");
    assert!((thoracic_pressure(&s) + 4.0).abs() < 1e-9, "{}", thoracic_pressure(&s));
    // CVSim's 3.5 mmHg at 90°: P_th = −4 − 3.5·sin α(t), along the ramp too.
    let mut s = sim(Scheme::GaussSeidel);
    s.set_param("reflex.enabled", 0.0).expect("open loop");
    s.set_param("tilt.thoracic_drop", 3.5).expect("drop");
    assert!((thoracic_pressure(&s) + 4.0).abs() < 1e-9, "supine: no fall");
    let t0 = s.state().time;
    s.set_param("tilt.angle", 75.0).expect("tilt");
    s.run_for(1.0).expect("half way");
    let alpha = s.network().tilt_angle_deg();
    assert!(alpha > 30.0 && alpha < 45.0, "{alpha}");
    let want = -4.0 - 3.5 * alpha.to_radians().sin();
    assert!((thoracic_pressure(&s) - want).abs() < 1e-9, "{} vs {want}", thoracic_pressure(&s));
    s.run_for(2.0 - (s.state().time - t0) + 1.0).expect("held");
    let want = -4.0 - 3.5 * 75f64.to_radians().sin();
    assert!((thoracic_pressure(&s) - want).abs() < 1e-9, "{} vs {want}", thoracic_pressure(&s));
    // Changing the baseline by hand keeps the fall.
    s.set_param("thorax.pressure", -3.0).expect("P_th");
    let want = -3.0 - 3.5 * 75f64.to_radians().sin();
    assert!((thoracic_pressure(&s) - want).abs() < 1e-9, "{} vs {want}", thoracic_pressure(&s));
    assert!(s.set_param("tilt.thoracic_drop", -1.0).is_err());
}

#[test]
fn reflex_resistances_move_linearly_between_the_16_hz_samples() {
    let mut s = sim(Scheme::GaussSeidel);
    s.set_param("tilt.angle", 75.0).expect("tilt");
    s.run_for(8.0).expect("reflex at work");
    let r = |s: &Simulation| s.network().param("r_sp1.resistance").expect("r_sp1");
    // Two sample intervals, step by step (dt 1e-4: 625 steps each).
    let mut values = vec![r(&s)];
    for _ in 0..1250 {
        let _ = s.step();
        values.push(r(&s));
    }
    let d: Vec<f64> = values.windows(2).map(|w| w[1] - w[0]).collect();
    // Held between samples would give ≤ 2 changes; linear gives a change every step,
    // with the same increment inside an interval (second differences at rounding)
    // and a kink only at the samples.
    let moving = d.iter().filter(|x| x.abs() > 1e-12).count();
    assert!(moving > 1000, "R changed in only {moving} of 1250 steps");
    let scale = d.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let kinks = d.windows(2).filter(|w| (w[1] - w[0]).abs() > 1e-6 * scale + 1e-15).count();
    assert!(kinks <= 4, "{kinks} kinks in two sample intervals");
}

#[test]
fn tilt_ramp_is_a_raised_cosine_over_ramp_s() {
    let mut s = sim(Scheme::GaussSeidel);
    s.set_param("tilt.ramp_s", 4.0).expect("ramp");
    let t0 = s.state().time;
    s.set_param("tilt.angle", 60.0).expect("tilt");
    s.run_for(1.0).expect("run");
    let t = s.state().time - t0;
    let want = 60.0 * (1.0 - (std::f64::consts::PI * t / 4.0).cos()) / 2.0;
    assert!((s.network().tilt_angle_deg() - want).abs() < 1e-9, "{} vs {want}", s.network().tilt_angle_deg());
    s.run_for(3.5).expect("run");
    assert_eq!(s.network().tilt_angle_deg(), 60.0);
}

#[test]
fn no_nan_or_panic_at_any_tilt_and_lbnp_up_to_100() {
    for (angle, lbnp) in [(0.0, 100.0), (45.0, 0.0), (90.0, 0.0), (90.0, 100.0), (30.0, 60.0)] {
        let mut s = sim(Scheme::GaussSeidel);
        s.set_param("sequestration.enabled", 1.0).expect("seq");
        s.set_param("tilt.angle", angle).expect("tilt");
        s.set_param("lbnp.pressure", lbnp).expect("lbnp");
        let _ = s.run_for(20.0);
        let st = s.state();
        assert!(st.volumes.iter().chain(&st.pressures).chain(&st.flows).all(|x| x.is_finite()), "{angle}° {lbnp} mmHg");
    }
    let mut s = sim(Scheme::GaussSeidel);
    assert!(s.set_param("tilt.angle", 91.0).is_err());
    assert!(s.set_param("lbnp.pressure", -1.0).is_err());
    assert!(s.set_param("sequestration.enabled", 0.5).is_err());
}

/// Mean of a metric over the beats of the last `seconds` of a run.
fn run_and_average(s: &mut Simulation, seconds: f64, average_last: f64) -> (f64, f64, f64) {
    let end = s.state().time + seconds;
    let (mut n, mut map, mut hr, mut sv) = (0.0, 0.0, 0.0, 0.0);
    while s.state().time < end {
        if let Some(b) = s.step().cloned()
            && s.state().time > end - average_last
        {
            let m = b.metrics(s.network());
            let get = |k: &str| m.get(k).copied().flatten().unwrap_or(f64::NAN);
            map += get("a_p_mean_mmhg");
            hr += get("hr_bpm");
            sv += get("sv_ml");
            n += 1.0;
        }
        assert!(s.instability().is_none(), "{:?}", s.instability());
    }
    (map / n, hr / n, sv / n)
}

#[test]
fn with_reflexes_tilt_raises_heart_rate_and_pressure_recovers() {
    let mut s = sim(Scheme::GaussSeidel);
    s.set_dt(2e-4).expect("dt");
    let (map0, hr0, sv0) = run_and_average(&mut s, 60.0, 20.0);
    println!("supine with reflexes: MAP {map0:.2} mmHg, HR {hr0:.2} bpm, SV {sv0:.2} ml");
    // Neutral set points: the reflex is (nearly) silent supine.
    assert!((map0 - 85.05).abs() < 2.0 && (hr0 - 60.0).abs() < 3.0, "MAP {map0}, HR {hr0}");
    s.set_param("tilt.angle", 75.0).expect("tilt");
    let (map1, hr1, sv1) = run_and_average(&mut s, 180.0, 30.0);
    println!("75° with reflexes: MAP {map1:.2} mmHg, HR {hr1:.2} bpm, SV {sv1:.2} ml");
    assert!(hr1 > hr0 + 5.0, "HR {hr0} → {hr1}");
    assert!(sv1 < sv0, "SV {sv0} → {sv1}");
    assert!((map1 - map0).abs() < 6.0, "MAP {map0} → {map1}");
    // Without them, the same tilt drops MAP by tens of mmHg.
    let mut open = sim(Scheme::GaussSeidel);
    open.set_dt(2e-4).expect("dt");
    open.set_param("reflex.enabled", 0.0).expect("off");
    open.set_param("tilt.angle", 75.0).expect("tilt");
    let (map2, hr2, _) = run_and_average(&mut open, 120.0, 20.0);
    println!("75° without reflexes: MAP {map2:.2} mmHg, HR {hr2:.2} bpm");
    assert!(map2 < map1 - 20.0 && (hr2 - 60.0).abs() < 1e-6, "MAP {map2}, HR {hr2}");
}
