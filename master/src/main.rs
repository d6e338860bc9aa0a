//! `master`: The master arm of the teleoperation system: its plant, the operator and the master half of controller (8), in real time. See the library docs.

fn main() -> std::process::ExitCode {
    net::node::program_main("master", "The master arm of the teleoperation system: its plant, the operator and the master half of controller (8), in real time.", master::run)
}
