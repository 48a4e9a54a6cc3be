//! The `quell` command: the workbench and every headless command, on the library.

mod cli;
#[cfg(test)]
mod testing;

fn main() -> std::process::ExitCode {
    cli::main()
}
