//! The report's figures, each one SVG drawn with plotters: the map's heatmaps, a move's
//! residual traces (raw against shaped) and its spectra with the chain's |H(f)|, and the
//! robustness sweep. Sizes are fixed in pixels; the page scales them to its width.
#![allow(
    clippy::indexing_slicing,
    reason = "per axis and per sample: rows and columns are counted here, axes come from a checked map"
)]

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::analysis::WindowAnalysis;
use crate::map::FrequencyMap;
use crate::shaping::Shaper;
use crate::workbench::raster::{self, Frame, Layer, Source};

/// A figure drawn: its file stem (for `--svg DIR`), its caption and its SVG text.
#[derive(Debug, Clone)]
pub struct Figure {
    pub name: String,
    pub caption: String,
    pub svg: String,
}

/// Why a figure could not be drawn (plotters' own error, as text).
#[derive(Debug, Clone, thiserror::Error)]
#[error("cannot draw the figure {name}: {message}")]
pub struct FigureError {
    pub name: String,
    pub message: String,
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
/// A curve to draw: its legend, its colour, its points.
type Curve<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);
type Drawn = Result<(), String>;

const FONT: &str = "sans-serif";
const RAW: RGBColor = RGBColor(0xd6, 0x4f, 0x2a);
const SHAPED: RGBColor = RGBColor(0x1f, 0x6f, 0xc9);
const RESPONSE: RGBColor = RGBColor(0x3a, 0x3a, 0x3a);
const GREY: RGBColor = RGBColor(0x88, 0x88, 0x88);

/// Draws into an SVG of `size` pixels with `draw`, named `name`.
fn svg(
    name: &str,
    caption: String,
    size: (u32, u32),
    draw: impl FnOnce(&Area<'_>) -> Drawn,
) -> Result<Figure, FigureError> {
    let mut text = String::new();
    let result = {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| e.to_string())
            .and_then(|()| draw(&root))
            .and_then(|()| root.present().map_err(|e| e.to_string()))
    };
    result.map_err(|message| FigureError {
        name: name.to_string(),
        message,
    })?;
    Ok(Figure {
        name: name.to_string(),
        caption,
        svg: text,
    })
}

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// The heat scale: the workbench's default theme's colours, blended between its stops.
#[derive(Debug, Clone)]
pub struct HeatScale(pub Vec<(u8, u8, u8)>);

impl HeatScale {
    /// The theme's heat colours, where they are RGB; else the dark theme's.
    pub fn of_theme(theme: &crate::workbench::theme::Theme) -> HeatScale {
        let rgb = |t: &crate::workbench::theme::Theme| -> Vec<(u8, u8, u8)> {
            t.heat
                .iter()
                .filter_map(|c| match c {
                    ratatui::style::Color::Rgb(r, g, b) => Some((*r, *g, *b)),
                    _ => None,
                })
                .collect()
        };
        let own = rgb(theme);
        if own.len() >= 2 {
            return HeatScale(own);
        }
        let dark = crate::workbench::theme::Theme::resolve(
            Some("dark"),
            crate::workbench::theme::Palette::TrueColor,
        );
        HeatScale(dark.map(|t| rgb(&t)).unwrap_or_default())
    }

    fn at(&self, t: f64) -> RGBColor {
        let stops = &self.0;
        if stops.is_empty() {
            return GREY;
        }
        let x = t.clamp(0.0, 1.0) * (stops.len() - 1) as f64;
        let i = (x.floor() as usize).min(stops.len() - 1);
        let j = (i + 1).min(stops.len() - 1);
        let f = x - i as f64;
        let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
        let (a, b) = (stops[i], stops[j]);
        RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
    }
}

/// Levels the heatmap's colours are rounded to: runs of one level in a row are drawn as one
/// rectangle, which keeps a heatmap's SVG under 100 KB.
const HEAT_LEVELS: f64 = 24.0;
/// Samples across the heatmap (and as many down).
const HEAT_SAMPLES: usize = 49;

/// A pose marked on the heatmap (A, B, C).
#[derive(Debug, Clone)]
pub struct Mark {
    pub label: String,
    pub pose_deg: [f64; 2],
}

/// One layer of the map over its two joints: the interpolated values the moves read, the
/// grid's nodes, the marks, a colour bar. `None` when the layer has no value anywhere (a
/// second mode no node found).
pub fn heatmap(
    map: &FrequencyMap,
    layer: Layer,
    mode: usize,
    joints: [&str; 2],
    marks: &[Mark],
    scale: &HeatScale,
) -> Result<Option<Figure>, FigureError> {
    let axes = &map.meta.axes_deg;
    let (Some(a0), Some(a1)) = (axes.first(), axes.get(1)) else {
        return Ok(None);
    };
    let axes2: [&[f64]; 2] = [a0, a1];
    let frame = Frame::of(axes2, HEAT_SAMPLES, HEAT_SAMPLES.div_ceil(2));
    let values = raster::sample(Source::Map(map), axes2, &frame, layer, mode);
    let Some((lo, hi)) = raster::range(&values) else {
        return Ok(None);
    };
    let span = (hi - lo).max(1e-12);
    let name = format!(
        "map-mode{}-{}",
        mode + 1,
        match layer {
            Layer::Frequency => "frequency",
            Layer::Damping => "damping",
            Layer::Snr => "snr",
            Layer::Uncertainty => "uncertainty",
        }
    );
    let caption = format!(
        "Map: {} over {} and {}, {}–{}",
        layer.title(mode),
        joints[0],
        joints[1],
        layer.label(lo),
        layer.label(hi)
    );
    let (cols, rows) = (frame.cols, 2 * frame.rows);
    let step = [
        (frame.hi[0] - frame.lo[0]) / (cols.max(2) - 1) as f64,
        (frame.hi[1] - frame.lo[1]) / (rows.max(2) - 1) as f64,
    ];
    let x_range = (frame.lo[0] - step[0] / 2.0)..(frame.hi[0] + step[0] / 2.0);
    let y_range = (frame.lo[1] - step[1] / 2.0)..(frame.hi[1] + step[1] / 2.0);
    let level = |v: f64| ((v - lo) / span * (HEAT_LEVELS - 1.0)).round();
    svg(&name, caption, (560, 440), |root| {
        let (plot, bar) = root.split_horizontally(470);
        let mut chart = ChartBuilder::on(&plot)
            .caption(layer.title(mode), (FONT, 16))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(44)
            .build_cartesian_2d(x_range.clone(), y_range.clone())
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(format!("{} (°)", joints[0]))
            .y_desc(format!("{} (°)", joints[1]))
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .label_style((FONT, 12))
            .draw()
            .map_err(err)?;
        // Row s runs from the top (joint 2 high); runs of one colour level are one rectangle.
        let mut cells = Vec::new();
        for s in 0..rows {
            let q2 = frame.q2(s);
            let mut c = 0;
            while c < cols {
                let here = values[s * cols + c].map(level);
                let mut end = c + 1;
                while end < cols && values[s * cols + end].map(level) == here {
                    end += 1;
                }
                if let Some(l) = here {
                    let colour = scale.at(l / (HEAT_LEVELS - 1.0));
                    cells.push(Rectangle::new(
                        [
                            (frame.q1(c) - step[0] / 2.0, q2 + step[1] / 2.0),
                            (frame.q1(end - 1) + step[0] / 2.0, q2 - step[1] / 2.0),
                        ],
                        colour.filled(),
                    ));
                }
                c = end;
            }
        }
        chart.draw_series(cells).map_err(err)?;
        let nodes: Vec<(f64, f64)> = a0
            .iter()
            .flat_map(|&q1| a1.iter().map(move |&q2| (q1, q2)))
            .collect();
        chart
            .draw_series(
                nodes
                    .iter()
                    .map(|&p| Cross::new(p, 4, BLACK.stroke_width(1))),
            )
            .map_err(err)?;
        chart
            .draw_series(marks.iter().map(|m| {
                let at = (m.pose_deg[0], m.pose_deg[1]);
                EmptyElement::at(at)
                    + Circle::new((0, 0), 6, WHITE.stroke_width(3))
                    + Circle::new((0, 0), 6, BLACK.stroke_width(1))
                    + Rectangle::new([(7, -19), (20, -3)], WHITE.mix(0.85).filled())
                    + Text::new(
                        m.label.clone(),
                        (9, -18),
                        (FONT, 15).into_font().color(&BLACK),
                    )
            }))
            .map_err(err)?;
        colour_bar(&bar, lo, hi, layer, scale)
    })
    .map(Some)
}

/// The colour bar beside a heatmap: the scale from `lo` (bottom) to `hi`, ticked at its ends
/// and quarters.
fn colour_bar(area: &Area<'_>, lo: f64, hi: f64, layer: Layer, scale: &HeatScale) -> Drawn {
    let mut chart = ChartBuilder::on(area)
        .margin_top(34)
        .margin_bottom(44)
        .margin_right(8)
        .y_label_area_size(46)
        .build_cartesian_2d(0.0..1.0, lo..hi.max(lo + 1e-9))
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(5)
        .y_label_formatter(&|v| layer.label(*v))
        .label_style((FONT, 11))
        .draw()
        .map_err(err)?;
    let n = 64;
    let span = (hi - lo).max(1e-12);
    chart
        .draw_series((0..n).map(|i| {
            let (a, b) = (
                lo + span * i as f64 / n as f64,
                lo + span * (i + 1) as f64 / n as f64,
            );
            Rectangle::new(
                [(0.0, a), (1.0, b)],
                scale.at(i as f64 / (n - 1) as f64).filled(),
            )
        }))
        .map_err(err)?;
    Ok(())
}

/// At most this many points per trace (a 4 s window at 200 Hz has 800).
const TRACE_POINTS: usize = 500;

/// One axis of a window about its mean, as (s after the command ended, m/s²), thinned.
fn trace(v: &[f64], fs: f64) -> Vec<(f64, f64)> {
    let finite: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    let mean = finite.iter().sum::<f64>() / finite.len().max(1) as f64;
    let every = v.len().div_ceil(TRACE_POINTS).max(1);
    v.iter()
        .enumerate()
        .step_by(every)
        .filter(|(_, x)| x.is_finite())
        .map(|(i, x)| (i as f64 / fs, x - mean))
        .collect()
}

/// A window to draw: its label, its axes, its sample rate.
pub struct Window<'a> {
    pub label: &'a str,
    pub axes: &'a [Vec<f64>; 3],
    pub sample_rate_hz: f64,
}

/// The residual after the command ended, on the axis the first window moves most on, each
/// window about its own mean: the raw move's against the shaped one's.
pub fn traces(name: &str, caption: String, windows: &[Window<'_>]) -> Result<Figure, FigureError> {
    let axis = windows
        .first()
        .map_or(0, |w| crate::method::moves::liveliest_axis(w.axes));
    let series: Vec<Curve<'_>> = windows
        .iter()
        .enumerate()
        .map(|(i, w)| {
            let colour = if windows.len() > 1 && i == 0 {
                RAW
            } else {
                SHAPED
            };
            (w.label, colour, trace(&w.axes[axis], w.sample_rate_hz))
        })
        .collect();
    let t_end = series
        .iter()
        .flat_map(|s| s.2.last().map(|p| p.0))
        .fold(0.1, f64::max);
    let a = series
        .iter()
        .flat_map(|s| s.2.iter().map(|p| p.1.abs()))
        .fold(1e-6, f64::max)
        * 1.1;
    svg(name, caption, (640, 300), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!("residual, IMU {} about its mean", ["x", "y", "z"][axis]),
                (FONT, 15),
            )
            .margin(8)
            .x_label_area_size(34)
            .y_label_area_size(52)
            .build_cartesian_2d(0.0..t_end, -a..a)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("s after the command ended")
            .y_desc("m/s²")
            .label_style((FONT, 12))
            .max_light_lines(0)
            .draw()
            .map_err(err)?;
        for (label, colour, points) in &series {
            line(&mut chart, points.iter().copied(), *colour, (1, 2), label)?;
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)
    })
}

/// A line through `points`, named in the legend by a short stroke of its colour; `widths`:
/// the line's and the legend stroke's, px.
fn line<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    points: impl IntoIterator<Item = (f64, f64)>,
    colour: RGBColor,
    widths: (u32, u32),
    label: &str,
) -> Drawn {
    chart
        .draw_series(LineSeries::new(points, colour.stroke_width(widths.0)))
        .map_err(err)?
        .label(label)
        .legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(widths.1))
        });
    Ok(())
}

fn legend<'a, DB: DrawingBackend + 'a, X: Ranged, Y: Ranged>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    at: SeriesLabelPosition,
) -> Drawn {
    chart
        .configure_series_labels()
        .position(at)
        .background_style(WHITE.mix(0.85))
        .border_style(GREY)
        .label_font((FONT, 12))
        .draw()
        .map_err(err)
}

/// The zoomed axis's end, Hz, unless a mode lies near or beyond it (as the workbench draws).
const ZOOM_HZ: f64 = 10.0;
/// How far a dB plot reaches below its top.
const DB_RANGE: f64 = 60.0;

/// A spectrum to draw: its label and its analysis.
pub struct Spectrum<'a> {
    pub label: &'a str,
    pub analysis: &'a WindowAnalysis,
}

/// The windows' amplitude spectra in dB (0 dB: the largest peak of them all), their modes
/// labelled, and the chain's |H(f)| in dB over them (0 dB: unshaped).
pub fn spectra(
    name: &str,
    caption: String,
    spectra: &[Spectrum<'_>],
    chain: Option<&Shaper>,
    band_hi_hz: f64,
) -> Result<Figure, FigureError> {
    let highest = spectra
        .iter()
        .flat_map(|s| s.analysis.modes.iter().map(|m| m.freq_hz))
        .fold(0.0, f64::max);
    let f_max = band_hi_hz.min(ZOOM_HZ.max(1.25 * highest));
    let top = spectra
        .iter()
        .flat_map(|s| s.analysis.spectrum.amplitude.iter().copied())
        .filter(|a| a.is_finite())
        .fold(1e-12, f64::max);
    let db = |a: f64| (20.0 * (a.max(1e-12) / top).log10()).max(-DB_RANGE);
    let curves: Vec<Curve<'_>> = spectra
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let colour = if spectra.len() > 1 && i == 0 {
                RAW
            } else {
                SHAPED
            };
            let sp = &s.analysis.spectrum;
            let points = sp
                .amplitude
                .iter()
                .enumerate()
                .map(|(k, &a)| (sp.freq(k), db(a)))
                .filter(|(f, _)| *f <= f_max)
                .collect();
            (s.label, colour, points)
        })
        .collect();
    svg(name, caption, (640, 320), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption("amplitude spectrum (dB below the largest peak)", (FONT, 15))
            .margin(8)
            .x_label_area_size(34)
            .y_label_area_size(46)
            .build_cartesian_2d(0.0..f_max, -DB_RANGE..6.0)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("Hz")
            .y_desc("dB")
            .label_style((FONT, 12))
            .max_light_lines(0)
            .draw()
            .map_err(err)?;
        for (label, colour, points) in &curves {
            line(&mut chart, points.iter().copied(), *colour, (2, 2), label)?;
        }
        if let Some(chain) = chain {
            let n = 200;
            let points = (0..=n).map(|i| {
                let f = f_max * i as f64 / n as f64;
                (
                    f,
                    (20.0 * chain.response(f).norm().max(1e-12).log10()).max(-DB_RANGE),
                )
            });
            line(&mut chart, points, RESPONSE, (1, 1), "|H(f)| of the chain")?;
        }
        for (s, (_, colour, _)) in spectra.iter().zip(&curves) {
            let peaks = s
                .analysis
                .modes
                .iter()
                .filter(|m| m.freq_hz <= f_max)
                .map(|m| {
                    let k = (m.freq_hz / s.analysis.spectrum.bin_hz).round() as usize;
                    let a = s.analysis.spectrum.amplitude.get(k).copied().unwrap_or(0.0);
                    EmptyElement::at((m.freq_hz, db(a)))
                        + TriangleMarker::new((0, 0), 4, colour.filled())
                        + Text::new(
                            format!("{:.2}", m.freq_hz),
                            (4, -16),
                            (FONT, 11).into_font().color(colour),
                        )
                });
            chart.draw_series(peaks).map_err(err)?;
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)
    })
}

/// One curve of the robustness sweep: a shaper type's mean reduction at each frequency error.
pub struct Sweep {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// Reduction against a deliberate error in the map's frequencies, one curve per shaper type.
pub fn robustness(sweeps: &[Sweep]) -> Result<Figure, FigureError> {
    let xs = sweeps.iter().flat_map(|s| s.points.iter().map(|p| p.0));
    let (x_lo, x_hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    });
    let (x_lo, x_hi) = if x_lo < x_hi {
        (x_lo, x_hi)
    } else {
        (-20.0, 20.0)
    };
    let y_lo = sweeps
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .fold(100.0, f64::min)
        .clamp(-100.0, 90.0);
    let colours = [
        RAW,
        SHAPED,
        RGBColor(0x2a, 0x9d, 0x5c),
        RGBColor(0x8e, 0x44, 0xad),
    ];
    svg(
        "robustness",
        "Robustness: mean reduction over A, B, C with the map's frequencies off on purpose".into(),
        (640, 320),
        |root| {
            let mut chart = ChartBuilder::on(root)
                .caption("reduction against frequency error", (FONT, 15))
                .margin(8)
                .x_label_area_size(34)
                .y_label_area_size(46)
                .build_cartesian_2d(x_lo..x_hi, (y_lo - 5.0).floor()..100.0)
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc("error in the map's frequencies (%)")
                .y_desc("reduction (%)")
                .label_style((FONT, 12))
                .max_light_lines(0)
                .draw()
                .map_err(err)?;
            for (i, s) in sweeps.iter().enumerate() {
                let colour = colours[i % colours.len()];
                line(
                    &mut chart,
                    s.points.iter().copied(),
                    colour,
                    (2, 2),
                    &s.label,
                )?;
                chart
                    .draw_series(s.points.iter().map(|&p| Circle::new(p, 3, colour.filled())))
                    .map_err(err)?;
            }
            legend(&mut chart, SeriesLabelPosition::LowerMiddle)
        },
    )
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]
    use super::*;

    #[test]
    fn the_heat_scale_runs_from_its_first_stop_to_its_last() {
        let s = HeatScale(vec![(0, 0, 0), (200, 100, 0)]);
        assert_eq!(s.at(0.0), RGBColor(0, 0, 0));
        assert_eq!(s.at(0.5), RGBColor(100, 50, 0));
        assert_eq!(s.at(1.0), RGBColor(200, 100, 0));
        assert_eq!(s.at(7.0), RGBColor(200, 100, 0));
        assert_eq!(HeatScale(vec![]).at(0.5), GREY);
    }

    #[test]
    fn a_trace_is_taken_about_its_mean_and_thinned() {
        let v: Vec<f64> = (0..1000)
            .map(|i| 10.0 + if i % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let t = trace(&v, 200.0);
        assert!(t.len() <= TRACE_POINTS);
        assert!(t.iter().all(|p| p.1.abs() <= 1.0 + 1e-9));
        assert_eq!(t[1].0, 2.0 / 200.0);
    }
}
