//! Fuzz targets 3 and 4 (issue 12), on the app core (egui_kittest, no rendering):
//!
//! 3. mutated share links and URL fragments (`share::netlist_from_link`):
//!    truncated, wrapped by a mail program, re-encoded, damaged, huge — never a
//!    panic, a refusal is one short line, an accepted link runs;
//! 4. random command sequences against one long-lived app — load, set, pin,
//!    compare, manoeuvre, undo, reset, links, play, step, in random order,
//!    with frames drawn in between: never a panic, and after every command the
//!    UI state is consistent (core not left borrowed, finite state, plausible
//!    read-outs, every parameter within its range, slider ranges well formed,
//!    model and scenario known).
//!
//! Short run: 1,000 link cases and 250 command sequences of 6 commands (each
//! model or scenario change settles the circulation, which dominates the time);
//! long: `bash .ci/fuzz-long`.

#![cfg(all(feature = "gui", not(target_arch = "wasm32")))]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod common;
mod fuzz_common;

use std::cell::RefCell;

use egui_kittest::Harness;
use haemolab::app::HaemoApp;
use haemolab::app::commands::Command;
use haemolab::app::state::compare::{Choice, Side};
use haemolab::app::state::core::CUSTOM;
use haemolab::app::state::share::{base64_encode, fragment_for, netlist_from_link};
use haemolab::app::view::widgets::param_rows;
use haemolab::sim::presets;
use proptest::prelude::*;

// ---- 3. share links ----

/// A link damaged by operation `op`.
fn damage_link(link: &str, op: u8, index: usize, u: f64) -> String {
    let n = link.len().max(1);
    let at = |i: usize| {
        let mut i = i % n;
        while !link.is_char_boundary(i) {
            i -= 1;
        }
        i
    };
    match op % 12 {
        0 => link[..at((u * n as f64) as usize)].to_string(),
        1 => {
            // Mail wrap: a line break every 76 characters, maybe with quoting.
            let quote = if index.is_multiple_of(2) { "\n" } else { "=\r\n> " };
            link.as_bytes().chunks(76).map(|c| String::from_utf8_lossy(c).into_owned()).collect::<Vec<_>>().join(quote)
        }
        2 => format!("{}{}", &link[..at(index)], &link[at(index + 1)..]),
        3 => format!("{}%{:02X}{}", &link[..at(index)], index % 256, &link[at(index)..]),
        4 => link.replace('+', " ").replace('/', "%2F"),
        5 => format!("{link}#scenario={link}"),
        6 => format!("{link}&scenario=AAAA"),
        7 => format!("https://example.org/haemolab/?dev{}", &link[at(index)..]),
        8 => format!("#scenario={}", "A".repeat(1 + (u * 4_000_000.0) as usize)),
        9 => format!("#scenario={}", base64_encode(&[0xff, 0xfe, 0x00, index as u8])),
        10 => {
            let json =
                r#"{"name":"x","heart_rate_bpm":8e-5,"driver":{"kind":"off"},"compartments":[],"connections":[]}"#;
            format!("#scenario={}", base64_encode(json.as_bytes()))
        }
        _ => {
            let mut b = link.as_bytes().to_vec();
            let i = index % b.len().max(1);
            if let Some(x) = b.get_mut(i) {
                *x = b"A/+=#&?%\n \x7f"[index % 11];
            }
            String::from_utf8_lossy(&b).into_owned()
        }
    }
}

proptest! {
    #![proptest_config(fuzz_common::config(1000))]

    #[test]
    fn mutated_share_links_give_a_clear_error_never_a_panic(
        model in 0usize..100,
        damage in prop::collection::vec((any::<u8>(), 0usize..100_000, 0.0f64..1.0), 1..4),
    ) {
        let names = presets::model_names();
        let netlist = presets::model(names[model % names.len()]).unwrap();
        let mut link = format!("https://haemolab.example/{}", fragment_for(&netlist));
        for &(op, index, u) in &damage {
            link = damage_link(&link, op, index, u);
        }
        match netlist_from_link(&link) {
            Ok(Some(n)) => {
                let sim = haemolab::sim::Simulation::new(n, haemolab::sim::Scheme::GaussSeidel, 1e-4);
                prop_assert!(sim.is_ok(), "an accepted link does not start: {:?}", sim.err());
            }
            Ok(None) => {}
            Err(e) => prop_assert!(!e.is_empty() && !e.contains('\n') && e.chars().count() < 700, "{} chars: {e:.200}", e.len()),
        }
    }
}

// ---- 4. command sequences ----

thread_local! {
    static HARNESS: RefCell<Option<Harness<'static, HaemoApp>>> = const { RefCell::new(None) };
}

/// A command from a selector and its arguments; the expensive ones (a
/// settle) come up about one time in six.
fn command(app: &HaemoApp, op: u8, index: usize, selector: u8, u: f64) -> Option<Command> {
    let models = presets::model_names();
    let core = app.core.borrow();
    let params = core.sim.network().params();
    let model = core.model.clone();
    drop(core);
    let scenarios = presets::scenarios_for(&model);
    Some(match op % 30 {
        0 => Command::SetModel(models[index % models.len()].to_string()),
        1 => match scenarios.get(index % scenarios.len().max(1)) {
            Some(s) => Command::SetScenario(s.name.clone()),
            None => Command::SetScenario("no-such-scenario".into()),
        },
        2 => Command::Reset,
        3 => Command::Settle,
        4 => {
            let link = fragment_for(app.core.borrow().sim.network().netlist());
            Command::LoadLink(damage_link(&link, selector, index, u))
        }
        5 => Command::LoadScenarioText(if index.is_multiple_of(2) {
            app.core.borrow().sim.network().netlist().to_json()
        } else {
            "{\"name\": 3}".into()
        }),
        6..=11 => {
            let p = &params[index % params.len()];
            Command::SetParam {
                path: p.path.clone(),
                value: fuzz_common::value_in_and_beyond(p.min, p.max, selector, u),
            }
        }
        12 => Command::TogglePlay,
        13 => Command::StepBeat,
        14 => Command::PinBaseline,
        15 => Command::ClearBaseline,
        16 => Command::StartOcclusion,
        17 => Command::CancelOcclusion,
        18 => Command::AfterloadStep(if index.is_multiple_of(2) { 1.5 } else { 1.0 / 1.5 }),
        19 => Command::Inotrope(1.5),
        20 => Command::UndoStep,
        21 => Command::OpenCompare,
        22 => Command::CloseCompare,
        23 => Command::SwapCompare,
        24 => Command::SetCompareChoice {
            side: if index.is_multiple_of(2) { Side::A } else { Side::B },
            choice: match scenarios.get(index % scenarios.len().max(1)) {
                Some(s) if !selector.is_multiple_of(3) => Choice::Scenario(s.name.clone()),
                _ => Choice::Current,
            },
        },
        25 => Command::ClearLoopFamily,
        26 => Command::SetSpeed(((u * 20.0) as f32).max(0.05)),
        27 => Command::SetBeatsShown((index % 5) as u32),
        28 => Command::ToggleHelp,
        _ => return None, // just frames
    })
}

fn check_consistent(app: &HaemoApp, what: &str) -> Result<(), TestCaseError> {
    let core = app.core.try_borrow_mut();
    prop_assert!(core.is_ok(), "{what}: the core is left borrowed");
    let core = core.unwrap();
    let s = core.sim.state();
    prop_assert!(
        s.pressures.iter().chain(&s.volumes).chain(&s.flows).all(|x| x.is_finite()),
        "{what}: non-finite state"
    );
    if let Some(b) = core.sim.last_beat() {
        prop_assert!(b.check_physical().is_ok(), "{what}: shows {:?}", b.check_physical());
    }
    for (k, v) in core.metrics() {
        prop_assert!(v.is_none_or(f64::is_finite), "{what}: read-out {k} = {v:?}");
    }
    for p in core.sim.network().params() {
        let competent = p.path.ends_with(".backflow_factor") && p.value == f64::INFINITY;
        prop_assert!(competent || (p.min..=p.max).contains(&p.value), "{what}: {} = {}", p.path, p.value);
    }
    let known = presets::model_names().contains(&core.model.as_str()) || core.scenario == CUSTOM;
    prop_assert!(known, "{what}: unknown model {}", core.model);
    let scenario_known = core.scenario == presets::HEALTHY
        || core.scenario == CUSTOM
        || presets::scenarios_for(&core.model).iter().any(|s| s.name == core.scenario);
    prop_assert!(scenario_known, "{what}: unknown scenario {}", core.scenario);
    prop_assert!(
        core.traces.channels.iter().all(|c| c.ring.as_slice().iter().all(|p| p.x.is_finite() && p.y.is_finite())),
        "{what}: non-finite trace sample"
    );
    drop(core);
    for row in param_rows(&app.core.borrow()) {
        prop_assert!(
            row.min.is_finite() && row.max.is_finite() && row.min < row.max,
            "{what}: slider {} [{}, {}]",
            row.desc.path,
            row.min,
            row.max
        );
        prop_assert!(
            row.min >= row.desc.min && row.max <= row.desc.max,
            "{what}: slider {} beyond its range",
            row.desc.path
        );
    }
    Ok(())
}

proptest! {
    #![proptest_config(fuzz_common::config(250))]

    #[test]
    fn random_command_sequences_keep_the_app_consistent(
        commands in prop::collection::vec((any::<u8>(), 0usize..10_000, any::<u8>(), 0.0f64..1.0), 6),
    ) {
        fuzz_common::progress("commands");
        HARNESS.with(|cell| -> Result<(), TestCaseError> {
            let mut slot = cell.borrow_mut();
            let harness = slot.get_or_insert_with(|| common::frame_harness(common::app("three"), [1280.0, 800.0]));
            for &(op, index, selector, u) in &commands {
                let Some(c) = command(harness.state(), op, index, selector, u) else {
                    harness.step();
                    continue;
                };
                let what = format!("{c:?}");
                let what: String = what.chars().take(200).collect();
                harness.state_mut().apply(None, c);
                harness.state_mut().tick(0.05);
                harness.step();
                check_consistent(harness.state(), &what)?;
            }
            Ok(())
        })?;
    }
}
