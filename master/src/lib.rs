//! The master arm program: the operator's arm in the lab. Its plant, the operator model and
//! the master half of controller (8) run in real time (`net::arm_node`, physics from
//! `common`); it publishes `teleop/<session>/master/state` every tick and controls with the
//! latest `teleop/<session>/slave/state/delayed`, i.e. `x_s(t - Ts(t))`.
//!
//! Glue only: nothing here knows physics or bytes.

use anyhow::Result;
use common::Side;
use net::node::NodeArgs;

/// Run the master until the scenario ends.
pub fn run(args: NodeArgs) -> Result<()> {
    net::arm_node::run(Side::Master, args)
}
