//! `quell shaper`: design a shaper or chain and report it.

use anyhow::anyhow;
use clap::Args;
use serde::Serialize;

use super::table::Table;
use super::{Failure, bad_input, emit, json};
use quell::schedule::auto::{Band, pick};
use quell::schedule::{ScheduleError, ShaperType, chain_of_dampings, chain_typed};
use quell::shaping::design::EI_DEFAULT_TOLERANCE;
use quell::shaping::{
    Damping, Impulse, MAX_CHAIN_MODES, Shaper, ShaperKind, k0_from_zeta, zeta_from_k0,
};

#[derive(Debug, Args)]
pub struct ShaperArgs {
    /// Shaper type: zv (the paper's), zvd, ei, mzv, or auto (per mode the shortest whose
    /// insensitivity band at --tolerance covers --within).
    #[arg(long = "type", default_value = "zv")]
    kind: ShaperType,
    #[command(flatten)]
    modes: ModeArgs,
    /// With --type auto: the frequency error each mode's shaper must cover, ± %, one for all
    /// or one per frequency (a map's uncertainty there; default 5).
    #[arg(long, value_delimiter = ',', num_args = 1.., value_name = "PCT")]
    within: Vec<f64>,
    /// Vibration tolerance: EI's design tolerance and the insensitivity band's threshold.
    #[arg(long, default_value_t = EI_DEFAULT_TOLERANCE)]
    tolerance: f64,
    /// Also print |H(f)| at N frequencies from FMIN to FMAX Hz (FMIN:FMAX:N).
    #[arg(long, value_name = "FMIN:FMAX:N", value_parser = parse_bode)]
    bode: Option<(f64, f64, usize)>,
    /// Print one JSON document instead of tables.
    #[arg(long)]
    json: bool,
}

/// The modes a chain is designed for: shared by `quell shaper` and `quell move`.
#[derive(Debug, Args)]
pub struct ModeArgs {
    /// Mode frequencies in Hz, comma separated; several make a chain. Natural frequencies with
    /// --damping, observed vibration frequencies (T = 1/f) with --k0.
    #[arg(long, value_delimiter = ',', num_args = 1.., allow_negative_numbers = true)]
    pub freq: Vec<f64>,
    /// Damping ratio ζ per frequency, or one for all (default 0).
    #[arg(long, value_delimiter = ',', conflicts_with = "k0", num_args = 1.., allow_negative_numbers = true)]
    pub damping: Vec<f64>,
    /// The paper's damping factor k0 per frequency, or one for all (k0 = 1: undamped).
    #[arg(long, value_delimiter = ',', num_args = 1.., allow_negative_numbers = true)]
    pub k0: Vec<f64>,
}

/// Highest frequency and most points of `--bode`.
const BODE_MAX_HZ: f64 = 10_000.0;
const BODE_MAX_POINTS: usize = 100_000;

fn parse_bode(s: &str) -> Result<(f64, f64, usize), String> {
    let parts: Vec<&str> = s.split(':').collect();
    let [lo, hi, n] = parts.as_slice() else {
        return Err(format!("expected FMIN:FMAX:N, got '{s}'"));
    };
    let lo: f64 = lo
        .trim()
        .parse()
        .map_err(|_| format!("'{lo}' is not a number"))?;
    let hi: f64 = hi
        .trim()
        .parse()
        .map_err(|_| format!("'{hi}' is not a number"))?;
    let n: usize = n
        .trim()
        .parse()
        .map_err(|_| format!("'{n}' is not a count"))?;
    // Beyond 10 kHz a Bode plot of a shaper for modes of at most 500 Hz shows nothing new,
    // and a range near f64::MAX overflows its own steps.
    if !((0.0..BODE_MAX_HZ).contains(&lo)
        && hi > lo
        && hi <= BODE_MAX_HZ
        && (2..=BODE_MAX_POINTS).contains(&n))
    {
        return Err(format!(
            "need 0 ≤ FMIN < FMAX ≤ {BODE_MAX_HZ} Hz and 2 ≤ N ≤ {BODE_MAX_POINTS}, got '{s}'"
        ));
    }
    Ok((lo, hi, n))
}

/// One mode the chain is designed for, as natural frequency and damping ratio.
#[derive(Debug, Serialize)]
pub struct ModeReport {
    freq_hz: f64,
    damping: f64,
    k0: f64,
}

#[derive(Debug, Serialize)]
struct BandReport {
    freq_hz: f64,
    lo_hz: Option<f64>,
    hi_hz: Option<f64>,
}

#[derive(Debug, Serialize)]
struct BodePoint {
    f_hz: f64,
    mag: f64,
    phase_deg: f64,
}

#[derive(Debug, Serialize)]
struct Report {
    #[serde(rename = "type")]
    kind: ShaperType,
    modes: Vec<ModeReport>,
    /// With --type auto: each mode's type and why.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    auto: Vec<AutoPick>,
    impulses: Vec<Impulse>,
    duration_s: f64,
    tolerance: f64,
    insensitivity_band: Vec<BandReport>,
    #[serde(skip_serializing_if = "Option::is_none")]
    bode: Option<Vec<BodePoint>>,
}

/// One mode's pick under --type auto.
#[derive(Debug, Serialize)]
struct AutoPick {
    kind: ShaperKind,
    within_pct: f64,
    covers: bool,
    bands: Vec<Band>,
}

/// The bound of --within, %: a map that unsure is no map.
const WITHIN_MAX_PCT: f64 = 100.0;
const WITHIN_DEFAULT_PCT: f64 = 5.0;

/// One value per frequency, or one for all.
fn per_mode(values: &[f64], count: usize, what: &str) -> Result<Vec<Option<f64>>, Failure> {
    match (values, values.len()) {
        ([], _) => Ok(vec![None; count]),
        (&[v], _) => Ok(vec![Some(v); count]),
        (_, n) if n == count => Ok(values.iter().copied().map(Some).collect()),
        (_, n) => Err(bad_input(anyhow!(
            "--{what} has {n} values for {count} frequencies (give one, or one per frequency)"
        ))),
    }
}

/// The modes `--freq` gives, each with its damping (`--damping` ζ or `--k0`), checked.
pub fn mode_dampings(args: &ModeArgs) -> Result<Vec<(f64, Damping)>, Failure> {
    let count = args.freq.len();
    if count > MAX_CHAIN_MODES {
        return Err(bad_input(anyhow!(
            "--freq has {count} frequencies: a chain has at most {MAX_CHAIN_MODES} modes"
        )));
    }
    let zetas = per_mode(&args.damping, count, "damping")?;
    let k0s = per_mode(&args.k0, count, "k0")?;
    Ok(args
        .freq
        .iter()
        .zip(zetas.iter().zip(&k0s))
        .map(|(&f, damping)| match damping {
            (_, &Some(k0)) => (f, Damping::K0(k0)),
            (zeta, None) => (f, Damping::Zeta(zeta.unwrap_or(0.0))),
        })
        .collect())
}

/// A chain the given modes cannot make, as `--freq`'s error.
pub fn freq_failure(e: ScheduleError) -> Failure {
    match e {
        ScheduleError::Shaper { mode, source } => {
            bad_input(anyhow!("--freq: mode {mode}: {source}"))
        }
        ScheduleError::Chain(e) => bad_input(anyhow!("--freq: {e}")),
        other => bad_input(anyhow!("--freq: {other}")),
    }
}

/// Designs one shaper of `kind` per mode and chains them; also returns each mode as natural
/// frequency and damping ratio.
pub fn design_chain(
    kind: ShaperKind,
    args: &ModeArgs,
    tolerance: f64,
) -> Result<(Shaper, Vec<ModeReport>), Failure> {
    if !(tolerance > 0.0 && tolerance < 1.0) {
        return Err(bad_input(anyhow!(
            "--tolerance must be in (0, 1), got {tolerance}"
        )));
    }
    let dampings = mode_dampings(args)?;
    let chain = chain_of_dampings(kind, &dampings, tolerance).map_err(freq_failure)?;
    let modes = dampings
        .iter()
        .map(|&(f, damping)| {
            let (freq_hz, zeta) = match damping {
                Damping::Zeta(z) => (f, z),
                Damping::K0(k0) => {
                    let z = zeta_from_k0(k0);
                    (f / (1.0 - z * z).sqrt(), z)
                }
            };
            ModeReport {
                freq_hz,
                damping: zeta,
                k0: k0_from_zeta(zeta),
            }
        })
        .collect();
    Ok((chain, modes))
}

/// --type auto: the modes as any type gives them, then per mode the shortest type whose band
/// covers its --within, chained.
fn design_auto(args: &ShaperArgs) -> Result<(Shaper, Vec<ModeReport>, Vec<AutoPick>), Failure> {
    let (_, modes) = design_chain(ShaperKind::Zv, &args.modes, args.tolerance)?;
    let within = per_mode(&args.within, modes.len(), "within")?;
    let mut picks = Vec::with_capacity(modes.len());
    for (m, w) in modes.iter().zip(within) {
        let within_pct = w.unwrap_or(WITHIN_DEFAULT_PCT);
        if !(0.0..=WITHIN_MAX_PCT).contains(&within_pct) {
            return Err(bad_input(anyhow!(
                "--within must be within 0–{WITHIN_MAX_PCT} %, got {within_pct}"
            )));
        }
        let (kind, covers, bands) = pick(
            m.freq_hz,
            m.damping,
            within_pct / 100.0,
            args.tolerance,
            args.tolerance,
        );
        picks.push(AutoPick {
            kind,
            within_pct,
            covers,
            bands,
        });
    }
    let typed: Vec<(ShaperKind, f64, Damping)> = modes
        .iter()
        .zip(&picks)
        .map(|(m, p)| (p.kind, m.freq_hz, Damping::Zeta(m.damping)))
        .collect();
    let chain =
        chain_typed(&typed, args.tolerance).map_err(|e| bad_input(anyhow!("--freq: {e}")))?;
    Ok((chain, modes, picks))
}

pub fn run(args: &ShaperArgs) -> Result<(), Failure> {
    if args.modes.freq.is_empty() {
        return Err(bad_input(anyhow!(
            "the following required argument was not provided: --freq <FREQ>..."
        )));
    }
    let (chain, modes, auto) = match args.kind {
        ShaperType::Fixed(kind) => {
            if !args.within.is_empty() {
                return Err(bad_input(anyhow!("--within is for --type auto")));
            }
            let (chain, modes) = design_chain(kind, &args.modes, args.tolerance)?;
            (chain, modes, Vec::new())
        }
        ShaperType::Auto => design_auto(args)?,
    };
    let insensitivity_band = modes
        .iter()
        .map(|m| {
            let band = chain.insensitivity_band(m.freq_hz, m.damping, args.tolerance);
            BandReport {
                freq_hz: m.freq_hz,
                lo_hz: band.map(|b| b.0),
                hi_hz: band.map(|b| b.1),
            }
        })
        .collect();
    let bode = args.bode.map(|(lo, hi, n)| {
        (0..n)
            .map(|k| {
                let f = lo + (hi - lo) * k as f64 / (n - 1) as f64;
                let h = chain.response(f);
                BodePoint {
                    f_hz: f,
                    mag: h.norm(),
                    phase_deg: h.arg().to_degrees(),
                }
            })
            .collect()
    });
    let report = Report {
        kind: args.kind,
        modes,
        auto,
        impulses: chain.impulses().to_vec(),
        duration_s: chain.duration(),
        tolerance: args.tolerance,
        insensitivity_band,
        bode,
    };
    emit(&if args.json {
        json(&report)?
    } else {
        render(&report)
    })
}

fn render(r: &Report) -> String {
    let modes: Vec<String> = r
        .modes
        .iter()
        .map(|m| format!("{:.4} Hz (ζ {:.4}, k0 {:.4})", m.freq_hz, m.damping, m.k0))
        .collect();
    let mut out = format!(
        "{} {} for {}\n\n",
        r.kind.to_string().to_uppercase(),
        if r.modes.len() > 1 { "chain" } else { "shaper" },
        modes.join(", ")
    );
    for (k, p) in r.auto.iter().enumerate() {
        let bands: Vec<String> = p
            .bands
            .iter()
            .map(|b| match b.band_pct {
                Some([lo, hi]) => format!("{} −{lo:.1}…+{hi:.1} %", b.kind),
                None => format!("{} none", b.kind),
            })
            .collect();
        out += &format!(
            "mode {}: {} {} ±{:.1} % ({})\n",
            k + 1,
            p.kind,
            if p.covers {
                "covers"
            } else {
                "is the widest; none covers"
            },
            p.within_pct,
            bands.join(", ")
        );
    }
    if !r.auto.is_empty() {
        out += "\n";
    }
    let mut impulses = Table::new(["#", "t (s)", "a"]);
    for (i, imp) in r.impulses.iter().enumerate() {
        impulses.row([
            (i + 1).to_string(),
            format!("{:.6}", imp.t),
            format!("{:.6}", imp.a),
        ]);
    }
    out += &impulses.render();
    out += &format!("\ntime penalty: {:.4} s\n", r.duration_s);
    out += &format!(
        "insensitivity band (residual vibration ≤ {:.0} %):\n",
        r.tolerance * 100.0
    );
    for b in &r.insensitivity_band {
        out += &match (b.lo_hz, b.hi_hz) {
            (Some(lo), Some(hi)) => format!(
                "  {:.4} Hz: {lo:.4}–{hi:.4} Hz ({:+.1} % / {:+.1} %)\n",
                b.freq_hz,
                100.0 * (lo / b.freq_hz - 1.0),
                100.0 * (hi / b.freq_hz - 1.0)
            ),
            _ => format!(
                "  {:.4} Hz: none (the chain does not reach it)\n",
                b.freq_hz
            ),
        };
    }
    if let Some(bode) = &r.bode {
        out += "\n";
        let mut t = Table::new(["f (Hz)", "|H|", "dB", "phase (°)"]);
        for p in bode {
            t.row([
                format!("{:.4}", p.f_hz),
                format!("{:.6}", p.mag),
                format!("{:.1}", 20.0 * p.mag.max(1e-12).log10()),
                format!("{:.1}", p.phase_deg),
            ]);
        }
        out += &t.render();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        #![proptest_config(crate::testing::proptest_cases(300))]

        /// `--bode` from outside: never a panic, and what it accepts gives finite frequencies.
        #[test]
        fn bode_ranges_are_bounded(
            text in "[-+0-9.eE:naifNIF ]{0,30}",
            lo in proptest::num::f64::ANY, hi in proptest::num::f64::ANY, n in 0usize..1_000_000,
        ) {
            for s in [text, format!("{lo}:{hi}:{n}")] {
                if let Ok((lo, hi, n)) = parse_bode(&s) {
                    proptest::prop_assert!((0.0..hi).contains(&lo) && hi <= BODE_MAX_HZ);
                    proptest::prop_assert!((2..=BODE_MAX_POINTS).contains(&n));
                    let last = lo + (hi - lo) * (n - 1) as f64 / (n - 1) as f64;
                    proptest::prop_assert!(last.is_finite());
                }
            }
        }
    }
}
