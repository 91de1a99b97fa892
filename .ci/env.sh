# Sourced by the .ci scripts: one environment for setup, serve and test.
# shellcheck shell=bash
HAEMOLAB_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export HAEMOLAB_ROOT
# A persistent target dir outside the work tree: a fresh clone (as CI makes) reuses the
# compiled dependencies of earlier runs on this machine. Override with CARGO_TARGET_DIR.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/haemolab/target}"
# npm's binaryen (wasm-opt 132) first: trunk takes wasm-opt and wasm-bindgen from PATH.
export PATH="$HAEMOLAB_ROOT/web/node_modules/.bin:$HOME/.cargo/bin:$PATH"
export TRUNK_SKIP_VERSION_CHECK=true
export CHROMEDRIVER="${CHROMEDRIVER:-/usr/bin/chromedriver}"
export CHROMIUM="${CHROMIUM:-/usr/bin/chromium}"
export WASM_BINDGEN_TEST_TIMEOUT="${WASM_BINDGEN_TEST_TIMEOUT:-300}"
export CARGO_TERM_COLOR="${CARGO_TERM_COLOR:-never}"
