//! A millisecond wall clock for measuring frame work — outside `src/sim`, which stays clock-free.
//!
//! On the web it is `performance.now()`; natively `std::time::Instant` since the first call.

/// Milliseconds since an arbitrary origin (monotonic where the platform allows).
#[cfg(target_arch = "wasm32")]
pub fn now_ms() -> f64 {
    web_sys::window().and_then(|w| w.performance()).map(|p| p.now()).unwrap_or(0.0)
}

/// Milliseconds since an arbitrary origin (monotonic where the platform allows).
#[cfg(not(target_arch = "wasm32"))]
pub fn now_ms() -> f64 {
    use std::sync::OnceLock;
    use std::time::Instant;
    static ORIGIN: OnceLock<Instant> = OnceLock::new();
    ORIGIN.get_or_init(Instant::now).elapsed().as_secs_f64() * 1000.0
}
