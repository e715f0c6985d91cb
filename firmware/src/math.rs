//! Small geometric helpers on nalgebra's fixed-size types (no allocation).
//!
//! Transcendental functions go through `libm` so the host build and the MCU build compute
//! the same numbers.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Three-vector of `f32`.
pub type Vec3 = Vector3<f32>;
/// Unit quaternion of `f32`, Hamilton, scalar first, body to inertial.
pub type Quat = UnitQuaternion<f32>;

/// `value` as a whole number `0..=max` (a message id, an item or mode number sent as a
/// float), or `None` (NaN, infinite, negative, fractional or above `max`).
pub fn whole_number(value: f32, max: u32) -> Option<u32> {
    let whole = value as u32;
    (value >= 0.0 && whole <= max && whole as f32 == value).then_some(whole)
}

/// `[x, y, z]` as a vector.
pub fn vec3(a: [f32; 3]) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}

/// True when every component is finite.
pub fn is_finite3(v: &Vec3) -> bool {
    v.iter().all(|c| c.is_finite())
}

/// Euclidean norm through `libm`.
pub fn norm3(v: &Vec3) -> f32 {
    libm::sqrtf(v.dot(v))
}

/// `v / |v|`, or `None` when `v` is (nearly) zero or not finite.
pub fn unit3(v: &Vec3) -> Option<Vec3> {
    let n = norm3(v);
    if n.is_finite() && n > 1e-9 {
        Some(v / n)
    } else {
        None
    }
}

/// The skew-symmetric matrix of the paper (`w~ x = w x x`), applied as a cross product.
pub fn cross(a: &Vec3, b: &Vec3) -> Vec3 {
    a.cross(b)
}

/// Rotates a body-frame vector into the inertial frame: `q (x) v (x) q*`.
pub fn rotate(q: &Quat, v: &Vec3) -> Vec3 {
    q.transform_vector(v)
}

/// Rotates an inertial vector into the body frame: `q* (x) v (x) q`.
pub fn rotate_inverse(q: &Quat, v: &Vec3) -> Vec3 {
    q.inverse_transform_vector(v)
}

/// Builds a unit quaternion from scalar-first components, normalising with `libm`.
/// Returns identity for a zero or non-finite input.
pub fn quat_from_wxyz(w: f32, x: f32, y: f32, z: f32) -> Quat {
    let n = libm::sqrtf(w * w + x * x + y * y + z * z);
    if !(n.is_finite() && n > 1e-12) {
        return Quat::identity();
    }
    Quat::new_unchecked(Quaternion::new(w / n, x / n, y / n, z / n))
}

/// Shortest-arc rotation taking unit vector `from` onto unit vector `to` (paper Section II-B):
/// `q = [1 + from.to, from x to] / sqrt(2 (1 + from.to))`.
///
/// At the antipodal singularity (`to = -from`) it returns a half turn about an axis
/// perpendicular to `from`.
pub fn shortest_arc(from: &Vec3, to: &Vec3) -> Quat {
    let c = from.dot(to);
    let axis = from.cross(to);
    if 1.0 + c < 1e-6 {
        // Any axis perpendicular to `from` will do.
        let helper = if from.x.abs() < 0.9 {
            Vec3::x()
        } else {
            Vec3::y()
        };
        let perp = unit3(&from.cross(&helper)).unwrap_or_else(Vec3::x);
        return quat_from_wxyz(0.0, perp.x, perp.y, perp.z);
    }
    let s = libm::sqrtf(2.0 * (1.0 + c));
    quat_from_wxyz((1.0 + c) / s, axis.x / s, axis.y / s, axis.z / s)
}

/// Rotation by `yaw` radians about the inertial down axis, `[cos(yaw/2), 0, 0, sin(yaw/2)]`.
pub fn yaw_quaternion(yaw: f32) -> Quat {
    quat_from_wxyz(libm::cosf(yaw / 2.0), 0.0, 0.0, libm::sinf(yaw / 2.0))
}

/// Roll, pitch, yaw (rad) of a body-to-inertial quaternion, ZYX convention.
pub fn euler_angles(q: &Quat) -> [f32; 3] {
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    let roll = libm::atan2f(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y));
    let pitch = libm::asinf((2.0 * (w * y - z * x)).clamp(-1.0, 1.0));
    let yaw = libm::atan2f(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z));
    [roll, pitch, yaw]
}

/// Angle between the body's thrust axis and the inertial up direction (tilt), rad.
pub fn tilt_angle(q: &Quat) -> f32 {
    let thrust = rotate(q, &Vec3::new(0.0, 0.0, -1.0));
    libm::acosf((-thrust.z).clamp(-1.0, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Vec3, b: &Vec3, tol: f32) -> bool {
        (a - b).norm() < tol
    }

    #[test]
    fn shortest_arc_maps_from_onto_to() {
        let from = Vec3::new(0.0, 0.0, -1.0);
        for to in [
            Vec3::new(0.3, -0.2, -0.9),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 0.0, 1.0),
            from,
        ] {
            let to = unit3(&to).unwrap_or(from);
            let q = shortest_arc(&from, &to);
            assert!(close(&rotate(&q, &from), &to, 1e-5), "{to:?}");
            assert!((q.norm() - 1.0).abs() < 1e-5);
        }
    }

    #[test]
    fn shortest_arc_has_no_yaw_twist() {
        let from = Vec3::new(0.0, 0.0, -1.0);
        let to = unit3(&Vec3::new(0.2, 0.1, -1.0)).unwrap_or(from);
        let q = shortest_arc(&from, &to);
        // The rotation axis is horizontal, so the quaternion has no z component.
        assert!(q.k.abs() < 1e-7);
    }

    #[test]
    fn rotations_round_trip_and_euler_angles_read_back() {
        let q = quat_from_wxyz(0.9, 0.1, -0.2, 0.3);
        let v = Vec3::new(1.0, 2.0, 3.0);
        assert!(close(&rotate_inverse(&q, &rotate(&q, &v)), &v, 1e-5));
        let yaw = yaw_quaternion(0.5);
        let e = euler_angles(&yaw);
        assert!(e[0].abs() < 1e-6 && e[1].abs() < 1e-6 && (e[2] - 0.5).abs() < 1e-6);
        assert!(tilt_angle(&yaw) < 1e-3);
    }

    #[test]
    fn degenerate_inputs_give_identity_or_none() {
        assert_eq!(quat_from_wxyz(f32::NAN, 0.0, 0.0, 0.0), Quat::identity());
        assert_eq!(unit3(&Vec3::zeros()), None);
        assert_eq!(unit3(&Vec3::new(f32::INFINITY, 0.0, 0.0)), None);
    }
}
