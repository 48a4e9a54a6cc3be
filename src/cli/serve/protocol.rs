//! The service's protocol: one JSON object a line each way. A request is one of `move`,
//! `trajectory`, `home`, `stop`, `status`, `shaping`, with an optional `id` (a string or a
//! number) echoed in every event about it; unknown fields are refused, naming them, and so is
//! a key given twice. The requests' JSON Schemas, README's, are derived from these types
//! ([`request_schemas`]); each field's doc comment is its description there.

use std::borrow::Cow;
use std::cell::RefCell;

use schemars::generate::{SchemaGenerator, SchemaSettings};
use schemars::transform::RecursiveTransform;
use schemars::{JsonSchema, Schema, json_schema};
use serde::Deserialize;
use serde::de::{DeserializeSeed, Deserializer, MapAccess, SeqAccess, Visitor};
use serde_json::{Map, Value, json};

use quell::schedule::{Schedule, ShaperType};

/// A point-to-point move from the goal the arm holds.
#[derive(Debug, Clone, PartialEq, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MoveRequest {
    /// The target, one angle a joint, °.
    pub to_deg: Vec<f64>,
    /// A trapezoidal profile's top speed, °/s (with amax_dps2: both or neither).
    pub vmax_dps: Option<f64>,
    /// The trapezoidal profile's acceleration, °/s².
    pub amax_dps2: Option<f64>,
    /// Default: the profile's [shaping] type while shaping is on, else none.
    #[schemars(default, schema_with = "shaper_schema")]
    pub shaper: Option<String>,
    /// Where the map is read (default: the profile's).
    #[schemars(default, schema_with = "schedule_schema")]
    pub schedule: Option<Schedule>,
    /// Measure the residual window after it (default true); false: done at arrival.
    pub measure: Option<bool>,
}

/// One point of a trajectory.
#[derive(Debug, Clone, PartialEq, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PointRequest {
    /// From the trajectory's start, s, increasing.
    #[schemars(range(min = 0))]
    pub t_s: f64,
    /// One angle a joint, °.
    pub pos_deg: Vec<f64>,
    /// °/s, one a joint; at every point: a cubic (Hermite) path, else linear.
    pub vel_dps: Option<Vec<f64>>,
}

/// A timed trajectory from the goal the arm holds.
#[derive(Debug, Clone, PartialEq, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryRequest {
    #[schemars(length(min = 1))]
    pub points: Vec<PointRequest>,
    /// Default: the profile's [shaping] type while shaping is on, else none.
    #[schemars(default, schema_with = "shaper_schema")]
    pub shaper: Option<String>,
    /// Stretch the times to keep within the joints' speed, instead of refusing.
    pub scale_time: Option<bool>,
    /// Measure the residual window after it (default true); false: done at arrival.
    pub measure: Option<bool>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum OnOff {
    On,
    Off,
}

/// A request line as it is written, every kind a field ([`parse`] takes exactly one).
#[derive(Debug, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
struct Wire {
    // Read by `id_of` from the object itself; here so that it is no unknown field.
    /// Echoed in every event about the request: a string of at most 256 bytes, or a number.
    #[serde(default, rename = "id")]
    #[schemars(schema_with = "id_schema")]
    _id: Option<serde::de::IgnoredAny>,
    #[serde(rename = "move")]
    motion: Option<MoveRequest>,
    trajectory: Option<TrajectoryRequest>,
    // `false` asks for nothing, and is refused.
    /// To the profile's home, by the rig's gentle approach; done once at rest there.
    #[schemars(schema_with = "only_true")]
    home: Option<bool>,
    /// Halt what runs and hold the arm there; drop the motions waiting.
    #[schemars(schema_with = "only_true")]
    stop: Option<bool>,
    /// Answered at once, even mid-motion.
    #[schemars(schema_with = "only_true")]
    status: Option<bool>,
    /// Shaping on or off, for the motions that start after it.
    shaping: Option<OnOff>,
}

/// The schemas of a request line, as README shows them under **Requests**: a `move`, a
/// `trajectory`, and the four without a body (`home`, `stop`, `status`, `shaping`). Each kind's
/// schema is [`Wire`]'s field; the rule that a line asks exactly one thing is [`parse`]'s,
/// written out here.
pub fn request_schemas() -> [Value; 3] {
    let wire = generator().into_root_schema_for::<Wire>();
    [
        line_schema(&wire, &["move"]),
        line_schema(&wire, &["trajectory"]),
        line_schema(&wire, &["home", "stop", "status", "shaping"]),
    ]
}

/// A line that asks one of `kinds` (with its optional id): their fields of `wire`, one of them
/// required.
fn line_schema(wire: &Schema, kinds: &[&str]) -> Value {
    let field = |name: &str| wire.get("properties").and_then(|p| p.get(name)).cloned();
    let properties: Map<String, Value> = std::iter::once("id")
        .chain(kinds.iter().copied())
        .map(|name| (name.to_string(), field(name).unwrap_or_default()))
        .collect();
    let mut schema = json!({
        "title": kinds.join(", "),
        "type": "object",
        "additionalProperties": false,
        "properties": properties,
    });
    let rule = match kinds {
        [one] => json!({"required": [one]}),
        _ => json!({"oneOf": kinds.iter().map(|k| json!({"required": [k]})).collect::<Vec<_>>()}),
    };
    if let (Some(schema), Value::Object(rule)) = (schema.as_object_mut(), rule) {
        schema.extend(rule);
    }
    schema
}

/// A generator of README's form: subschemas inline, no meta-schema, and [`tidy`].
fn generator() -> SchemaGenerator {
    SchemaSettings::draft2020_12()
        .with(|s| {
            s.meta_schema = None;
            s.inline_subschemas = true;
        })
        .with_transform(RecursiveTransform(tidy as fn(&mut Schema)))
        .into_generator()
}

/// Leaves out of a schema what only clutters it for a client: the `null` an `Option` adds
/// (serde reads a null as an absent field, but nothing asks a client to send one) and its
/// `"default": null`, f64's `format`, and the line breaks of a doc comment.
fn tidy(schema: &mut Schema) {
    let Some(o) = schema.as_object_mut() else {
        return;
    };
    // `shift_remove`, not `remove`, which would move the last member into the gap.
    o.shift_remove("format");
    if o.get("default").is_some_and(Value::is_null) {
        o.shift_remove("default");
    }
    if let Some(Value::Array(names)) = o.get_mut("enum") {
        names.retain(|n| !n.is_null());
    }
    if let Some(Value::Array(types)) = o.get_mut("type") {
        types.retain(|t| t != "null");
        if let [only] = types.as_slice() {
            let only = only.clone();
            o.insert("type".into(), only);
        }
    }
    if let Some(Value::Array(any)) = o.get("anyOf") {
        let not_null: Vec<&Value> = any
            .iter()
            .filter(|s| s.get("type") != Some(&json!("null")))
            .collect();
        if let [only] = not_null.as_slice()
            && let Some(inner) = only.as_object().cloned()
        {
            o.shift_remove("anyOf");
            o.extend(inner);
        }
    }
    // Last, after what it describes (derived fields have it first or last).
    if let Some(Value::String(d)) = o.shift_remove("description") {
        o.insert("description".into(), d.replace('\n', " ").into());
    }
}

/// A request's id (checked by [`id_of`]).
fn id_schema(_: &mut SchemaGenerator) -> Schema {
    json_schema!({"type": ["string", "number"]})
}

/// A request without a body: `true`, the only value that asks it.
fn only_true(_: &mut SchemaGenerator) -> Schema {
    json_schema!({"const": true})
}

/// A motion's `shaper`: none, or a type the service designs ([`ShaperType::ALL`]).
fn shaper_schema(_: &mut SchemaGenerator) -> Schema {
    let names: Vec<String> = std::iter::once("none".to_string())
        .chain(ShaperType::ALL.iter().map(ToString::to_string))
        .collect();
    json_schema!({"enum": names})
}

/// Every [`Schedule`] by the name serde reads (the match stops the build where one is added
/// and not listed).
fn schedule_schema(_: &mut SchemaGenerator) -> Schema {
    let names: Vec<String> = [Schedule::Path, Schedule::EndPose]
        .into_iter()
        .map(|s| match s {
            Schedule::Path | Schedule::EndPose => s.to_string(),
        })
        .collect();
    json_schema!({"enum": names})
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

/// Longest string id, bytes: it is echoed in every event about its request.
pub const MAX_ID: usize = 256;

/// Longest `message` of an `error` event, bytes (a refusal that quotes what it was sent quotes
/// this much of it at most).
pub const MAX_MESSAGE: usize = 1024;

/// Every `error` code there is (README's table and schema list the same).
#[cfg(test)]
pub const CODES: &[&str] = &[
    "bad_json",
    "bad_request",
    "limits",
    "busy",
    "no_map",
    "shaping",
    "stopped",
    "cancelled",
    "fault",
    "save",
    "slow_client",
];

/// The byte order mark some editors and Windows tools put before a line; a line may start with
/// one (it is left out).
const BOM: char = '\u{feff}';

/// Parses one request line.
pub fn parse(line: &str) -> Result<(Option<Value>, Ask), Refusal> {
    let refuse = |id: Option<Value>, code, message: String| Refusal { id, code, message };
    let line = line.strip_prefix(BOM).unwrap_or(line);
    let value = strict(line)?;
    let Value::Object(object) = &value else {
        return Err(refuse(
            None,
            "bad_request",
            "a request is a JSON object, such as {\"move\": {\"to_deg\": [45, 45]}}".into(),
        ));
    };
    let id = id_of(object)?;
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
        1 => Ok((id, asks.remove(0))),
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

/// A request's id, checked: a string of at most [`MAX_ID`] bytes, or a number. A refusal of
/// the id carries none (a long one is not echoed).
fn id_of(object: &Map<String, Value>) -> Result<Option<Value>, Refusal> {
    let refuse = |message: String| Refusal {
        id: None,
        code: "bad_request",
        message,
    };
    match object.get("id") {
        None => Ok(None),
        Some(Value::String(s)) if s.len() > MAX_ID => Err(refuse(format!(
            "an id is at most {MAX_ID} bytes, this one is {}",
            s.len()
        ))),
        Some(id @ (Value::String(_) | Value::Number(_))) => Ok(Some(id.clone())),
        Some(bad) => Err(refuse(format!(
            "an id is a string or a number, not {}",
            kind_of(bad)
        ))),
    }
}

/// What a JSON value is, in a word.
fn kind_of(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// A key given twice, and the path to its object (innermost last once reversed).
#[derive(Debug, Default)]
struct Duplicate {
    key: String,
    /// The keys and indices leading to the object, innermost first.
    path: Vec<String>,
}

impl Duplicate {
    /// `move.to_deg`, `trajectory.points[2].t_s`.
    fn shown(&self) -> String {
        let mut out = String::new();
        for step in self.path.iter().rev().chain(std::iter::once(&self.key)) {
            if !(out.is_empty() || step.starts_with('[')) {
                out.push('.');
            }
            out.push_str(&shorten(step, 64));
        }
        out
    }
}

/// A line as JSON, every object's keys checked to be distinct (serde_json would keep the last
/// of two, silently: `{"to_deg": [10, 10], "to_deg": [90, 90]}` went to 90°).
fn strict(line: &str) -> Result<Value, Refusal> {
    let duplicate = RefCell::new(None);
    let mut de = serde_json::Deserializer::from_str(line);
    let parsed = Strict {
        duplicate: &duplicate,
    }
    .deserialize(&mut de)
    .and_then(|v| de.end().map(|()| v));
    let e = match parsed {
        Ok(v) => return Ok(v),
        Err(e) => e,
    };
    if let Some(d) = duplicate.into_inner() {
        // The id, where it is not the key given twice (serde_json's own reading keeps the
        // last of two).
        let id = if d.path.is_empty() && d.key == "id" {
            None
        } else {
            serde_json::from_str::<Value>(line)
                .ok()
                .and_then(|v| v.as_object().and_then(|o| id_of(o).ok().flatten()))
        };
        return Err(Refusal {
            id,
            code: "bad_request",
            message: format!(
                "duplicate key `{}` (column {}): a key is given once",
                d.shown(),
                e.column()
            ),
        });
    }
    if e.to_string().starts_with("number out of range") {
        return Err(Refusal {
            id: None,
            code: "bad_request",
            message: format!(
                "a number is out of range at column {}: a request's numbers are finite, within \
                 ±1.8e308",
                e.column()
            ),
        });
    }
    Err(Refusal {
        id: None,
        code: "bad_json",
        message: format!("not JSON: {e}"),
    })
}

/// `s`, cut to at most `max` bytes (at a character's boundary) with "…" where it was cut.
fn shorten(s: &str, max: usize) -> Cow<'_, str> {
    if s.len() <= max {
        return Cow::Borrowed(s);
    }
    let end = (0..=max)
        .rev()
        .find(|&i| s.is_char_boundary(i))
        .unwrap_or(0);
    Cow::Owned(format!("{}…", s.get(..end).unwrap_or_default()))
}

/// serde_json's own reading of a value, but a key given twice in an object is an error (kept
/// in `duplicate`, with the path to its object).
#[derive(Clone, Copy)]
struct Strict<'a> {
    duplicate: &'a RefCell<Option<Duplicate>>,
}

impl Strict<'_> {
    /// On the way out of a nested value's error: where it lay, for a duplicate key's path.
    fn through(&self, step: impl FnOnce() -> String) {
        if let Some(d) = self.duplicate.borrow_mut().as_mut() {
            d.path.push(step());
        }
    }
}

impl<'de> DeserializeSeed<'de> for Strict<'_> {
    type Value = Value;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<Value, D::Error> {
        deserializer.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for Strict<'_> {
    type Value = Value;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a JSON value")
    }

    fn visit_bool<E>(self, v: bool) -> Result<Value, E> {
        Ok(Value::Bool(v))
    }

    fn visit_i64<E>(self, v: i64) -> Result<Value, E> {
        Ok(Value::Number(v.into()))
    }

    fn visit_u64<E>(self, v: u64) -> Result<Value, E> {
        Ok(Value::Number(v.into()))
    }

    fn visit_f64<E>(self, v: f64) -> Result<Value, E> {
        Ok(serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number))
    }

    fn visit_str<E>(self, v: &str) -> Result<Value, E> {
        Ok(Value::String(v.to_owned()))
    }

    fn visit_string<E>(self, v: String) -> Result<Value, E> {
        Ok(Value::String(v))
    }

    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }

    fn visit_none<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }

    fn visit_some<D: Deserializer<'de>>(self, deserializer: D) -> Result<Value, D::Error> {
        self.deserialize(deserializer)
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        let mut out = Vec::new();
        loop {
            match seq.next_element_seed(self) {
                Ok(Some(v)) => out.push(v),
                Ok(None) => return Ok(Value::Array(out)),
                Err(e) => {
                    let i = out.len();
                    self.through(|| format!("[{i}]"));
                    return Err(e);
                }
            }
        }
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        let mut out = Map::new();
        while let Some(key) = map.next_key::<String>()? {
            if out.contains_key(&key) {
                let shown = format!("duplicate key `{}`", shorten(&key, 64));
                *self.duplicate.borrow_mut() = Some(Duplicate {
                    key,
                    path: Vec::new(),
                });
                return Err(serde::de::Error::custom(shown));
            }
            match map.next_value_seed(self) {
                Ok(v) => {
                    out.insert(key, v);
                }
                Err(e) => {
                    self.through(|| key);
                    return Err(e);
                }
            }
        }
        Ok(Value::Object(out))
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

/// An `error` event; its message is cut to [`MAX_MESSAGE`] bytes.
pub fn error(id: Option<&Value>, code: &str, message: &str) -> String {
    event(
        "error",
        id,
        json!({"code": code, "message": shorten(message, MAX_MESSAGE)}),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use proptest::test_runner::TestCaseError;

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

    #[test]
    fn a_key_given_twice_is_refused_at_any_depth_naming_it() {
        for (line, key, id) in [
            (
                r#"{"id": "m", "move": {"to_deg": [10, 10], "to_deg": [90, 90]}}"#,
                "move.to_deg",
                json!("m"),
            ),
            (
                r#"{"id": 3, "move": {"to_deg": [10, 10]}, "move": {"to_deg": [90, 90]}}"#,
                "move",
                json!(3),
            ),
            (
                r#"{"id": "a", "id": "b", "status": true}"#,
                "id",
                Value::Null,
            ),
            (
                r#"{"id": "t", "trajectory": {"points": [{"t_s": 1, "pos_deg": [1, 2]}, {"t_s": 2, "t_s": 3, "pos_deg": [1, 2]}]}}"#,
                "trajectory.points[1].t_s",
                json!("t"),
            ),
            (r#"{"stop": true, "stop": true}"#, "stop", Value::Null),
        ] {
            // serde_json alone takes each, the last of the two winning.
            assert!(serde_json::from_str::<Value>(line).is_ok(), "{line}");
            let e = parse(line).unwrap_err();
            assert_eq!(e.code, "bad_request", "{line}");
            assert_eq!(e.id.unwrap_or(Value::Null), id, "{line}");
            assert!(
                e.message.contains(&format!("duplicate key `{key}`")),
                "{line}: {}",
                e.message
            );
        }
        // Equal keys in different objects are no duplicates.
        let (_, ask) = parse(
            r#"{"trajectory": {"points": [{"t_s": 1, "pos_deg": [1, 2]}, {"t_s": 2, "pos_deg": [3, 4]}]}}"#,
        )
        .unwrap();
        assert!(matches!(ask, Ask::Trajectory(t) if t.points.len() == 2));
    }

    #[test]
    fn a_string_id_is_at_most_256_bytes_and_its_refusal_does_not_echo_it() {
        let at = |n: usize| format!(r#"{{"id": "{}", "status": true}}"#, "i".repeat(n));
        let (id, _) = parse(&at(MAX_ID)).unwrap();
        assert_eq!(id, Some(json!("i".repeat(MAX_ID))));
        for n in [MAX_ID + 1, 16 << 20] {
            let e = parse(&at(n)).unwrap_err();
            assert_eq!((e.code, &e.id), ("bad_request", &None), "{n}");
            assert!(e.message.contains("at most 256 bytes"), "{}", e.message);
            let line = error(e.id.as_ref(), e.code, &e.message);
            assert!(line.len() < 200, "{line}");
        }
        // Nor is an id of the wrong kind echoed.
        let huge = format!(r#"{{"id": [{}1], "stop": true}}"#, "1,".repeat(1 << 20));
        let e = parse(&huge).unwrap_err();
        assert!(e.message.contains("not an array"), "{}", e.message);
        assert!(e.message.len() < 100);
    }

    #[test]
    fn an_out_of_range_number_is_a_clear_bad_request() {
        let digits = "9".repeat(309);
        for line in [
            r#"{"id": "r", "move": {"to_deg": [1e309, 0]}}"#.to_string(),
            r#"{"move": {"to_deg": [-1e400, 0]}}"#.to_string(),
            format!(r#"{{"move": {{"to_deg": [{digits}, 0]}}}}"#),
        ] {
            let e = parse(&line).unwrap_err();
            assert_eq!(e.code, "bad_request", "{line}: {}", e.message);
            assert!(
                e.message.contains("out of range") && e.message.contains("1.8e308"),
                "{}",
                e.message
            );
        }
        // 308 digits are a number (a target far outside the joints: the service says so).
        let (_, ask) = parse(&format!(
            r#"{{"move": {{"to_deg": [{}, 0]}}}}"#,
            "9".repeat(308)
        ))
        .unwrap();
        assert!(matches!(ask, Ask::Move(m) if m.to_deg[0] > 9e307));
    }

    #[test]
    fn a_byte_order_mark_before_a_line_is_left_out() {
        assert_eq!(
            parse("\u{feff}{\"id\": 1, \"stop\": true}").unwrap(),
            (Some(json!(1)), Ask::Stop)
        );
        // Only at the start: within a line it is a character like another.
        assert_eq!(
            parse("{\"stop\": true}\u{feff}").unwrap_err().code,
            "bad_json"
        );
    }

    #[test]
    fn an_error_message_is_bounded_whatever_it_quotes() {
        let field = "é".repeat(1 << 20);
        let e = parse(&format!(
            r#"{{"move": {{"to_deg": [1, 2], "{field}": 1}}}}"#
        ))
        .unwrap_err();
        assert_eq!(e.code, "bad_request");
        let line = error(None, e.code, &e.message);
        let v: Value = serde_json::from_str(&line).unwrap();
        let message = v["message"].as_str().unwrap();
        assert!(
            message.len() <= MAX_MESSAGE + '…'.len_utf8(),
            "{}",
            message.len()
        );
        assert!(message.starts_with("unknown field `éé") && message.ends_with('…'));
    }

    /// `value` laid out as README shows a schema: what fits in 120 columns on one line (from
    /// `column`), else one member a line.
    fn laid_out(value: &Value, column: usize, indent: usize) -> String {
        let flat = one_line(value);
        let Value::Object(members) = value else {
            return flat;
        };
        if column + flat.chars().count() <= 120 {
            return flat;
        }
        let pad = " ".repeat(indent + 1);
        let lines: Vec<String> = members
            .iter()
            .map(|(k, v)| {
                let key = format!("{}: ", json!(k));
                let at = pad.len() + key.chars().count();
                format!("{pad}{key}{}", laid_out(v, at, indent + 1))
            })
            .collect();
        format!("{{\n{}}}", lines.join(",\n"))
    }

    /// `value` on one line, spaced as README writes JSON.
    fn one_line(value: &Value) -> String {
        match value {
            Value::Array(items) => {
                let items: Vec<String> = items.iter().map(one_line).collect();
                format!("[{}]", items.join(", "))
            }
            Value::Object(members) => {
                let members: Vec<String> = members
                    .iter()
                    .map(|(k, v)| format!("{}: {}", json!(k), one_line(v)))
                    .collect();
                format!("{{{}}}", members.join(", "))
            }
            other => other.to_string(),
        }
    }

    #[test]
    fn the_schemas_name_what_the_service_takes() {
        let [motion, trajectory, flags] = request_schemas();
        let names = |v: &Value| -> Vec<String> {
            v.as_array()
                .unwrap()
                .iter()
                .map(|n| n.as_str().unwrap().to_string())
                .collect()
        };
        let body = &motion["properties"]["move"]["properties"];
        for shaper in names(&body["shaper"]["enum"]) {
            assert!(
                shaper == "none" || shaper.parse::<ShaperType>().is_ok(),
                "{shaper}"
            );
        }
        for schedule in names(&body["schedule"]["enum"]) {
            assert!(serde_json::from_value::<Schedule>(json!(schedule)).is_ok());
        }
        assert_eq!(
            trajectory["properties"]["trajectory"]["properties"]["shaper"],
            body["shaper"]
        );
        // Each kind `parse` reads is a property of its line's schema, by the name `Ask` gives.
        for (line, ask) in [
            (r#"{"move": {"to_deg": [1, 2]}}"#, &motion),
            (r#"{"trajectory": {"points": []}}"#, &trajectory),
            (r#"{"home": true}"#, &flags),
            (r#"{"stop": true}"#, &flags),
            (r#"{"status": true}"#, &flags),
            (r#"{"shaping": "on"}"#, &flags),
        ] {
            let (_, parsed) = parse(line).unwrap();
            assert!(ask["properties"].get(parsed.kind()).is_some(), "{line}");
        }
    }

    #[test]
    fn readme_shows_the_request_schemas_the_types_give() {
        let readme = include_str!("../../../README.md");
        let section = readme
            .split("\n**Requests**")
            .nth(1)
            .and_then(|s| s.split("\n**Trajectories.**").next())
            .unwrap();
        let shown: Vec<Value> = section
            .split("```json\n")
            .skip(1)
            .map(|block| serde_json::from_str(block.split("```").next().unwrap()).unwrap())
            .collect();
        let generated = request_schemas();
        let laid: Vec<String> = generated.iter().map(|s| laid_out(s, 0, 0)).collect();
        // As values: README's layout is its own, and its members may come in any order.
        assert!(
            shown == generated,
            "README's **Requests** blocks are not what the types give; these are:\n\n{}",
            laid.join("\n\n")
        );
    }

    #[test]
    fn readme_lists_every_error_code() {
        let readme = include_str!("../../../README.md");
        let section = readme
            .split("## Operation: `quell serve`")
            .nth(1)
            .and_then(|s| s.split("\n## ").next())
            .unwrap();
        for code in CODES {
            assert!(
                section.contains(&format!("\"{code}\"")),
                "the error schema lists {code}"
            );
            let row = format!("`{code}`");
            assert!(
                section
                    .lines()
                    .any(|l| l.starts_with("| `") && l.contains(&row)),
                "the code table lists {code}"
            );
        }
    }

    /// A JSON value built of the protocol's own words, so that a good part of the cases come
    /// near a request.
    fn value() -> impl Strategy<Value = Value> {
        let key = prop_oneof![
            4 => prop::sample::select(vec![
                "id", "move", "to_deg", "vmax_dps", "amax_dps2", "shaper", "schedule", "measure",
                "trajectory", "points", "t_s", "pos_deg", "vel_dps", "scale_time", "home", "stop",
                "status", "shaping",
            ])
            .prop_map(String::from),
            1 => ".{0,8}",
        ];
        let leaf = prop_oneof![
            Just(Value::Null),
            any::<bool>().prop_map(Value::from),
            any::<i64>().prop_map(Value::from),
            any::<f64>()
                .prop_map(|f| serde_json::Number::from_f64(f).map_or(Value::Null, Value::Number)),
            (-200.0..200.0f64).prop_map(Value::from),
            prop::sample::select(vec!["on", "off", "zv", "none", "auto", "path", "end-pose"])
                .prop_map(Value::from),
            ".{0,300}".prop_map(Value::from),
        ];
        leaf.prop_recursive(5, 64, 6, move |inner| {
            prop_oneof![
                prop::collection::vec(inner.clone(), 0..6).prop_map(Value::Array),
                prop::collection::vec((key.clone(), inner), 0..6)
                    .prop_map(|kv| Value::Object(kv.into_iter().collect())),
            ]
        })
    }

    /// A request to mutate: a real one, or anything.
    fn request() -> impl Strategy<Value = Value> {
        prop_oneof![
            (value(), prop::collection::vec(-20.0..120.0f64, 0..4)).prop_map(|(id, to)| {
                json!({"id": id, "move": {"to_deg": to, "vmax_dps": 30, "amax_dps2": 100}})
            }),
            prop::collection::vec((0.0..10.0f64, -20.0..120.0f64), 0..5).prop_map(|pts| {
                let points: Vec<Value> = pts
                    .iter()
                    .map(|(t, q)| json!({"t_s": t, "pos_deg": [q, q]}))
                    .collect();
                json!({"id": "t", "trajectory": {"points": points}})
            }),
            value(),
        ]
    }

    /// What a client is told about a line: its refusal, or that it was understood.
    fn told(line: &str) -> Result<String, String> {
        match parse(line) {
            Ok((id, ask)) => {
                if let Some(Value::String(s)) = &id {
                    prop_assert_len(s.len() <= MAX_ID, "a long id was taken")?;
                }
                Ok(event(
                    "accepted",
                    id.as_ref(),
                    json!({"kind": ask.kind(), "ahead": 0}),
                ))
            }
            Err(r) => {
                prop_assert_len(CODES.contains(&r.code), r.code)?;
                Ok(error(r.id.as_ref(), r.code, &r.message))
            }
        }
    }

    fn prop_assert_len(ok: bool, what: &str) -> Result<(), String> {
        if ok { Ok(()) } else { Err(what.to_string()) }
    }

    /// An event is JSON, one line, and short (an id of 256 bytes, a message of 1 KiB, each
    /// escaped at most 6 bytes a byte).
    fn check_event(line: &str) -> Result<(), TestCaseError> {
        prop_assert!(
            line.len() <= 6 * (MAX_ID + MAX_MESSAGE) + 256,
            "{} bytes",
            line.len()
        );
        prop_assert!(!line.contains('\n'));
        let v: Value =
            serde_json::from_str(line).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert!(v["event"].is_string(), "{line}");
        Ok(())
    }

    proptest! {
        #![proptest_config(crate::testing::proptest_cases(512))]

        #[test]
        fn any_text_is_parsed_or_refused_with_a_known_code(text in ".{0,200}") {
            let line = told(&text).map_err(TestCaseError::fail)?;
            check_event(&line)?;
        }

        #[test]
        fn any_bytes_are_parsed_or_refused_with_a_known_code(
            bytes in prop::collection::vec(any::<u8>(), 0..200),
        ) {
            let text = String::from_utf8_lossy(&bytes);
            let line = told(&text).map_err(TestCaseError::fail)?;
            check_event(&line)?;
        }

        #[test]
        fn a_mutated_request_is_parsed_or_refused_with_a_known_code(
            request in request(),
            cut in any::<prop::sample::Index>(),
            at in any::<prop::sample::Index>(),
            insert in prop::sample::select(vec![
                "", "\"", "{", "}", "[", "]", ",", ":", "1e309", "-", "\u{feff}", "\\u0000",
                "\"id\": 1, ", "\"move\": {}, ", "null", "\u{0}", "\"to_deg\": [1, 1], ",
            ]),
            how in 0..4u8,
        ) {
            let text = request.to_string();
            let spot = |i: prop::sample::Index| {
                let i = i.index(text.len() + 1);
                (0..=i).rev().find(|&i| text.is_char_boundary(i)).unwrap_or(0)
            };
            let mutated = match how {
                0 => text.clone(),
                1 => text[..spot(cut)].to_string(),
                2 => format!("{}{insert}{}", &text[..spot(at)], &text[spot(at)..]),
                _ => {
                    // The text of one key and value given twice, next to itself.
                    let start = text.find('"').unwrap_or(0);
                    let end = text[start..].find(',').map_or(text.len(), |e| start + e);
                    format!("{}{},{}", &text[..end], &text[start..end], &text[end..])
                }
            };
            let line = told(&mutated).map_err(TestCaseError::fail)?;
            check_event(&line)?;
            if how == 0 {
                // Unmutated, the strict reading is serde_json's own.
                prop_assert_eq!(strict(&text).map_err(|r| TestCaseError::fail(r.message))?, request);
            }
        }
    }
}
