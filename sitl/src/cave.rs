//! Procedurally generated submerged caves: the truth the vehicle flies in and the prior map
//! it starts with (paper Appendix "Procedurally Generated Environments", Section IV;
//! design brief sections 5 and 6).
//!
//! # Grid
//! Voxel `(i, j, k)` is the 1 m cube centred on the integer point `x = i, y = j, h = k`
//! (metres, h positive down, `k = 0` at the top). Voxels are stored with `i` fastest:
//! `index = i + nx * (j + ny * k)`. Everything outside the grid counts as rock.
//!
//! # Generation (paper Appendix)
//! Two 3D Perlin noise fields spanning the environment encode the angles of a bore step:
//! the polar angle `theta = pi/2 + (pi/2) n_theta` (from the downward h axis, range pi) and
//! the azimuth `phi = 0.55 pi n_phi` (from +x in the x-y plane, range 1.1 pi), with
//! `n in [-1, 1]` the noise value at the current point. A bore starts at a random point and
//! repeatedly steps `l_bore` along `(theta, phi)` until it has `n_max` segments or the next
//! point would leave the grid; bores with more than `n_min` segments are kept until there are
//! `N_bores`. Voxels whose centre lies within `R_bore` of a kept bore's segments are free,
//! all else is rock. Because every bore follows the same noise field, bores started apart
//! drift into the same flow lines and intersect, and the azimuth range keeps them moving
//! along +x across the environment instead of folding back.
//!
//! # Water
//! The surface lies exactly at half the height: with `H` voxels it is the plane
//! `h = H/2 - 0.5`, a voxel boundary, so each voxel is wholly air or wholly water.
//!
//! # Prior map (how the environment is made "dynamic")
//! The paper maps "a random y-z and x-y plane as free space". Here the truth is the carved
//! cave and the prior map equals it except in two random planes:
//! - the x-y plane `k = k_phantom` is marked free everywhere in the prior: wherever the truth
//!   has rock there, the map shows a phantom gallery the planner is lured into and must
//!   re-plan around once its sensors see the rock;
//! - the y-z plane `i = i_phantom` (rows with `k != k_phantom`) is marked rock everywhere in
//!   the prior: every passage through it is unknown, so every plan from one x boundary to
//!   the other crosses assumed rock and changes when the sensors see the passage free.
//!
//! `i_phantom` keeps more than `endpoint_margin` voxels from both x boundaries, where the
//! start and goal sit.
//!
//! # Endpoints (paper Section IV)
//! Each cave poses an air problem and a water problem: start and goal are free voxels of
//! that medium (in truth and prior) within `endpoint_margin` columns of x = 0 and of
//! x = nx - 1, picked by a generator seeded from the cave. Because bores mostly run along
//! +x from random starts, many drawn caves lack such voxels in some medium near x = 0; a
//! seed therefore draws caves (fresh noise, bores and planes from the same generator) until
//! one has candidates for both problems ([`Cave::draw`] says which draw was kept). Whether
//! the endpoints connect is [`Cave::connects`] on the truth, with [`Neighbourhood::Face`]
//! in [`Cave::summary`].
//!
//! # Determinism
//! Only the seeded `Pcg64` and the noise crate's seeded permutation tables are used: the same
//! seed and parameters give a byte-identical cave ([`Cave::content_hash`]).

mod ply;
mod slices;
#[cfg(test)]
// a test reports failure by panicking
mod tests;

use std::collections::VecDeque;
use std::fmt;

use noise::{NoiseFn, Perlin};
use rand::{Rng, RngExt, SeedableRng};
use rand_pcg::Pcg64;
use serde::Serialize;
use shared::Medium;

/// Largest number of voxels a cave may have: the capacity of the firmware's voxel map
/// (65,536 voxels, design brief section 5).
pub const MAX_VOXELS: usize = 65_536;

/// Smallest bore radius, m: half the voxel diagonal, so every point of a bore axis lies
/// within `R_bore` of some voxel centre and a bore is carved without gaps.
pub const MIN_BORE_RADIUS: f64 = 0.866_025_403_784_438_6;

/// Parameters of the cave generator (paper Appendix). The defaults give 48 x 24 x 16 m caves
/// (18,432 voxels, about 13 % free) tuned so that over seeds 0..200 the endpoints connect
/// about as often as the paper's planners solved problems (Section V: air 52 % single-medium,
/// 74 % hybrid; water 47.5 % and 67 %): measured 49.5 % / 72 % in air and 48.5 % / 69.5 % in
/// water (face neighbourhood, see the `statistics` tests).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaveParams {
    /// Grid size `[nx, ny, nh]` in 1 m voxels; `nh` even (surface on a voxel boundary) and
    /// `nx * ny * nh <= MAX_VOXELS`.
    pub dims: [usize; 3],
    /// `N_bores`: number of bores carved.
    pub bores: usize,
    /// `n_min`: a bore is kept only with more than this many segments.
    pub min_segments: usize,
    /// `n_max`: a bore stops growing at this many segments.
    pub max_segments: usize,
    /// `l_bore`: length of one bore segment, m.
    pub segment_length: f64,
    /// `R_bore`: voxels whose centre lies within this distance of a bore are free, m.
    pub bore_radius: f64,
    /// Spacing of the Perlin noise lattice, m: the distance over which a bore's direction
    /// changes appreciably.
    pub noise_period: f64,
    /// Start (goal) voxels are chosen among the `endpoint_margin` voxel columns nearest to the
    /// x = 0 (x = nx - 1) boundary.
    pub endpoint_margin: usize,
    /// Bore start points tried in one noise field before it is given up.
    pub max_bore_attempts: usize,
    /// Caves (noise fields and bores) drawn per seed until one has endpoint voxels in both
    /// media at both x boundaries (the paper's experiment has both problems in every cave);
    /// after that many the parameter set is declared impossible.
    pub max_cave_attempts: usize,
}

impl Default for CaveParams {
    fn default() -> Self {
        CaveParams {
            dims: [48, 24, 16],
            bores: 6,
            min_segments: 14,
            max_segments: 40,
            segment_length: 2.0,
            bore_radius: 2.0,
            noise_period: 40.0,
            endpoint_margin: 3,
            max_bore_attempts: 2_000,
            max_cave_attempts: 100,
        }
    }
}

/// Why a cave could not be generated or queried.
#[derive(Debug, Clone, PartialEq)]
pub enum CaveError {
    /// The parameter set is inconsistent; the text names the offending field.
    InvalidParams(String),
    /// In the last cave drawn, fewer than `N_bores` bores with more than `n_min` segments
    /// were found in the allowed number of start points (and no earlier draw succeeded).
    TooFewBores {
        /// Bores kept.
        found: usize,
        /// Bores wanted.
        wanted: usize,
        /// Start points tried.
        attempts: usize,
    },
    /// No cave drawn for this seed had free voxels in both media near both x boundaries.
    NoEndpointsInAnyAttempt {
        /// Caves drawn.
        attempts: usize,
    },
    /// No free voxel of `medium` lies within the endpoint margin of the named x boundary.
    NoEndpoint {
        /// Medium of the problem.
        medium: Medium,
        /// `"start"` (x = 0 side) or `"goal"` (x = nx - 1 side).
        side: &'static str,
    },
}

impl fmt::Display for CaveError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CaveError::InvalidParams(why) => write!(f, "invalid cave parameters: {why}"),
            CaveError::TooFewBores {
                found,
                wanted,
                attempts,
            } => write!(
                f,
                "no cave drawn succeeded; the last had only {found} of {wanted} bores \
                 longer than min_segments after {attempts} start points"
            ),
            CaveError::NoEndpointsInAnyAttempt { attempts } => write!(
                f,
                "no cave of {attempts} drawn had free air and water voxels near both x boundaries"
            ),
            CaveError::NoEndpoint { medium, side } => write!(
                f,
                "no free {} voxel within the margin of the {side} x boundary",
                medium.name()
            ),
        }
    }
}

impl std::error::Error for CaveError {}

/// A voxel index `[i, j, k]`.
pub type Voxel = [usize; 3];

/// One bore: its points, consecutive points joined by segments of length `l_bore`.
#[derive(Debug, Clone, PartialEq)]
pub struct Bore {
    /// Points `[x, y, h]` in metres, at least two.
    pub points: Vec<[f64; 3]>,
}

impl Bore {
    /// Number of segments.
    pub fn segments(&self) -> usize {
        self.points.len().saturating_sub(1)
    }
}

/// Which free voxels a connectivity query may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Domain {
    /// Only voxels of one medium (air-only or water-only vehicle).
    Only(Medium),
    /// Voxels of both media (hybrid vehicle).
    Hybrid,
}

/// Which neighbours a connectivity query steps to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Neighbourhood {
    /// The 6 face neighbours. Under the paper's collision rule (Section III-A: a segment
    /// touching an edge or vertex touches every voxel sharing it) a straight move is free
    /// only if a face-connected chain of free voxels carries it, so face connectivity is
    /// exactly what a grid-complete planner can solve; surface crossings are then vertical,
    /// as transition edges must be (design brief section 5).
    Face,
    /// All 26 neighbours (faces, edges, vertices): the looser, purely geometric notion.
    Full,
}

/// A generated cave: truth, prior map and the bores that carved it.
#[derive(Debug, Clone, PartialEq)]
pub struct Cave {
    /// `[nx, ny, nh]` in voxels.
    pub dims: [usize; 3],
    /// Truth, `true` = rock, indexed as in the module doc.
    pub truth: Vec<bool>,
    /// Prior map the vehicle starts with, `true` = assumed rock.
    pub prior: Vec<bool>,
    /// Water surface h in voxel coordinates (`nh / 2 - 0.5`); `k > water_level` is water.
    pub water_level: f64,
    /// Seed the cave was generated from.
    pub seed: u64,
    /// Parameters the cave was generated with.
    pub params: CaveParams,
    /// The bores, in the order they were carved.
    pub bores: Vec<Bore>,
    /// The y-z plane `i` where the prior marks rock everywhere.
    pub phantom_wall_i: usize,
    /// The x-y plane `k` where the prior marks free space everywhere.
    pub phantom_gallery_k: usize,
    /// Which draw of this seed was kept (1 = the first had endpoints in both media).
    pub draw: usize,
    endpoint_seed: u64,
}

/// Free voxel counts and endpoint connectivity of a cave (truth, face neighbourhood).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaveSummary {
    /// Seed.
    pub seed: u64,
    /// `[nx, ny, nh]`.
    pub dims: [usize; 3],
    /// Water surface h in voxel coordinates.
    pub water_level: f64,
    /// Free air voxels in the truth.
    pub free_air: usize,
    /// Free water voxels in the truth.
    pub free_water: usize,
    /// Voxels where prior and truth differ.
    pub prior_differences: usize,
    /// The y-z plane `i` marked rock in the prior.
    pub phantom_wall_i: usize,
    /// The x-y plane `k` marked free in the prior.
    pub phantom_gallery_k: usize,
    /// Which draw of the seed was kept ([`Cave::draw`]).
    pub draw: usize,
    /// [`Cave::content_hash`] as 16 hex digits.
    pub content_hash: String,
    /// The air problem.
    pub air: ProblemSummary,
    /// The water problem.
    pub water: ProblemSummary,
}

/// Endpoints of one problem and whether they connect.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProblemSummary {
    /// Start voxel (near x = 0).
    pub start: Voxel,
    /// Goal voxel (near x = nx - 1).
    pub goal: Voxel,
    /// Connected through voxels of the problem's medium only.
    pub single_medium: bool,
    /// Connected through voxels of both media.
    pub hybrid: bool,
}

impl CaveParams {
    fn validate(&self) -> Result<(), CaveError> {
        let bad = |why: &str| Err(CaveError::InvalidParams(why.to_string()));
        let [nx, ny, nh] = self.dims;
        if nx < 2 || ny < 2 || nh < 2 {
            return bad("every dimension needs at least 2 voxels");
        }
        if nh % 2 != 0 {
            return bad("height must be even so the surface lies on a voxel boundary");
        }
        match nx.checked_mul(ny).and_then(|a| a.checked_mul(nh)) {
            Some(n) if n <= MAX_VOXELS => {}
            _ => return bad("more voxels than the firmware map holds (65536)"),
        }
        if self.bores == 0 {
            return bad("bores must be at least 1");
        }
        if self.max_segments <= self.min_segments {
            return bad("max_segments must exceed min_segments");
        }
        if !(self.segment_length.is_finite() && self.segment_length > 0.0) {
            return bad("segment_length must be positive");
        }
        if !(self.bore_radius.is_finite() && self.bore_radius >= MIN_BORE_RADIUS) {
            return bad("bore_radius must be at least half the voxel diagonal (0.866 m)");
        }
        if !(self.noise_period.is_finite() && self.noise_period > 0.0) {
            return bad("noise_period must be positive");
        }
        if self.endpoint_margin == 0 || nx < 2 * self.endpoint_margin + 3 {
            return bad("endpoint_margin must be >= 1 and leave room for the phantom wall");
        }
        if self.max_bore_attempts < self.bores || self.max_cave_attempts == 0 {
            return bad("attempt limits too small");
        }
        Ok(())
    }
}

impl Cave {
    /// Generates the cave of `seed` (paper Appendix; see the module doc for every rule).
    pub fn generate(seed: u64, params: &CaveParams) -> Result<Cave, CaveError> {
        params.validate()?;
        let mut rng = Pcg64::seed_from_u64(seed);
        let mut failure = None;
        for draw in 1..=params.max_cave_attempts {
            match Cave::draw_once(seed, params, &mut rng) {
                Ok(cave) if cave.has_endpoint_candidates() => return Ok(Cave { draw, ..cave }),
                Ok(_) => {}
                Err(too_few) => failure = Some(too_few),
            }
        }
        Err(failure.unwrap_or(CaveError::NoEndpointsInAnyAttempt {
            attempts: params.max_cave_attempts,
        }))
    }

    /// Draws one cave: fresh noise fields, bores, phantom planes. Fails when the noise field
    /// admits too few long bores.
    fn draw_once(seed: u64, params: &CaveParams, rng: &mut Pcg64) -> Result<Cave, CaveError> {
        let theta_noise = Perlin::new(rng.next_u32());
        let phi_noise = Perlin::new(rng.next_u32());
        let dims = params.dims;
        let upper = dims.map(|n| (n - 1) as f64);
        let mut bores = Vec::with_capacity(params.bores);
        let mut attempts = 0;
        while bores.len() < params.bores {
            if attempts == params.max_bore_attempts {
                return Err(CaveError::TooFewBores {
                    found: bores.len(),
                    wanted: params.bores,
                    attempts,
                });
            }
            attempts += 1;
            let start = upper.map(|u| rng.random_range(0.0..=u));
            let bore = grow_bore(start, params, &theta_noise, &phi_noise);
            if bore.segments() > params.min_segments {
                bores.push(bore);
            }
        }
        let mut truth = vec![true; dims.iter().product()];
        for bore in &bores {
            carve(&mut truth, dims, bore, params.bore_radius);
        }
        let margin = params.endpoint_margin;
        let phantom_wall_i = rng.random_range(margin + 1..dims[0] - margin - 1);
        let phantom_gallery_k = rng.random_range(0..dims[2]);
        let endpoint_seed = rng.next_u64();
        let mut prior = truth.clone();
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    let index = i + dims[0] * (j + dims[1] * k);
                    if k == phantom_gallery_k {
                        prior[index] = false;
                    } else if i == phantom_wall_i {
                        prior[index] = true;
                    }
                }
            }
        }
        Ok(Cave {
            dims,
            truth,
            prior,
            water_level: dims[2] as f64 / 2.0 - 0.5,
            seed,
            params: params.clone(),
            bores,
            phantom_wall_i,
            phantom_gallery_k,
            draw: 1,
            endpoint_seed,
        })
    }

    /// Linear index of an in-grid voxel.
    fn index(&self, [i, j, k]: Voxel) -> Option<usize> {
        let [nx, ny, nh] = self.dims;
        (i < nx && j < ny && k < nh).then(|| i + nx * (j + ny * k))
    }

    /// Whether voxel `(i, j, k)` is rock in the truth (outside the grid: rock).
    pub fn is_obstacle_truth(&self, i: usize, j: usize, k: usize) -> bool {
        self.index([i, j, k]).is_none_or(|n| self.truth[n])
    }

    /// Whether voxel `(i, j, k)` is assumed rock in the prior map (outside the grid: rock).
    pub fn is_obstacle_prior(&self, i: usize, j: usize, k: usize) -> bool {
        self.index([i, j, k]).is_none_or(|n| self.prior[n])
    }

    /// Medium of the voxel layer `k`: water below the surface (`k > water_level`).
    pub fn medium_of(&self, k: usize) -> Medium {
        if k as f64 > self.water_level {
            Medium::Water
        } else {
            Medium::Air
        }
    }

    /// Voxels free in truth and prior, of `medium`, in the x columns `columns`.
    fn endpoint_candidates(
        &self,
        medium: Medium,
        columns: std::ops::Range<usize>,
    ) -> impl Iterator<Item = Voxel> + '_ {
        let [_, ny, nh] = self.dims;
        (0..nh)
            .filter(move |&k| self.medium_of(k) == medium)
            .flat_map(move |k| {
                let columns = columns.clone();
                (0..ny).flat_map(move |j| columns.clone().map(move |i| [i, j, k]))
            })
            .filter(|&[i, j, k]| {
                !self.is_obstacle_truth(i, j, k) && !self.is_obstacle_prior(i, j, k)
            })
    }

    fn start_columns(&self) -> std::ops::Range<usize> {
        0..self.params.endpoint_margin
    }

    fn goal_columns(&self) -> std::ops::Range<usize> {
        self.dims[0] - self.params.endpoint_margin..self.dims[0]
    }

    fn has_endpoint_candidates(&self) -> bool {
        Medium::ALL.iter().all(|&m| {
            self.endpoint_candidates(m, self.start_columns())
                .next()
                .is_some()
                && self
                    .endpoint_candidates(m, self.goal_columns())
                    .next()
                    .is_some()
        })
    }

    /// Start and goal of the `medium` problem (paper Section IV): free voxels of that medium
    /// (in truth and prior) within the endpoint margin of x = 0 and of x = nx - 1, chosen
    /// uniformly by a generator seeded from the cave.
    pub fn endpoints(&self, medium: Medium) -> Result<(Voxel, Voxel), CaveError> {
        let stream = match medium {
            Medium::Air => 1,
            Medium::Water => 2,
        };
        let mut rng = Pcg64::seed_from_u64(self.endpoint_seed ^ stream);
        let mut pick = |columns, side| {
            let candidates: Vec<Voxel> = self.endpoint_candidates(medium, columns).collect();
            if candidates.is_empty() {
                return Err(CaveError::NoEndpoint { medium, side });
            }
            Ok(candidates[rng.random_range(0..candidates.len())])
        };
        let start = pick(self.start_columns(), "start")?;
        let goal = pick(self.goal_columns(), "goal")?;
        Ok((start, goal))
    }

    /// Whether `start` and `goal` are joined by a chain of free truth voxels allowed by
    /// `domain`, stepping to `neighbourhood` neighbours (breadth-first search). False if
    /// either end is rock or outside the domain.
    pub fn connects(
        &self,
        start: Voxel,
        goal: Voxel,
        domain: Domain,
        neighbourhood: Neighbourhood,
    ) -> bool {
        self.free_distance(start, goal, domain, neighbourhood)
            .is_some()
    }

    /// Steps of the shortest chain of free truth voxels allowed by `domain` from `start` to
    /// `goal`, stepping to `neighbourhood` neighbours (breadth-first search; with face
    /// neighbours, metres along the flood fill). `None` when they are not connected.
    pub fn free_distance(
        &self,
        start: Voxel,
        goal: Voxel,
        domain: Domain,
        neighbourhood: Neighbourhood,
    ) -> Option<usize> {
        let allowed = |v: Voxel| {
            let free = self.index(v).is_some_and(|n| !self.truth[n]);
            free && match domain {
                Domain::Only(m) => self.medium_of(v[2]) == m,
                Domain::Hybrid => true,
            }
        };
        let start_index = self.index(start)?;
        if !allowed(start) || !allowed(goal) {
            return None;
        }
        let mut seen = vec![false; self.truth.len()];
        seen[start_index] = true;
        let mut queue = VecDeque::from([(start, 0usize)]);
        while let Some((v, steps)) = queue.pop_front() {
            if v == goal {
                return Some(steps);
            }
            for w in neighbours(v, neighbourhood) {
                if let Some(n) = self.index(w)
                    && !seen[n]
                    && allowed(w)
                {
                    seen[n] = true;
                    queue.push_back((w, steps + 1));
                }
            }
        }
        None
    }

    /// A stable 64-bit FNV-1a hash of the dimensions, the water level, the truth and the
    /// prior: equal for byte-identical caves.
    pub fn content_hash(&self) -> u64 {
        const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
        const PRIME: u64 = 0x0000_0100_0000_01b3;
        let dims = self.dims.iter().flat_map(|&d| (d as u64).to_le_bytes());
        let level = self.water_level.to_bits().to_le_bytes();
        let voxels = self.truth.iter().chain(&self.prior).map(|&b| u8::from(b));
        dims.chain(level)
            .chain(voxels)
            .fold(OFFSET, |h, byte| (h ^ u64::from(byte)).wrapping_mul(PRIME))
    }

    /// Free voxels (truth) per medium: `(air, water)`.
    pub fn free_counts(&self) -> (usize, usize) {
        let layer = self.dims[0] * self.dims[1];
        self.truth
            .iter()
            .enumerate()
            .filter(|&(_, &rock)| !rock)
            .fold((0, 0), |(air, water), (n, _)| {
                match self.medium_of(n / layer) {
                    Medium::Air => (air + 1, water),
                    Medium::Water => (air, water + 1),
                }
            })
    }

    /// Counts, endpoints and face-neighbourhood connectivity of both problems.
    pub fn summary(&self) -> Result<CaveSummary, CaveError> {
        let problem = |medium| -> Result<ProblemSummary, CaveError> {
            let (start, goal) = self.endpoints(medium)?;
            Ok(ProblemSummary {
                start,
                goal,
                single_medium: self.connects(
                    start,
                    goal,
                    Domain::Only(medium),
                    Neighbourhood::Face,
                ),
                hybrid: self.connects(start, goal, Domain::Hybrid, Neighbourhood::Face),
            })
        };
        let (free_air, free_water) = self.free_counts();
        Ok(CaveSummary {
            seed: self.seed,
            dims: self.dims,
            water_level: self.water_level,
            free_air,
            free_water,
            prior_differences: self
                .truth
                .iter()
                .zip(&self.prior)
                .filter(|(t, p)| t != p)
                .count(),
            phantom_wall_i: self.phantom_wall_i,
            phantom_gallery_k: self.phantom_gallery_k,
            draw: self.draw,
            content_hash: format!("{:016x}", self.content_hash()),
            air: problem(Medium::Air)?,
            water: problem(Medium::Water)?,
        })
    }
}

/// Grows one bore from `start` along the noise-encoded directions (paper Appendix).
fn grow_bore(
    start: [f64; 3],
    params: &CaveParams,
    theta_noise: &Perlin,
    phi_noise: &Perlin,
) -> Bore {
    let upper = params.dims.map(|n| (n - 1) as f64);
    let inside = |p: &[f64; 3]| p.iter().zip(&upper).all(|(&c, &u)| (0.0..=u).contains(&c));
    let mut points = vec![start];
    let mut p = start;
    while points.len() <= params.max_segments {
        let at = p.map(|c| c / params.noise_period);
        let theta = std::f64::consts::FRAC_PI_2 * (1.0 + theta_noise.get(at).clamp(-1.0, 1.0));
        let phi = 0.55 * std::f64::consts::PI * phi_noise.get(at).clamp(-1.0, 1.0);
        let l = params.segment_length;
        let next = [
            p[0] + l * theta.sin() * phi.cos(),
            p[1] + l * theta.sin() * phi.sin(),
            p[2] + l * theta.cos(),
        ];
        if !inside(&next) {
            break;
        }
        points.push(next);
        p = next;
    }
    Bore { points }
}

/// Distance from `c` to the segment `a`-`b`.
fn distance_to_segment(c: [f64; 3], a: [f64; 3], b: [f64; 3]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let ac = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let len2 = ab.iter().map(|d| d * d).sum::<f64>();
    let t = if len2 > 0.0 {
        (ab.iter().zip(&ac).map(|(u, v)| u * v).sum::<f64>() / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (0..3)
        .map(|n| (ac[n] - t * ab[n]).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Frees every voxel whose centre lies within `radius` of one of the bore's segments.
fn carve(truth: &mut [bool], dims: [usize; 3], bore: &Bore, radius: f64) {
    for pair in bore.points.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let range = |axis: usize| {
            let lo = (a[axis].min(b[axis]) - radius).ceil().max(0.0) as usize;
            let hi = ((a[axis].max(b[axis]) + radius).floor() as usize).min(dims[axis] - 1);
            lo..=hi
        };
        for k in range(2) {
            for j in range(1) {
                for i in range(0) {
                    if distance_to_segment([i as f64, j as f64, k as f64], a, b) <= radius {
                        truth[i + dims[0] * (j + dims[1] * k)] = false;
                    }
                }
            }
        }
    }
}

/// In-grid-or-not neighbours of `v` (negative coordinates are skipped).
fn neighbours(v: Voxel, neighbourhood: Neighbourhood) -> impl Iterator<Item = Voxel> {
    const STEPS: [isize; 3] = [-1, 0, 1];
    STEPS
        .iter()
        .flat_map(|&dk| {
            STEPS
                .iter()
                .flat_map(move |&dj| STEPS.iter().map(move |&di| [di, dj, dk]))
        })
        .filter(move |d| {
            let moved = d.iter().filter(|&&c| c != 0).count();
            match neighbourhood {
                Neighbourhood::Face => moved == 1,
                Neighbourhood::Full => moved >= 1,
            }
        })
        .filter_map(move |d| {
            Some([
                v[0].checked_add_signed(d[0])?,
                v[1].checked_add_signed(d[1])?,
                v[2].checked_add_signed(d[2])?,
            ])
        })
}
