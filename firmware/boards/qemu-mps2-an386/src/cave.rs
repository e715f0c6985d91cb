//! The measurement cave: a deterministic procedural world made with firmware types only (no
//! simulator on the target), and the range sensor cast against it.
//!
//! Two halls of the default cave's size (48 x 24 x 16 voxels, water below layer 7) split by a
//! wall 8 voxels thick, twice `r_MaxEdge`, so no roadmap edge crosses it. The truth and the
//! prior differ where the mission has to find out:
//! - the prior's opening through the wall (a 3 x 3 bore) is in truth plugged with rock: the
//!   initial plan goes through it, the scans and the flight find the plug (re-plans);
//! - the true way through is a bent tunnel one voxel wide, believed free: too narrow and
//!   crooked for the roadmap's straight edges, so once the plug is known the roadmap has no
//!   finite path and the edge case's lattice finds the tunnel and lays nodes along it;
//! - a block of phantom rock in the far hall is in truth free (the initial path avoids it,
//!   scans clear it);
//! - pillars stand in both halls; the prior knows about half of them (the others are rock
//!   the prior believes free, met by the scans or on the way).

use firmware::hal::RangeScan;
use firmware::planning::supercover::Supercover;
use firmware::planning::voxel::{MapError, Occupancy, Voxel, VoxelMap, VoxelState, WaterLevel};

/// Voxels per axis (the default cave's dimensions, `sitl::cave::CaveParams`).
pub const DIMS: [u32; 3] = [48, 24, 16];
/// Layers `0..=LAST_AIR_LAYER` are air, the deeper ones water.
pub const LAST_AIR_LAYER: i32 = 7;
/// Start of the mission, in the first hall (air).
pub const START: Voxel = Voxel::new(3, 12, 4);
/// Goal of the mission, in the far hall (air).
pub const GOAL: Voxel = Voxel::new(44, 12, 4);

/// The wall's extent along `i`.
const WALL_I: (i32, i32) = (18, 25);

/// True inside the wall's slab.
fn in_wall(v: Voxel) -> bool {
    (WALL_I.0..=WALL_I.1).contains(&v.i)
}

/// The prior's opening through the wall (in truth plugged).
fn in_false_opening(v: Voxel) -> bool {
    in_wall(v) && (15..=17).contains(&v.j) && (2..=4).contains(&v.k)
}

/// The true way through: one voxel wide, along `i` at `j = 5`, along `j` at `i = 21`, along
/// `i` at `j = 9`, all at `k = 4`.
fn in_tunnel(v: Voxel) -> bool {
    v.k == 4
        && ((v.j == 5 && (WALL_I.0..=21).contains(&v.i))
            || (v.i == 21 && (5..=9).contains(&v.j))
            || (v.j == 9 && (21..=WALL_I.1).contains(&v.i)))
}

/// Phantom rock: the prior's block in the far hall, free in truth.
fn in_phantom(v: Voxel) -> bool {
    (31..=34).contains(&v.i) && (9..=15).contains(&v.j) && (1..=9).contains(&v.k)
}

/// A small deterministic hash (splitmix32-like) of a column.
fn hash(i: i32, j: i32, salt: u32) -> u32 {
    let mut x = (i as u32).wrapping_mul(0x9E37_79B9) ^ (j as u32).wrapping_mul(0x85EB_CA6B) ^ salt;
    x ^= x >> 16;
    x = x.wrapping_mul(0x7FEB_352D);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846C_A68B);
    x ^ (x >> 16)
}

/// A pillar: a 2 x 2 column of rock of full height on a coarse grid, away from the wall, the
/// endpoints and the phantom block.
fn in_pillar(v: Voxel) -> bool {
    let (ci, cj) = (v.i.div_euclid(2), v.j.div_euclid(2));
    let clear_of = |c: Voxel| (v.i - c.i).abs() > 3 || (v.j - c.j).abs() > 3;
    !in_wall(v)
        && !(16..=27).contains(&v.i)
        && clear_of(START)
        && clear_of(GOAL)
        && !in_phantom(v)
        && hash(ci, cj, 0x5EED).is_multiple_of(7)
}

/// True when the prior knows the pillar at `v`.
fn pillar_known(v: Voxel) -> bool {
    hash(v.i.div_euclid(2), v.j.div_euclid(2), 0xB1A5).is_multiple_of(2)
}

/// The truth: rock in the wall (but the tunnel) and in the pillars.
pub fn truth_is_rock(v: Voxel) -> bool {
    (in_wall(v) && !in_tunnel(v)) || in_pillar(v)
}

/// The prior: the wall but its false opening and the tunnel, the known pillars and the
/// phantom block.
pub fn prior_is_rock(v: Voxel) -> bool {
    (in_wall(v) && !in_tunnel(v) && !in_false_opening(v))
        || (in_pillar(v) && pillar_known(v))
        || in_phantom(v)
}

/// The truth as the sensor and the executor see it.
#[derive(Debug, Clone, Copy)]
pub struct Truth;

impl Occupancy for Truth {
    fn in_bounds(&self, v: Voxel) -> bool {
        (0..3).all(|axis| (0..DIMS[axis] as i32).contains(&v.to_array()[axis]))
    }

    fn is_obstacle(&self, v: Voxel) -> bool {
        !self.in_bounds(v) || truth_is_rock(v)
    }

    fn water_level(&self) -> WaterLevel {
        WaterLevel::below_layer(LAST_AIR_LAYER)
    }
}

/// The firmware map of the prior: its rock as assumed obstacles.
pub fn prior_map() -> Result<VoxelMap, MapError> {
    let mut map = VoxelMap::new(DIMS, [0.0; 3], WaterLevel::below_layer(LAST_AIR_LAYER))?;
    for index in 0..map.voxel_count() {
        if let Some(v) = map.voxel_at_index(index)
            && prior_is_rock(v)
        {
            map.set_state(v, VoxelState::AssumedObstacle);
        }
    }
    Ok(map)
}

/// One sweep of the 26 rays from the centre of `sensor` against the truth, by the
/// firmware's ideal caster (`firmware::planning::ray_cast`, the simulator's).
pub fn scan(sensor: Voxel, max_range_m: f32) -> RangeScan {
    firmware::planning::ray_cast::scan(&Truth, sensor, max_range_m)
}

/// The first rock voxel on the straight flight from `from` to `to` (the collision rule's
/// supercover), if any.
pub fn rock_between(from: Voxel, to: Voxel) -> Option<Voxel> {
    Supercover::new(from, to)
        .map(|c| c.voxel)
        .find(|&v| Truth.is_obstacle(v))
}
