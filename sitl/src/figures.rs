//! The appendix figure (paper Fig. 10) and the trace CSV of a maneuver.

use crate::maneuver::TraceSample;
use crate::plot::{Panel, Series, draw_panels};
use std::io::Write;
use std::path::Path;

/// Reads one 3-vector out of a trace sample.
type Field<'a> = &'a dyn Fn(&TraceSample) -> [f64; 3];

fn axis_series(
    trace: &[TraceSample],
    label: &str,
    observed: Field<'_>,
    target: Option<Field<'_>>,
) -> Vec<Series> {
    let names = ["x", "y", "h"];
    let mut out = Vec::new();
    for (axis, name) in names.iter().enumerate() {
        out.push(Series {
            label: format!("{label} {name}"),
            colour: axis,
            dashed: false,
            points: trace.iter().map(|s| (s.time, observed(s)[axis])).collect(),
        });
        if let Some(target) = target {
            out.push(Series {
                label: format!("{label} {name} target"),
                colour: axis,
                dashed: true,
                points: trace.iter().map(|s| (s.time, target(s)[axis])).collect(),
            });
        }
    }
    out
}

fn panel(title: &str, y_label: &str, series: Vec<Series>) -> Panel {
    Panel {
        title: title.to_string(),
        x_label: "time (s)".to_string(),
        y_label: y_label.to_string(),
        series,
    }
}

/// Draws the seven panels of the appendix figure (position, orientation, velocity, body
/// rates, acceleration, motor RPM, energy; observed solid, target dashed) into `path`.
pub fn appendix_figure(path: &Path, title: &str, trace: &[TraceSample]) -> anyhow::Result<()> {
    let euler = |s: &TraceSample| s.euler_deg;
    let euler_t = |s: &TraceSample| s.euler_target_deg;
    let mut orientation = Vec::new();
    for (axis, name) in ["roll", "pitch", "yaw"].iter().enumerate() {
        orientation.push(Series {
            label: (*name).to_string(),
            colour: axis,
            dashed: false,
            points: trace.iter().map(|s| (s.time, euler(s)[axis])).collect(),
        });
        orientation.push(Series {
            label: format!("{name} target"),
            colour: axis,
            dashed: true,
            points: trace.iter().map(|s| (s.time, euler_t(s)[axis])).collect(),
        });
    }
    let mut rates = Vec::new();
    for (axis, name) in ["p", "q", "r"].iter().enumerate() {
        rates.push(Series {
            label: (*name).to_string(),
            colour: axis,
            dashed: false,
            points: trace
                .iter()
                .map(|s| (s.time, s.body_rates_deg[axis]))
                .collect(),
        });
        rates.push(Series {
            label: format!("{name} target"),
            colour: axis,
            dashed: true,
            points: trace
                .iter()
                .map(|s| (s.time, s.body_rates_target_deg[axis]))
                .collect(),
        });
    }
    let mut rpm = Vec::new();
    for motor in 0..4 {
        rpm.push(Series {
            label: format!("motor {}", motor + 1),
            colour: motor,
            dashed: false,
            points: trace.iter().map(|s| (s.time, s.rotor_rpm[motor])).collect(),
        });
    }
    let energy = vec![Series {
        label: "energy".to_string(),
        colour: 0,
        dashed: false,
        points: trace.iter().map(|s| (s.time, s.energy)).collect(),
    }];
    let panels = vec![
        panel(
            "Position",
            "m",
            axis_series(
                trace,
                "",
                &|s: &TraceSample| s.position,
                Some(&|s: &TraceSample| s.position_target),
            ),
        ),
        panel("Orientation", "deg", orientation),
        panel(
            "Velocity",
            "m/s",
            axis_series(
                trace,
                "",
                &|s: &TraceSample| s.velocity,
                Some(&|s: &TraceSample| s.velocity_target),
            ),
        ),
        panel("Body rates", "deg/s", rates),
        panel(
            "Acceleration",
            "m/s^2",
            axis_series(
                trace,
                "",
                &|s: &TraceSample| s.acceleration,
                Some(&|s: &TraceSample| s.acceleration_target),
            ),
        ),
        panel("Motor RPM", "rpm", rpm),
        panel("Energy", "J", energy),
    ];
    draw_panels(path, title, &panels, 2, (640, 300))
}

/// Writes the trace as CSV with a header row.
pub fn write_trace_csv(path: &Path, trace: &[TraceSample]) -> anyhow::Result<()> {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        out,
        "time_s,x,y,h,x_d,y_d,h_d,vx,vy,vh,vx_d,vy_d,vh_d,ax,ay,ah,ax_d,ay_d,ah_d,roll_deg,pitch_deg,yaw_deg,roll_d_deg,pitch_d_deg,yaw_d_deg,p_dps,q_dps,r_dps,p_d_dps,q_d_dps,r_d_dps,rpm1,rpm2,rpm3,rpm4,energy_j,power_w,x_est,y_est,h_est,attitude_error_deg"
    )?;
    for s in trace {
        let mut fields: Vec<f64> = vec![s.time];
        for v in [
            s.position,
            s.position_target,
            s.velocity,
            s.velocity_target,
            s.acceleration,
            s.acceleration_target,
            s.euler_deg,
            s.euler_target_deg,
            s.body_rates_deg,
            s.body_rates_target_deg,
        ] {
            fields.extend(v);
        }
        fields.extend(s.rotor_rpm);
        fields.extend([s.energy, s.power]);
        fields.extend(s.position_estimate);
        fields.push(s.attitude_error_deg);
        let line: Vec<String> = fields.iter().map(|v| format!("{v:.6}")).collect();
        writeln!(out, "{}", line.join(","))?;
    }
    out.flush()?;
    Ok(())
}
