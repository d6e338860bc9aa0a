//! The slave arm program: the remote arm. Its plant (the only place its true g lives) and the
//! slave half of controller (8) run in real time (`net::arm_node`, physics from `common`); it
//! publishes `teleop/<session>/slave/state` every tick and controls with the latest
//! `teleop/<session>/master/state/delayed`, i.e. `x_m(t - Tm(t))`. Its controller sees g only
//! in the `known` gravity mode: that is the point of the paper.
//!
//! Glue only: nothing here knows physics or bytes.

use anyhow::Result;
use common::Side;
use net::node::NodeArgs;

/// Run the slave until the scenario ends.
pub fn run(args: NodeArgs) -> Result<()> {
    net::arm_node::run(Side::Slave, args)
}
