//! Caps on the runs a script asks for (issue 12: every run bounded in
//! simulated time and in wall time; a limit reached is a message, never a hang).
//!
//! The app's own runs are bounded elsewhere: playing by [`crate::app::MAX_FRAME_WALL_S`]
//! of wall time × speed and [`crate::app::FRAME_BUDGET_MS`] per frame, a settle or
//! compare side by [`super::core::SETTLE_MAX_BEATS`] beats (and, with heart rates
//! ≥ 10 bpm, ≤ 6 s per beat) split over frames, "step one beat" by 20 s, a vena
//! cava occlusion by its planned beats. What `window.haemolab` can ask for in one
//! call (`run`, `benchmark`) is bounded here, before it starts.

use super::core::Core;

/// Longest `window.haemolab.run(seconds)` \[s of simulated time\] (ten minutes:
/// a few seconds of wall time for the largest model).
pub const MAX_SCRIPT_RUN_S: f64 = 600.0;
/// Wall time one `run` may take \[ms\] before it stops with a message.
pub const SCRIPT_RUN_BUDGET_MS: f64 = 30_000.0;
/// Most beats of one `window.haemolab.benchmark(beats)`.
pub const MAX_BENCHMARK_BEATS: u32 = 10_000;

/// Checks a benchmark's beat count: within [1, [`MAX_BENCHMARK_BEATS`]].
pub fn check_benchmark_beats(beats: u32) -> Result<u64, String> {
    if (1..=MAX_BENCHMARK_BEATS).contains(&beats) {
        Ok(u64::from(beats))
    } else {
        Err(format!("benchmark: beats must be within [1, {MAX_BENCHMARK_BEATS}], got {beats}"))
    }
}

impl Core {
    /// Runs `seconds` of simulated time now, recorded as if played (the hook's
    /// `run`), within [`SCRIPT_RUN_BUDGET_MS`] of wall time. `Ok(false)` if an
    /// instability stopped it (the status says why).
    pub fn run_script(&mut self, seconds: f64) -> Result<bool, String> {
        self.run_script_within(seconds, SCRIPT_RUN_BUDGET_MS)
    }

    /// [`Self::run_script`] with a given wall-time budget \[ms\]: a duration
    /// outside [0, [`MAX_SCRIPT_RUN_S`]] is refused before a step is taken; a
    /// run the budget cuts short is an error saying how far it got (what ran
    /// is kept, as when playing).
    pub fn run_script_within(&mut self, seconds: f64, budget_ms: f64) -> Result<bool, String> {
        if !(0.0..=MAX_SCRIPT_RUN_S).contains(&seconds) {
            return Err(format!(
                "run: seconds must be within [0, {MAX_SCRIPT_RUN_S}] s of simulated time, got {seconds}"
            ));
        }
        let start = self.sim.state().time;
        let ok = self.advance(seconds, budget_ms);
        let ran = self.sim.state().time - start;
        if ok && ran < seconds - 2.0 * self.sim.dt() {
            return Err(format!(
                "run stopped at its wall-time budget of {:.0} s after {ran:.1} of {seconds} s simulated",
                budget_ms / 1000.0
            ));
        }
        Ok(ok)
    }
}
