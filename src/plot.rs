//! PNG plots (plotters, with the DejaVu Sans font shipped in `assets/` so text
//! renders the same on every machine, no system fonts needed).

use anyhow::{Context, Result};
use hhma_agents::mission::EpisodeResult;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

/// Registers the bundled font under the family name plotters asks for.
pub fn fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let font: &'static [u8] = include_bytes!("../assets/DejaVuSans.ttf");
        // Registration fails only for a corrupt font, which include_bytes! rules out.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, font);
    });
}

const UUV_COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(23, 190, 207),
    RGBColor(188, 189, 34),
    RGBColor(140, 86, 75),
];

/// Top view (x–y) and side view (x–z) of every UUV path, the USV tracks, the
/// target, the sonar detections and where the target was found.
pub fn trajectory(ep: &EpisodeResult, lo: [f64; 3], hi: [f64; 3], file: &Path) -> Result<()> {
    fonts();
    let root = BitMapBackend::new(file, (1400, 720)).into_drawing_area();
    root.fill(&WHITE)?;
    let outcome = if ep.success {
        format!(
            "found by {} at {:.0} s",
            ep.found_by.as_deref().unwrap_or("?"),
            ep.time
        )
    } else {
        format!("not found in {:.0} s", ep.time)
    };
    let root = root.titled(
        &format!("planner {} · seed {} · {outcome}", ep.planner, ep.seed),
        ("sans-serif", 24),
    )?;
    let (top, side) = root.split_horizontally(700);
    let n_uuv = ep.trace.first().map_or(0, |s| s.uuvs.len());
    let target = ep.trace.last().map(|s| s.target).unwrap_or([0.0; 3]);
    for (area, vertical, label) in [(top, 1usize, "y (m)"), (side, 2usize, "z (m)")] {
        let yr = if vertical == 1 {
            lo[1]..hi[1]
        } else {
            lo[2]..hi[2]
        };
        let mut chart = ChartBuilder::on(&area)
            .margin(15)
            .caption(
                if vertical == 1 {
                    "top view"
                } else {
                    "side view"
                },
                ("sans-serif", 20),
            )
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(lo[0]..hi[0], yr)?;
        chart
            .configure_mesh()
            .x_desc("x (m)")
            .y_desc(label)
            .light_line_style(WHITE.mix(0.0))
            .draw()?;
        for u in 0..n_uuv {
            let colour = UUV_COLOURS[u % UUV_COLOURS.len()];
            let pts = ep
                .trace
                .iter()
                .map(|s| (s.uuvs[u].pose[0], s.uuvs[u].pose[vertical]));
            chart
                .draw_series(LineSeries::new(pts, colour.stroke_width(2)))?
                .label(format!("f{}/uuv{}", u / 3, u % 3 + 1))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
        }
        if vertical == 1 {
            let n_usv = ep.trace.first().map_or(0, |s| s.usvs.len());
            for f in 0..n_usv {
                let pts = ep.trace.iter().map(|s| (s.usvs[f][0], s.usvs[f][1]));
                chart
                    .draw_series(LineSeries::new(pts, BLACK.mix(0.6).stroke_width(1)))?
                    .label(format!("f{f}/usv"))
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.6)));
            }
        }
        let det = ep
            .detections
            .iter()
            .map(|(_, p)| Circle::new((p[0], p[vertical]), 2, RGBColor(255, 127, 14).filled()));
        chart
            .draw_series(det)?
            .label("sonar detections")
            .legend(|(x, y)| Circle::new((x + 10, y), 3, RGBColor(255, 127, 14).filled()));
        chart
            .draw_series(std::iter::once(Cross::new(
                (target[0], target[vertical]),
                9,
                RED.stroke_width(3),
            )))?
            .label("target")
            .legend(|(x, y)| Cross::new((x + 10, y), 6, RED.stroke_width(2)));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
    }
    root.present()
        .with_context(|| format!("writing {}", file.display()))?;
    Ok(())
}
