//! The 1D arterial tree in a closed loop with the six-compartment heart and lungs
//! (`six-adan56`): blood volume conserved, a periodic steady state, the Windkessel limit
//! (the tree against its lumped reduction), an aortic valve that never leaks and obeys
//! its law at every step, the implicit valve solve against its closed form, bad inputs
//! refused with their reason.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::OnceLock;

use haemolab::sim::arteries::closed_loop::{self, LoopRun};
use haemolab::sim::arteries::{self, ArterialModel, BuildOptions, ClosedLoop, ClosedLoopFile};
use haemolab::sim::elements::{Edpvr, ElastanceChamber};

/// Grid of the loop checks (the CLI's figures use the default 2.5 mm).
const DX_MM: f64 = 5.0;
/// Beats to the periodic state.
const BEATS: u64 = 30;

fn options() -> BuildOptions {
    BuildOptions { dx_mm: Some(DX_MM), ..BuildOptions::default() }
}

fn loop_file() -> ClosedLoopFile {
    arteries::closed_loop("six-adan56").unwrap()
}

/// The tree loop and the lumped loop after [`BEATS`] beats, computed once.
fn settled(model: ArterialModel) -> &'static (ClosedLoop, LoopRun) {
    static TREE: OnceLock<(ClosedLoop, LoopRun)> = OnceLock::new();
    static LUMPED: OnceLock<(ClosedLoop, LoopRun)> = OnceLock::new();
    let cell = match model {
        ArterialModel::Tree => &TREE,
        ArterialModel::Lumped => &LUMPED,
    };
    cell.get_or_init(|| {
        let mut lp = ClosedLoop::new(&loop_file(), &options(), model).unwrap();
        let probes = lp.all_sites();
        let run = lp.run_beats(BEATS, &probes).unwrap();
        (lp, run)
    })
}

#[test]
fn loop_volume_changes_only_by_the_trees_truncation_error_and_less_on_a_finer_grid() {
    let (_, run) = settled(ArterialModel::Tree);
    eprintln!("Δx {DX_MM} mm, volume change per beat (relative): {:?}", run.volume_changes);
    let periodic = &run.volume_changes[run.volume_changes.len() - 5..];
    for dv in periodic {
        assert!(dv.abs() < 5e-5, "volume change per beat {dv:e} (last five beats {periodic:?})");
    }
    // The vessels' end half-cells are not conservative (their area comes from the
    // characteristic closure): the change is a truncation error and shrinks with Δx.
    let fine_options = BuildOptions { dx_mm: Some(DX_MM / 2.0), ..BuildOptions::default() };
    let mut fine = ClosedLoop::new(&loop_file(), &fine_options, ArterialModel::Tree).unwrap();
    let fine_run = fine.run_beats(10, &[]).unwrap();
    let (coarse, fine) = (run.volume_changes[9], fine_run.volume_changes[9]);
    eprintln!("beat 10: volume change {coarse:e} at Δx {DX_MM} mm, {fine:e} at {} mm", DX_MM / 2.0);
    assert!(fine.abs() < 0.5 * coarse.abs(), "{fine:e} vs {coarse:e}");
    // Without the tree the loop's bookkeeping is exact: round-off only.
    let (_, lumped) = settled(ArterialModel::Lumped);
    eprintln!("lumped loop: largest volume change per beat {:e}", lumped.max_volume_change());
    assert!(lumped.max_volume_change() < 1e-12, "{:e}", lumped.max_volume_change());
}

#[test]
fn loop_reaches_a_periodic_state_with_balanced_flows_and_an_amplified_pulse() {
    let (lp, run) = settled(ArterialModel::Tree);
    let last = run.last().unwrap();
    let before = &run.summaries[run.summaries.len() - 2];
    eprintln!("beat {BEATS}: {last:?}\nresidual {} mmHg", run.residual_mmhg);
    assert!(run.residual_mmhg < 0.1, "residual {} mmHg", run.residual_mmhg);
    assert!((last.cardiac_output_l_min - before.cardiac_output_l_min).abs() < 0.01);
    // At a periodic state what the heart ejects returns through the Windkessels.
    let balance = last.venous_return_l_min / last.cardiac_output_l_min - 1.0;
    assert!(balance.abs() < 1e-3, "venous return / CO − 1 = {balance:e}");
    // The pulse pressure grows from the root to the leg.
    let period = lp.file().period();
    let root = run.site("aortic_root", period).unwrap();
    let femoral = run.site("femoral_R_II_mid", period).unwrap();
    let tibial = run.site("anterior_tibial_R_mid", period).unwrap();
    eprintln!("PP root {} femoral II {} tibial {} mmHg", root.pp_mmhg, femoral.pp_mmhg, tibial.pp_mmhg);
    assert!(femoral.pp_mmhg > 1.3 * root.pp_mmhg && tibial.pp_mmhg > femoral.pp_mmhg);
    // The mean pressure falls along the tree (its vessels' resistance).
    assert!(root.mean_mmhg > femoral.mean_mmhg && femoral.mean_mmhg > tibial.mean_mmhg);
    assert!((root.mean_mmhg - last.root_mean_mmhg).abs() < 1e-9);
}

#[test]
fn tree_and_its_windkessel_reduction_agree_on_means_and_output() {
    let (_, tree) = settled(ArterialModel::Tree);
    let (lumped_loop, lumped) = settled(ArterialModel::Lumped);
    let (t, l) = (tree.last().unwrap(), lumped.last().unwrap());
    eprintln!("tree:   {t:?}\nlumped: {l:?}\nlumped arteries {:?}", lumped_loop.lumped().unwrap());
    let rel = |a: f64, b: f64| (a / b - 1.0).abs();
    assert!(rel(l.root_mean_mmhg, t.root_mean_mmhg) < 0.03, "mean root pressure");
    assert!(rel(l.cardiac_output_l_min, t.cardiac_output_l_min) < 0.03, "CO");
    assert!(rel(l.p_vc_mean_mmhg, t.p_vc_mean_mmhg) < 0.03, "mean venous pressure");
    // Without the tree's characteristic impedance the lumped pulse is narrower.
    assert!(l.root_sys_mmhg - l.root_dia_mmhg < t.root_sys_mmhg - t.root_dia_mmhg);
}

#[test]
fn aortic_valve_never_leaks_and_obeys_its_law_at_every_step() {
    let (settled_loop, _) = settled(ArterialModel::Tree);
    let mut lp = settled_loop.clone();
    let r_av = lp.file().resistances.av;
    let (mut open, mut shut) = (0, 0);
    for _ in 0..lp.steps_per_beat() {
        lp.step().unwrap();
        let q = lp.flows().av;
        let gradient = lp.p_lv() - lp.p_root();
        assert!(q >= 0.0, "backward flow {q}");
        if q > 0.0 {
            open += 1;
            assert!((gradient - r_av * q).abs() < 1e-9, "open: ΔP {gradient} vs R·Q {}", r_av * q);
        } else {
            shut += 1;
            assert!(gradient <= 1e-12, "shut with P_lv − P_root = {gradient} mmHg");
        }
        let tree = lp.tree().unwrap();
        let root = tree.flows(tree.topology().root)[0];
        assert!((haemolab::sim::units::flow_from_si(root) - q).abs() < 1e-9, "root flow ≠ valve flow");
    }
    eprintln!("valve open {open} steps, shut {shut}");
    assert!(open > 100 && shut > 100);
}

#[test]
fn implicit_valve_solve_matches_its_closed_form() {
    let lv = ElastanceChamber { ees: 0.75, vd: 5.0, edpvr: Edpvr::Linear { eed: 0.0025, v0: 0.0 }, k_r: 0.0 };
    let (v_star, e, dt, r, a, b) = (150.0, 0.9, 2e-4, 0.02, -1500.0, 18.0);
    let (q, p) = closed_loop::eject(&lv, v_star, e, dt, r, a, b).unwrap();
    // Linear chamber: P_lv = e·Ees(V − Vd) + (1 − e)·Eed·V, V = V* − Δt·Q.
    let elastance = e * 0.75 + (1.0 - e) * 0.0025;
    let p0 = lv.pressure(v_star, e);
    let exact = (p0 + a / b) / (r + dt * elastance + 1.0 / b);
    assert!((q - exact).abs() < 1e-9 * exact, "{q} vs {exact}");
    assert!((p - (q - a) / b).abs() < 1e-9);
    // Below the root's shut pressure −a/b the valve stays shut.
    let (q, p) = closed_loop::eject(&lv, v_star, 0.05, dt, r, a, b).unwrap();
    assert_eq!(q, 0.0);
    assert!((p + a / b).abs() < 1e-12);
    // Exponential EDPVR: Newton converges to the root of the valve law.
    let stiff = ElastanceChamber { edpvr: Edpvr::Exponential { p0: 1.0, lambda: 0.03, v0: 0.0 }, ..lv };
    let (q, p) = closed_loop::eject(&stiff, v_star, 0.3, dt, r, a, b).unwrap();
    let residual = r * q - (stiff.pressure(v_star - dt * q, 0.3) - p);
    assert!(q > 0.0 && residual.abs() < 1e-9, "q {q}, residual {residual}");
}

#[test]
fn bad_inputs_are_refused_with_their_reason() {
    let file = loop_file();
    let expect_err = |r: Result<ClosedLoop, arteries::ArteryError>, needle: &str| match r {
        Ok(_) => panic!("accepted; expected an error with \"{needle}\""),
        Err(e) => assert!(e.0.contains(needle), "\"{}\" does not say \"{needle}\"", e.0),
    };
    let mut network = arteries::network("adan56").unwrap();
    network.vessels[3].r_prox_mm = 0.0;
    let id = network.vessels[3].id.clone();
    expect_err(
        ClosedLoop::with_network(&file, &network, &options(), ArterialModel::Tree),
        &format!("vessel {id}: length, radii and E must be positive"),
    );
    let mut bad = file.clone();
    bad.compliances.vc = -1.0;
    expect_err(ClosedLoop::new(&bad, &options(), ArterialModel::Tree), "every compliance must be positive");
    let mut bad = file.clone();
    bad.resistances.av = 0.0;
    expect_err(ClosedLoop::new(&bad, &options(), ArterialModel::Tree), "every resistance must be positive");
    let mut bad = file.clone();
    bad.network = "nowhere".into();
    expect_err(ClosedLoop::new(&bad, &options(), ArterialModel::Tree), "unknown network \"nowhere\"");
    let mut bad = file.clone();
    bad.lv.k_r = 0.001;
    expect_err(ClosedLoop::new(&bad, &options(), ArterialModel::Tree), "Voigt");
    let single = arteries::network("boileau-single-pulse").unwrap();
    expect_err(
        ClosedLoop::with_network(&file, &single, &options(), ArterialModel::Tree),
        "an absorbing outlet has nowhere to send its blood",
    );
    let text = arteries::CLOSED_LOOPS[0].1.replace("\"heart_rate_bpm\": 80.0", "\"heart_rate_bpm\": 0.0");
    let e = ClosedLoopFile::from_json(&text).unwrap_err();
    assert!(e.0.contains("heart_rate_bpm must be within"), "{}", e.0);
    let e = ClosedLoopFile::from_json("{\"name\": 3}").unwrap_err();
    assert!(e.0.starts_with("closed-loop JSON:"), "{}", e.0);
}
