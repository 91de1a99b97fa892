//! `haemolab`: the command-line runner and desktop app (native), the web app (wasm32).

#[cfg(not(target_arch = "wasm32"))]
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match haemolab::cli::run(&args) {
        Ok(text) => print!("{text}"),
        Err(e) => {
            eprintln!("haemolab: error: {}", e.message);
            std::process::exit(e.code);
        }
    }
}

#[cfg(target_arch = "wasm32")]
fn main() {}
