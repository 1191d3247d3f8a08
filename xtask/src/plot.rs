//! Line charts as PNG for the reproduction reports (plotters into a buffer, `image` encodes).
use std::path::Path;

use plotters::prelude::*;

/// The bundled font (`xtask/fonts/`, DejaVu Sans: its licence beside it), so that the plots
/// need no system fontconfig.
const SANS: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");

/// Registers [`SANS`] as plotters' "sans-serif", once.
fn register_font() -> Result<(), String> {
    static DONE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    DONE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, SANS)
            .map_err(|_| "the bundled font does not parse".to_string())
    })
    .clone()
}

/// One named series of (x, y) points.
pub struct Series {
    /// Legend label.
    pub name: String,
    /// Points.
    pub points: Vec<(f64, f64)>,
}

/// Draws the series as lines with markers; `log_y` uses a logarithmic y axis.
pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    log_y: bool,
) -> Result<(), String> {
    register_font()?;
    let (w, h) = (900u32, 560u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    // A log axis is drawn as log10(y) on a linear axis, labelled with 10^v.
    let logged: Vec<Series>;
    let series = if log_y {
        logged = series
            .iter()
            .map(|s| Series {
                name: s.name.clone(),
                points: s
                    .points
                    .iter()
                    .filter(|p| p.1 > 0.0)
                    .map(|&(x, y)| (x, y.log10()))
                    .collect(),
            })
            .collect();
        &logged[..]
    } else {
        series
    };
    let ylab = move |v: f64| if log_y { tick(10f64.powf(v)) } else { tick(v) };
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let pts = series.iter().flat_map(|s| s.points.iter());
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for &(x, y) in pts {
            x0 = x0.min(x);
            x1 = x1.max(x);
            if y.is_finite() {
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
        if x0 >= x1 {
            x1 = x0 + 1.0;
        }
        if y0 >= y1 {
            y1 = y0 + 1.0;
        }
        let mut b = ChartBuilder::on(&root);
        b.caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70);
        let colors = [
            RED,
            BLUE,
            GREEN,
            MAGENTA,
            CYAN,
            BLACK,
            RGBColor(255, 140, 0),
            RGBColor(140, 86, 75),
            RGBColor(128, 128, 128),
            RGBColor(128, 128, 0),
        ];
        macro_rules! draw {
            ($chart:expr) => {{
                let mut chart = $chart;
                chart
                    .configure_mesh()
                    .x_desc(x_label)
                    .y_desc(y_label)
                    .y_label_formatter(&|v: &f64| ylab(*v))
                    .x_label_formatter(&|v: &f64| tick(*v))
                    .draw()
                    .map_err(|e| e.to_string())?;
                for (i, s) in series.iter().enumerate() {
                    let c = colors[i % colors.len()];
                    // earlier series drawn wider, so identical later ones stay visible on top
                    // (up to six series; beyond, every line is thin and has its own colour)
                    let width = if s.points.len() > 100 {
                        1
                    } else if series.len() > 6 {
                        2
                    } else {
                        2 + 2 * (series.len() - 1 - i) as u32
                    };
                    chart
                        .draw_series(LineSeries::new(
                            s.points.iter().copied(),
                            c.stroke_width(width),
                        ))
                        .map_err(|e| e.to_string())?
                        .label(s.name.clone())
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                        });
                    if s.points.len() <= 100 {
                        chart
                            .draw_series(s.points.iter().map(|&p| Circle::new(p, 3, c.filled())))
                            .map_err(|e| e.to_string())?;
                    }
                }
                chart
                    .configure_series_labels()
                    .border_style(BLACK)
                    .background_style(WHITE.mix(0.9))
                    .draw()
                    .map_err(|e| e.to_string())?;
            }};
        }
        let pad = 0.05 * (y1 - y0);
        draw!(
            b.build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
                .map_err(|e| e.to_string())?
        );
        root.present().map_err(|e| e.to_string())?;
    }
    let img = image::RgbImage::from_raw(w, h, buf).ok_or("plot buffer size")?;
    img.save(path)
        .map_err(|e| format!("{}: {e}", path.display()))
}

/// A short tick label: three significant digits, scientific notation for very small or
/// large magnitudes.
fn tick(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e5).contains(&a) {
        format!("{v:.2e}")
    } else if a >= 100.0 || a == 0.0 {
        format!("{v:.0}")
    } else {
        let digits = (2 - a.log10().floor() as i32).clamp(0, 6) as usize;
        format!("{v:.digits$}")
    }
}
