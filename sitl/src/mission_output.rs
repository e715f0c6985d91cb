//! The files of a mission's output folder: the true and estimated state as CSV, the cave as
//! PLY, the flown route over the cave slices and a 3D picture of the trajectory (paper Fig. 7).

use crate::cave::Cave;
use crate::mission::MissionRun;
use crate::plot::{FONT_FAMILY, ensure_font};
use plotters::prelude::*;
use std::io::Write;
use std::path::Path;

/// Writes `state.csv`, `cave.ply`, `route-slices.png` and `trajectory-3d.png` into `dir`.
pub fn write_all(dir: &Path, run: &MissionRun) -> Result<(), crate::output::OutputError> {
    write_state_csv(&dir.join("state.csv"), run)?;
    let mut ply = std::io::BufWriter::new(std::fs::File::create(dir.join("cave.ply"))?);
    run.scenario.cave.to_ply(&mut ply)?;
    ply.flush()?;
    let route: Vec<[f64; 3]> = run.trace.iter().map(|s| s.position).collect();
    run.scenario
        .cave
        .write_slices_png_with_route(&dir.join("route-slices.png"), &route)?;
    trajectory_3d(&dir.join("trajectory-3d.png"), run)?;
    Ok(())
}

fn write_state_csv(path: &Path, run: &MissionRun) -> Result<(), crate::output::OutputError> {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        out,
        "time_s,x,y,h,x_est,y_est,h_est,x_sp,y_sp,h_sp,speed_mps,power_w,energy_j,in_water"
    )?;
    for s in &run.trace {
        writeln!(
            out,
            "{:.3},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.2},{:.2},{}",
            s.time,
            s.position[0],
            s.position[1],
            s.position[2],
            s.estimate[0],
            s.estimate[1],
            s.estimate[2],
            s.setpoint[0],
            s.setpoint[1],
            s.setpoint[2],
            s.speed,
            s.power,
            s.energy,
            u8::from(s.in_water)
        )?;
    }
    out.flush()?;
    Ok(())
}

/// The flown trajectory in 3D through the cave's free voxels (h drawn upward as -h).
fn trajectory_3d(path: &Path, run: &MissionRun) -> Result<(), crate::output::OutputError> {
    ensure_font();
    let cave = &run.scenario.cave;
    let [nx, ny, nh] = cave.dims;
    let root = BitMapBackend::new(path, (1200, 900)).into_drawing_area();
    root.fill(&WHITE)?;
    let title = format!(
        "cave {} ({} problem, {} vehicle): {}",
        cave.seed,
        run.scenario.problem.name(),
        run.scenario.vehicle.name(),
        run.result.reason
    );
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT_FAMILY, 24))
        .margin(20)
        .build_cartesian_3d(0.0..nx as f64, -(nh as f64)..0.0, 0.0..ny as f64)?;
    chart.with_projection(|mut p| {
        p.pitch = 0.35;
        p.yaw = 0.6;
        p.scale = 0.9;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .label_style((FONT_FAMILY, 12))
        .draw()?;
    // The cave's walls: air grey, water blue.
    let (wall_air, wall_water) = walls(cave);
    chart.draw_series(
        wall_air
            .iter()
            .map(|&p| Circle::new(p, 1, RGBColor(170, 170, 170).filled())),
    )?;
    chart.draw_series(
        wall_water
            .iter()
            .map(|&p| Circle::new(p, 1, RGBColor(120, 170, 230).filled())),
    )?;
    let route: Vec<(f64, f64, f64)> = run
        .trace
        .iter()
        .map(|s| (s.position[0], -s.position[2], s.position[1]))
        .collect();
    chart.draw_series(LineSeries::new(
        route,
        ShapeStyle::from(&RGBColor(214, 39, 40)).stroke_width(3),
    ))?;
    let nodes: Vec<(f64, f64, f64)> = run
        .nodes
        .iter()
        .map(|n| (f64::from(n[0]), -f64::from(n[2]), f64::from(n[1])))
        .collect();
    chart.draw_series(nodes.iter().map(|&p| Circle::new(p, 3, BLACK.filled())))?;
    root.present()?;
    Ok(())
}

/// A 3D chart point of voxel `(i, j, k)`: x, h drawn upward, y.
type WallPoint = (f64, f64, f64);

/// The cave's walls, its free voxels next to rock, as chart points: those in air, those in
/// water.
fn walls(cave: &Cave) -> (Vec<WallPoint>, Vec<WallPoint>) {
    let [nx, ny, nh] = cave.dims;
    let mut wall_air = Vec::new();
    let mut wall_water = Vec::new();
    for k in 0..nh {
        for j in 0..ny {
            for i in 0..nx {
                if cave.is_obstacle_truth(i, j, k) || !next_to_rock(cave, i, j, k) {
                    continue;
                }
                let p = (i as f64, -(k as f64), j as f64);
                if (k as f64) > cave.water_level {
                    wall_water.push(p)
                } else {
                    wall_air.push(p)
                }
            }
        }
    }
    (wall_air, wall_water)
}

/// Whether a face neighbour of voxel `(i, j, k)` is rock (outside the grid counts as rock).
fn next_to_rock(cave: &Cave, i: usize, j: usize, k: usize) -> bool {
    [
        (1i64, 0i64, 0i64),
        (-1, 0, 0),
        (0, 1, 0),
        (0, -1, 0),
        (0, 0, 1),
        (0, 0, -1),
    ]
    .iter()
    .any(|(di, dj, dk)| {
        let (a, b, c) = (i as i64 + di, j as i64 + dj, k as i64 + dk);
        a < 0 || b < 0 || c < 0 || cave.is_obstacle_truth(a as usize, b as usize, c as usize)
    })
}
