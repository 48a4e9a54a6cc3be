//! TUI themes: TOML files under `themes/` (dark is the default and is compiled in), colours as
//! `#rrggbb`, an ANSI name or a 256-colour index, shown in truecolour only where the terminal
//! says it has it, and monochrome under `NO_COLOR`.
#![allow(
    clippy::indexing_slicing,
    reason = "RGB triples indexed 0..3, the 16 ANSI and 6x6x6 cube colours indexed by a colour number reduced to their range first, the heat ramp by an index clamped to it"
)]

use std::path::Path;

use ratatui::style::Color;
use serde::Deserialize;

use crate::input::{CONFIG_MAX_BYTES, read_text};
use crate::tomlfile::{self, TomlError, quote};

/// Traces: one colour per IMU axis and joint, cycled beyond; heat: a scale, low to high.
const TRACE_COLOURS_MAX: usize = 16;
const HEAT_COLOURS_MAX: usize = 64;
const NAME_CHARS_MAX: usize = 64;

pub(crate) const BUILTIN_DARK: &str = include_str!("../../themes/dark.toml");
pub(crate) const BUILTIN_MONO: &str = include_str!("../../themes/mono.toml");
const BUILTIN: [(&str, &str); 4] = [
    ("dark", BUILTIN_DARK),
    ("light", include_str!("../../themes/light.toml")),
    (
        "high-contrast",
        include_str!("../../themes/high-contrast.toml"),
    ),
    ("mono", BUILTIN_MONO),
];

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct ThemeFile {
    name: String,
    colors: Colors<String>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct Colors<C> {
    text: C,
    dim: C,
    border: C,
    focus: C,
    accent: C,
    ok: C,
    warn: C,
    error: C,
    /// The IMU's x, y, z traces (and joints 1, 2).
    trace: Vec<C>,
    /// The heatmap's scale, low to high.
    heat: Vec<C>,
}

/// A loaded theme.
#[derive(Debug, Clone, PartialEq)]
pub struct Theme {
    pub name: String,
    pub text: Color,
    pub dim: Color,
    pub border: Color,
    pub focus: Color,
    pub accent: Color,
    pub ok: Color,
    pub warn: Color,
    pub error: Color,
    pub trace: Vec<Color>,
    pub heat: Vec<Color>,
    /// No colour at all: emphasis by bold and reverse video only.
    pub mono: bool,
}

/// How many colours the terminal shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Palette {
    TrueColor,
    Indexed256,
    /// The 16 ANSI colours (a terminal whose `TERM` does not say 256).
    Ansi16,
}

impl Palette {
    /// From the environment: truecolour only when `COLORTERM` says so, 256 colours when `TERM`
    /// does, else the 16 ANSI colours.
    pub fn detect() -> Self {
        let term = std::env::var("TERM").unwrap_or_default();
        match std::env::var("COLORTERM").as_deref() {
            Ok("truecolor") | Ok("24bit") => Palette::TrueColor,
            _ if term.contains("256") || term.starts_with("tmux") || term.starts_with("screen") => {
                Palette::Indexed256
            }
            _ => Palette::Ansi16,
        }
    }
}

/// Why `--theme` could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ThemeError {
    /// The file could not be read (`path` as shown, quoted).
    #[error("cannot read theme {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    /// It is not a valid theme: where, and why.
    #[error(transparent)]
    Invalid(#[from] TomlError),
    /// No file and no built-in theme of that name (`name` quoted).
    #[error("unknown theme '{name}' (dark, light, high-contrast, mono, or a path)")]
    Unknown { name: String },
}

fn parse_color(s: &str, palette: Palette) -> Result<Color, String> {
    let t = s.trim();
    let not_a_colour = || format!("'{}' is not a colour (#rrggbb, a name or 0–255)", quote(s));
    if let Some(hex) = t.strip_prefix('#') {
        if hex.len() != 6 || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(not_a_colour());
        }
        let v = u32::from_str_radix(hex, 16).map_err(|_| not_a_colour())?;
        let (r, g, b) = ((v >> 16) as u8, (v >> 8) as u8, v as u8);
        return Ok(match palette {
            Palette::TrueColor => Color::Rgb(r, g, b),
            Palette::Indexed256 => Color::Indexed(nearest_256(r, g, b)),
            Palette::Ansi16 => nearest_16(r, g, b),
        });
    }
    if let Ok(i) = t.parse::<u8>() {
        return Ok(Color::Indexed(i));
    }
    t.parse::<Color>().map_err(|_| not_a_colour())
}

/// The 16 ANSI colours as xterm draws them.
const ANSI: [(Color, [u8; 3]); 16] = [
    (Color::Black, [0, 0, 0]),
    (Color::Red, [205, 0, 0]),
    (Color::Green, [0, 205, 0]),
    (Color::Yellow, [205, 205, 0]),
    (Color::Blue, [0, 0, 238]),
    (Color::Magenta, [205, 0, 205]),
    (Color::Cyan, [0, 205, 205]),
    (Color::Gray, [229, 229, 229]),
    (Color::DarkGray, [127, 127, 127]),
    (Color::LightRed, [255, 0, 0]),
    (Color::LightGreen, [0, 255, 0]),
    (Color::LightYellow, [255, 255, 0]),
    (Color::LightBlue, [92, 92, 255]),
    (Color::LightMagenta, [255, 0, 255]),
    (Color::LightCyan, [0, 255, 255]),
    (Color::White, [255, 255, 255]),
];

/// An sRGB channel (0–255) in linear light.
fn linear(v: u8) -> f64 {
    let c = f64::from(v) / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// A colour in Oklab (Björn Ottosson's perceptual space): distances there follow how different
/// two colours look, so a pastel green stays a green instead of the grey that is nearest in
/// plain RGB.
fn oklab([r, g, b]: [u8; 3]) -> [f64; 3] {
    let (r, g, b) = (linear(r), linear(g), linear(b));
    let l = (0.412_221_470_8 * r + 0.536_332_536_3 * g + 0.051_445_992_9 * b).cbrt();
    let m = (0.211_903_498_2 * r + 0.680_699_545_1 * g + 0.107_396_956_6 * b).cbrt();
    let s = (0.088_302_461_9 * r + 0.281_718_837_6 * g + 0.629_978_700_5 * b).cbrt();
    [
        0.210_454_255_3 * l + 0.793_617_785_0 * m - 0.004_072_046_8 * s,
        1.977_998_495_1 * l - 2.428_592_205_0 * m + 0.450_593_709_9 * s,
        0.025_904_037_1 * l + 0.782_771_766_2 * m - 0.808_675_766_0 * s,
    ]
}

/// How different two colours (in Oklab) look: their Euclidean distance.
fn perceptual_distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

/// Below this Oklab chroma a colour is a grey.
const GREY_CHROMA: f64 = 0.04;

/// The ANSI colour that looks nearest, hue first: the 16 colours are four greys and twelve
/// hues at two fixed brightnesses, so a colour is matched by its hue among the twelve (then by
/// lightness), a grey among the greys. Nearest in any one space, a dark or pastel green is
/// nearer the grey a border is drawn in than the ANSI green.
fn nearest_16(r: u8, g: u8, b: u8) -> Color {
    let [l, a, bb] = oklab([r, g, b]);
    let grey = a.hypot(bb) < GREY_CHROMA;
    let hue = bb.atan2(a);
    let cost = |rgb: [u8; 3]| -> Option<f64> {
        let [l2, a2, b2] = oklab(rgb);
        if (a2.hypot(b2) < GREY_CHROMA) != grey {
            return None;
        }
        let dh = (hue - b2.atan2(a2)).abs();
        let dh = if grey {
            0.0
        } else {
            dh.min(std::f64::consts::TAU - dh)
        };
        Some(dh * dh + 2.0 * (l - l2).powi(2))
    };
    ANSI.iter()
        .filter_map(|(c, rgb)| cost(*rgb).map(|d| (*c, d)))
        .min_by(|x, y| x.1.total_cmp(&y.1))
        .map_or(Color::Reset, |(c, _)| c)
}

/// xterm's RGB for a 256-colour index: the 16 ANSI colours, the 6 × 6 × 6 cube, the grey ramp.
fn rgb_of_index(i: u8) -> [u8; 3] {
    const STEPS: [u8; 6] = [0, 95, 135, 175, 215, 255];
    match i {
        0..=15 => ANSI[usize::from(i)].1,
        16..=231 => {
            let c = usize::from(i - 16);
            [STEPS[c / 36], STEPS[(c / 6) % 6], STEPS[c % 6]]
        }
        _ => {
            let v = 8 + 10 * (i - 232);
            [v, v, v]
        }
    }
}

/// The colour of the xterm 256-colour cube or grey ramp that looks nearest (the 16 ANSI
/// colours are left out: terminals redefine them).
fn nearest_256(r: u8, g: u8, b: u8) -> u8 {
    let target = oklab([r, g, b]);
    (16..=255u8)
        .map(|i| (i, perceptual_distance(oklab(rgb_of_index(i)), target)))
        .min_by(|x, y| x.1.total_cmp(&y.1))
        .map_or(16, |(i, _)| i)
}

/// The RGB a colour is drawn in (xterm's for indexed and named ones); `None` for the
/// terminal's own default.
fn rgb_of(color: Color) -> Option<[u8; 3]> {
    match color {
        Color::Rgb(r, g, b) => Some([r, g, b]),
        Color::Indexed(i) => Some(rgb_of_index(i)),
        Color::Reset => None,
        named => ANSI.iter().find(|(c, _)| *c == named).map(|(_, v)| *v),
    }
}

/// Black or white, whichever reads better on `background` by the WCAG contrast ratio of
/// their relative luminances (white where the background is the terminal's own).
pub(crate) fn text_on(background: Color) -> Color {
    let Some([r, g, b]) = rgb_of(background) else {
        return Color::White;
    };
    let luminance = 0.2126 * linear(r) + 0.7152 * linear(g) + 0.0722 * linear(b);
    // Contrast with black (L + 0.05) / 0.05 against white's 1.05 / (L + 0.05).
    if (luminance + 0.05) / 0.05 >= 1.05 / (luminance + 0.05) {
        Color::Black
    } else {
        Color::White
    }
}

impl Theme {
    /// Parses theme text (`origin` names it in errors).
    pub fn parse(text: &str, origin: &str, palette: Palette) -> Result<Theme, TomlError> {
        if text.len() as u64 > CONFIG_MAX_BYTES {
            return Err(tomlfile::too_large(origin, CONFIG_MAX_BYTES));
        }
        let file: ThemeFile = tomlfile::parse(text, origin)?;
        let n = file.name.chars().count();
        if n == 0 || n > NAME_CHARS_MAX || file.name.chars().any(char::is_control) {
            return Err(tomlfile::at_key(
                text,
                origin,
                "",
                "name",
                format!(
                    "'{}' must be 1..={NAME_CHARS_MAX} printable characters, got {n}",
                    quote(&file.name)
                ),
            ));
        }
        let c = &file.colors;
        let one = |key: &str, v: &String| {
            parse_color(v, palette).map_err(|m| tomlfile::at_key(text, origin, "colors", key, m))
        };
        let many = |key: &str, v: &[String], max: usize| {
            if v.is_empty() || v.len() > max {
                return Err(tomlfile::at_key(
                    text,
                    origin,
                    "colors",
                    key,
                    format!("needs 1..={max} colours, got {}", v.len()),
                ));
            }
            v.iter().map(|s| one(key, s)).collect::<Result<Vec<_>, _>>()
        };
        Ok(Theme {
            mono: file.name == "mono",
            name: file.name.clone(),
            text: one("text", &c.text)?,
            dim: one("dim", &c.dim)?,
            border: one("border", &c.border)?,
            focus: one("focus", &c.focus)?,
            accent: one("accent", &c.accent)?,
            ok: one("ok", &c.ok)?,
            warn: one("warn", &c.warn)?,
            error: one("error", &c.error)?,
            trace: many("trace", &c.trace, TRACE_COLOURS_MAX)?,
            heat: many("heat", &c.heat, HEAT_COLOURS_MAX)?,
        })
    }

    /// `--theme NAME|PATH`: a path, `themes/NAME.toml`, or a built-in name; `NO_COLOR` (when no
    /// theme is asked for) gives the monochrome one.
    pub fn resolve(spec: Option<&str>, palette: Palette) -> Result<Theme, ThemeError> {
        let spec = match spec {
            Some(s) => s.to_string(),
            None if std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty()) => "mono".into(),
            None => "dark".into(),
        };
        let load = |path: &Path| -> Result<Theme, ThemeError> {
            let text = read_text(path, CONFIG_MAX_BYTES).map_err(|source| ThemeError::Read {
                path: quote(&path.display().to_string()),
                source,
            })?;
            Ok(Theme::parse(&text, &path.display().to_string(), palette)?)
        };
        if spec.contains('/') || spec.ends_with(".toml") {
            return load(Path::new(&spec));
        }
        let local = Path::new("themes").join(format!("{spec}.toml"));
        if local.is_file() {
            return load(&local);
        }
        BUILTIN
            .iter()
            .find(|(name, _)| *name == spec)
            .map(|(name, text)| {
                Ok(Theme::parse(
                    text,
                    &format!("<built-in theme {name}>"),
                    palette,
                )?)
            })
            .unwrap_or_else(|| Err(ThemeError::Unknown { name: quote(&spec) }))
    }

    /// The heat colour for `t` in [0, 1].
    pub(crate) fn heat_at(&self, t: f64) -> Color {
        let i = (t.clamp(0.0, 1.0) * (self.heat.len() - 1) as f64).round() as usize;
        self.heat[i.min(self.heat.len() - 1)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shipped_theme_loads() {
        for (name, text) in BUILTIN {
            let t = Theme::parse(text, name, Palette::TrueColor).unwrap();
            assert_eq!(t.name, name);
            assert!(t.trace.len() >= 3 && t.heat.len() >= 2);
        }
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/themes");
        assert_eq!(std::fs::read_dir(dir).unwrap().count(), BUILTIN.len());
    }

    #[test]
    fn colours_map_to_what_looks_nearest_on_16_and_256_colour_terminals() {
        // The dark theme's pastel green and the light theme's: green, not the grey that plain
        // RGB distance picks.
        for green in ["#5fd75f", "#5faf5f", "#87d787"] {
            let c = parse_color(green, Palette::Ansi16).unwrap();
            assert!(
                matches!(c, Color::Green | Color::LightGreen),
                "{green}: {c:?}"
            );
        }
        assert_eq!(parse_color("#808080", Palette::Ansi16), Ok(Color::DarkGray));
        assert_eq!(parse_color("#ff5f5f", Palette::Ansi16), Ok(Color::LightRed));
        // Every cube and grey colour maps onto itself.
        for i in 16..=255u8 {
            let [r, g, b] = rgb_of_index(i);
            assert_eq!(nearest_256(r, g, b), i);
        }
    }

    #[test]
    fn on_16_colours_every_theme_keeps_its_traces_apart_and_off_the_greys() {
        let greys = [Color::Black, Color::DarkGray, Color::Gray, Color::White];
        for (name, text) in BUILTIN {
            let t = Theme::parse(text, name, Palette::Ansi16).unwrap();
            if t.mono {
                continue;
            }
            let axes = &t.trace[..3];
            for c in axes.iter().chain([&t.ok, &t.warn, &t.error]) {
                assert!(!greys.contains(c), "{name}: {c:?} looks like a border");
            }
            assert!(
                axes[0] != axes[1] && axes[1] != axes[2] && axes[0] != axes[2],
                "{name}: {axes:?}"
            );
        }
    }

    #[test]
    fn text_on_a_heat_cell_is_chosen_by_its_luminance() {
        assert_eq!(text_on(Color::Rgb(255, 255, 224)), Color::Black); // pale yellow
        assert_eq!(text_on(Color::Rgb(0, 0, 95)), Color::White); // dark blue
        assert_eq!(text_on(Color::Rgb(215, 0, 0)), Color::White); // dark red
        assert_eq!(text_on(Color::Indexed(226)), Color::Black); // the cube's yellow
        assert_eq!(text_on(Color::Blue), Color::White);
        assert_eq!(text_on(Color::Reset), Color::White);
    }

    #[test]
    fn colours_follow_the_terminal() {
        assert_eq!(
            parse_color("#ff0000", Palette::TrueColor),
            Ok(Color::Rgb(255, 0, 0))
        );
        assert_eq!(
            parse_color("#ff0000", Palette::Indexed256),
            Ok(Color::Indexed(196))
        );
        assert_eq!(
            parse_color("#808080", Palette::Indexed256),
            Ok(Color::Indexed(244))
        );
        assert_eq!(
            parse_color("42", Palette::TrueColor),
            Ok(Color::Indexed(42))
        );
        assert_eq!(
            parse_color("lightblue", Palette::TrueColor),
            Ok(Color::LightBlue)
        );
    }

    #[test]
    fn a_bad_theme_names_file_line_and_key() {
        let text = BUILTIN_DARK.replacen("accent = ", "accent = \"#12345\" # was ", 1);
        let e = Theme::parse(&text, "t.toml", Palette::TrueColor)
            .unwrap_err()
            .to_string();
        let line = text.lines().position(|l| l.contains("#12345")).unwrap() + 1;
        assert!(
            e.starts_with(&format!("t.toml:{line}: key 'colors.accent': ")),
            "{e}"
        );
        let text = BUILTIN_DARK.replacen("[colors]", "[colors]\nsparkle = \"red\"", 1);
        let e = Theme::parse(&text, "t.toml", Palette::TrueColor)
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown field `sparkle`"), "{e}");
        assert!(Theme::resolve(Some("nope"), Palette::TrueColor).is_err());
    }

    fn error(text: &str) -> String {
        Theme::parse(text, "t.toml", Palette::TrueColor)
            .unwrap_err()
            .to_string()
    }

    fn line_of(text: &str, needle: &str) -> usize {
        text.lines().position(|l| l.contains(needle)).unwrap() + 1
    }

    #[test]
    fn counts_names_and_quoted_values_are_bounded() {
        let heat = format!("heat = [{}]", vec!["\"#000000\""; 65].join(", "));
        let text = BUILTIN_DARK.replacen("heat = [", &format!("{heat}\nold_heat = ["), 1);
        let text = text.replacen("old_heat = [", "# ", 1);
        let e = error(&text);
        assert_eq!(
            e,
            format!(
                "t.toml:{}: key 'colors.heat': needs 1..=64 colours, got 65",
                line_of(&text, "heat = [")
            )
        );
        // An escape sequence, and a long value, never reach the terminal raw.
        let text = BUILTIN_DARK.replacen("accent = ", "accent = \"\\u001b[31mred\" # ", 1);
        let e = error(&text);
        assert!(
            e.contains("key 'colors.accent': '\\x1b[31mred' is not a colour"),
            "{e}"
        );
        let long = "x".repeat(5000);
        let text = BUILTIN_DARK.replacen("accent = ", &format!("accent = \"{long}\" # "), 1);
        assert!(error(&text).len() < 200);
        let text = BUILTIN_DARK.replacen("name = \"dark\"", "name = \"\"", 1);
        assert!(error(&text).starts_with("t.toml:1: key 'name': '' must be 1..=64"));
        // A missing colour names [colors], not the table before it.
        let text = BUILTIN_DARK.replacen("error = \"#ff5f5f\"\n", "", 1);
        assert_eq!(
            error(&text),
            format!(
                "t.toml:{}: [colors] is missing key 'error'",
                line_of(&text, "[colors]")
            )
        );
        // Multi-byte characters after '#' are not a hex colour (nor a panic).
        assert!(parse_color("#ééé", Palette::TrueColor).is_err());
        assert!(parse_color("#+12345", Palette::TrueColor).is_err());
        let e = Theme::resolve(Some("/dev/zero"), Palette::TrueColor).unwrap_err();
        assert!(matches!(e, ThemeError::Read { .. }), "{e}");
        assert_eq!(
            e.to_string(),
            "cannot read theme /dev/zero: not a regular file (a device)"
        );
    }

    mod fuzz {
        use super::*;
        use proptest::prelude::*;

        fn well_formed(e: &TomlError, origin: &str, text: &str) -> Result<(), TestCaseError> {
            let shown = e.to_string();
            prop_assert!(e.line >= 1 && e.line <= text.lines().count() + 1, "{shown}");
            prop_assert!(
                shown.starts_with(&format!("{origin}:{}: ", e.line)),
                "{shown}"
            );
            prop_assert!(!shown.chars().any(char::is_control), "{shown:?}");
            prop_assert!(shown.chars().count() < 600, "{shown}");
            Ok(())
        }

        proptest! {
            #![proptest_config(crate::testing::proptest_cases(200))]

            #[test]
            fn any_text_is_refused_cleanly(text in "(?s).{0,300}") {
                if let Err(e) = Theme::parse(&text, "any.toml", Palette::Ansi16) {
                    well_formed(&e, "any.toml", &text)?;
                }
            }

            /// One line of a shipped theme set to anything: it loads, or says where and why.
            #[test]
            fn a_mutated_shipped_theme_loads_or_says_where(
                file in any::<prop::sample::Index>(),
                line in any::<prop::sample::Index>(),
                new in prop_oneof![
                    "[#0-9a-zA-Z\"\\[\\], .=_-]{0,24}",
                    prop::sample::select(vec![
                        "\"#ffffff\"", "\"#fffffff\"", "\"#ééé\"", "\"256\"", "\"-1\"",
                        "[]", "[\"red\"]", "\"\\u001b[2J\"", "42", "\"lightblue\"",
                    ]).prop_map(str::to_string),
                ],
                palette in prop::sample::select(vec![
                    Palette::TrueColor, Palette::Indexed256, Palette::Ansi16,
                ]),
            ) {
                let (origin, text) = BUILTIN[file.index(BUILTIN.len())];
                let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
                let n = line.index(lines.len());
                lines[n] = match lines[n].split_once('=') {
                    Some((key, _)) => format!("{key}= {new}"),
                    None => format!("{} {new}", lines[n]),
                };
                let edited = lines.join("\n") + "\n";
                match Theme::parse(&edited, origin, palette) {
                    Err(e) => well_formed(&e, origin, &edited)?,
                    Ok(t) => {
                        prop_assert!(!t.trace.is_empty() && t.trace.len() <= TRACE_COLOURS_MAX);
                        prop_assert!(!t.heat.is_empty() && t.heat.len() <= HEAT_COLOURS_MAX);
                        let _ = t.heat_at(0.5);
                    }
                }
            }
        }
    }
}
