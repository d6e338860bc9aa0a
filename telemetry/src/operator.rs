//! What a person publishes from the Foxglove app, parsed at the edge into the hand's inputs
//! (`[operator] kind = "live"`, `common::hand`). JSON on three topics, each panel's own:
//!
//! - `/operator/target` (the Publish panel): `{"x_m": 0.6, "y_m": 0.4}`, the target;
//! - `/clicked_point` (the 3D panel's publish-point tool, `geometry_msgs/PointStamped`):
//!   `{"point": {"x": .., "y": .., "z": ..}}`, approached at the hand's rate limit;
//! - `/cmd_vel` (the Teleop panel, `geometry_msgs/Twist`): `{"linear": {"x": .., "y": ..}}`,
//!   a velocity of the target, m/s, that lasts `hold_s` after the last message.
//!
//! Anything else is refused with its reason (counted by the live view): an unknown topic,
//! JSON that is not the topic's shape, a number that is not finite or is out of range.

use common::hand::HandInput;
use common::Vec2;

/// The topics a client may publish on.
pub const TOPICS: [&str; 3] = ["/operator/target", "/clicked_point", "/cmd_vel"];

/// The largest position accepted, m (the workspace clamp does the rest).
pub const MAX_POSITION_M: f64 = 1.0e3;

/// The largest velocity accepted, m/s.
pub const MAX_SPEED_M_S: f64 = 10.0;

/// The input of a message on `topic`, or why it is refused (`topic`, `json`, `value`).
pub fn parse(topic: &str, payload: &[u8]) -> Result<HandInput, &'static str> {
    let v: serde_json::Value = serde_json::from_slice(payload).map_err(|_| "json")?;
    let pair =
        |x: &serde_json::Value, y: &serde_json::Value, bound: f64| -> Result<Vec2, &'static str> {
            let (x, y) = (x.as_f64().ok_or("json")?, y.as_f64().ok_or("json")?);
            if !(x.is_finite() && y.is_finite() && x.abs() <= bound && y.abs() <= bound) {
                return Err("value");
            }
            Ok(Vec2::new(x, y))
        };
    match topic {
        "/operator/target" => Ok(HandInput::Target(pair(
            &v["x_m"],
            &v["y_m"],
            MAX_POSITION_M,
        )?)),
        "/clicked_point" => Ok(HandInput::Point(pair(
            &v["point"]["x"],
            &v["point"]["y"],
            MAX_POSITION_M,
        )?)),
        "/cmd_vel" => Ok(HandInput::Velocity(pair(
            &v["linear"]["x"],
            &v["linear"]["y"],
            MAX_SPEED_M_S,
        )?)),
        _ => Err("topic"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_panel_s_message_is_its_input_and_garbage_is_refused_with_its_reason() {
        assert_eq!(
            parse("/operator/target", br#"{"x_m": 0.6, "y_m": 0.4}"#),
            Ok(HandInput::Target(Vec2::new(0.6, 0.4)))
        );
        assert_eq!(
            parse(
                "/clicked_point",
                br#"{"header": {}, "point": {"x": 0.5, "y": 0.3, "z": 0}}"#
            ),
            Ok(HandInput::Point(Vec2::new(0.5, 0.3)))
        );
        assert_eq!(
            parse(
                "/cmd_vel",
                br#"{"linear": {"x": 0.1, "y": -0.2, "z": 0}, "angular": {}}"#
            ),
            Ok(HandInput::Velocity(Vec2::new(0.1, -0.2)))
        );
        assert_eq!(parse("/cmd_vel", b"{not json"), Err("json"));
        assert_eq!(
            parse("/operator/target", br#"{"x_m": "near"}"#),
            Err("json")
        );
        assert_eq!(
            parse("/operator/target", br#"{"x_m": 1e300, "y_m": 0}"#),
            Err("value")
        );
        assert_eq!(
            parse("/cmd_vel", br#"{"linear": {"x": 50.0, "y": 0}}"#),
            Err("value")
        );
        assert_eq!(parse("/tf", br#"{}"#), Err("topic"));
    }
}
