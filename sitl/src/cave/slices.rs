//! PNG picture of a cave: horizontal (x-y) and vertical (x-h) slices of truth and prior.

use std::path::Path;
use std::sync::OnceLock;

use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};
use shared::Medium;

use super::Cave;

/// DejaVu Sans (Bitstream Vera licence, `assets/DejaVuSans-LICENSE.txt`).
const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
/// Family name the font is registered under.
const FONT_FAMILY: &str = "sans-serif";

const ROCK: RGBColor = RGBColor(60, 52, 45);
const AIR: RGBColor = RGBColor(250, 248, 240);
const WATER: RGBColor = RGBColor(140, 185, 235);
/// Rock in the truth that the prior map shows free (phantom gallery).
const PHANTOM_FREE: RGBColor = RGBColor(220, 40, 40);
/// Free in the truth but rock in the prior map (unknown passage).
const HIDDEN_FREE: RGBColor = RGBColor(255, 165, 0);
const WATER_LINE: RGBColor = RGBColor(0, 50, 200);
/// A route drawn over the slices.
const ROUTE: RGBColor = RGBColor(210, 0, 210);

/// Slices per column.
const ROWS: usize = 5;
/// Pixels around and between panels.
const PAD: i32 = 12;
/// Height of a panel's title line, px.
const TITLE: i32 = 18;
/// Height of the legend strip, px.
const LEGEND: i32 = 40;

fn font_registered() -> Result<(), crate::output::OutputError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok =
        *REGISTERED.get_or_init(|| register_font(FONT_FAMILY, FontStyle::Normal, FONT).is_ok());
    ok.then_some(()).ok_or(crate::output::OutputError::Font)
}

/// One slice: a title and a voxel lookup from panel cell (column, row) to `(i, j, k)`.
struct Slice {
    title: String,
    columns: usize,
    rows: usize,
    voxel: Box<dyn Fn(usize, usize) -> [usize; 3]>,
    water_line: Option<f64>,
    /// Voxel axes a route is projected on: (column, row).
    route_axes: [usize; 2],
}

impl Cave {
    /// Draws five horizontal slices (two in air, two in water, and the phantom-gallery layer)
    /// and five vertical x-h slices at evenly spaced y, rock dark, free air light, free water
    /// blue, the water line drawn on the vertical slices, and the voxels where the prior map
    /// differs from the truth in red (prior free, truly rock) or orange (prior rock, truly
    /// free). Writes a PNG to `path`.
    pub fn write_slices_png(&self, path: &Path) -> Result<(), crate::output::OutputError> {
        self.write_slices_png_with_route(path, &[])
    }

    /// [`Self::write_slices_png`] with `route` (voxel coordinates `[i, j, k]`, in order)
    /// drawn over every slice: projected on x-y in the horizontal slices and on x-h in the
    /// vertical ones. A route of fewer than two points draws the plain slices.
    pub fn write_slices_png_with_route(
        &self,
        path: &Path,
        route: &[[f64; 3]],
    ) -> Result<(), crate::output::OutputError> {
        font_registered()?;
        let [nx, ny, nh] = self.dims;
        let cell = (300 / nx).clamp(2, 8) as i32;
        let panel_w = nx as i32 * cell;
        let panel_h = ny.max(nh) as i32 * cell;
        let width = 2 * panel_w + 3 * PAD;
        let height = ROWS as i32 * (panel_h + TITLE + PAD) + PAD + LEGEND;
        let half = nh / 2;
        let layers: [usize; ROWS] = [
            half / 2,
            half - 1,
            half,
            half + half / 2,
            self.phantom_gallery_k,
        ];
        let left: Vec<Slice> = layers
            .iter()
            .enumerate()
            .map(|(n, &k)| Slice {
                title: format!(
                    "x-y at h = {k}{}",
                    if n == ROWS - 1 {
                        " (phantom gallery layer)".to_string()
                    } else {
                        format!(" ({})", self.medium_of(k).name())
                    }
                ),
                columns: nx,
                rows: ny,
                voxel: Box::new(move |i, j| [i, j, k]),
                water_line: None,
                route_axes: [0, 1],
            })
            .collect();
        let right: Vec<Slice> = (1..=ROWS)
            .map(|n| {
                let j = n * ny / (ROWS + 1);
                Slice {
                    title: format!("x-h at y = {j}"),
                    columns: nx,
                    rows: nh,
                    voxel: Box::new(move |i, k| [i, j, k]),
                    water_line: Some(self.water_level),
                    route_axes: [0, 2],
                }
            })
            .collect();

        let root = BitMapBackend::new(path, (width as u32, height as u32)).into_drawing_area();
        let draw_err = |e: DrawingAreaErrorKind<_>| {
            crate::output::OutputError::Draw(format!("{}: {e}", path.display()))
        };
        root.fill(&WHITE).map_err(draw_err)?;
        let title_style = (FONT_FAMILY, 14).into_font().color(&BLACK);
        for (column, slices) in [left, right].iter().enumerate() {
            let x0 = PAD + column as i32 * (panel_w + PAD);
            for (row, slice) in slices.iter().enumerate() {
                let y0 = PAD + row as i32 * (panel_h + TITLE + PAD);
                root.draw_text(&slice.title, &title_style, (x0, y0))
                    .map_err(draw_err)?;
                let top = y0 + TITLE;
                for r in 0..slice.rows {
                    for c in 0..slice.columns {
                        let [i, j, k] = (slice.voxel)(c, r);
                        let colour = self.voxel_colour(i, j, k);
                        let (px, py) = (x0 + c as i32 * cell, top + r as i32 * cell);
                        root.draw(&Rectangle::new(
                            [(px, py), (px + cell, py + cell)],
                            colour.filled(),
                        ))
                        .map_err(draw_err)?;
                    }
                }
                if let Some(level) = slice.water_line {
                    let y = top + ((level + 0.5) * cell as f64).round() as i32;
                    root.draw(&PathElement::new(
                        vec![(x0, y), (x0 + panel_w, y)],
                        WATER_LINE.stroke_width(2),
                    ))
                    .map_err(draw_err)?;
                }
                if route.len() >= 2 {
                    let [c, r] = slice.route_axes;
                    let centre = |x: f64| (x * f64::from(cell) + f64::from(cell) / 2.0).round();
                    let points: Vec<(i32, i32)> = route
                        .iter()
                        .map(|p| (x0 + centre(p[c]) as i32, top + centre(p[r]) as i32))
                        .collect();
                    root.draw(&PathElement::new(points, ROUTE.stroke_width(2)))
                        .map_err(draw_err)?;
                }
            }
        }
        let legend_y = height - LEGEND + 8;
        let entries = [
            (ROCK, "rock"),
            (AIR, "free air"),
            (WATER, "free water"),
            (PHANTOM_FREE, "prior free, truly rock"),
            (HIDDEN_FREE, "prior rock, truly free"),
        ];
        let mut x = PAD;
        for (colour, label) in entries {
            root.draw(&Rectangle::new(
                [(x, legend_y), (x + 14, legend_y + 14)],
                colour.filled(),
            ))
            .map_err(draw_err)?;
            root.draw(&Rectangle::new(
                [(x, legend_y), (x + 14, legend_y + 14)],
                BLACK.stroke_width(1),
            ))
            .map_err(draw_err)?;
            root.draw_text(label, &title_style, (x + 18, legend_y))
                .map_err(draw_err)?;
            x += 24 + 8 * label.len() as i32;
        }
        root.present().map_err(|e| {
            crate::output::OutputError::Draw(format!("writing {}: {e}", path.display()))
        })
    }

    fn voxel_colour(&self, i: usize, j: usize, k: usize) -> RGBColor {
        match (
            self.is_obstacle_truth(i, j, k),
            self.is_obstacle_prior(i, j, k),
        ) {
            (true, true) => ROCK,
            (true, false) => PHANTOM_FREE,
            (false, true) => HIDDEN_FREE,
            (false, false) => match self.medium_of(k) {
                Medium::Air => AIR,
                Medium::Water => WATER,
            },
        }
    }
}
