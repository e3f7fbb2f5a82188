//! PNG figures in the spirit of the paper's Fig. 4 (safety and efficiency per method
//! and vehicle count) and Fig. 5 (negotiation rounds by group size).

use std::path::Path;

use plotters::prelude::*;
use thiserror::Error;

use crate::grid::Method;
use crate::summary::{Cell, Summary};

/// A figure could not be drawn or written.
#[derive(Debug, Error)]
#[error("drawing {path}: {message}")]
pub struct FigureError {
    /// The PNG being written.
    pub path: String,
    /// What the plotting backend said.
    pub message: String,
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(214, 39, 40),
    RGBColor(255, 127, 14),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(127, 127, 127),
];

fn color(method: Method) -> RGBColor {
    PALETTE[Method::ALL.iter().position(|m| *m == method).unwrap_or(0)]
}

/// A cell's (low, high) whisker, when it has one.
type Whisker = fn(&Cell) -> Option<(f64, f64)>;

/// One panel: a value per (method, vehicle count), drawn as a line per method.
struct Panel<'a> {
    title: &'a str,
    y_label: &'a str,
    value: fn(&Cell) -> Option<f64>,
    /// Optional (low, high) whisker.
    range: Option<Whisker>,
}

/// Writes `fig4_safety_efficiency.png` and `fig5_rounds.png` into `dir`.
pub fn draw_all(summary: &Summary, dir: &Path) -> Result<Vec<String>, FigureError> {
    let fig4 = dir.join("fig4_safety_efficiency.png");
    let fig5 = dir.join("fig5_rounds.png");
    draw_fig4(summary, &fig4).map_err(|e| FigureError {
        path: fig4.display().to_string(),
        message: e.to_string(),
    })?;
    draw_fig5(summary, &fig5).map_err(|e| FigureError {
        path: fig5.display().to_string(),
        message: e.to_string(),
    })?;
    Ok(vec![fig4.display().to_string(), fig5.display().to_string()])
}

type DrawResult = Result<(), Box<dyn std::error::Error>>;

fn methods_of(summary: &Summary) -> Vec<Method> {
    let mut methods: Vec<Method> = Vec::new();
    for c in &summary.cells {
        if !methods.contains(&c.method) {
            methods.push(c.method);
        }
    }
    methods
}

fn draw_fig4(summary: &Summary, path: &Path) -> DrawResult {
    let panels = [
        Panel {
            title: "(a) Collision rate",
            y_label: "collision episodes (%)",
            value: |c| c.collision_rate.map(|r| 100.0 * r),
            range: None,
        },
        Panel {
            title: "(b) PET of conflicting pairs (median, p5-max of episode minima)",
            y_label: "PET (s)",
            value: |c| c.pet.map(|p| p.median),
            range: Some(|c| c.pet.map(|p| (p.p5, c.min_pet.map_or(p.median, |m| m.max)))),
        },
        Panel {
            title: "(c) Average speed",
            y_label: "speed (m/s)",
            value: |c| c.mean_speed.map(|s| s.mean),
            range: Some(|c| c.mean_speed.map(|s| (s.min, s.max))),
        },
        Panel {
            title: "(d) Delay",
            y_label: "delay (s)",
            value: |c| c.mean_delay.map(|s| s.mean),
            range: Some(|c| c.mean_delay.map(|s| (s.min, s.max))),
        },
    ];
    let root = BitMapBackend::new(path, (1400, 1000)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((2, 2));
    let methods = methods_of(summary);
    let counts: Vec<usize> = {
        let mut c: Vec<usize> = summary.cells.iter().map(|c| c.vehicles).collect();
        c.sort();
        c.dedup();
        c
    };
    let x_max = counts.last().copied().unwrap_or(1) as f64 + 1.0;
    for (area, panel) in areas.iter().zip(&panels) {
        let mut values: Vec<f64> = summary.cells.iter().filter_map(panel.value).collect();
        if let Some(range) = panel.range {
            values.extend(
                summary
                    .cells
                    .iter()
                    .filter_map(range)
                    .flat_map(|(a, b)| [a, b]),
            );
        }
        let y_max = values.iter().copied().fold(0.0_f64, f64::max).max(1e-3) * 1.15;
        // Negative PETs (both vehicles in the zone at once) must stay visible.
        let y_min = values.iter().copied().fold(0.0_f64, f64::min) * 1.15;
        let mut chart = ChartBuilder::on(area)
            .caption(panel.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..x_max, y_min..y_max)?;
        chart
            .configure_mesh()
            .x_desc("vehicles")
            .y_desc(panel.y_label)
            .x_labels(counts.len() + 2)
            .x_label_formatter(&|x| {
                if counts.contains(&(x.round() as usize)) {
                    format!("{x:.0}")
                } else {
                    String::new()
                }
            })
            .draw()?;
        for (k, &method) in methods.iter().enumerate() {
            let style = color(method);
            // Offset methods a little so whiskers do not overlap.
            let offset = (k as f64 - (methods.len() as f64 - 1.0) / 2.0) * 0.12;
            let points: Vec<(f64, f64)> = summary
                .cells
                .iter()
                .filter(|c| c.method == method)
                .filter_map(|c| (panel.value)(c).map(|v| (c.vehicles as f64 + offset, v)))
                .collect();
            chart
                .draw_series(LineSeries::new(points.clone(), style.stroke_width(2)))?
                .label(method.label())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], style.stroke_width(2))
                });
            chart.draw_series(points.iter().map(|&p| Circle::new(p, 5, style.filled())))?;
            if let Some(range) = panel.range {
                for c in summary.cells.iter().filter(|c| c.method == method) {
                    if let Some((lo, hi)) = range(c) {
                        let x = c.vehicles as f64 + offset;
                        chart.draw_series(std::iter::once(PathElement::new(
                            vec![(x, lo), (x, hi)],
                            style,
                        )))?;
                    }
                }
            }
        }
        chart
            .configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE.mix(0.8))
            .draw()?;
    }
    root.present()?;
    Ok(())
}

fn draw_fig5(summary: &Summary, path: &Path) -> DrawResult {
    let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let rows: Vec<_> = summary
        .rounds
        .iter()
        .filter(|r| r.level == "intra")
        .collect();
    let size_max = rows.iter().map(|r| r.group_size).max().unwrap_or(1) as f64 + 1.0;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Intra-group negotiation rounds by group size (mean, min-max)",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..size_max, 0.0..22.0)?;
    chart
        .configure_mesh()
        .x_desc("vehicles in the group")
        .y_desc("rounds (cap 21)")
        .draw()?;
    let methods = methods_of(summary);
    for (k, &method) in methods.iter().enumerate() {
        let style = color(method);
        let offset = (k as f64 - (methods.len() as f64 - 1.0) / 2.0) * 0.12;
        let mine: Vec<_> = rows.iter().filter(|r| r.method == method).collect();
        if mine.is_empty() {
            continue;
        }
        let points: Vec<(f64, f64)> = mine
            .iter()
            .map(|r| (r.group_size as f64 + offset, r.rounds.mean))
            .collect();
        chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 5, style.filled())))?
            .label(method.label())
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, style.filled()));
        for r in &mine {
            let x = r.group_size as f64 + offset;
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(x, r.rounds.min), (x, r.rounds.max)],
                style,
            )))?;
        }
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .draw()?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::{EpisodeRecord, GroupRounds, PairPet};
    use crate::summary::summarize;
    use v2x_core::modes::Mode;

    #[test]
    fn draws_both_figures() {
        let episodes: Vec<EpisodeRecord> = [("ivd", true), ("iign", false)]
            .iter()
            .flat_map(|&(method, collision)| {
                [2usize, 4].into_iter().map(move |n| {
                    let mut e = EpisodeRecord::failed(method, n, 0, String::new(), 1.0);
                    e.failure = None;
                    e.collision = collision;
                    e.pets = vec![PairPet {
                        first: "a".into(),
                        second: "b".into(),
                        pet: 1.5 + n as f64,
                    }];
                    e.min_pet = Some(1.5 + n as f64);
                    e.mean_speed = Some(8.0);
                    e.mean_delay = Some(0.5 * n as f64);
                    e.rounds = vec![GroupRounds {
                        size: n,
                        rounds: n as u32 - 1,
                        level: "intra".into(),
                        fallback: false,
                    }];
                    e
                })
            })
            .collect();
        let summary = summarize(
            &[Method::Mode(Mode::Ivd), Method::Mode(Mode::Iign)],
            &episodes,
        );
        let dir = std::env::temp_dir().join(format!("v2x-figures-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let files = draw_all(&summary, &dir).unwrap();
        for f in files {
            let bytes = std::fs::read(&f).unwrap();
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{f} is a PNG");
            assert!(
                bytes.len() > 10_000,
                "{f} has content ({} bytes)",
                bytes.len()
            );
        }
        if std::env::var_os("V2X_KEEP_FIGURES").is_none() {
            std::fs::remove_dir_all(&dir).unwrap();
        }
    }
}
