//! The JSON interface of the `pose-calib` tool (also usable from code).
//!
//! Angles in the JSON are degrees; covariances of angles are deg². Matrices are nested rows;
//! frame rotations may be given as 3×3 or 4×4 (homogeneous; the rotation block is used).
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use core_math::rotation::euler_zyx_from_matrix;

use crate::Error;
use crate::frames::{self, DEFAULT_ROTATION_TOLERANCE};
use crate::solve::{Method, P3, SolveParams, solve};
use crate::uncertainty::{PointNoise, TrackerNoise, euler_covariance, rotation_covariance};

/// A `solve` request.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolveRequest {
    /// Targets at the start pose, tracker frame.
    pub before: Vec<[f64; 3]>,
    /// The same targets after the motion.
    pub after: Vec<[f64; 3]>,
    /// Optional non-negative weights, one per pair.
    #[serde(default)]
    pub weights: Option<Vec<f64>>,
    /// Point noise σ per coordinate (same unit as the points); isotropic model.
    #[serde(default)]
    pub sigma: Option<f64>,
    /// A laser-tracker noise model instead of `sigma`.
    #[serde(default)]
    pub tracker_noise: Option<TrackerNoise>,
    /// `R_B^L` (3×3 or 4×4).
    #[serde(default)]
    pub base_in_tracker: Option<Vec<Vec<f64>>>,
    /// `R_E0^B` (3×3 or 4×4).
    #[serde(default)]
    pub tool_in_base_before: Option<Vec<Vec<f64>>>,
    /// The controller's nominal `R_E1^B` (3×3 or 4×4).
    #[serde(default)]
    pub nominal_tool_in_base_after: Option<Vec<Vec<f64>>>,
    /// Method (overridden by the command line's `--method`).
    #[serde(default)]
    pub method: Option<Method>,
}

/// Covariance block of a response.
#[derive(Debug, Clone, Serialize)]
pub struct CovarianceOut {
    /// Where the noise came from: `sigma`, `tracker_noise` or `residuals`.
    pub source: &'static str,
    /// Cov(δ) of the tracker-frame rotation, rad² (left perturbation).
    pub rotation_rad2: [[f64; 3]; 3],
    /// √trace, degrees: the RMS rotation error predicted.
    pub rms_angle_deg: f64,
    /// The σ used (estimated from residuals, or given).
    pub sigma: Option<f64>,
    /// Cov of `euler_zyx_deg` (deg²); absent near gimbal lock or without frames.
    pub euler_zyx_deg2: Option<[[f64; 3]; 3]>,
}

/// Orientation error block.
pub type OrientationErrorOut = frames::OrientationError;

/// A `solve` response.
#[derive(Debug, Clone, Serialize)]
pub struct SolveResponse {
    /// The method used.
    pub method: &'static str,
    /// Rotation carrying the centred `before` onto the centred `after`, tracker frame.
    pub rotation: [[f64; 3]; 3],
    /// `after ≈ rotation · before + translation`.
    pub translation: [f64; 3],
    /// Rotation angle, degrees.
    pub rotation_angle_deg: f64,
    /// Weighted RMS residual, the points' unit.
    pub rms_residual: f64,
    /// Newton iterations (refined method).
    pub iterations: usize,
    /// Present when σ is given or estimable (always, for n ≥ 3).
    pub covariance: Option<CovarianceOut>,
    /// Frobenius distance of the supplied `base_in_tracker` to SO(3) before projection.
    pub base_in_tracker_projection_distance: Option<f64>,
    /// `R_E1^B`.
    pub tool_in_base_after: Option<[[f64; 3]; 3]>,
    /// z-y-x angles of `R_E1^B`, `[φz, φy, φx]`, degrees (roll = 0 at gimbal lock).
    pub euler_zyx_deg: Option<[f64; 3]>,
    /// Against `nominal_tool_in_base_after`.
    pub orientation_error: Option<OrientationErrorOut>,
}

/// A `calibrate-base` request.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrateRequest {
    /// Tool-centre positions in the base frame.
    pub base_points: Vec<[f64; 3]>,
    /// The same positions measured by the tracker.
    pub tracker_points: Vec<[f64; 3]>,
    /// Optional weights.
    #[serde(default)]
    pub weights: Option<Vec<f64>>,
}

/// A `calibrate-base` response.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrateResponse {
    /// `R_B^L`.
    pub rotation: [[f64; 3]; 3],
    /// `t_B^L`.
    pub translation: [f64; 3],
    /// Weighted RMS residual distance.
    pub rms_residual: f64,
    /// Per-point residual distances.
    pub residuals: Vec<f64>,
}

fn rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [0, 1, 2].map(|i| [0, 1, 2].map(|j| m[(i, j)]))
}

fn deg2(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    let k = 180.0 / std::f64::consts::PI;
    rows(&(m * k * k))
}

/// Parses a 3×3 or 4×4 nested-row matrix (its rotation block).
pub fn parse_rotation_block(what: &'static str, m: &[Vec<f64>]) -> Result<Matrix3<f64>, Error> {
    let n = m.len();
    if !(n == 3 || n == 4) || m.iter().any(|r| r.len() != n) {
        return Err(Error::InvalidParameter {
            name: what,
            value: n as f64,
            reason: "must be a 3x3 or 4x4 matrix of rows",
        });
    }
    if n == 4 {
        let last = &m[3];
        if last[0] != 0.0 || last[1] != 0.0 || last[2] != 0.0 || last[3] != 1.0 {
            return Err(Error::InvalidParameter {
                name: what,
                value: last[3],
                reason: "a 4x4 matrix must end with the row [0, 0, 0, 1]",
            });
        }
    }
    Ok(Matrix3::from_fn(|i, j| m[i][j]))
}

fn pts(v: &[[f64; 3]]) -> Vec<P3> {
    v.iter().map(|p| P3::from(*p)).collect()
}

/// Runs one `solve` request (`method` overrides the request's own).
pub fn run_solve(req: &SolveRequest, method: Option<Method>) -> Result<SolveResponse, Error> {
    let method = method.or(req.method).unwrap_or_default();
    let before = pts(&req.before);
    let after = pts(&req.after);
    let w = req.weights.as_deref();
    let params = SolveParams::with_method(method).check()?;
    let sol = solve(&before, &after, w, &params)?;
    let (noise, source) = match (req.sigma, req.tracker_noise) {
        (Some(_), Some(_)) => {
            return Err(Error::InvalidParameter {
                name: "sigma",
                value: req.sigma.unwrap_or(f64::NAN),
                reason: "give either `sigma` or `tracker_noise`, not both",
            });
        }
        (Some(sigma), None) => (PointNoise::Isotropic { sigma }, "sigma"),
        (None, Some(t)) => (PointNoise::Tracker(t), "tracker_noise"),
        (None, None) => (PointNoise::FromResiduals, "residuals"),
    };
    let cov = rotation_covariance(&sol, &before, &after, w, &noise).ok();

    let mut resp = SolveResponse {
        method: method.name(),
        rotation: rows(&sol.rotation),
        translation: sol.translation.into(),
        rotation_angle_deg: sol.rotation_angle.to_degrees(),
        rms_residual: sol.rms_residual,
        iterations: sol.iterations,
        covariance: cov.as_ref().map(|c| CovarianceOut {
            source,
            rotation_rad2: rows(&c.rotation),
            rms_angle_deg: c.rms_angle().to_degrees(),
            sigma: c.sigma,
            euler_zyx_deg2: None,
        }),
        base_in_tracker_projection_distance: None,
        tool_in_base_after: None,
        euler_zyx_deg: None,
        orientation_error: None,
    };
    let frame =
        |what, m: &Option<Vec<Vec<f64>>>| -> Result<Option<frames::ProjectedRotation>, Error> {
            m.as_ref()
                .map(|m| {
                    frames::as_rotation(
                        what,
                        &parse_rotation_block(what, m)?,
                        DEFAULT_ROTATION_TOLERANCE,
                    )
                })
                .transpose()
        };
    let base = frame("base_in_tracker", &req.base_in_tracker)?;
    let tool0 = frame("tool_in_base_before", &req.tool_in_base_before)?;
    let nominal = frame(
        "nominal_tool_in_base_after",
        &req.nominal_tool_in_base_after,
    )?;
    if let Some(b) = &base {
        resp.base_in_tracker_projection_distance = Some(b.report.projection_distance);
    }
    if let (Some(b), Some(t0)) = (&base, &tool0) {
        let r1 = frames::tool_in_base_after(&sol.rotation, &b.rotation, &t0.rotation);
        resp.tool_in_base_after = Some(rows(&r1));
        resp.euler_zyx_deg = Some(euler_zyx_from_matrix(&r1).to_array().map(f64::to_degrees));
        if let (Some(c), Some(out)) = (&cov, resp.covariance.as_mut()) {
            // δ_base = R_B^Lᵀ δ_tracker
            let cb = c.rotated(&b.rotation.transpose());
            out.euler_zyx_deg2 = euler_covariance(&r1, &cb).map(|m| deg2(&m));
        }
        if let Some(n) = &nominal {
            resp.orientation_error = Some(frames::orientation_error(&r1, &n.rotation));
        }
    } else if nominal.is_some() {
        return Err(Error::InvalidParameter {
            name: "nominal_tool_in_base_after",
            value: f64::NAN,
            reason: "needs base_in_tracker and tool_in_base_before",
        });
    }
    Ok(resp)
}

/// Runs one `calibrate-base` request.
pub fn run_calibrate(req: &CalibrateRequest) -> Result<CalibrateResponse, Error> {
    let c = frames::calibrate_base(
        &pts(&req.base_points),
        &pts(&req.tracker_points),
        req.weights.as_deref(),
    )?;
    Ok(CalibrateResponse {
        rotation: rows(&c.rotation),
        translation: c.translation.into(),
        rms_residual: c.rms_residual,
        residuals: c.residuals,
    })
}
