//! Plain-text tables for the readable (non-JSON) reports.

/// Left-aligned columns separated by two spaces, with a header row.
pub struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    pub fn new<S: Into<String>>(header: impl IntoIterator<Item = S>) -> Self {
        Self {
            header: header.into_iter().map(Into::into).collect(),
            rows: Vec::new(),
        }
    }

    pub fn row<S: Into<String>>(&mut self, cells: impl IntoIterator<Item = S>) {
        self.rows.push(cells.into_iter().map(Into::into).collect());
    }

    pub fn render(&self) -> String {
        let columns = self.header.len();
        let width = |c: usize| {
            std::iter::once(&self.header)
                .chain(&self.rows)
                .filter_map(|r| r.get(c))
                .map(|s| s.chars().count())
                .max()
                .unwrap_or(0)
        };
        let widths: Vec<usize> = (0..columns).map(width).collect();
        let mut out = String::new();
        for row in std::iter::once(&self.header).chain(&self.rows) {
            let cells: Vec<String> = row
                .iter()
                .zip(&widths)
                .map(|(cell, w)| format!("{cell:<w$}"))
                .collect();
            out.push_str(cells.join("  ").trim_end());
            out.push('\n');
        }
        out
    }
}

/// The modes of a window, one row each.
pub fn modes(modes: &[quell::analysis::Mode]) -> String {
    let mut t = Table::new([
        "mode",
        "freq (Hz)",
        "damping ζ",
        "amplitude (m/s²)",
        "SNR (dB)",
    ]);
    for (i, m) in modes.iter().enumerate() {
        t.row([
            (i + 1).to_string(),
            format!("{:.4}", m.freq_hz),
            m.damping.map_or("–".into(), |z| format!("{z:.4}")),
            format!("{:.4}", m.amplitude),
            format!("{:.1}", m.snr_db),
        ]);
    }
    t.render()
}
