//! The `teleop` executable: everything it does is in the library (`teleop::main`), so that the
//! tests can parse the documentation's command lines with the very parser this binary uses.

fn main() -> std::process::ExitCode {
    teleop::main()
}
