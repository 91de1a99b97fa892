//! What the UI (and keyboard) asks for: a [`Command`] queued during a frame
//! and applied after it by [`super::HaemoApp::apply`], so drawing never
//! mutates the simulation.

use super::state::compare::{Choice, Side};
use super::state::embed::View;
use super::state::settings::PressureUnit;
use super::state::traces::{Group, Heart};

/// One user action.
#[derive(Clone, Debug, PartialEq)]
#[must_use]
pub enum Command {
    /// Switch model (its healthy scenario).
    SetModel(String),
    /// Switch scenario of the current model.
    SetScenario(String),
    /// Back to the scenario's defaults.
    Reset,
    /// Change a parameter of the running simulation (clinical units).
    SetParam {
        /// Parameter path.
        path: String,
        /// New value.
        value: f64,
    },
    /// Play ↔ pause.
    TogglePlay,
    /// Simulated seconds per wall second.
    SetSpeed(f32),
    /// Multiply the speed (keyboard + / −).
    ScaleSpeed(f32),
    /// Run to the end of the current beat (pauses).
    StepBeat,
    /// Jump to the periodic steady state.
    Settle,
    /// Stop a running settle job where it is (Esc).
    CancelSettle,
    /// Keep the current loop, traces and read-outs as a grey baseline.
    PinBaseline,
    /// Forget the baseline.
    ClearBaseline,
    /// Pressure display unit.
    SetPressureUnit(PressureUnit),
    /// Light/dark theme.
    SetDark(bool),
    /// Presenter mode (large).
    SetPresenter(bool),
    /// Open/close the help panel.
    ToggleHelp,
    /// Beats in the Wiggers diagram.
    SetBeatsShown(u32),
    /// Whose Wiggers diagram is shown.
    SetWiggers(Heart),
    /// The plot shown below the pressures when there is room for two only.
    SetWiggersTab(Group),
    /// Put the scenario in the URL fragment and on the clipboard.
    CopyLink,
    /// Load a scenario from a link or fragment.
    LoadLink(String),
    /// Save the scenario as a JSON netlist.
    SaveScenario,
    /// Ask for a scenario file (web: file dialog; desktop: the fixed file).
    OpenScenario,
    /// Load a scenario from JSON netlist text.
    LoadScenarioText(String),
    /// Export the last beat's traces and the read-outs as CSV.
    ExportCsv,
    /// Save the window as PNG.
    Screenshot,
    /// Show an error in the status line.
    ShowError(String),
    /// Put the `<iframe>` snippet of this view on the clipboard (Share / export → Embed code).
    CopyEmbedCode(View),
    // Manoeuvres (H3)
    /// Start a vena cava occlusion (stressed volume −30 % over 8 beats, loops kept, ESPVR fitted).
    StartOcclusion,
    /// Stop the occlusion in progress and restore the stressed volume.
    CancelOcclusion,
    /// Remove the occlusion's family of loops from the PV plot.
    ClearLoopFamily,
    /// Pin the current loop, then multiply the systemic resistance by the factor.
    AfterloadStep(f64),
    /// Pin the current loop, then multiply Ees of every ventricle by the factor.
    Inotrope(f64),
    /// Undo the last afterload or inotrope step.
    UndoStep,
    // Compare (H4)
    /// Open the two-scenario comparison (A = the current settings, B = another scenario).
    OpenCompare,
    /// Close the comparison.
    CloseCompare,
    /// Choose what one side of the comparison shows (that side is recomputed).
    SetCompareChoice {
        /// A or B.
        side: Side,
        /// What it shows.
        choice: Choice,
    },
    /// Swap the comparison's sides (Δ is B − A).
    SwapCompare,
    /// Export the comparison table and loops as CSV.
    ExportCompareCsv,
    /// Save a picture of the comparison as PNG.
    ExportComparePng,
    // Fit to patient
    /// Fit the running model to these measurements (frame by frame).
    StartFit(Vec<crate::sim::fit::Target>),
    /// Stop the fit; the best model so far keeps running.
    CancelFit,
}
