//! Rotations on nalgebra types: Cayley (Rodrigues) parameters, rotation vectors (axis-angle),
//! z-y-x Euler angles robust at gimbal lock, geodesic angles, and projection onto SO(3).
//!
//! Conventions (all angles in radians):
//! - [`skew`]`(v)` is the matrix with `skew(v)·x = v × x`.
//! - Cayley parameters `c = tan(θ/2)·axis`; `R = (I − [c]×)⁻¹(I + [c]×)`. They diverge at
//!   θ = π, where [`cayley_from_matrix`] returns [`Error::Singular`].
//! - z-y-x Euler angles (yaw ψ about z, pitch θ about the new y, roll φ about the newest x,
//!   intrinsic; SciPy's `'ZYX'`): `R = Rz(ψ)·Ry(θ)·Rx(φ)`. At gimbal lock (|cos θ| below
//!   [`GIMBAL_LOCK_EPS`]) only ψ − φ (θ = +90°) or ψ + φ (θ = −90°) is determined; the
//!   convention is **roll = 0** and yaw carries the whole rotation about the vertical, which is
//!   SciPy's choice too. The returned angles rebuild the rotation to rounding, and at lock
//!   to within |cos θ| < [`GIMBAL_LOCK_EPS`].
//! - [`geodesic_angle`]`(a, b)` is the angle of `aᵀb` in `[0, π]`.
use std::f64::consts::PI;

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::{Error, Result};

/// Below this |cos pitch| the z-y-x decomposition is treated as gimbal-locked.
pub const GIMBAL_LOCK_EPS: f64 = 1e-10;

/// The skew-symmetric (cross-product) matrix of `v`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The vector of a skew-symmetric matrix: the inverse of [`skew`] applied to `(m − mᵀ)/2`.
pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    ) * 0.5
}

/// The rotation of Cayley parameters `c`: `R = I + 2/(1 + |c|²)·(S + S²)`, `S = [c]×`, which
/// equals `(I − S)⁻¹(I + S)`.
pub fn matrix_from_cayley(c: &Vector3<f64>) -> Matrix3<f64> {
    let s = skew(c);
    Matrix3::identity() + (s + s * s) * (2.0 / (1.0 + c.norm_squared()))
}

/// The Cayley parameters of a rotation: `c = 2·vee(R) / (1 + tr R) = tan(θ/2)·axis`, where
/// `vee(R) = sin θ·axis`. Errors with [`Error::Singular`] within `1e-12` of `1 + tr R = 0` (θ = π).
pub fn cayley_from_matrix(r: &Matrix3<f64>) -> Result<Vector3<f64>> {
    let den = 1.0 + r.trace();
    if den < 1e-12 {
        return Err(Error::Singular {
            what: "Cayley parameterisation",
            angle_rad: rotation_angle(r),
        });
    }
    Ok(vee(r) * (2.0 / den))
}

/// The rotation vector (axis · angle, angle in `[0, π]`) of a rotation matrix, robust at 0
/// and π (through a unit quaternion, Shepperd's branch choice in nalgebra).
pub fn rotation_vector(r: &Matrix3<f64>) -> Vector3<f64> {
    let q = quaternion(r);
    // q and −q are the same rotation; take w ≥ 0 so the angle is in [0, π].
    let (w, v) = if q.w < 0.0 {
        (-q.w, -q.imag())
    } else {
        (q.w, q.imag())
    };
    let s = v.norm();
    if s < 1e-300 {
        return Vector3::zeros();
    }
    let angle = 2.0 * s.atan2(w);
    v * (angle / s)
}

/// The rotation of a rotation vector (the exponential map, Rodrigues' formula).
pub fn matrix_from_rotation_vector(v: &Vector3<f64>) -> Matrix3<f64> {
    let theta = v.norm();
    let k = skew(v);
    let (a, b) = if theta < 1e-6 {
        // Taylor series of sin θ/θ and (1 − cos θ)/θ².
        let t2 = theta * theta;
        (1.0 - t2 / 6.0, 0.5 - t2 / 24.0)
    } else {
        (theta.sin() / theta, (1.0 - theta.cos()) / (theta * theta))
    };
    Matrix3::identity() + k * a + k * k * b
}

/// The unit quaternion of a rotation matrix (assumed orthonormal).
pub fn quaternion(r: &Matrix3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(*r))
}

/// The rotation angle of `r` in `[0, π]`: `atan2(|vee(R − Rᵀ)|, (tr R − 1)/2)`, accurate at
/// both ends.
pub fn rotation_angle(r: &Matrix3<f64>) -> f64 {
    let s = vee(r).norm();
    let c = (r.trace() - 1.0) * 0.5;
    s.atan2(c)
}

/// The geodesic distance on SO(3): the angle of `aᵀ·b` in `[0, π]`.
pub fn geodesic_angle(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    rotation_angle(&(a.transpose() * b))
}

/// Elementary rotation about x.
pub fn rot_x(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Elementary rotation about y.
pub fn rot_y(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Elementary rotation about z.
pub fn rot_z(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// z-y-x Euler angles, radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EulerZyx {
    /// ψ, about z, in (−π, π].
    pub yaw: f64,
    /// θ, about y, in [−π/2, π/2].
    pub pitch: f64,
    /// φ, about x, in (−π, π]; 0 at gimbal lock.
    pub roll: f64,
    /// Whether |cos θ| < [`GIMBAL_LOCK_EPS`] (roll was set to 0).
    pub gimbal_lock: bool,
}

impl EulerZyx {
    /// The angles as `[yaw, pitch, roll]` (the paper's `[φz, φy, φx]` order).
    pub fn to_array(&self) -> [f64; 3] {
        [self.yaw, self.pitch, self.roll]
    }
}

/// `Rz(yaw)·Ry(pitch)·Rx(roll)`.
pub fn matrix_from_euler_zyx(yaw: f64, pitch: f64, roll: f64) -> Matrix3<f64> {
    rot_z(yaw) * rot_y(pitch) * rot_x(roll)
}

/// Decomposes `r` into z-y-x Euler angles (see the module docs for the gimbal-lock rule).
///
/// `pitch = atan2(−r20, hypot(r00, r10))` and `yaw = atan2(r10, r00)`. Roll is not taken from
/// `atan2(r21, r22)`, whose entries shrink with cos θ, but from the combination the large
/// entries fix to full precision: `φ − ψ = atan2(r01 − r12, r11 + r02)` (divided by 1 + sin θ)
/// for θ ≥ 0 and `φ + ψ = atan2(−(r01 + r12), r11 − r02)` (divided by 1 − sin θ) for θ < 0.
/// The angles then rebuild `r` to rounding even near lock, where yaw and roll are individually
/// ill-conditioned (their error grows like ε / cos θ, the rebuilt matrix's does not). At lock
/// roll = 0 and yaw is the determined combination; the rebuild is then off by at most
/// |cos θ| < [`GIMBAL_LOCK_EPS`] in the entries that vanish with cos θ.
pub fn euler_zyx_from_matrix(r: &Matrix3<f64>) -> EulerZyx {
    let cp = r[(0, 0)].hypot(r[(1, 0)]);
    let pitch = (-r[(2, 0)]).atan2(cp);
    // ψ − φ (θ ≥ 0) or ψ + φ (θ < 0), whichever the large entries determine.
    let up = r[(2, 0)] <= 0.0;
    let combined = if up {
        (r[(1, 2)] - r[(0, 1)]).atan2(r[(1, 1)] + r[(0, 2)])
    } else {
        (-(r[(0, 1)] + r[(1, 2)])).atan2(r[(1, 1)] - r[(0, 2)])
    };
    if cp < GIMBAL_LOCK_EPS {
        EulerZyx {
            yaw: combined,
            pitch,
            roll: 0.0,
            gimbal_lock: true,
        }
    } else {
        let yaw = r[(1, 0)].atan2(r[(0, 0)]);
        let roll = if up { yaw - combined } else { combined - yaw };
        EulerZyx {
            yaw,
            pitch,
            roll: wrap_pi(roll),
            gimbal_lock: false,
        }
    }
}

/// Wraps an angle into (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let mut x = a % t;
    if x <= -PI {
        x += t;
    } else if x > PI {
        x -= t;
    }
    x
}

/// How far a matrix is from SO(3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrthonormalityReport {
    /// max |(MᵀM − I)_ij|.
    pub max_orthogonality_error: f64,
    /// det M.
    pub determinant: f64,
    /// Frobenius distance ‖M − R‖ to the nearest rotation R.
    pub projection_distance: f64,
}

/// Checks every entry is finite (row-major index in the error).
pub fn check_finite(what: &'static str, m: &Matrix3<f64>) -> Result<()> {
    for i in 0..3 {
        for j in 0..3 {
            if !m[(i, j)].is_finite() {
                return Err(Error::NonFinite {
                    what,
                    index: 3 * i + j,
                });
            }
        }
    }
    Ok(())
}

/// The rotation nearest to `m` in the Frobenius norm: `U·diag(1, 1, det(U Vᵀ))·Vᵀ` from the
/// SVD `m = U Σ Vᵀ`, with a report of how far `m` was from SO(3).
///
/// Errors: non-finite entries; rank below 2 (the nearest rotation is then not unique).
///
/// ```
/// use nalgebra::Matrix3;
/// use core_math::rotation::{nearest_rotation, rot_z};
/// let noisy = rot_z(0.5) + Matrix3::from_element(1e-4);
/// let (r, rep) = nearest_rotation(&noisy).unwrap();
/// assert!((r.determinant() - 1.0).abs() < 1e-12);
/// assert!(rep.projection_distance < 1e-3);
/// ```
pub fn nearest_rotation(m: &Matrix3<f64>) -> Result<(Matrix3<f64>, OrthonormalityReport)> {
    check_finite("matrix", m)?;
    let svd = m.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return Err(Error::Singular {
            what: "SVD",
            angle_rad: f64::NAN,
        });
    };
    let mut sv: Vec<f64> = svd.singular_values.iter().copied().collect();
    sv.sort_by(|a, b| b.total_cmp(a));
    if sv[0] == 0.0 || sv[1] <= sv[0] * 1e-12 {
        return Err(Error::InvalidParameter {
            name: "matrix rank",
            value: sv[1] / sv[0].max(f64::MIN_POSITIVE),
            reason: "rank below 2: the nearest rotation is not unique",
        });
    }
    let d = (u * vt).determinant().signum();
    let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * vt;
    let mtm = m.transpose() * m - Matrix3::identity();
    let report = OrthonormalityReport {
        max_orthogonality_error: mtm.abs().max(),
        determinant: m.determinant(),
        projection_distance: (m - r).norm(),
    };
    Ok((r, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn unit(v: [f64; 3]) -> Vector3<f64> {
        let v = Vector3::from(v);
        if v.norm() < 1e-6 {
            Vector3::x()
        } else {
            v.normalize()
        }
    }

    /// Naïve reference: Rodrigues' formula written directly from axis and angle.
    fn reference_axis_angle(axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
        let k = skew(axis);
        Matrix3::identity() * angle.cos()
            + k * angle.sin()
            + axis * axis.transpose() * (1.0 - angle.cos())
    }

    fn assert_rot_eq(a: &Matrix3<f64>, b: &Matrix3<f64>, tol: f64) {
        assert!((a - b).abs().max() < tol, "{a} vs {b}");
    }

    #[test]
    fn cayley_matches_the_inverse_form() {
        let c = Vector3::new(0.3, -0.2, 0.9);
        let s = skew(&c);
        let direct = (Matrix3::identity() - s).try_inverse().unwrap() * (Matrix3::identity() + s);
        assert_rot_eq(&matrix_from_cayley(&c), &direct, 1e-14);
        let back = cayley_from_matrix(&direct).unwrap();
        assert!((back - c).norm() < 1e-14);
    }

    #[test]
    fn cayley_is_singular_at_half_turn() {
        let r = rot_x(PI);
        match cayley_from_matrix(&r) {
            Err(Error::Singular { angle_rad, .. }) => assert!((angle_rad - PI).abs() < 1e-12),
            other => panic!("expected Singular, got {other:?}"),
        }
        // 179.9° still works and equals tan(θ/2)
        let t = 179.9f64.to_radians();
        let c = cayley_from_matrix(&rot_y(t)).unwrap();
        assert!((c.y - (t / 2.0).tan()).abs() / c.y < 1e-9);
    }

    #[test]
    fn wrap() {
        assert!((wrap_pi(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_pi(-0.1) + 0.1).abs() < 1e-15);
    }

    #[test]
    fn gimbal_lock_rebuilds() {
        for &pitch in &[FRAC_PI_2, -FRAC_PI_2] {
            for &(yaw, roll) in &[(0.3, 0.0), (1.0, -0.4), (-2.9, 2.9), (PI, PI)] {
                let r = matrix_from_euler_zyx(yaw, pitch, roll);
                let e = euler_zyx_from_matrix(&r);
                assert!(e.gimbal_lock);
                assert_eq!(e.roll, 0.0);
                assert_rot_eq(&matrix_from_euler_zyx(e.yaw, e.pitch, e.roll), &r, 1e-14);
            }
        }
    }

    #[test]
    fn half_turn_rotation_vector() {
        for axis in [Vector3::x(), Vector3::y(), unit([1.0, -2.0, 0.5])] {
            let r = reference_axis_angle(&axis, PI);
            let v = rotation_vector(&r);
            assert!((v.norm() - PI).abs() < 1e-12);
            assert!(v.normalize().cross(&axis).norm() < 1e-7);
            assert_rot_eq(&matrix_from_rotation_vector(&v), &r, 1e-12);
            assert!((rotation_angle(&r) - PI).abs() < 1e-12);
        }
    }

    #[test]
    fn nearest_rotation_fixes_reflections_and_rejects_rank_one() {
        let refl = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
        let (r, rep) = nearest_rotation(&refl).unwrap();
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        assert!((rep.determinant + 1.0).abs() < 1e-12);
        let rank1 = Vector3::new(1.0, 2.0, 3.0) * Vector3::new(1.0, 0.0, 0.0).transpose();
        assert!(nearest_rotation(&rank1).is_err());
        let mut nan = Matrix3::identity();
        nan[(1, 2)] = f64::NAN;
        assert_eq!(
            nearest_rotation(&nan).unwrap_err(),
            Error::NonFinite {
                what: "matrix",
                index: 5
            }
        );
    }

    proptest! {
        #[test]
        fn exp_log_round_trip(ax in prop::array::uniform3(-1.0f64..1.0), angle in 0.0f64..=PI) {
            let axis = unit(ax);
            let r = reference_axis_angle(&axis, angle);
            prop_assert!((matrix_from_rotation_vector(&(axis * angle)) - r).abs().max() < 1e-12);
            let v = rotation_vector(&r);
            prop_assert!((matrix_from_rotation_vector(&v) - r).abs().max() < 1e-12);
            prop_assert!((rotation_angle(&r) - angle).abs() < 1e-7);
            prop_assert!((r.transpose() * r - Matrix3::identity()).abs().max() < 1e-14);
            prop_assert!((r.determinant() - 1.0).abs() < 1e-14);
        }

        #[test]
        fn cayley_round_trip(ax in prop::array::uniform3(-1.0f64..1.0), angle in 0.0f64..3.1) {
            let axis = unit(ax);
            let r = reference_axis_angle(&axis, angle);
            let c = cayley_from_matrix(&r).unwrap();
            prop_assert!((c - axis * (angle / 2.0).tan()).norm() < 1e-9 * (1.0 + c.norm()));
            prop_assert!((matrix_from_cayley(&c) - r).abs().max() < 1e-12);
        }

        #[test]
        fn euler_round_trip(yaw in -PI..PI, pitch in -FRAC_PI_2..=FRAC_PI_2, roll in -PI..PI) {
            let r = matrix_from_euler_zyx(yaw, pitch, roll);
            let e = euler_zyx_from_matrix(&r);
            prop_assert!((matrix_from_euler_zyx(e.yaw, e.pitch, e.roll) - r).abs().max() < 1e-12);
            if pitch.cos() > 1e-6 {
                prop_assert!((e.pitch - pitch).abs() < 1e-9);
                prop_assert!(geodesic_angle(&rot_z(e.yaw), &rot_z(yaw)) < 1e-9);
            }
        }

        #[test]
        fn euler_round_trip_near_lock(
            yaw in -PI..PI,
            log_dp in -16.0f64..-5.0,
            roll in -PI..PI,
            sign in prop::bool::ANY,
            ax in prop::array::uniform3(-3.0f64..3.0),
        ) {
            let dp = 10f64.powf(log_dp);
            let pitch = if sign { FRAC_PI_2 - dp } else { -FRAC_PI_2 + dp };
            let r0 = matrix_from_euler_zyx(yaw, pitch, roll);
            // The same rotation with rounding errors of absolute size ε in every entry, as a
            // measured or composed matrix has (r0's small entries are exact to ε relative).
            let a = matrix_from_rotation_vector(&Vector3::from(ax));
            for r in [r0, a * (a.transpose() * r0)] {
                let e = euler_zyx_from_matrix(&r);
                let tol = 1e-14 + if e.gimbal_lock { 2.0 * GIMBAL_LOCK_EPS } else { 0.0 };
                let err = (matrix_from_euler_zyx(e.yaw, e.pitch, e.roll) - r).abs().max();
                prop_assert!(err < tol, "rebuild error {err:e} at cos pitch {:e}", pitch.cos());
                prop_assert!(e.yaw > -PI && e.yaw <= PI && e.roll > -PI && e.roll <= PI);
            }
        }

        #[test]
        fn geodesic_is_a_metric(a in prop::array::uniform3(-3.0f64..3.0), b in prop::array::uniform3(-3.0f64..3.0)) {
            let ra = matrix_from_rotation_vector(&Vector3::from(a));
            let rb = matrix_from_rotation_vector(&Vector3::from(b));
            let d = geodesic_angle(&ra, &rb);
            prop_assert!((d - geodesic_angle(&rb, &ra)).abs() < 1e-12);
            prop_assert!((0.0..=PI).contains(&d));
            prop_assert!(geodesic_angle(&ra, &ra) < 1e-7);
        }

        #[test]
        fn projection_recovers_perturbed_rotation(a in prop::array::uniform3(-3.0f64..3.0), noise in prop::array::uniform9(-1e-3f64..1e-3)) {
            let r = matrix_from_rotation_vector(&Vector3::from(a));
            let m = r + Matrix3::from_row_slice(&noise);
            let (p, rep) = nearest_rotation(&m).unwrap();
            prop_assert!((p.transpose() * p - Matrix3::identity()).abs().max() < 1e-12);
            prop_assert!((p.determinant() - 1.0).abs() < 1e-12);
            prop_assert!(geodesic_angle(&p, &r) < 5e-3);
            // no rotation is closer than the projection: compare with the truth
            prop_assert!(rep.projection_distance <= (m - r).norm() + 1e-12);
        }
    }
}
