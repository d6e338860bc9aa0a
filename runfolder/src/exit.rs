//! Exit codes shared by every program: 0 success, 2 bad input, 1 any other failure.

use common::scenario::ScenarioError;

/// Input from the outside world (an argument, a file, a flag combination) was refused.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

/// The user stopped the program (Ctrl-C, SIGTERM) and what it wrote is partial.
#[derive(Debug, thiserror::Error)]
#[error("interrupted")]
pub struct Interrupted;

/// Exit code after an interruption (128 + SIGINT, as shells report it).
pub const INTERRUPTED: u8 = 130;

/// Exit code for bad input.
pub const BAD_INPUT: u8 = 2;
/// Exit code for any other failure.
pub const FAILURE: u8 = 1;

/// 2 if anything in the error's chain is bad input, 130 for an interruption, 1 otherwise.
pub fn code_for(err: &anyhow::Error) -> u8 {
    if err.chain().any(|e| e.is::<Interrupted>()) {
        INTERRUPTED
    } else if err
        .chain()
        .any(|e| e.is::<BadInput>() || e.is::<ScenarioError>())
    {
        BAD_INPUT
    } else {
        FAILURE
    }
}
