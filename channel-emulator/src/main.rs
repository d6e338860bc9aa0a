//! `channel-emulator`: Relay master and slave states with the scenario's delays Tm(t) and Ts(t). See the library docs.

fn main() -> std::process::ExitCode {
    net::node::program_main(
        "channel-emulator",
        "Relay master and slave states with the scenario's delays Tm(t) and Ts(t).",
        channel_emulator::run,
    )
}
