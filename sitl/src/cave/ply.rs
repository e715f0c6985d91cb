//! ASCII PLY export of a cave's rock surface, for ParaView or MeshLab.

use std::collections::HashMap;
use std::io::{self, Write};

use shared::Medium;

use super::Cave;

/// Face colour on the boundary of free air, RGB.
const AIR_FACE_RGB: [u8; 3] = [214, 190, 150];
/// Face colour on the boundary of free water, RGB.
const WATER_FACE_RGB: [u8; 3] = [70, 130, 200];

/// One square face: four corners in doubled voxel coordinates (so half-integer corners are
/// integers), counter-clockwise seen from the rock side, and the medium of its free voxel.
struct Quad {
    corners: [[i64; 3]; 4],
    medium: Medium,
}

impl Cave {
    /// Writes the truth's free/rock boundary as an ASCII PLY mesh: one quad per face of a free
    /// voxel that borders rock or the edge of the grid, oriented with its normal pointing out
    /// of the free space, coloured by the free voxel's medium. Vertices are shared between
    /// quads. Vertex coordinates are `(x, -y, -h)` in metres, the cave frame turned 180 degrees
    /// about x so that a z-up viewer shows the surface on top and the cave the right way round.
    pub fn to_ply<W: Write>(&self, out: &mut W) -> io::Result<()> {
        let quads = self.boundary_quads();
        let mut vertex_of: HashMap<[i64; 3], usize> = HashMap::new();
        let mut vertices: Vec<[i64; 3]> = Vec::new();
        let faces: Vec<([usize; 4], Medium)> = quads
            .iter()
            .map(|quad| {
                let ids = quad.corners.map(|c| {
                    *vertex_of.entry(c).or_insert_with(|| {
                        vertices.push(c);
                        vertices.len() - 1
                    })
                });
                (ids, quad.medium)
            })
            .collect();
        writeln!(out, "ply")?;
        writeln!(out, "format ascii 1.0")?;
        writeln!(
            out,
            "comment AQWUA cave seed {} dims {}x{}x{} water level h={} (voxel units, 1 m)",
            self.seed, self.dims[0], self.dims[1], self.dims[2], self.water_level
        )?;
        writeln!(
            out,
            "comment vertex = (x, -y, -h) m; faces bound the free space"
        )?;
        writeln!(out, "element vertex {}", vertices.len())?;
        writeln!(out, "property float x")?;
        writeln!(out, "property float y")?;
        writeln!(out, "property float z")?;
        writeln!(out, "element face {}", faces.len())?;
        writeln!(out, "property list uchar int vertex_indices")?;
        writeln!(out, "property uchar red")?;
        writeln!(out, "property uchar green")?;
        writeln!(out, "property uchar blue")?;
        writeln!(out, "end_header")?;
        for [x, y, h] in &vertices {
            let half = |c: i64| c as f64 / 2.0;
            writeln!(out, "{} {} {}", half(*x), -half(*y), -half(*h))?;
        }
        for ([a, b, c, d], medium) in &faces {
            let [r, g, bl] = match medium {
                Medium::Air => AIR_FACE_RGB,
                Medium::Water => WATER_FACE_RGB,
            };
            writeln!(out, "4 {a} {b} {c} {d} {r} {g} {bl}")?;
        }
        Ok(())
    }

    /// Faces between a free truth voxel and rock or the outside, in voxel order.
    fn boundary_quads(&self) -> Vec<Quad> {
        let [nx, ny, nh] = self.dims;
        let mut quads = Vec::new();
        for k in 0..nh {
            for j in 0..ny {
                for i in 0..nx {
                    if self.is_obstacle_truth(i, j, k) {
                        continue;
                    }
                    let centre = [i, j, k].map(|c| 2 * c as i64);
                    for axis in 0..3 {
                        for sign in [-1i64, 1] {
                            let mut n = [i, j, k];
                            let rock = match n[axis].checked_add_signed(sign as isize) {
                                Some(c) => {
                                    n[axis] = c;
                                    self.is_obstacle_truth(n[0], n[1], n[2])
                                }
                                None => true,
                            };
                            if rock {
                                quads.push(Quad {
                                    corners: face_corners(centre, axis, sign),
                                    medium: self.medium_of(k),
                                });
                            }
                        }
                    }
                }
            }
        }
        quads
    }
}

/// Corners of the face of the voxel at doubled `centre` whose outward normal is `sign` along
/// `axis`, counter-clockwise seen from outside (right-hand rule gives the normal).
fn face_corners(centre: [i64; 3], axis: usize, sign: i64) -> [[i64; 3]; 4] {
    let u = (axis + 1) % 3;
    let v = (axis + 2) % 3;
    let corner = |du: i64, dv: i64| {
        let mut c = centre;
        c[axis] += sign;
        c[u] += du;
        c[v] += dv;
        c
    };
    let ccw = [corner(-1, -1), corner(1, -1), corner(1, 1), corner(-1, 1)];
    if sign > 0 {
        ccw
    } else {
        [ccw[0], ccw[3], ccw[2], ccw[1]]
    }
}
