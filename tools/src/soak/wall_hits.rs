//! The soak's wall hits judged against the no-safe-action table of docs/reliability.md ("When
//! a wall hit is expected", the table of the second revision): a wall hit in a mission whose
//! faults include one of its windows is expected; every other wall hit is a failure of ours.
//!
//! The soak records the problem and the vehicle, not the medium the vehicle was in when a
//! window opened: for the hybrid vehicle the problem's medium stands in for it (a "proxy"
//! judgement, counted apart).

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use shared::Medium;
use sitl::faults::{Fault, ScheduledFault, Sensor, SensorTarget, Window};

/// The end reason of a mission that hit the cave wall (`firmware::outcome`'s words).
pub const COLLISION: &str = "collision";

/// Longest window with every sensor lost that the vehicle survives in air, s.
pub const ALL_SENSORS_AIR_S: f64 = 3.0;
/// Longest window with every sensor lost that the vehicle survives in water, s.
pub const ALL_SENSORS_WATER_S: f64 = 5.0;
/// Longest odometry loss with the IMU working that the vehicle survives in air, s.
pub const ODOMETRY_AIR_S: f64 = 3.0;
/// Longest IMU loss with a damaged rotor that the vehicle survives in air, s (rotor loss up to
/// [`ROTOR_LOSS_SURVIVED`]).
pub const IMU_WITH_DAMAGED_ROTOR_AIR_S: f64 = 3.0;
/// Largest rotor loss with which an IMU loss of up to [`IMU_WITH_HEAVILY_DAMAGED_ROTOR_S`] is
/// survived in both media.
pub const ROTOR_LOSS_SURVIVED: f64 = 0.2;
/// Longest IMU loss survived with a rotor loss above [`ROTOR_LOSS_SURVIVED`], s (water, 30 %:
/// 0.62 m off the leg after 1 s, 0.94 m after 3 s).
pub const IMU_WITH_HEAVILY_DAMAGED_ROTOR_S: f64 = 1.0;

/// What one mission of a soak says for judging (the soak's `MissionReport` has more).
#[derive(Debug, Clone, Deserialize)]
pub struct Judged {
    /// Mission index.
    pub index: u32,
    /// Problem (`air` or `water`).
    pub problem: String,
    /// Vehicle (`hybrid`, `air` or `water`).
    pub vehicle: String,
    /// The fault texts.
    pub faults: Vec<String>,
    /// Why it ended.
    pub reason: String,
    /// The command that flies it again.
    #[serde(default)]
    pub command: String,
}

/// The wall hits of a soak, judged.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct WallHits {
    /// Missions that ended on the cave wall.
    pub total: u32,
    /// Wall hits in a class with no safe action, per class.
    pub expected: BTreeMap<String, u32>,
    /// Of those, judged on the problem's medium for the hybrid vehicle.
    pub expected_proxy: u32,
    /// The wall hits of ours: mission indices.
    pub ours: Vec<u32>,
    /// Wall hits that could not be judged (a fault text that does not parse, an unknown
    /// vehicle or problem: the soak writes neither), with why; counted as ours too.
    pub unjudged: Vec<String>,
}

impl WallHits {
    /// Judges every mission of `runs` that hit the wall.
    pub fn of<'a>(runs: impl IntoIterator<Item = &'a Judged>) -> WallHits {
        let mut hits = WallHits::default();
        for run in runs {
            if run.reason != COLLISION {
                continue;
            }
            hits.total += 1;
            match judge(run) {
                Ok((Some(class), proxy)) => {
                    *hits.expected.entry(class.to_string()).or_default() += 1;
                    hits.expected_proxy += u32::from(proxy);
                }
                Ok((None, _)) => hits.ours.push(run.index),
                Err(why) => {
                    hits.ours.push(run.index);
                    hits.unjudged.push(format!("mission {}: {why}", run.index));
                }
            }
        }
        hits
    }
}

impl WallHits {
    /// The judgement as report lines.
    pub fn table(&self) -> String {
        let expected: u32 = self.expected.values().sum();
        let mut out = format!(
            "wall hits: {} ({} with no safe action, {} of them judged on the hybrid vehicle's \
             problem; {} of ours)\n",
            self.total,
            expected,
            self.expected_proxy,
            self.ours.len()
        );
        for (class, n) in &self.expected {
            out.push_str(&format!("  no safe action: {class}: {n}\n"));
        }
        for why in &self.unjudged {
            out.push_str(&format!("  not judged: {why}\n"));
        }
        out
    }
}

/// Arguments of `tools soak-hits`.
#[derive(Debug, clap::Args)]
pub struct SoakHitsArgs {
    /// A file with the output of `tools soak --json` (its last JSON line is read).
    pub file: PathBuf,
}

/// `tools soak-hits`: judges the wall hits of a soak flown before (its `--json` output)
/// against the table as it is now, and lists the wall hits of ours with their commands.
pub fn run_hits(args: &SoakHitsArgs) -> crate::error::Result<()> {
    #[derive(Deserialize)]
    struct Soak {
        runs: Vec<Judged>,
    }
    let text =
        std::fs::read_to_string(&args.file).map_err(|source| crate::error::FileError::Read {
            path: args.file.clone(),
            source,
        })?;
    let line = text
        .lines()
        .rev()
        .find(|l| l.trim_start().starts_with('{'))
        .ok_or_else(|| {
            crate::error::Error::Arguments(format!(
                "{}: no JSON line (the output of `tools soak --json`)",
                args.file.display()
            ))
        })?;
    let soak: Soak = serde_json::from_str(line)?;
    let hits = WallHits::of(&soak.runs);
    print!("{}", hits.table());
    for run in soak.runs.iter().filter(|r| hits.ours.contains(&r.index)) {
        println!("wall hit of ours, mission {}: {}", run.index, run.command);
    }
    Ok(())
}

/// One mission's class of the table (if any) and whether its medium is a proxy.
fn judge(run: &Judged) -> Result<(Option<&'static str>, bool), String> {
    let (medium, proxy) = medium_of(&run.vehicle, &run.problem).ok_or_else(|| {
        format!(
            "unknown vehicle '{}' or problem '{}'",
            run.vehicle, run.problem
        )
    })?;
    let faults = run
        .faults
        .iter()
        .map(|f| ScheduledFault::parse(f))
        .collect::<Result<Vec<_>, _>>()?;
    Ok((no_safe_action(&faults, medium), proxy))
}

/// The medium a mission is judged in and whether it is a proxy (the hybrid vehicle's problem).
fn medium_of(vehicle: &str, problem: &str) -> Option<(Medium, bool)> {
    let medium = |name: &str| match name {
        "air" => Some(Medium::Air),
        "water" => Some(Medium::Water),
        _ => None,
    };
    match vehicle {
        "hybrid" => medium(problem).map(|m| (m, true)),
        other => medium(other).map(|m| (m, false)),
    }
}

/// The sensor a fault silences or spoils (a dropout, a frozen or a non-finite sensor), if any.
fn lost_sensor(fault: &Fault) -> Option<SensorTarget> {
    match *fault {
        Fault::Dropout { sensor } | Fault::Stale { sensor } | Fault::NonFinite { sensor } => {
            Some(sensor)
        }
        _ => None,
    }
}

fn end_s(w: &Window) -> f64 {
    w.start_s + w.duration_s
}

/// Whether `t` lies strictly inside `w`.
fn inside(t: f64, w: &Window) -> bool {
    t > w.start_s && t < end_s(w)
}

fn overlap(a: &Window, b: &Window) -> bool {
    a.start_s < end_s(b) && b.start_s < end_s(a)
}

/// The class of the table a plan of `faults` falls in when flown in `medium`, if any: the
/// first that matches, in the table's order.
pub fn no_safe_action(faults: &[ScheduledFault], medium: Medium) -> Option<&'static str> {
    let windows = |target: fn(SensorTarget) -> bool| {
        faults
            .iter()
            .filter(move |f| lost_sensor(&f.fault).is_some_and(target))
            .map(|f| f.window)
    };
    let all = |t: SensorTarget| t == SensorTarget::All;
    let odometry = |t: SensorTarget| t == SensorTarget::One(Sensor::Odometry);
    let imu = |t: SensorTarget| matches!(t, SensorTarget::All | SensorTarget::One(Sensor::Imu));
    let longest =
        |it: &mut dyn Iterator<Item = Window>| it.map(|w| w.duration_s).fold(0.0, f64::max);
    let air = medium == Medium::Air;

    let all_lost = longest(&mut windows(all));
    if air && all_lost > ALL_SENSORS_AIR_S {
        return Some("every sensor lost for more than 3 s, in air");
    }
    if !air && all_lost > ALL_SENSORS_WATER_S {
        return Some("every sensor lost for more than 5 s, in water");
    }
    if air && longest(&mut windows(odometry)) > ODOMETRY_AIR_S {
        return Some("odometry lost for more than 3 s, in air");
    }
    let rotors: Vec<(Window, f64)> = faults
        .iter()
        .filter_map(|f| match f.fault {
            Fault::Rotor { loss, .. } if loss > 0.0 => Some((f.window, loss)),
            _ => None,
        })
        .collect();
    for imu_window in windows(imu) {
        let changes = |(w, _): &(Window, f64)| {
            inside(w.start_s, &imu_window) || inside(end_s(w), &imu_window)
        };
        if rotors.iter().any(changes) {
            return Some("a rotor's damage changing while the IMU is lost");
        }
        let damaged = rotors.iter().filter(|(w, _)| overlap(w, &imu_window));
        let worst = damaged.map(|(_, loss)| *loss).fold(0.0, f64::max);
        if worst <= 0.0 {
            continue;
        }
        let heavy = worst > ROTOR_LOSS_SURVIVED;
        if heavy && imu_window.duration_s > IMU_WITH_HEAVILY_DAMAGED_ROTOR_S
            || air && imu_window.duration_s > IMU_WITH_DAMAGED_ROTOR_AIR_S
        {
            return Some("the IMU lost with a damaged rotor, beyond the lengths survived");
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(faults: &[&str]) -> Vec<ScheduledFault> {
        faults
            .iter()
            .map(|f| ScheduledFault::parse(f).unwrap())
            .collect()
    }

    #[test]
    fn every_sensor_lost_is_expected_beyond_3_s_in_air_and_5_s_in_water() {
        let four = plan(&["dropout:all@10+4"]);
        assert!(no_safe_action(&four, Medium::Air).is_some());
        assert_eq!(no_safe_action(&four, Medium::Water), None);
        assert!(no_safe_action(&plan(&["stale:all@10+5.5"]), Medium::Water).is_some());
        assert_eq!(
            no_safe_action(&plan(&["non-finite:all@10+2.9"]), Medium::Air),
            None
        );
    }

    #[test]
    fn odometry_loss_is_expected_in_air_only() {
        let p = plan(&["non-finite:odometry@10+8"]);
        assert!(no_safe_action(&p, Medium::Air).is_some());
        assert_eq!(no_safe_action(&p, Medium::Water), None);
    }

    #[test]
    fn a_rotor_changing_inside_an_imu_window_is_expected_and_one_outside_is_not() {
        // Mission 11 of the 200-mission soak: the rotor heals 0.1 s into the dropout.
        let p = plan(&["dropout:imu@22.9+4.0", "rotor:2=0.16@20.5+2.5"]);
        assert_eq!(
            no_safe_action(&p, Medium::Air),
            Some("a rotor's damage changing while the IMU is lost")
        );
        let before = plan(&["dropout:imu@22.9+4.0", "rotor:2=0.16@10+2.5"]);
        assert_eq!(no_safe_action(&before, Medium::Air), None);
    }

    #[test]
    fn a_damaged_rotor_through_an_imu_loss_is_expected_beyond_the_survived_lengths() {
        let light_short = plan(&["dropout:imu@10+3", "rotor:1=0.15"]);
        assert_eq!(no_safe_action(&light_short, Medium::Air), None);
        let light_long = plan(&["dropout:imu@10+3.5", "rotor:1=0.15"]);
        assert!(no_safe_action(&light_long, Medium::Air).is_some());
        assert_eq!(no_safe_action(&light_long, Medium::Water), None);
        let heavy = plan(&["stale:imu@10+1.5", "rotor:1=0.25"]);
        assert!(no_safe_action(&heavy, Medium::Water).is_some());
    }

    #[test]
    fn buoyancy_steps_imu_losses_alone_and_other_faults_are_ours() {
        for faults in [
            &["buoyancy:-10@24+11", "gust:1.87,1.96,-0.37,0.18@29+9.7"][..],
            &["dropout:imu@10+15"],
            &["dropout:depth@10+15", "current:0.1,0,0@5+10"],
        ] {
            for medium in [Medium::Air, Medium::Water] {
                assert_eq!(no_safe_action(&plan(faults), medium), None, "{faults:?}");
            }
        }
    }

    #[test]
    fn wall_hits_count_the_collisions_and_name_ours() {
        let run = |index, vehicle: &str, faults: &[&str], reason: &str| Judged {
            index,
            problem: "air".into(),
            vehicle: vehicle.into(),
            faults: faults.iter().map(|f| f.to_string()).collect(),
            reason: reason.into(),
            command: String::new(),
        };
        let runs = [
            run(0, "hybrid", &["dropout:all@10+4"], COLLISION),
            run(1, "air", &["buoyancy:+10@5+3"], COLLISION),
            run(2, "air", &["dropout:all@10+4"], "goal reached"),
        ];
        let hits = WallHits::of(&runs);
        assert_eq!(hits.total, 2);
        assert_eq!(hits.ours, vec![1]);
        assert_eq!(hits.expected_proxy, 1);
        assert_eq!(hits.expected.values().sum::<u32>(), 1);
        let bad = [run(3, "air", &["nonsense"], COLLISION)];
        let hits = WallHits::of(&bad);
        assert_eq!(hits.ours, vec![3]);
        assert!(hits.unjudged[0].starts_with("mission 3: "), "{hits:?}");
    }
}
