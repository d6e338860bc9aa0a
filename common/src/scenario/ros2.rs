//! `[ros2]`: the run's arms as ROS 2 nodes (published over Zenoh the way rmw_zenoh does, so a
//! ROS 2 client on the run's Zenoh endpoint sees them). Its presence turns ROS 2 on; each
//! program's `--ros2` turns it on with these keys' defaults when the file has no `[ros2]`.

use super::{invalid, ScenarioError};
use serde::{Deserialize, Serialize};

/// `[ros2]` as written.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawRos2 {
    /// The ROS domain (`ROS_DOMAIN_ID`), 0..=232 (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub domain_id: Option<u32>,
    /// The namespace of the nodes and their topics (default `/teleop`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub namespace: Option<String>,
    /// How often each arm publishes its state, Hz (default 100, at most every tick).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
}

/// The largest domain id ROS 2 allows (`ROS_DOMAIN_ID` is at most 232 on every middleware).
pub const MAX_DOMAIN_ID: u32 = 232;

/// The default namespace.
pub const DEFAULT_NAMESPACE: &str = "/teleop";

/// The default state rate, Hz.
pub const DEFAULT_RATE_HZ: f64 = 100.0;

/// `[ros2]`, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct Ros2Config {
    /// The ROS domain.
    pub domain_id: u32,
    /// The namespace: `/` followed by names of letters, digits and `_`, joined by `/`.
    pub namespace: String,
    /// Each arm publishes its state every this many ticks.
    pub every: u64,
}

impl Default for Ros2Config {
    /// The defaults at 1 kHz (what `--ros2` gives a scenario without `[ros2]` is
    /// [`RawRos2::validate`] of the default).
    fn default() -> Self {
        Ros2Config {
            domain_id: 0,
            namespace: DEFAULT_NAMESPACE.into(),
            every: 10,
        }
    }
}

impl RawRos2 {
    /// Validate against the run's step `dt_s`: the rate must divide the tick rate, so that
    /// every message is one tick's state.
    pub fn validate(&self, dt_s: f64) -> Result<Ros2Config, ScenarioError> {
        let domain_id = self.domain_id.unwrap_or(0);
        if domain_id > MAX_DOMAIN_ID {
            return Err(invalid(
                "ros2.domain_id",
                format!("{domain_id} is above ROS 2's largest domain, {MAX_DOMAIN_ID}"),
            ));
        }
        let namespace = self
            .namespace
            .clone()
            .unwrap_or_else(|| DEFAULT_NAMESPACE.into());
        if let Err(why) = check_namespace(&namespace) {
            return Err(invalid("ros2.namespace", format!("{namespace:?}: {why}")));
        }
        let rate_hz = self.rate_hz.unwrap_or(DEFAULT_RATE_HZ);
        let tick_hz = 1.0 / dt_s;
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(invalid(
                "ros2.rate_hz",
                format!("must be positive, got {rate_hz}"),
            ));
        }
        let every = (tick_hz / rate_hz).round();
        if every < 1.0 || ((tick_hz / rate_hz) - every).abs() > 1e-6 * every {
            return Err(invalid(
                "ros2.rate_hz",
                format!(
                    "{rate_hz} Hz must divide the tick rate ({tick_hz} Hz: run.dt_s = {dt_s} s) \
                     and be at most it"
                ),
            ));
        }
        Ok(Ros2Config {
            domain_id,
            namespace,
            every: every as u64,
        })
    }
}

/// Why `ns` is not a ROS 2 namespace (absolute, as `rcl` validates it: `/`, or `/` and
/// tokens of letters, digits and underscores that do not start with a digit, joined by
/// single `/`, without a trailing `/`).
pub fn check_namespace(ns: &str) -> Result<(), &'static str> {
    let Some(rest) = ns.strip_prefix('/') else {
        return Err("must start with '/'");
    };
    if rest.is_empty() {
        return Ok(());
    }
    for token in rest.split('/') {
        if token.is_empty() {
            return Err("has an empty name ('//' or a trailing '/')");
        }
        if !token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err("names may hold only letters, digits and '_'");
        }
        if token.starts_with(|c: char| c.is_ascii_digit()) {
            return Err("a name may not start with a digit");
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_publish_every_tenth_tick_at_1_khz() {
        let c = RawRos2::default().validate(0.001).unwrap();
        assert_eq!(c, Ros2Config::default());
        let every_tick = RawRos2 {
            rate_hz: Some(1000.0),
            ..RawRos2::default()
        };
        assert_eq!(every_tick.validate(0.001).unwrap().every, 1);
    }

    #[test]
    fn bad_keys_are_named() {
        let cases = [
            (
                RawRos2 {
                    domain_id: Some(233),
                    ..RawRos2::default()
                },
                "ros2.domain_id",
            ),
            (
                RawRos2 {
                    rate_hz: Some(300.0),
                    ..RawRos2::default()
                },
                "ros2.rate_hz",
            ),
            (
                RawRos2 {
                    rate_hz: Some(2000.0),
                    ..RawRos2::default()
                },
                "ros2.rate_hz",
            ),
            (
                RawRos2 {
                    rate_hz: Some(f64::NAN),
                    ..RawRos2::default()
                },
                "ros2.rate_hz",
            ),
        ];
        for (raw, key) in cases {
            let e = raw.validate(0.001).unwrap_err().to_string();
            assert!(e.starts_with(key), "{e}");
        }
        for ns in ["teleop", "/teleop/", "/a//b", "/1a", "/a-b", "/a b"] {
            let raw = RawRos2 {
                namespace: Some(ns.into()),
                ..RawRos2::default()
            };
            let e = raw.validate(0.001).unwrap_err().to_string();
            assert!(e.starts_with("ros2.namespace"), "{ns}: {e}");
        }
        for ns in ["/", "/teleop", "/lab_2/arm"] {
            assert_eq!(check_namespace(ns), Ok(()), "{ns}");
        }
    }
}
