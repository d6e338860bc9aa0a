//! `[operator] kind = "live"` and `kind = "recorded"`: the hand's limits and the session, each
//! key checked (see `common::hand`).

use super::validate::{finite, positive, vec2};
use super::{invalid, RawOperator, ScenarioError, SideConfig};
use crate::hand::{Hand, HandConfig};

/// The hand of `raw` (`Hand::Model` for the operator models).
pub(super) fn hand(
    raw: &RawOperator,
    slave: &SideConfig,
    steps: u64,
) -> Result<Hand, ScenarioError> {
    Ok(match raw {
        RawOperator::Live {
            start_m,
            reach_m,
            rate_m_s,
            hold_s,
            step_m,
            ..
        } => {
            let reach = reach_m.unwrap_or(0.95 * (slave.arm.l1_m + slave.arm.l2_m));
            let config = HandConfig {
                start_m: vec2("operator.start_m", *start_m)?,
                reach_m: positive("operator.reach_m", reach)?,
                rate_m_s: positive("operator.rate_m_s", rate_m_s.unwrap_or(0.5))?,
                hold_s: positive("operator.hold_s", hold_s.unwrap_or(0.3))?,
                step_m: positive("operator.step_m", step_m.unwrap_or(0.01))?,
            };
            if config.start_m.norm() > config.reach_m {
                return Err(invalid(
                    "operator.start_m",
                    format!(
                        "outside the workspace (a disc of operator.reach_m = {} m)",
                        config.reach_m
                    ),
                ));
            }
            Hand::Live(config)
        }
        RawOperator::Recorded { targets, .. } => {
            let mut events = Vec::with_capacity(targets.len());
            let mut last: Option<u64> = None;
            for (i, [tick, x1, x2]) in targets.iter().enumerate() {
                let key = format!("operator.targets[{i}]");
                let whole = tick.fract() == 0.0 && *tick >= 0.0 && *tick <= steps as f64;
                if !whole {
                    return Err(invalid(
                        key,
                        format!("the tick must be a whole number in 0..={steps}, got {tick}"),
                    ));
                }
                let tick = *tick as u64;
                if last.is_some_and(|l| tick <= l) {
                    return Err(invalid(
                        key,
                        format!(
                            "ticks must increase, got {tick} after {}",
                            last.unwrap_or(0)
                        ),
                    ));
                }
                last = Some(tick);
                let target = crate::Vec2::new(finite(&key, *x1)?, finite(&key, *x2)?);
                events.push((tick, target));
            }
            Hand::Recorded(events.into())
        }
        _ => Hand::Model,
    })
}
