//! The appendix figure (paper Fig. 10) and the trace CSV of a maneuver.

use crate::maneuver::TraceSample;
use crate::plot::{Panel, Series, draw_panels};
use std::io::Write;
use std::path::Path;

/// Reads one 3-vector out of a trace sample.
type Field<'a> = &'a dyn Fn(&TraceSample) -> [f64; 3];

/// Legend names of the x, y and h series (the legend has always written them after a space).
const XYH: [&str; 3] = [" x", " y", " h"];

/// The observed (solid) and target (dashed) series of three axes named `names`, one colour
/// per axis; a target is labelled "`name` target".
fn axis_series(
    trace: &[TraceSample],
    names: [&str; 3],
    observed: Field<'_>,
    target: Field<'_>,
) -> Vec<Series> {
    let mut out = Vec::new();
    for (axis, name) in names.iter().enumerate() {
        out.push(Series {
            label: (*name).to_string(),
            colour: axis,
            dashed: false,
            points: trace.iter().map(|s| (s.time, observed(s)[axis])).collect(),
        });
        out.push(Series {
            label: format!("{name} target"),
            colour: axis,
            dashed: true,
            points: trace.iter().map(|s| (s.time, target(s)[axis])).collect(),
        });
    }
    out
}

/// The speed of each motor, one colour per motor.
fn motor_series(trace: &[TraceSample]) -> Vec<Series> {
    (0..4)
        .map(|motor| Series {
            label: format!("motor {}", motor + 1),
            colour: motor,
            dashed: false,
            points: trace.iter().map(|s| (s.time, s.rotor_rpm[motor])).collect(),
        })
        .collect()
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
pub fn appendix_figure(
    path: &Path,
    title: &str,
    trace: &[TraceSample],
) -> Result<(), crate::output::OutputError> {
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
            axis_series(trace, XYH, &|s| s.position, &|s| s.position_target),
        ),
        panel(
            "Orientation",
            "deg",
            axis_series(trace, ["roll", "pitch", "yaw"], &|s| s.euler_deg, &|s| {
                s.euler_target_deg
            }),
        ),
        panel(
            "Velocity",
            "m/s",
            axis_series(trace, XYH, &|s| s.velocity, &|s| s.velocity_target),
        ),
        panel(
            "Body rates",
            "deg/s",
            axis_series(trace, ["p", "q", "r"], &|s| s.body_rates_deg, &|s| {
                s.body_rates_target_deg
            }),
        ),
        panel(
            "Acceleration",
            "m/s^2",
            axis_series(trace, XYH, &|s| s.acceleration, &|s| s.acceleration_target),
        ),
        panel("Motor RPM", "rpm", motor_series(trace)),
        panel("Energy", "J", energy),
    ];
    draw_panels(path, title, &panels, 2, (640, 300))
}

/// Writes the trace as CSV with a header row.
pub fn write_trace_csv(
    path: &Path,
    trace: &[TraceSample],
) -> Result<(), crate::output::OutputError> {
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
