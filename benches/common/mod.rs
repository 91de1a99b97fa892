//! Shared by the benchmarks: where their plain-text reports go.

/// Writes a benchmark report to `$CARGO_TARGET_DIR/NAME` (else `target/NAME`).
pub fn write_report(name: &str, text: &str) {
    let dir = std::env::var("CARGO_TARGET_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target"));
    let _ = std::fs::create_dir_all(&dir);
    let _ = std::fs::write(dir.join(name), text);
}
