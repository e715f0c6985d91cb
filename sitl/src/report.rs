//! What the `sitl` command prints of a flight: its text lines and its JSON (maneuvers,
//! crossings, missions and the links they flew over).

use crate::crossing::LegReport;
use crate::link::LinkSpec;
use crate::maneuver::ManeuverResult;
use serde_json::json;
use std::path::Path;

/// Prints what the link of a mission went through; the same as JSON.
pub fn print_mission_link(
    link: &LinkSpec,
    lockstep: &crate::link::LockstepCounters,
    firmware: &crate::mission::FirmwareRecord,
    tlog: &Path,
) -> serde_json::Value {
    println!(
        "  MAVLink link: {} lockstep ticks ({} lost, {} late, {} duplicated), {} telemetry frames, {} range requests ({} resent), tlog {}",
        lockstep.ticks,
        lockstep.lost,
        lockstep.late,
        lockstep.duplicated,
        lockstep.telemetry_frames,
        firmware.ranges.requests,
        firmware.ranges.resent,
        tlog.display()
    );
    println!(
        "  dropped: {} frames refused and {} bytes skipped from the firmware, {} and {} from the ground station, {} of its frames not forwarded (not a ground-station message) and {} datagrams from other addresses; firmware errors_comm {}, {} commands unanswered, {} HIL frames from other senders and {} HIL time jumps refused",
        lockstep.rejected_frames,
        lockstep.skipped_bytes,
        lockstep.gcs_rejected_frames,
        lockstep.gcs_skipped_bytes,
        lockstep.gcs_refused_messages,
        lockstep.gcs_foreign_datagrams,
        firmware.link.comm_errors(),
        firmware.link.commands_dropped,
        firmware.lockstep.foreign_input,
        firmware.lockstep.time_jumps
    );
    json!({
        "kind": link_name(link),
        "ticks": lockstep.ticks,
        "lost": lockstep.lost,
        "late": lockstep.late,
        "duplicated": lockstep.duplicated,
        "telemetry_frames": lockstep.telemetry_frames,
        "gcs_frames": lockstep.gcs_frames,
        "range_requests": firmware.ranges.requests,
        "range_requests_resent": firmware.ranges.resent,
        "firmware_tx_dropped": firmware.link.tx_dropped,
        "firmware_status_dropped": firmware.link.status_dropped,
        "firmware_commands_dropped": firmware.link.commands_dropped,
        "firmware_comm_errors": firmware.link.comm_errors(),
        "rejected_frames": lockstep.rejected_frames,
        "skipped_bytes": lockstep.skipped_bytes,
        "gcs_rejected_frames": lockstep.gcs_rejected_frames,
        "gcs_skipped_bytes": lockstep.gcs_skipped_bytes,
        "gcs_refused_messages": lockstep.gcs_refused_messages,
        "gcs_foreign_datagrams": lockstep.gcs_foreign_datagrams,
        "firmware_hil_foreign_input": firmware.lockstep.foreign_input,
        "firmware_hil_time_jumps": firmware.lockstep.time_jumps,
    })
}

/// The name of a `--link` kind, as JSON reports it.
pub fn link_name(link: &LinkSpec) -> &'static str {
    match link {
        LinkSpec::Direct => "direct",
        LinkSpec::InProcess => "inproc",
        LinkSpec::Udp(_) => "udp",
        LinkSpec::Tcp(_) => "tcp",
        LinkSpec::Qemu => "qemu",
        LinkSpec::Serial { .. } => "serial",
    }
}

/// A maneuver's figures as JSON.
pub fn maneuver_json(r: &ManeuverResult) -> serde_json::Value {
    json!({
        "medium": r.medium.name(),
        "from": r.from,
        "target": r.target,
        "settled": r.settled,
        "settling_time_s": r.settling_time_s,
        "overshoot_pct": r.overshoot_pct,
        "final_position": r.final_position,
        "energy_j": r.energy_j,
        "rotor_rpm": r.rotor_rpm,
        "max_tilt_deg": r.max_tilt_deg,
        "max_attitude_error_deg": r.max_attitude_error_deg,
        "max_position_error_m": r.max_position_error_m,
        "trajectory_duration_s": r.trajectory_duration_s,
        "sim_time_s": r.sim_time_s,
        "real_time_factor": r.real_time_factor,
        "non_finite": r.non_finite,
    })
}

/// Prints what a maneuver's link went through (lockstep and injected faults).
pub fn print_link_report(l: &crate::link::LockstepCounters, f: &crate::link::FaultCounters) {
    println!(
        "  link: {} ticks, {} resent, {} late, {} duplicated answers, {} + {} frames refused (firmware + ground station); faults: {} of {} + {} packets lost, {} duplicated, {} reordered, {} corrupted, {} delayed",
        l.ticks,
        l.lost,
        l.late,
        l.duplicated,
        l.rejected_frames,
        l.gcs_rejected_frames,
        f.lost,
        f.packets_out,
        f.packets_in,
        f.duplicated,
        f.reordered,
        f.corrupted,
        f.delayed
    );
}

/// The lockstep and fault counters of a maneuver's link as JSON.
pub fn link_json(
    l: &crate::link::LockstepCounters,
    f: &crate::link::FaultCounters,
) -> serde_json::Value {
    json!({
        "ticks": l.ticks,
        "resent": l.lost,
        "late": l.late,
        "duplicated_answers": l.duplicated,
        "telemetry_frames": l.telemetry_frames,
        "rejected_frames": l.rejected_frames,
        "skipped_bytes": l.skipped_bytes,
        "gcs_rejected_frames": l.gcs_rejected_frames,
        "gcs_skipped_bytes": l.gcs_skipped_bytes,
        "faults": {
            "packets_out": f.packets_out,
            "packets_in": f.packets_in,
            "lost": f.lost,
            "duplicated": f.duplicated,
            "reordered": f.reordered,
            "corrupted": f.corrupted,
            "delayed": f.delayed,
        },
    })
}

/// Prints a maneuver's figures.
pub fn print_maneuver(r: &ManeuverResult) {
    println!(
        "{} maneuver ({:.2}, {:.2}, {:.2}) -> ({:.2}, {:.2}, {:.2}): {} in {:.2} s, overshoot {:.2} %, energy {:.1} J, max tilt {:.1} deg",
        r.medium.name(),
        r.from[0],
        r.from[1],
        r.from[2],
        r.target[0],
        r.target[1],
        r.target[2],
        if r.settled {
            "settled (2 % criterion)"
        } else {
            "NOT settled"
        },
        r.settling_time_s,
        r.overshoot_pct,
        r.energy_j,
        r.max_tilt_deg
    );
    println!(
        "  final position ({:.3}, {:.3}, {:.3}) m, rotors {:.0} {:.0} {:.0} {:.0} rpm, estimator error <= {:.2} deg / {:.3} m, {:.0}x real time",
        r.final_position[0],
        r.final_position[1],
        r.final_position[2],
        r.rotor_rpm[0],
        r.rotor_rpm[1],
        r.rotor_rpm[2],
        r.rotor_rpm[3],
        r.max_attitude_error_deg,
        r.max_position_error_m,
        r.real_time_factor
    );
}

/// One crossing leg's figures as JSON.
pub fn leg_json(l: &LegReport) -> serde_json::Value {
    json!({
        "direction": l.direction,
        "max_height_error_m": l.max_height_error_m,
        "max_tilt_deg": l.max_tilt_deg,
        "max_horizontal_error_m": l.max_horizontal_error_m,
        "max_buoyancy_step_n": l.max_buoyancy_step_n,
        "max_drag_step_n": l.max_drag_step_n,
        "max_thrust_step_n": l.max_thrust_step_n,
        "reached": l.reached,
        "duration_s": l.duration_s,
        "energy_j": l.energy_j,
    })
}
