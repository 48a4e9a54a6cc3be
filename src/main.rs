//! The `quell` command: the workbench and every headless command, on the library.
#![cfg_attr(test, allow(clippy::unwrap_used, clippy::indexing_slicing))]

mod cli;
#[cfg(test)]
mod testing;

fn main() -> std::process::ExitCode {
    cli::main()
}
