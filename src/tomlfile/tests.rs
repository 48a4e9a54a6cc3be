use super::*;

use proptest::prelude::*;

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(dead_code)]
struct File {
    name: String,
    rig: Rig,
    control: Control,
    #[serde(default)]
    joints: Vec<Joint>,
}

#[derive(Debug, serde::Deserialize)]
#[allow(dead_code)]
struct Rig {
    kind: String,
}

#[derive(Debug, serde::Deserialize)]
#[allow(dead_code)]
struct Control {
    rate_hz: f64,
}

#[derive(Debug, serde::Deserialize)]
#[allow(dead_code)]
struct Joint {
    name: String,
    max_deg: f64,
}

fn error(text: &str) -> TomlError {
    parse::<File>(text, "f.toml").unwrap_err()
}

#[test]
fn a_missing_key_names_its_own_table_at_its_header() {
    let e = error("name = \"x\"\n[rig]\nkind = \"sim\"\n\n[control]\n# none\n");
    assert_eq!(e.line, 5);
    assert_eq!(e.key.as_deref(), Some("control.rate_hz"));
    assert_eq!(
        e.to_string(),
        "f.toml:5: [control] is missing key 'rate_hz'"
    );

    let text = "name = \"x\"\n[rig]\nkind = \"sim\"\n[control]\nrate_hz = 1\n\
                [[joints]]\nname = \"a\"\nmax_deg = 1\n[[joints]]\nmax_deg = 2\n";
    let e = error(text);
    assert_eq!(e.key.as_deref(), Some("joints.1.name"));
    assert_eq!(
        e.to_string(),
        "f.toml:9: [[joints]] entry 2 is missing key 'name'"
    );

    let e = error("name = \"x\"\n[rig]\nkind = \"sim\"\n");
    assert_eq!(e.to_string(), "f.toml:1: missing key 'control'");
}

#[test]
fn a_key_inside_an_array_of_tables_carries_its_index() {
    let text = "name = \"x\"\n[rig]\nkind = \"sim\"\n[control]\nrate_hz = 1\n\
                [[joints]]\nname = \"a\"\nmax_deg = 1\n[[joints]]\nname = \"b\"\nmax_deg = \"far\"\n";
    let e = error(text);
    assert_eq!((e.line, e.key.as_deref()), (11, Some("joints.1.max_deg")));
}

#[test]
fn quoted_values_are_shortened_and_escaped() {
    let long = "x".repeat(100_000);
    let e = error(&format!(
        "name = \"x\"\n[rig]\nkind = \"sim\"\n[control]\nrate_hz = \"{long}\"\n"
    ))
    .to_string();
    assert!(e.len() < 300, "{} chars: {}", e.len(), &e[..300]);
    assert!(
        e.contains(&format!("\"{}… (", "x".repeat(QUOTE_MAX_CHARS))),
        "{e}"
    );
    assert!(e.contains("expected f64"), "{e}");

    // TOML's \u escapes put any character in a string, the terminal's escape included.
    let e = error("name = \"x\"\n[rig]\nkind = \"sim\"\n[control]\nrate_hz = \"\\u001b[2J\"\n")
        .to_string();
    assert!(!e.chars().any(char::is_control), "{e:?}");
    assert!(e.contains("\\u{1b}[2J"), "{e}");
    let e = error("name = \"x\"\n\"\\u001b]0;owned\\u0007\" = 1\n").to_string();
    assert!(!e.chars().any(char::is_control), "{e:?}");

    assert_eq!(quote("a\u{0}b\nc"), "a\\0b\\nc");
    assert_eq!(
        quote(&"é".repeat(90)),
        format!("{}… (20 bytes more)", "é".repeat(80))
    );
    let e = at_key("", "bad\u{1b}name", "", "k", "m".into());
    assert_eq!(e.origin, "bad\\x1bname");
}

proptest! {
    #![proptest_config(crate::testing::proptest_cases(256))]

    /// Whatever the text, an error has a line inside the file and no control character.
    #[test]
    fn any_text_gives_a_clean_located_error(text in "(?s).{0,400}") {
        if let Err(e) = parse::<File>(&text, "f.toml") {
            prop_assert!(e.line >= 1 && e.line <= text.lines().count().max(1) + 1, "{e}");
            let shown = e.to_string();
            prop_assert!(shown.starts_with(&format!("f.toml:{}: ", e.line)), "{shown}");
            prop_assert!(!shown.chars().any(char::is_control), "{shown:?}");
        }
    }
}

#[test]
fn a_long_file_name_is_kept_whole() {
    let origin = format!("/{}/p.toml", "d".repeat(200));
    let e = at_key("", &origin, "", "k", "m".into());
    assert_eq!(e.origin, origin);
}

#[test]
fn a_nested_array_of_tables_is_counted_under_its_own_parent() {
    let text = "[[a]]\n[[a.b]]\nx = 1\n[[a]]\n[[a.b]]\nx = 1\n[[a.b]]\nx = oops\n";
    let (line, table, key) = locate(text, text.find("oops").unwrap());
    assert_eq!(line, 8);
    assert_eq!(table.as_deref(), Some("a.1.b.1"));
    assert_eq!(key.as_deref(), Some("a.1.b.1.x"));
}
