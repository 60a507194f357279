//! The grid figure: a run's occupancy grid over the world's true grid, each true cell coloured
//! by what the map says of it ([`crate::grid::Verdict`]): the disagreements stand out.

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use plotters::prelude::*;

use crate::grid::{GridScores, OccupancyGrid, Verdict, verdicts};

use super::register_font;

/// Each verdict's colour and legend, in the legend's order.
const KEY: [(Verdict, RGBColor, &str); 7] = [
    (Verdict::Wall, RGBColor(20, 20, 20), "wall, mapped"),
    (Verdict::Free, RGBColor(255, 255, 255), "free, mapped"),
    (Verdict::FalseWall, RGBColor(220, 30, 30), "false wall"),
    (Verdict::MissedWall, RGBColor(40, 90, 230), "missed wall"),
    (Verdict::FalseFree, RGBColor(255, 150, 0), "false free"),
    (Verdict::UnseenWall, RGBColor(150, 150, 150), "wall never reached"),
    (Verdict::Unknown, RGBColor(215, 215, 215), "unknown"),
];

/// The legend's height, px.
const LEGEND: u32 = 64;

/// Writes the figure of `map` over `truth` to `path`, titled with `title` and the scores.
pub fn grid_figure(
    map: &OccupancyGrid,
    truth: &OccupancyGrid,
    scores: &GridScores,
    title: &str,
    path: &Path,
) -> Result<()> {
    register_font();
    let v = verdicts(map, truth, scores.tolerance);
    let (w, h) = (truth.width, truth.height);
    // Cells of at least 2 px, the figure at least 900 px wide where that fits in 4000.
    let scale = (900 / w.max(1)).clamp(2, (4000 / w.max(h).max(1)).max(1));
    let (pw, ph) = ((w * scale).max(900), h * scale + LEGEND);
    let root = BitMapBackend::new(path, (pw, ph)).into_drawing_area();
    let draw = || -> std::result::Result<(), Box<dyn std::error::Error + '_>> {
        root.fill(&WHITE)?;
        let font = ("sans-serif", 15).into_font();
        root.draw(&Text::new(
            format!(
                "{title}: F1 {:.3} (precision {:.3}, recall {:.3} within {} m), false free {:.2}%, coverage {:.1}%",
                scores.f1,
                scores.precision,
                scores.recall,
                scores.tolerance,
                100.0 * scores.false_free,
                100.0 * scores.coverage
            ),
            (8, 6),
            font.clone(),
        ))?;
        let mut x = 8;
        for (_, colour, label) in KEY {
            root.draw(&Rectangle::new(
                [(x, 32), (x + 16, 48)],
                ShapeStyle::from(&colour).filled(),
            ))?;
            root.draw(&Rectangle::new([(x, 32), (x + 16, 48)], BLACK))?;
            root.draw(&Text::new(label, (x + 22, 32), font.clone()))?;
            x += 28 + 7 * label.len() as i32;
        }
        let colour = |verdict: Verdict| {
            KEY.iter()
                .find(|(k, _, _)| *k == verdict)
                .map_or(BLACK, |(_, c, _)| *c)
        };
        for j in 0..h {
            for i in 0..w {
                let c = colour(v[(j * w + i) as usize]);
                // Row 0 (the lowest y) at the bottom.
                let (x0, y0) = ((i * scale) as i32, (LEGEND + (h - 1 - j) * scale) as i32);
                for dy in 0..scale as i32 {
                    for dx in 0..scale as i32 {
                        root.draw_pixel((x0 + dx, y0 + dy), &c)?;
                    }
                }
            }
        }
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| anyhow!("{e}"))
        .with_context(|| format!("drawing {}", path.display()))
}
