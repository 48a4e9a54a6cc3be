//! The service's protocol: one JSON object a line each way. A request is one of `move`,
//! `trajectory`, `home`, `stop`, `status`, `shaping`, with an optional `id` (a string or a
//! number) echoed in every event about it; unknown fields are refused, naming them.

use serde::Deserialize;
use serde_json::{Map, Value, json};

use quell::schedule::Schedule;

/// A point-to-point move from the goal the arm holds.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MoveRequest {
    pub to_deg: Vec<f64>,
    /// A trapezoidal profile (both or neither), °/s and °/s².
    pub vmax_dps: Option<f64>,
    pub amax_dps2: Option<f64>,
    /// none, zv, zvd, ei, mzv or auto (default: the profile's, or none without a map).
    pub shaper: Option<String>,
    pub schedule: Option<Schedule>,
    /// Measure the residual window after it (default true); false: done at arrival.
    pub measure: Option<bool>,
}

/// One point of a trajectory: joint angles (°) and optionally velocities (°/s), `t_s` after
/// its start.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointRequest {
    pub t_s: f64,
    pub pos_deg: Vec<f64>,
    pub vel_dps: Option<Vec<f64>>,
}

/// A timed trajectory from the goal the arm holds.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryRequest {
    pub points: Vec<PointRequest>,
    /// none, zv, zvd, ei or mzv (default: the profile's, or none without a map).
    pub shaper: Option<String>,
    /// Stretch its times to keep within the joints' speed, instead of refusing it.
    pub scale_time: Option<bool>,
    pub measure: Option<bool>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OnOff {
    On,
    Off,
}

/// A request line as it is written, every kind a field.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Wire {
    #[serde(default)]
    id: Option<Value>,
    #[serde(rename = "move")]
    motion: Option<MoveRequest>,
    trajectory: Option<TrajectoryRequest>,
    home: Option<bool>,
    stop: Option<bool>,
    status: Option<bool>,
    shaping: Option<OnOff>,
}

/// What a request asks.
#[derive(Debug, Clone, PartialEq)]
pub enum Ask {
    Move(MoveRequest),
    Trajectory(TrajectoryRequest),
    Home,
    Stop,
    Status,
    Shaping(bool),
}

impl Ask {
    /// The request's kind, as `done` events name it.
    pub fn kind(&self) -> &'static str {
        match self {
            Ask::Move(_) => "move",
            Ask::Trajectory(_) => "trajectory",
            Ask::Home => "home",
            Ask::Stop => "stop",
            Ask::Status => "status",
            Ask::Shaping(_) => "shaping",
        }
    }
}

/// A request refused before it was understood: its `error` event's code and message, and the
/// id where the line had one.
#[derive(Debug, Clone, PartialEq)]
pub struct Refusal {
    pub id: Option<Value>,
    pub code: &'static str,
    pub message: String,
}

/// Longest request line, bytes (a trajectory of 100 000 points fits).
pub const MAX_LINE: usize = 16 << 20;

/// Parses one request line.
pub fn parse(line: &str) -> Result<(Option<Value>, Ask), Refusal> {
    let refuse = |id: Option<Value>, code, message: String| Refusal { id, code, message };
    let value: Value = serde_json::from_str(line)
        .map_err(|e| refuse(None, "bad_json", format!("not JSON: {e}")))?;
    let Value::Object(object) = &value else {
        return Err(refuse(
            None,
            "bad_request",
            "a request is a JSON object, such as {\"move\": {\"to_deg\": [45, 45]}}".into(),
        ));
    };
    let id = object.get("id").cloned();
    if let Some(bad) = id.as_ref().filter(|v| !(v.is_string() || v.is_number())) {
        return Err(refuse(
            None,
            "bad_request",
            format!("an id is a string or a number, not {bad}"),
        ));
    }
    let wire: Wire = serde_json::from_value(value)
        .map_err(|e| refuse(id.clone(), "bad_request", e.to_string()))?;
    let mut asks = Vec::new();
    if let Some(m) = wire.motion {
        asks.push(Ask::Move(m));
    }
    if let Some(t) = wire.trajectory {
        asks.push(Ask::Trajectory(t));
    }
    for (flag, ask) in [
        (wire.home, Ask::Home),
        (wire.stop, Ask::Stop),
        (wire.status, Ask::Status),
    ] {
        match flag {
            Some(true) => asks.push(ask),
            Some(false) => {
                return Err(refuse(
                    id,
                    "bad_request",
                    format!("\"{}\": false asks for nothing; leave it out", ask.kind()),
                ));
            }
            None => {}
        }
    }
    if let Some(s) = wire.shaping {
        asks.push(Ask::Shaping(s == OnOff::On));
    }
    match asks.len() {
        1 => Ok((wire.id, asks.remove(0))),
        0 => Err(refuse(
            id,
            "bad_request",
            "a request asks one of move, trajectory, home, stop, status, shaping".into(),
        )),
        _ => Err(refuse(
            id,
            "bad_request",
            format!(
                "one request asks one thing, this one {}",
                asks.iter().map(Ask::kind).collect::<Vec<_>>().join(" and ")
            ),
        )),
    }
}

/// An event line: `{"event": name, "id": id, …fields}` (no id where there is none).
pub fn event(name: &str, id: Option<&Value>, fields: Value) -> String {
    let mut out = Map::new();
    out.insert("event".into(), json!(name));
    if let Some(id) = id {
        out.insert("id".into(), id.clone());
    }
    if let Value::Object(fields) = fields {
        out.extend(fields);
    }
    Value::Object(out).to_string()
}

/// An `error` event.
pub fn error(id: Option<&Value>, code: &str, message: &str) -> String {
    event("error", id, json!({"code": code, "message": message}))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_parse_with_their_ids() {
        let (id, ask) = parse(r#"{"id": "m1", "move": {"to_deg": [45, 45]}}"#).unwrap();
        assert_eq!(id, Some(json!("m1")));
        assert!(
            matches!(ask, Ask::Move(MoveRequest { ref to_deg, .. }) if to_deg == &[45.0, 45.0])
        );
        assert_eq!(parse(r#"{"stop": true}"#).unwrap(), (None, Ask::Stop));
        assert_eq!(
            parse(r#"{"id": 7, "shaping": "off"}"#).unwrap(),
            (Some(json!(7)), Ask::Shaping(false))
        );
        let (_, t) = parse(
            r#"{"trajectory": {"points": [{"t_s": 1, "pos_deg": [10, 0]}], "scale_time": true}}"#,
        )
        .unwrap();
        assert!(matches!(
            t,
            Ask::Trajectory(TrajectoryRequest {
                scale_time: Some(true),
                ..
            })
        ));
    }

    #[test]
    fn a_bad_request_says_what_is_wrong_and_keeps_its_id() {
        let e = parse("{\"move\": ").unwrap_err();
        assert_eq!((e.code, e.id), ("bad_json", None));
        let e = parse(r#"{"id": "x", "move": {"to_deg": [1, 2], "speed": 3}}"#).unwrap_err();
        assert_eq!(e.code, "bad_request");
        assert_eq!(e.id, Some(json!("x")));
        assert!(e.message.contains("unknown field `speed`"), "{}", e.message);
        let e = parse(r#"{"id": "y", "jump": true}"#).unwrap_err();
        assert!(e.message.contains("unknown field `jump`"), "{}", e.message);
        let e = parse(r#"{"home": true, "stop": true}"#).unwrap_err();
        assert!(e.message.contains("home and stop"), "{}", e.message);
        assert!(
            parse(r#"{"id": "z"}"#)
                .unwrap_err()
                .message
                .contains("asks one of")
        );
        assert!(parse("[1]").unwrap_err().message.contains("JSON object"));
        assert!(
            parse(r#"{"id": [1], "stop": true}"#)
                .unwrap_err()
                .message
                .contains("id")
        );
        assert!(
            parse(r#"{"stop": false}"#)
                .unwrap_err()
                .message
                .contains("asks for nothing")
        );
    }

    #[test]
    fn events_carry_their_name_and_id_first() {
        let line = event("done", Some(&json!("m1")), json!({"kind": "move"}));
        assert_eq!(line, r#"{"event":"done","id":"m1","kind":"move"}"#);
        assert_eq!(
            error(None, "bad_json", "x"),
            r#"{"event":"error","code":"bad_json","message":"x"}"#
        );
    }
}
