//! Figures (SVG or PNG by extension, through plotters): the paper's Fig. 6 (curves coloured
//! by class), Fig. 7 (the distance matrix as a heat map, rows grouped by class, with a colour
//! bar) and Fig. 8 (precision–recall of several methods). Text is drawn with a TrueType font
//! found on the system (DejaVu, Liberation, ... or `WDD_FONT=/path/font.ttf`).

use crate::retrieval::DistanceMatrix;
use plotters::prelude::*;
use std::path::Path;

/// Why a figure could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// No usable font.
    #[error("no TrueType font found for the figure's text: set WDD_FONT=/path/to/font.ttf or install fonts-dejavu-core")]
    NoFont,
    /// The extension is neither .svg nor .png.
    #[error("{0}: figures are .svg or .png")]
    Format(String),
    /// Drawing or writing failed.
    #[error("drawing {path}: {msg}")]
    Draw {
        /// Output.
        path: String,
        /// Backend message.
        msg: String,
    },
    /// Nothing to draw.
    #[error("nothing to plot: {0}")]
    Empty(String),
    /// The output file cannot be created.
    #[error("cannot create {path}: {source}")]
    Create {
        /// Output.
        path: String,
        /// Cause (shown in the message, not repeated as a source).
        #[source]
        source: std::io::Error,
    },
}

const FONT_PATHS: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/liberation/LiberationSans-Regular.ttf",
    "/System/Library/Fonts/Supplemental/Arial.ttf",
    "C:\\Windows\\Fonts\\arial.ttf",
];

fn ensure_font() -> Result<(), PlotError> {
    static DONE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        let candidates = std::env::var("WDD_FONT")
            .ok()
            .into_iter()
            .chain(FONT_PATHS.iter().map(|s| s.to_string()));
        for p in candidates {
            if let Ok(bytes) = std::fs::read(&p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        false
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::NoFont)
    }
}

/// A categorical palette (Tableau 10), cycled.
pub fn class_color(i: usize) -> RGBColor {
    const P: [(u8, u8, u8); 10] = [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ];
    let (r, g, b) = P[i % P.len()];
    RGBColor(r, g, b)
}

fn draw_err(path: &Path, e: impl std::fmt::Display) -> PlotError {
    PlotError::Draw {
        path: path.display().to_string(),
        msg: e.to_string(),
    }
}

/// Runs a drawing body on an SVG or PNG backend chosen by the path's extension.
macro_rules! with_backend {
    ($path:expr, $size:expr, |$root:ident| $body:block) => {{
        ensure_font()?;
        let path: &Path = $path;
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        if !matches!(ext.as_deref(), Some("svg" | "png")) {
            return Err(PlotError::Format(path.display().to_string()));
        }
        // The backends report an unwritable path as a debug dump: try the file first.
        std::fs::File::create(path).map_err(|source| PlotError::Create {
            path: path.display().to_string(),
            source,
        })?;
        let result: Result<(), String> = match ext.as_deref() {
            Some("svg") => {
                let $root = SVGBackend::new(path, $size).into_drawing_area();
                (|| -> Result<(), String> {
                    $body;
                    $root.present().map_err(|e| e.to_string())
                })()
            }
            Some("png") => {
                let $root = BitMapBackend::new(path, $size).into_drawing_area();
                (|| -> Result<(), String> {
                    $body;
                    $root.present().map_err(|e| e.to_string())
                })()
            }
            _ => return Err(PlotError::Format(path.display().to_string())),
        };
        result.map_err(|e| draw_err(path, e))
    }};
}

/// One curve to draw: its class and points.
pub struct Series<'a> {
    /// Legend group.
    pub class: &'a str,
    /// x values.
    pub x: &'a [f64],
    /// y values.
    pub y: &'a [f64],
}

fn bounds<'a>(series: impl Iterator<Item = &'a [f64]>) -> (f64, f64) {
    let (lo, hi) = series
        .flat_map(|s| s.iter().copied())
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.02).max(1e-9);
    (lo - pad, hi + pad)
}

/// Line chart with one series per item, coloured (and legended) by class.
pub fn lines(
    path: &Path,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    series: &[Series],
    yrange: Option<(f64, f64)>,
) -> Result<(), PlotError> {
    if series.is_empty() {
        return Err(PlotError::Empty(path.display().to_string()));
    }
    let mut classes: Vec<&str> = Vec::new();
    for s in series {
        if !classes.contains(&s.class) {
            classes.push(s.class);
        }
    }
    let (x0, x1) = bounds(series.iter().map(|s| s.x));
    let (y0, y1) = yrange.unwrap_or_else(|| bounds(series.iter().map(|s| s.y)));
    with_backend!(path, (1000, 700), |root| {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 26))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc(xlabel)
            .y_desc(ylabel)
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .draw()
            .map_err(|e| e.to_string())?;
        let mut labelled = vec![false; classes.len()];
        for s in series {
            let ci = classes.iter().position(|c| *c == s.class).unwrap();
            let color = class_color(ci);
            let pts: Vec<(f64, f64)> = s.x.iter().copied().zip(s.y.iter().copied()).collect();
            let drawn = chart
                .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                .map_err(|e| e.to_string())?;
            if !labelled[ci] {
                labelled[ci] = true;
                drawn.label(s.class).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
                });
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(|e| e.to_string())?;
    })
}

/// Colour of a distance: black (0) through white (the mean) to red (the maximum), as the
/// paper's Fig. 7.
fn heat(v: f64, mean: f64, max: f64) -> RGBColor {
    if v <= mean {
        let t = if mean > 0.0 {
            (v / mean).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let c = (255.0 * t) as u8;
        RGBColor(c, c, c)
    } else {
        let t = if max > mean {
            ((v - mean) / (max - mean)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let c = (255.0 * (1.0 - t)) as u8;
        RGBColor(255, c, c)
    }
}

/// Heat map of a distance matrix with rows and columns grouped by class, class boundaries and
/// names, and a colour bar.
pub fn heatmap(
    path: &Path,
    title: &str,
    d: &DistanceMatrix,
    classes: &[String],
) -> Result<(), PlotError> {
    let n = d.n();
    if n == 0 {
        return Err(PlotError::Empty(path.display().to_string()));
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| (&classes[a], &d.labels[a]).cmp(&(&classes[b], &d.labels[b])));
    let off: Vec<f64> = (0..n)
        .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
        .map(|(i, j)| d.get(i, j))
        .collect();
    let mean = off.iter().sum::<f64>() / off.len().max(1) as f64;
    let max = off.iter().cloned().fold(0.0, f64::max);
    with_backend!(path, (1000, 860), |root| {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let (main, bar) = root.split_horizontally(880);
        let mut chart = ChartBuilder::on(&main)
            .caption(title, ("sans-serif", 24))
            .margin(10)
            .x_label_area_size(20)
            .y_label_area_size(150)
            .build_cartesian_2d(0f64..n as f64, n as f64..0f64)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_labels(0)
            .draw()
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(
                (0..n)
                    .flat_map(|r| (0..n).map(move |c| (r, c)))
                    .map(|(r, c)| {
                        let v = d.get(order[r], order[c]);
                        Rectangle::new(
                            [(c as f64, r as f64), (c as f64 + 1.0, r as f64 + 1.0)],
                            heat(v, mean, max).filled(),
                        )
                    }),
            )
            .map_err(|e| e.to_string())?;
        // Class blocks: boundaries and a label at each block's middle.
        let mut start = 0;
        while start < n {
            let c = &classes[order[start]];
            let mut end = start;
            while end < n && &classes[order[end]] == c {
                end += 1;
            }
            for b in [start as f64, end as f64] {
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(0.0, b), (n as f64, b)],
                        BLUE.stroke_width(1),
                    )))
                    .map_err(|e| e.to_string())?;
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(b, 0.0), (b, n as f64)],
                        BLUE.stroke_width(1),
                    )))
                    .map_err(|e| e.to_string())?;
            }
            let mid = (start + end) as f64 / 2.0;
            chart
                .draw_series(std::iter::once(Text::new(
                    c.clone(),
                    (-0.02 * n as f64 - 0.5, mid),
                    ("sans-serif", 14).into_font().color(&BLACK).pos(
                        plotters::style::text_anchor::Pos::new(
                            plotters::style::text_anchor::HPos::Right,
                            plotters::style::text_anchor::VPos::Center,
                        ),
                    ),
                )))
                .map_err(|e| e.to_string())?;
            start = end;
        }
        // Colour bar.
        let mut cb = ChartBuilder::on(&bar)
            .margin_top(50)
            .margin_bottom(30)
            .margin_right(10)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..1f64, 0f64..max.max(1e-12))
            .map_err(|e| e.to_string())?;
        cb.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc("distance")
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(|e| e.to_string())?;
        let steps = 200;
        cb.draw_series((0..steps).map(|i| {
            let (a, b) = (
                max * i as f64 / steps as f64,
                max * (i + 1) as f64 / steps as f64,
            );
            Rectangle::new(
                [(0.0, a), (1.0, b)],
                heat(0.5 * (a + b), mean, max).filled(),
            )
        }))
        .map_err(|e| e.to_string())?;
    })
}
