//! The report's figures: the Fig. 8-like energy bars and the Fig. 9-like prediction scatter
//! plots, PNG drawn with the shared bundled font.

use std::path::Path;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use sitl::plot::{FONT_FAMILY, PALETTE, ensure_font};

use super::{ColumnStats, EnergyTable, PredictionPoint, SCENARIOS};
use crate::campaign::stats::{MeanSe, Regression};

/// A PNG being drawn.
type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
/// A chart of one PNG with both axes continuous.
type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The bars of each scenario group of Fig. 8, in order.
const BAR_NAMES: [&str; 4] = [
    "hybrid graph",
    "hybrid executed",
    "single-medium graph",
    "single-medium executed",
];
/// Width of one scenario group of Fig. 8 on its x axis (a bar is 0.9 wide).
const GROUP_WIDTH: f64 = 5.0;

/// Colour of a vehicle class in the figures: hybrid, single-medium.
fn class_colour(hybrid: bool) -> RGBColor {
    PALETTE[if hybrid { 0 } else { 1 }]
}

/// Fig. 8-like grouped bar chart with standard-error bars.
pub(super) fn draw_energy_bars(path: &Path, table: &EnergyTable) -> crate::error::Result<()> {
    ensure_font();
    let top = energy_axis_top(table);
    let root = BitMapBackend::new(path, (960, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "Energy, mean and standard error (failures at {:.3e} J)",
                table.failure_energy_j
            ),
            (FONT_FAMILY, 22),
        )
        .margin(12)
        .x_label_area_size(34)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..GROUP_WIDTH * SCENARIOS.len() as f64, 0.0..top)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_label_formatter(&|_| String::new())
        .y_desc("energy, J")
        .y_label_formatter(&|v| format!("{v:.2e}"))
        .label_style((FONT_FAMILY, 13))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    for (bar, name) in BAR_NAMES.iter().enumerate() {
        draw_bar_series(&mut chart, table, bar, name)?;
    }
    label_scenarios(&root, &chart)?;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperMiddle)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT_FAMILY, 12))
        .draw()?;
    root.present()?;
    Ok(())
}

/// The value of bar `bar` ([`BAR_NAMES`]) of scenario `scenario`.
fn bar_value(table: &EnergyTable, scenario: usize, bar: usize) -> Option<MeanSe> {
    let pair = table.bars.get(scenario)?.get(bar / 2)?;
    if bar.is_multiple_of(2) {
        pair.graph_j
    } else {
        pair.actual_j
    }
}

/// Top of the energy axis: the highest bar with its error bar, and room above for the
/// legend (1 J without a bar).
fn energy_axis_top(table: &EnergyTable) -> f64 {
    let mut top: f64 = 0.0;
    for scenario in 0..SCENARIOS.len() {
        for bar in 0..BAR_NAMES.len() {
            if let Some(m) = bar_value(table, scenario, bar) {
                top = top.max(m.mean + m.standard_error.unwrap_or(0.0));
            }
        }
    }
    if top.is_finite() && top > 0.0 {
        top * 1.45
    } else {
        1.0
    }
}

/// Bar `bar` of every scenario group, with its legend entry and standard-error whiskers;
/// graph bars are pale, executed ones solid.
fn draw_bar_series(
    chart: &mut Chart<'_, '_>,
    table: &EnergyTable,
    bar: usize,
    name: &str,
) -> crate::error::Result<()> {
    let colour = class_colour(bar < 2);
    let style = if bar.is_multiple_of(2) {
        colour.mix(0.4).filled()
    } else {
        colour.filled()
    };
    let rectangles: Vec<Rectangle<(f64, f64)>> = (0..SCENARIOS.len())
        .filter_map(|scenario| {
            let m = bar_value(table, scenario, bar)?;
            let x0 = scenario as f64 * GROUP_WIDTH + 0.5 + bar as f64;
            Some(Rectangle::new([(x0, 0.0), (x0 + 0.9, m.mean)], style))
        })
        .collect();
    chart
        .draw_series(rectangles)?
        .label(name)
        .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], style));
    let whiskers: Vec<PathElement<(f64, f64)>> = (0..SCENARIOS.len())
        .filter_map(|scenario| {
            let m = bar_value(table, scenario, bar)?;
            let se = m.standard_error?;
            let x = scenario as f64 * GROUP_WIDTH + 0.95 + bar as f64;
            Some(PathElement::new(
                vec![(x, m.mean - se), (x, m.mean + se)],
                BLACK.stroke_width(2),
            ))
        })
        .collect();
    chart.draw_series(whiskers)?;
    Ok(())
}

/// The scenario names under the x axis, centred on their groups.
fn label_scenarios(root: &Area<'_>, chart: &Chart<'_, '_>) -> crate::error::Result<()> {
    let label_style =
        TextStyle::from((FONT_FAMILY, 16).into_font()).pos(Pos::new(HPos::Center, VPos::Top));
    for (i, name) in SCENARIOS.iter().enumerate() {
        let (x, y) = chart.backend_coord(&((i as f64 + 0.5) * GROUP_WIDTH, 0.0));
        root.draw(&Text::new(*name, (x, y + 8), label_style.clone()))?;
    }
    Ok(())
}

/// One panel of Fig. 9: the quantity on its x axis.
struct PredictionAxis {
    /// End of the panel's caption.
    title: &'static str,
    /// Label of the x axis.
    x_label: &'static str,
    /// The x value of a point.
    pick: fn(&PredictionPoint) -> f64,
    /// The column's regression on that x.
    regression: fn(&ColumnStats) -> Option<Regression>,
}

/// The two panels of Fig. 9, left to right.
const PREDICTION_AXES: [PredictionAxis; 2] = [
    PredictionAxis {
        title: "vs speed increase",
        x_label: "speed increase over column median, %",
        pick: |p| p.speed_increase_pct,
        regression: |c| c.against_speed,
    },
    PredictionAxis {
        title: "vs trajectory length",
        x_label: "trajectory length, m",
        pick: |p| p.length_m,
        regression: |c| c.against_length,
    },
];

/// Fig. 9-like scatter plots of the relative prediction difference with regression lines.
pub(super) fn draw_prediction(path: &Path, columns: &[ColumnStats]) -> crate::error::Result<()> {
    ensure_font();
    let root = BitMapBackend::new(path, (1200, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let panels = root.split_evenly((1, 2));
    for (area, axis) in panels.iter().zip(&PREDICTION_AXES) {
        draw_prediction_panel(area, columns, axis)?;
    }
    root.present()?;
    Ok(())
}

/// The x and y ranges `(x0, x1, y0, y1)` of every column's finite points on `pick`'s x axis;
/// a unit box when there is none.
fn prediction_extent(
    columns: &[ColumnStats],
    pick: fn(&PredictionPoint) -> f64,
) -> (f64, f64, f64, f64) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in columns.iter().flat_map(|c| &c.points) {
        let (x, y) = (pick(p), p.relative_difference_pct);
        if x.is_finite() && y.is_finite() {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, -1.0, 1.0);
    }
    (x0, x1, y0, y1)
}

/// One panel of Fig. 9: each column's points on `axis` and its regression line.
fn draw_prediction_panel(
    area: &Area<'_>,
    columns: &[ColumnStats],
    axis: &PredictionAxis,
) -> crate::error::Result<()> {
    let pick = axis.pick;
    let (x0, x1, y0, y1) = prediction_extent(columns, pick);
    let (xpad, ypad) = (((x1 - x0) * 0.05).max(1e-3), ((y1 - y0) * 0.08).max(1e-3));
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("relative prediction difference {}", axis.title),
            (FONT_FAMILY, 18),
        )
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(60)
        .build_cartesian_2d(x0 - xpad..x1 + xpad, y0 - ypad..y1 + ypad)?;
    chart
        .configure_mesh()
        .x_desc(axis.x_label)
        .y_desc("(graph - executed) / executed, %")
        .label_style((FONT_FAMILY, 13))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    for (i, column) in columns.iter().enumerate() {
        let colour = PALETTE[i % PALETTE.len()];
        let dots: Vec<Circle<(f64, f64), i32>> = column
            .points
            .iter()
            .map(|p| (pick(p), p.relative_difference_pct))
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|xy| Circle::new(xy, 3, colour.filled()))
            .collect();
        chart
            .draw_series(dots)?
            .label(column.column.label)
            .legend(move |(x, y)| Circle::new((x + 7, y), 4, colour.filled()));
        if let Some(r) = (axis.regression)(column) {
            let line = [x0 - xpad, x1 + xpad].map(|x| (x, r.intercept + r.slope * x));
            chart.draw_series(LineSeries::new(line, colour.stroke_width(2)))?;
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT_FAMILY, 12))
        .draw()?;
    Ok(())
}
