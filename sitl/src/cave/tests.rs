use std::collections::{HashSet, VecDeque};
use std::time::Instant;

use super::*;

fn cave(seed: u64) -> Cave {
    match Cave::generate(seed, &CaveParams::default()) {
        Ok(c) => c,
        Err(e) => panic!("seed {seed}: {e}"),
    }
}

fn all_voxels(dims: [usize; 3]) -> impl Iterator<Item = Voxel> {
    (0..dims[2])
        .flat_map(move |k| (0..dims[1]).flat_map(move |j| (0..dims[0]).map(move |i| [i, j, k])))
}

/// Distance from point `c` to segment `a`-`b`, by sampling the segment densely and refining
/// with the closed-form projection: an oracle written independently of `distance_to_segment`.
fn oracle_distance(c: [f64; 3], a: [f64; 3], b: [f64; 3]) -> f64 {
    let at = |t: f64| [0, 1, 2].map(|n| a[n] + t * (b[n] - a[n]));
    let dist = |p: [f64; 3]| {
        ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt()
    };
    // Ternary search on the convex distance along the segment.
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..100 {
        let m1 = lo + (hi - lo) / 3.0;
        let m2 = hi - (hi - lo) / 3.0;
        if dist(at(m1)) < dist(at(m2)) {
            hi = m2;
        } else {
            lo = m1;
        }
    }
    dist(at(0.5 * (lo + hi)))
}

/// Flood fill over `set` with the given neighbourhood; returns the number of components.
fn components(set: &HashSet<Voxel>, full: bool) -> usize {
    let mut seen: HashSet<Voxel> = HashSet::new();
    let mut count = 0;
    for &v in set {
        if !seen.insert(v) {
            continue;
        }
        count += 1;
        let mut queue = VecDeque::from([v]);
        while let Some(u) = queue.pop_front() {
            for w in set {
                let d: Vec<usize> = (0..3).map(|n| u[n].abs_diff(w[n])).collect();
                let adjacent = if full {
                    d.iter().all(|&x| x <= 1)
                } else {
                    d.iter().sum::<usize>() == 1
                };
                if adjacent && seen.insert(*w) {
                    queue.push_back(*w);
                }
            }
        }
    }
    count
}

#[test]
fn same_seed_gives_an_identical_cave_and_hash() {
    for seed in [0, 7, 123_456_789] {
        let (a, b) = (cave(seed), cave(seed));
        assert_eq!(a, b);
        assert_eq!(a.content_hash(), b.content_hash());
    }
}

#[test]
fn different_seeds_give_different_caves() {
    let hashes: HashSet<u64> = (0..12).map(|s| cave(s).content_hash()).collect();
    assert_eq!(hashes.len(), 12);
}

#[test]
fn hash_covers_every_voxel_of_truth_and_prior() {
    let base = cave(3);
    let mut flipped = base.clone();
    let last = flipped.truth.len() - 1;
    flipped.truth[last] = !flipped.truth[last];
    assert_ne!(flipped.content_hash(), base.content_hash());
    let mut flipped = base.clone();
    flipped.prior[0] = !flipped.prior[0];
    assert_ne!(flipped.content_hash(), base.content_hash());
}

#[test]
fn water_fills_exactly_the_lower_half() {
    for nh in [16, 10, 4] {
        let params = CaveParams {
            dims: [24, 12, nh],
            bores: 8,
            min_segments: 3,
            max_segments: 12,
            bore_radius: 1.5,
            ..CaveParams::default()
        };
        let c = Cave::generate(5, &params).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.water_level, nh as f64 / 2.0 - 0.5);
        let water_layers = (0..nh).filter(|&k| c.medium_of(k) == Medium::Water).count();
        assert_eq!(water_layers, nh / 2);
        assert_eq!(c.medium_of(nh / 2 - 1), Medium::Air);
        assert_eq!(c.medium_of(nh / 2), Medium::Water);
    }
    let odd = CaveParams {
        dims: [48, 24, 15],
        ..CaveParams::default()
    };
    assert!(matches!(
        Cave::generate(1, &odd),
        Err(CaveError::InvalidParams(_))
    ));
}

#[test]
fn bores_respect_the_parameters_and_are_continuous() {
    let params = CaveParams::default();
    for seed in [0, 1, 2] {
        let c = cave(seed);
        assert_eq!(c.bores.len(), params.bores);
        let mut union: HashSet<Voxel> = HashSet::new();
        for bore in &c.bores {
            assert!(
                bore.segments() > params.min_segments && bore.segments() <= params.max_segments
            );
            for pair in bore.points.windows(2) {
                let len = (0..3)
                    .map(|n| (pair[1][n] - pair[0][n]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                assert!((len - params.segment_length).abs() < 1e-9);
            }
            for p in &bore.points {
                for (&x, &n) in p.iter().zip(&c.dims) {
                    assert!(x >= 0.0 && x <= (n - 1) as f64);
                }
            }
            let voxels: HashSet<Voxel> = all_voxels(c.dims)
                .filter(|v| {
                    let centre = v.map(|x| x as f64);
                    let r = params.bore_radius;
                    let near_box = |s: &[[f64; 3]]| {
                        (0..3).all(|n| {
                            centre[n] >= s[0][n].min(s[1][n]) - r - 1.0
                                && centre[n] <= s[0][n].max(s[1][n]) + r + 1.0
                        })
                    };
                    bore.points
                        .windows(2)
                        .any(|s| near_box(s) && oracle_distance(centre, s[0], s[1]) <= r + 1e-9)
                })
                .collect();
            assert!(
                voxels
                    .iter()
                    .all(|&[i, j, k]| !c.is_obstacle_truth(i, j, k))
            );
            assert_eq!(
                components(&voxels, true),
                1,
                "seed {seed}: bore not 26-connected"
            );
            assert_eq!(
                components(&voxels, false),
                1,
                "seed {seed}: bore not face-connected"
            );
            union.extend(voxels);
        }
        let free: HashSet<Voxel> = all_voxels(c.dims)
            .filter(|&[i, j, k]| !c.is_obstacle_truth(i, j, k))
            .collect();
        assert_eq!(
            free, union,
            "seed {seed}: free space is not exactly the bores"
        );
    }
}

#[test]
fn prior_differs_from_truth_only_in_the_two_phantom_planes() {
    let params = CaveParams::default();
    for seed in 0..8 {
        let c = cave(seed);
        let (wall, gallery) = (c.phantom_wall_i, c.phantom_gallery_k);
        assert!(wall > params.endpoint_margin && wall < c.dims[0] - 1 - params.endpoint_margin);
        let (mut phantom_free, mut hidden_free) = (0, 0);
        for [i, j, k] in all_voxels(c.dims) {
            let (truth, prior) = (c.is_obstacle_truth(i, j, k), c.is_obstacle_prior(i, j, k));
            if k == gallery {
                assert!(!prior);
                phantom_free += usize::from(truth);
            } else if i == wall {
                assert!(prior);
                hidden_free += usize::from(!truth);
            } else {
                assert_eq!(truth, prior, "seed {seed} voxel {:?}", [i, j, k]);
            }
        }
        assert!(
            phantom_free > 0 && hidden_free > 0,
            "seed {seed}: a plane changes nothing"
        );
        assert_eq!(
            c.summary().map(|s| s.prior_differences),
            Ok(phantom_free + hidden_free)
        );
    }
}

#[test]
fn endpoints_are_free_voxels_of_their_medium_near_the_x_boundaries() {
    let margin = CaveParams::default().endpoint_margin;
    for seed in 0..10 {
        let c = cave(seed);
        for medium in Medium::ALL {
            let (start, goal) = c.endpoints(medium).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(c.endpoints(medium), Ok((start, goal)));
            assert!(start[0] < margin && goal[0] >= c.dims[0] - margin);
            for [i, j, k] in [start, goal] {
                assert_eq!(c.medium_of(k), medium);
                assert!(!c.is_obstacle_truth(i, j, k) && !c.is_obstacle_prior(i, j, k));
            }
        }
    }
}

/// Connected-component labels of the free truth voxels under a domain and neighbourhood,
/// by repeated label propagation until nothing changes (independent of the BFS).
fn labels(c: &Cave, domain: Domain, full: bool) -> Vec<Option<usize>> {
    let n = c.truth.len();
    let allowed = |v: Voxel| {
        !c.is_obstacle_truth(v[0], v[1], v[2])
            && match domain {
                Domain::Only(m) => c.medium_of(v[2]) == m,
                Domain::Hybrid => true,
            }
    };
    let voxels: Vec<Voxel> = all_voxels(c.dims).collect();
    let mut label: Vec<Option<usize>> = (0..n).map(|x| allowed(voxels[x]).then_some(x)).collect();
    let index = |v: [i64; 3]| -> Option<usize> {
        let d = c.dims.map(|x| x as i64);
        (v.iter().all(|&x| x >= 0) && v[0] < d[0] && v[1] < d[1] && v[2] < d[2])
            .then(|| (v[0] + d[0] * (v[1] + d[1] * v[2])) as usize)
    };
    loop {
        let mut changed = false;
        for x in 0..n {
            let Some(mine) = label[x] else { continue };
            let v = voxels[x].map(|q| q as i64);
            let mut best = mine;
            for d in
                (-1..=1).flat_map(|a| (-1..=1).flat_map(move |b| (-1..=1).map(move |e| [a, b, e])))
            {
                let moved = d.iter().filter(|&&q: &&i64| q != 0).count();
                if moved == 0 || (!full && moved > 1) {
                    continue;
                }
                if let Some(y) = index([v[0] + d[0], v[1] + d[1], v[2] + d[2]])
                    && let Some(other) = label[y]
                {
                    best = best.min(other);
                }
            }
            if best < mine {
                label[x] = Some(best);
                changed = true;
            }
        }
        if !changed {
            return label;
        }
    }
}

#[test]
fn connectivity_matches_a_component_labelling_oracle() {
    let domains = [
        Domain::Only(Medium::Air),
        Domain::Only(Medium::Water),
        Domain::Hybrid,
    ];
    for seed in [0, 4] {
        let c = cave(seed);
        for domain in domains {
            for (full, neighbourhood) in [(false, Neighbourhood::Face), (true, Neighbourhood::Full)]
            {
                let label = labels(&c, domain, full);
                for medium in Medium::ALL {
                    let (s, g) = c.endpoints(medium).unwrap_or_else(|e| panic!("{e}"));
                    let at = |v: Voxel| label[v[0] + c.dims[0] * (v[1] + c.dims[1] * v[2])];
                    let expected = at(s).is_some() && at(s) == at(g);
                    assert_eq!(c.connects(s, g, domain, neighbourhood), expected);
                }
            }
        }
        // Rock and out-of-grid ends never connect.
        let rock = all_voxels(c.dims).find(|&[i, j, k]| c.is_obstacle_truth(i, j, k));
        let (s, _) = c.endpoints(Medium::Air).unwrap_or_else(|e| panic!("{e}"));
        if let Some(r) = rock {
            assert!(!c.connects(s, r, Domain::Hybrid, Neighbourhood::Full));
        }
        assert!(!c.connects(s, [c.dims[0], 0, 0], Domain::Hybrid, Neighbourhood::Full));
    }
}

#[test]
fn impossible_and_invalid_parameters_are_errors() {
    let impossible = CaveParams {
        bores: 50,
        min_segments: 38,
        max_segments: 40,
        max_bore_attempts: 200,
        max_cave_attempts: 3,
        ..CaveParams::default()
    };
    assert!(matches!(
        Cave::generate(1, &impossible),
        Err(CaveError::TooFewBores {
            wanted: 50,
            attempts: 200,
            ..
        })
    ));
    let d = CaveParams::default();
    let invalid = [
        CaveParams {
            dims: [64, 64, 32],
            ..d.clone()
        },
        CaveParams {
            dims: [1, 24, 16],
            ..d.clone()
        },
        CaveParams {
            bores: 0,
            ..d.clone()
        },
        CaveParams {
            min_segments: 40,
            ..d.clone()
        },
        CaveParams {
            segment_length: 0.0,
            ..d.clone()
        },
        CaveParams {
            bore_radius: 0.5,
            ..d.clone()
        },
        CaveParams {
            noise_period: f64::NAN,
            ..d.clone()
        },
        CaveParams {
            endpoint_margin: 30,
            ..d.clone()
        },
        CaveParams {
            max_cave_attempts: 0,
            ..d.clone()
        },
    ];
    for p in invalid {
        assert!(
            matches!(Cave::generate(1, &p), Err(CaveError::InvalidParams(_))),
            "{p:?}"
        );
    }
}

#[test]
fn ply_mesh_matches_its_header_and_the_rock_boundary() {
    let c = cave(2);
    let mut bytes = Vec::new();
    c.to_ply(&mut bytes).unwrap_or_else(|e| panic!("{e}"));
    let text = String::from_utf8(bytes).unwrap_or_else(|e| panic!("{e}"));
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("ply"));
    let (mut vertices, mut faces) = (None, None);
    for line in lines.by_ref() {
        if line == "end_header" {
            break;
        }
        if let Some(n) = line.strip_prefix("element vertex ") {
            vertices = n.parse::<usize>().ok();
        }
        if let Some(n) = line.strip_prefix("element face ") {
            faces = n.parse::<usize>().ok();
        }
    }
    let (vertices, faces) = (vertices.unwrap_or(0), faces.unwrap_or(0));
    let body: Vec<&str> = lines.collect();
    assert_eq!(body.len(), vertices + faces);
    let points: Vec<[f64; 3]> = body[..vertices]
        .iter()
        .map(|l| {
            let v: Vec<f64> = l
                .split(' ')
                .map(|x| x.parse().unwrap_or(f64::NAN))
                .collect();
            assert_eq!(v.len(), 3);
            // Back from (x, -y, -h) to (x, y, h); corners sit on half-integers.
            let p = [v[0], -v[1], -v[2]];
            assert!(
                p.iter()
                    .all(|x| (x - 0.5).fract() == 0.0 || (x + 0.5).fract() == 0.0)
            );
            p
        })
        .collect();
    let expected_faces: usize = all_voxels(c.dims)
        .filter(|&[i, j, k]| !c.is_obstacle_truth(i, j, k))
        .map(|[i, j, k]| {
            let v = [i as i64, j as i64, k as i64];
            (0..3)
                .flat_map(|a| [-1i64, 1].map(move |s| (a, s)))
                .filter(|&(a, s)| {
                    let mut n = v;
                    n[a] += s;
                    n[a] < 0 || c.is_obstacle_truth(n[0] as usize, n[1] as usize, n[2] as usize)
                })
                .count()
        })
        .sum();
    assert_eq!(faces, expected_faces);
    for line in &body[vertices..] {
        let f: Vec<usize> = line
            .split(' ')
            .map(|x| x.parse().unwrap_or(usize::MAX))
            .collect();
        assert_eq!(f.len(), 8);
        assert_eq!(f[0], 4);
        let q: Vec<[f64; 3]> = f[1..5].iter().map(|&n| points[n]).collect();
        let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        for n in 0..4 {
            let e = sub(q[(n + 1) % 4], q[n]);
            assert_eq!(
                e.iter().map(|x| x * x).sum::<f64>(),
                1.0,
                "unit square edges"
            );
        }
        // Right-hand normal of the corner order, then the voxel on each side of the face.
        let (e1, e2) = (sub(q[1], q[0]), sub(q[2], q[1]));
        let normal = [
            e1[1] * e2[2] - e1[2] * e2[1],
            e1[2] * e2[0] - e1[0] * e2[2],
            e1[0] * e2[1] - e1[1] * e2[0],
        ];
        let centre = [0, 1, 2].map(|a| q.iter().map(|p| p[a]).sum::<f64>() / 4.0);
        let side = |s: f64| [0, 1, 2].map(|a| (centre[a] + s * 0.5 * normal[a]).round() as i64);
        let inside = side(-1.0);
        let outside = side(1.0);
        assert!(!c.is_obstacle_truth(inside[0] as usize, inside[1] as usize, inside[2] as usize));
        assert!(
            outside.iter().any(|&x| x < 0)
                || c.is_obstacle_truth(
                    outside[0] as usize,
                    outside[1] as usize,
                    outside[2] as usize
                )
        );
    }
}

#[test]
fn slices_png_is_written_and_unwritable_paths_fail() {
    let c = cave(1);
    let dir = std::env::temp_dir().join(format!("aqwua-cave-slices-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    let path = dir.join("slices.png");
    c.write_slices_png(&path)
        .unwrap_or_else(|e| panic!("{e:#}"));
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let width = u32::from_be_bytes([bytes[16], bytes[17], bytes[18], bytes[19]]);
    assert!(width > 2 * c.dims[0] as u32);
    assert!(
        c.write_slices_png(&dir.join("missing-dir").join("x.png"))
            .is_err()
    );
    std::fs::remove_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
}

/// What [`statistics`] measures over a range of seeds.
struct Statistics {
    /// Air single-medium, air hybrid, water single-medium, water hybrid connections.
    counts: [usize; 4],
    /// Mean wall time of `Cave::generate`, s.
    generate_s: f64,
    /// Mean wall time of `Cave::summary` (endpoints and four searches), s.
    summary_s: f64,
    /// Mean number of draws until a cave had endpoints in both media.
    draws: f64,
}

/// Connectivity counts over `seeds`, each hybrid connection checked to include the
/// single-medium one.
fn statistics(seeds: std::ops::Range<u64>) -> Statistics {
    let mut counts = [0; 4];
    let (mut generate_s, mut summary_s, mut draws) = (0.0, 0.0, 0);
    let n = (seeds.end - seeds.start) as f64;
    for seed in seeds {
        let started = Instant::now();
        let c = cave(seed);
        generate_s += started.elapsed().as_secs_f64();
        let started = Instant::now();
        let s = c.summary().unwrap_or_else(|e| panic!("{e}"));
        summary_s += started.elapsed().as_secs_f64();
        draws += c.draw;
        for (slot, problem) in [(0, &s.air), (2, &s.water)] {
            assert!(problem.hybrid || !problem.single_medium, "seed {seed}");
            counts[slot] += usize::from(problem.single_medium);
            counts[slot + 1] += usize::from(problem.hybrid);
        }
    }
    Statistics {
        counts,
        generate_s: generate_s / n,
        summary_s: summary_s / n,
        draws: draws as f64 / n,
    }
}

#[test]
fn statistics_hybrid_connects_more_but_not_all() {
    let n = 20;
    let [air, air_hybrid, water, water_hybrid] = statistics(0..n as u64).counts;
    for (single, hybrid) in [(air, air_hybrid), (water, water_hybrid)] {
        assert!(
            single > 0 && single < hybrid && hybrid < n,
            "{single} {hybrid} of {n}"
        );
    }
}

/// The figures reported for 200 caves: `cargo test -p sitl --release --lib cave -- --ignored
/// --nocapture`.
#[test]
#[ignore = "measurement over 200 caves; run explicitly"]
fn statistics_over_200_caves() {
    let s = statistics(0..200);
    let [air, air_hybrid, water, water_hybrid] = s.counts;
    println!(
        "200 caves: generate {:.2} ms, summary {:.2} ms per cave, {:.1} draws per seed; air \
         endpoints connect air-only {air}, hybrid {air_hybrid}; water endpoints water-only \
         {water}, hybrid {water_hybrid}",
        s.generate_s * 1e3,
        s.summary_s * 1e3,
        s.draws
    );
}
