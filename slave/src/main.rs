//! `slave`: The slave arm of the teleoperation system: its plant and the slave half of controller (8), in real time. See the library docs.

fn main() -> std::process::ExitCode {
    net::node::program_main("slave", "The slave arm of the teleoperation system: its plant and the slave half of controller (8), in real time.", slave::run)
}
