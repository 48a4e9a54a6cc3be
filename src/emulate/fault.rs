//! Fault injection: `KIND:ID[@SECONDS]`, the fault starting that long after the emulator.

use std::str::FromStr;

/// What goes wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// The servo stops answering.
    Silent,
    /// Its status packets carry a wrong CRC.
    Crc,
    /// It reports a hardware error (overload): alert bit set, torque off.
    HwError,
    /// One status packet garbled on the cable, then healthy again (a byte lost on USB).
    Glitch,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    pub kind: FaultKind,
    pub id: u8,
    /// Emulator time it starts, s.
    pub at_s: f64,
}

impl FromStr for Fault {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let usage = || {
            format!("'{s}': expected KIND:ID[@SECONDS], KIND one of silent, crc, hwerror, glitch")
        };
        let (kind, rest) = s.split_once(':').ok_or_else(usage)?;
        let kind = match kind.trim() {
            "silent" => FaultKind::Silent,
            "crc" => FaultKind::Crc,
            "hwerror" => FaultKind::HwError,
            "glitch" => FaultKind::Glitch,
            _ => return Err(usage()),
        };
        let (id, at) = match rest.split_once('@') {
            Some((id, at)) => (id, Some(at)),
            None => (rest, None),
        };
        let id: u8 = id
            .trim()
            .parse()
            .ok()
            .filter(|&id| id < 0xFD)
            .ok_or_else(|| format!("'{s}': '{id}' is not a servo ID (0..252)"))?;
        let at_s = match at {
            Some(at) => at
                .trim()
                .parse::<f64>()
                .ok()
                .filter(|t| t.is_finite() && *t >= 0.0)
                .ok_or_else(|| format!("'{s}': '{at}' is not a time in seconds"))?,
            None => 0.0,
        };
        Ok(Fault { kind, id, at_s })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_parse_with_and_without_a_time() {
        assert_eq!(
            "silent:2@1.5".parse(),
            Ok(Fault {
                kind: FaultKind::Silent,
                id: 2,
                at_s: 1.5
            })
        );
        assert_eq!("crc:1".parse::<Fault>().map(|f| f.at_s), Ok(0.0));
        assert!("melt:1".parse::<Fault>().is_err());
        assert!("crc:x".parse::<Fault>().is_err());
        assert!("crc:1@-2".parse::<Fault>().is_err());
    }

    proptest::proptest! {
        #![proptest_config(crate::testing::proptest_cases(256))]
        /// Anything on the command line: an error or a fault, never a panic.
        #[test]
        fn any_text_parses_or_is_refused(text in ".{0,40}") {
            if let Ok(f) = text.parse::<Fault>() {
                proptest::prop_assert!(f.id < 0xFD && f.at_s.is_finite() && f.at_s >= 0.0);
            }
        }

        #[test]
        fn written_faults_read_back(
            kind in proptest::sample::select(vec!["silent", "crc", "hwerror", "glitch"]),
            id in 0u8..0xFD,
            at in 0.0f64..1e6,
        ) {
            let f: Fault = format!("{kind}:{id}@{at}").parse().unwrap();
            proptest::prop_assert_eq!((f.id, f.at_s), (id, at));
        }
    }
}
