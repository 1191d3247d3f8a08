//! The files users have: laser-tracker point exports and robot controllers' pose lists.
//!
//! ## Tracker point exports ([`read_points`])
//!
//! | [`PointFormat`] | layout |
//! |---|---|
//! | `Csv` | comma separated; either no header and the columns `name, x, y, z[, σ \| , σx, σy, σz]`, or a header row naming the columns (any order, extra columns ignored, see below) |
//! | `SpatialAnalyzer { name_fields }` | SpatialAnalyzer's ASCII point export: lines starting `//` are comments (the SA version, frame and axis comments), fields separated by commas or by spaces, `name_fields` name fields (3: *Collection Group Target*, the export's default; 2: *Group Target*; 1: *Target*), then `x y z`, then nothing, one σ, or the three coordinate uncertainties (the export's "coordinate uncertainties" option; other options such as tolerances, time stamps or comments must be off) |
//! | `PolyWorks` | a PolyWorks\|Inspector-style table: lines starting `#` are comments, the first other line is a header naming the columns, fields separated by tabs (or by spaces when the header has no tab) |
//!
//! Header names are matched case-blind, with units in brackets and the characters `. _ -`
//! and spaces removed: the name column is `name`, `point`, `point name`, `label`, `id`,
//! `target` or `feature`; a coordinate is `x`, `meas x`, `measured x` or `actual x` (a
//! measured column wins over a plain one; `nom x`, `nominal x`, `dev x` are ignored); σ is
//! `sigma`, `σ`, `u`, `uncertainty`, `std`, `std dev` or `rms` (one for all three
//! axes), or the same with an axis letter after it (`sigma x`, `ux`, …). PolyWorks' own
//! export options and column titles are configurable and were not at hand when this was
//! written: the table form above is what this reader takes, stated rather than assumed.
//!
//! A tracker's σ is per coordinate, in the points' unit. Points are paired across the two
//! exports by their target name ([`pair_points`]), never by position in the file.
//!
//! ## Robot pose lists ([`read_poses`])
//!
//! One pose per line, comma (or space) separated, an optional header row and an optional
//! leading label column; positions are converted to **metres**.
//!
//! | [`PoseConvention`] | columns | rotation |
//! |---|---|---|
//! | `Abb` | x, y, z (mm), q1, q2, q3, q4 | RAPID `orient`: q1 = w, (q2, q3, q4) = (x, y, z); must be normalised (‖q‖ within [`QUATERNION_NORM_TOLERANCE`] of 1) |
//! | `Kuka` | X, Y, Z (mm), A, B, C (°) | `Rz(A)·Ry(B)·Rx(C)` (z-y′-x″ intrinsic) |
//! | `Fanuc` | X, Y, Z (mm), W, P, R (°) | `Rz(R)·Ry(P)·Rx(W)` (fixed x-y-z) |
//! | `Ur` | x, y, z (m), rx, ry, rz (rad) | rotation vector (axis × angle) |
//! | `RotvecMm`, `RotvecM` | x, y, z (mm or m), rx, ry, rz (rad) | rotation vector: a sensor's pose as OpenCV's `rvec`/`tvec` |
//!
//! The conventions are the controllers' own (ABB's RAPID reference, `orient`; KUKA's and
//! FANUC's as the Roboception pose-format pages state them; the URScript manual,
//! `rotvec2rpy`); the tests check each against the examples those documents print.
use std::str::FromStr;

use nalgebra::Matrix3;

use crate::Error;
use crate::handeye::Pose;
use crate::solve::P3;
use core_math::rotation::{
    euler_zyx_from_matrix, matrix_from_euler_zyx, matrix_from_rotation_vector, rotation_vector,
};
use core_math::text::split_csv;

/// How far from 1 an ABB quaternion's norm may be (RAPID's own data carry 6 decimals).
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-4;

/// One measured target of a tracker export.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerPoint {
    /// The target's name (the pairing key).
    pub name: String,
    /// Spatial Analyzer's collection and group (`Collection::Group`), when exported.
    pub group: Option<String>,
    /// The position, in the file's unit.
    pub position: P3,
    /// σ per coordinate, in the file's unit, when the export has it.
    pub sigma: Option<P3>,
}

/// A tracker point export's layout (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointFormat {
    /// CSV with or without a header.
    Csv,
    /// SpatialAnalyzer's ASCII export with this many name fields (1 to 3).
    SpatialAnalyzer {
        /// 3: Collection Group Target; 2: Group Target; 1: Target.
        name_fields: usize,
    },
    /// A PolyWorks-style table with a header.
    PolyWorks,
}

impl FromStr for PointFormat {
    type Err = String;
    /// `csv`, `sa` (3 name fields), `sa1`, `sa2`, `sa3`, `polyworks`.
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "csv" => PointFormat::Csv,
            "sa" | "sa3" => PointFormat::SpatialAnalyzer { name_fields: 3 },
            "sa2" => PointFormat::SpatialAnalyzer { name_fields: 2 },
            "sa1" => PointFormat::SpatialAnalyzer { name_fields: 1 },
            "polyworks" => PointFormat::PolyWorks,
            _ => {
                return Err(format!(
                    "unknown point format `{s}` (csv, sa, sa1, sa2, sa3, polyworks)"
                ));
            }
        })
    }
}

fn format_error(line: usize, value: &str, reason: &'static str) -> Error {
    Error::Format {
        line,
        value: value.chars().take(80).collect(),
        reason,
    }
}

/// Commas when the line has one, else runs of white space.
fn split_comma_or_space(line: &str) -> Vec<String> {
    if line.contains(',') {
        split_csv(line)
    } else {
        line.split_whitespace().map(str::to_string).collect()
    }
}

fn number(line: usize, s: &str) -> Result<f64, Error> {
    let v: f64 = s
        .parse()
        .map_err(|_| format_error(line, s, "is not a number"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format_error(line, s, "is not finite"))
    }
}

fn is_number(s: &str) -> bool {
    s.parse::<f64>().is_ok()
}

/// What a header cell names.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Cell {
    Name,
    /// Axis 0..3, measured (a `meas`/`actual` prefix) or plain.
    Coord(usize, bool),
    /// σ for all axes (`None`) or one.
    Sigma(Option<usize>),
    Other,
}

fn classify(cell: &str) -> Cell {
    // units in brackets dropped, then separators
    let mut s = String::new();
    let mut depth = 0;
    for c in cell.chars() {
        match c {
            '(' | '[' => depth += 1,
            ')' | ']' => depth -= 1,
            _ if depth > 0 => {}
            '.' | '_' | '-' | ' ' | '\t' => {}
            _ => s.extend(c.to_lowercase()),
        }
    }
    let axis = |c: char| "xyz".find(c);
    if matches!(
        s.as_str(),
        "name" | "point" | "pointname" | "label" | "id" | "target" | "feature" | "featurename"
    ) {
        return Cell::Name;
    }
    for (prefix, measured) in [
        ("", false),
        ("meas", true),
        ("measured", true),
        ("actual", true),
    ] {
        if let Some(rest) = s.strip_prefix(prefix)
            && rest.chars().count() == 1
            && let Some(a) = rest.chars().next().and_then(axis)
        {
            return Cell::Coord(a, measured);
        }
    }
    for stem in ["sigma", "σ", "u", "uncertainty", "std", "stddev", "rms"] {
        if let Some(rest) = s.strip_prefix(stem) {
            if rest.is_empty() {
                return Cell::Sigma(None);
            }
            if rest.chars().count() == 1
                && let Some(a) = rest.chars().next().and_then(axis)
            {
                return Cell::Sigma(Some(a));
            }
        }
    }
    Cell::Other
}

/// Where a table's fields are.
#[derive(Debug, Clone)]
struct Columns {
    name: usize,
    xyz: [usize; 3],
    sigma: Sigma,
}

#[derive(Debug, Clone, Copy)]
enum Sigma {
    None,
    One(usize),
    Three([usize; 3]),
}

impl Columns {
    fn from_header(line: usize, cells: &[String]) -> Result<Columns, Error> {
        let kinds: Vec<Cell> = cells.iter().map(|c| classify(c)).collect();
        let find = |want: &dyn Fn(Cell) -> bool| kinds.iter().position(|&k| want(k));
        let name = find(&|k| k == Cell::Name)
            .ok_or_else(|| format_error(line, &cells.join(","), "has no name column"))?;
        let mut xyz = [0; 3];
        for (a, slot) in xyz.iter_mut().enumerate() {
            *slot = find(&|k| k == Cell::Coord(a, true))
                .or_else(|| find(&|k| k == Cell::Coord(a, false)))
                .ok_or_else(|| format_error(line, &cells.join(","), "lacks an x, y or z column"))?;
        }
        let per_axis: Vec<Option<usize>> = (0..3)
            .map(|a| find(&|k| k == Cell::Sigma(Some(a))))
            .collect();
        let sigma = if let [Some(x), Some(y), Some(z)] = per_axis[..] {
            Sigma::Three([x, y, z])
        } else if let Some(s) = find(&|k| k == Cell::Sigma(None)) {
            Sigma::One(s)
        } else {
            Sigma::None
        };
        Ok(Columns { name, xyz, sigma })
    }

    fn read(&self, line: usize, f: &[String]) -> Result<TrackerPoint, Error> {
        let get = |i: usize| {
            f.get(i)
                .map(String::as_str)
                .ok_or_else(|| format_error(line, &f.join(","), "has too few fields"))
        };
        let name = get(self.name)?.to_string();
        if name.is_empty() {
            return Err(format_error(line, &f.join(","), "has an empty name"));
        }
        let c = |i: usize| -> Result<f64, Error> { number(line, get(i)?) };
        let position = P3::new(c(self.xyz[0])?, c(self.xyz[1])?, c(self.xyz[2])?);
        let sigma = match self.sigma {
            Sigma::None => None,
            Sigma::One(i) => Some(P3::repeat(c(i)?)),
            Sigma::Three([x, y, z]) => Some(P3::new(c(x)?, c(y)?, c(z)?)),
        };
        Ok(TrackerPoint {
            name,
            group: None,
            position,
            sigma,
        })
    }
}

/// Reads a tracker export (see the module docs for the layouts). Errors name the line (1
/// based) and the field: a field that is not a finite number, a missing column, a row too
/// short, two targets with one name ([`Error::DuplicateName`]), an empty file.
pub fn read_points(text: &str, format: PointFormat) -> Result<Vec<TrackerPoint>, Error> {
    let mut points: Vec<TrackerPoint> = Vec::new();
    let mut columns: Option<Columns> = None;
    let mut tab_separated = false;
    for (i, raw) in text.lines().enumerate() {
        let n = i + 1;
        let line = raw.trim_start_matches('\u{feff}').trim();
        if line.is_empty() {
            continue;
        }
        let point = match format {
            PointFormat::Csv => {
                let f = split_csv(line);
                match &columns {
                    Some(c) => c.read(n, &f)?,
                    None if f.len() >= 4 && !is_number(&f[1]) => {
                        columns = Some(Columns::from_header(n, &f)?);
                        continue;
                    }
                    None => {
                        let sigma = match f.len() {
                            4 => Sigma::None,
                            5 => Sigma::One(4),
                            7 => Sigma::Three([4, 5, 6]),
                            _ => {
                                return Err(format_error(
                                    n,
                                    line,
                                    "needs name, x, y, z and then 0, 1 or 3 sigma fields",
                                ));
                            }
                        };
                        let c = Columns {
                            name: 0,
                            xyz: [1, 2, 3],
                            sigma,
                        };
                        let p = c.read(n, &f)?;
                        columns = Some(c);
                        p
                    }
                }
            }
            PointFormat::SpatialAnalyzer { name_fields } => {
                if line.starts_with("//") {
                    continue;
                }
                if !(1..=3).contains(&name_fields) {
                    return Err(Error::InvalidParameter {
                        name: "name_fields",
                        value: name_fields as f64,
                        reason: "Spatial Analyzer exports have 1, 2 or 3 name fields",
                    });
                }
                let f = split_comma_or_space(line);
                let sigma = match f.len().checked_sub(name_fields + 3) {
                    Some(0) => Sigma::None,
                    Some(1) => Sigma::One(name_fields + 3),
                    Some(3) => Sigma::Three([3, 4, 5].map(|k| name_fields + k)),
                    _ => {
                        return Err(format_error(
                            n,
                            line,
                            "needs the name fields, x, y, z and then 0, 1 or 3 uncertainties",
                        ));
                    }
                };
                let c = Columns {
                    name: name_fields - 1,
                    xyz: [0, 1, 2].map(|k| name_fields + k),
                    sigma,
                };
                let mut p = c.read(n, &f)?;
                p.group = (name_fields > 1).then(|| f[..name_fields - 1].join("::"));
                p
            }
            PointFormat::PolyWorks => {
                if line.starts_with('#') {
                    continue;
                }
                let split = |tabs: bool| -> Vec<String> {
                    if tabs {
                        raw.split('\t').map(|s| s.trim().to_string()).collect()
                    } else {
                        line.split_whitespace().map(str::to_string).collect()
                    }
                };
                match &columns {
                    Some(c) => c.read(n, &split(tab_separated))?,
                    None => {
                        tab_separated = raw.contains('\t');
                        columns = Some(Columns::from_header(n, &split(tab_separated))?);
                        continue;
                    }
                }
            }
        };
        if let Some(s) = point.sigma
            && !s.iter().all(|&v| v > 0.0)
        {
            return Err(format_error(
                n,
                line,
                "has a sigma <= 0 (a perfect measurement cannot be weighed)",
            ));
        }
        if let Some(first) = points.iter().position(|p| p.name == point.name) {
            return Err(Error::DuplicateName {
                name: point.name,
                first,
                second: points.len(),
            });
        }
        points.push(point);
    }
    if points.is_empty() {
        return Err(format_error(0, "", "holds no points"));
    }
    Ok(points)
}

/// Two exports' targets matched by name, in the order of the first.
#[derive(Debug, Clone, PartialEq)]
pub struct PointPairs {
    /// The targets' names.
    pub names: Vec<String>,
    /// Their positions before the motion.
    pub before: Vec<P3>,
    /// After the motion.
    pub after: Vec<P3>,
    /// σ per coordinate before and after, when both exports carry it for every target.
    pub sigma: Option<(Vec<P3>, Vec<P3>)>,
}

/// Pairs the targets measured before and after the motion by name. A target in one export
/// and not the other is an error naming it (a missed reflector must be left out knowingly,
/// not silently).
pub fn pair_points(before: &[TrackerPoint], after: &[TrackerPoint]) -> Result<PointPairs, Error> {
    let missing = |name: &str, reason| Error::Format {
        line: 0,
        value: name.to_string(),
        reason,
    };
    if let Some(p) = after
        .iter()
        .find(|p| !before.iter().any(|b| b.name == p.name))
    {
        return Err(missing(
            &p.name,
            "is measured after the motion but not before",
        ));
    }
    let mut pairs = PointPairs {
        names: Vec::with_capacity(before.len()),
        before: Vec::with_capacity(before.len()),
        after: Vec::with_capacity(before.len()),
        sigma: None,
    };
    let mut sigma = (Vec::new(), Vec::new());
    let mut all_sigma = true;
    for b in before {
        let a = after
            .iter()
            .find(|a| a.name == b.name)
            .ok_or_else(|| missing(&b.name, "is measured before the motion but not after"))?;
        pairs.names.push(b.name.clone());
        pairs.before.push(b.position);
        pairs.after.push(a.position);
        match (b.sigma, a.sigma) {
            (Some(sb), Some(sa)) => {
                sigma.0.push(sb);
                sigma.1.push(sa);
            }
            _ => all_sigma = false,
        }
    }
    pairs.sigma = all_sigma.then_some(sigma);
    Ok(pairs)
}

/// A robot controller's (or a sensor's) pose convention (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseConvention {
    /// ABB: mm and the quaternion q1..q4 (w first).
    Abb,
    /// KUKA: mm and A, B, C in degrees, `Rz(A)·Ry(B)·Rx(C)`.
    Kuka,
    /// FANUC: mm and W, P, R in degrees, `Rz(R)·Ry(P)·Rx(W)`.
    Fanuc,
    /// Universal Robots: m and a rotation vector in radians.
    Ur,
    /// mm and a rotation vector in radians.
    RotvecMm,
    /// m and a rotation vector in radians.
    RotvecM,
}

impl FromStr for PoseConvention {
    type Err = String;
    /// `abb`, `kuka`, `fanuc`, `ur`, `rotvec-mm`, `rotvec-m`.
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "abb" => PoseConvention::Abb,
            "kuka" => PoseConvention::Kuka,
            "fanuc" => PoseConvention::Fanuc,
            "ur" => PoseConvention::Ur,
            "rotvec-mm" => PoseConvention::RotvecMm,
            "rotvec-m" => PoseConvention::RotvecM,
            _ => {
                return Err(format!(
                    "unknown pose convention `{s}` (abb, kuka, fanuc, ur, rotvec-mm, rotvec-m)"
                ));
            }
        })
    }
}

impl PoseConvention {
    /// The number of values per pose (7 for ABB, else 6).
    pub fn value_count(self) -> usize {
        if self == PoseConvention::Abb { 7 } else { 6 }
    }

    /// Metres per unit of the position columns.
    pub fn metres_per_unit(self) -> f64 {
        match self {
            PoseConvention::Ur | PoseConvention::RotvecM => 1.0,
            _ => 1e-3,
        }
    }

    /// The names of the columns, in order.
    pub fn columns(self) -> &'static [&'static str] {
        match self {
            PoseConvention::Abb => &["x_mm", "y_mm", "z_mm", "q1", "q2", "q3", "q4"],
            PoseConvention::Kuka => &["x_mm", "y_mm", "z_mm", "a_deg", "b_deg", "c_deg"],
            PoseConvention::Fanuc => &["x_mm", "y_mm", "z_mm", "w_deg", "p_deg", "r_deg"],
            PoseConvention::Ur | PoseConvention::RotvecM => {
                &["x_m", "y_m", "z_m", "rx_rad", "ry_rad", "rz_rad"]
            }
            PoseConvention::RotvecMm => &["x_mm", "y_mm", "z_mm", "rx_rad", "ry_rad", "rz_rad"],
        }
    }

    /// The rotation of one pose's orientation values (after the three positions).
    pub fn rotation(self, v: &[f64]) -> Result<Matrix3<f64>, Error> {
        if v.len() != self.value_count() - 3 || !v.iter().all(|x| x.is_finite()) {
            return Err(Error::InvalidParameter {
                name: "orientation",
                value: v.len() as f64,
                reason: "needs 4 finite values (ABB) or 3 (the others)",
            });
        }
        Ok(match self {
            PoseConvention::Abb => {
                let norm = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + v[3] * v[3]).sqrt();
                if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
                    return Err(Error::InvalidParameter {
                        name: "quaternion norm",
                        value: norm,
                        reason: "an ABB orient must be normalised (q1² + q2² + q3² + q4² = 1)",
                    });
                }
                let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    v[0], v[1], v[2], v[3],
                ));
                *q.to_rotation_matrix().matrix()
            }
            PoseConvention::Kuka => {
                matrix_from_euler_zyx(v[0].to_radians(), v[1].to_radians(), v[2].to_radians())
            }
            PoseConvention::Fanuc => {
                matrix_from_euler_zyx(v[2].to_radians(), v[1].to_radians(), v[0].to_radians())
            }
            PoseConvention::Ur | PoseConvention::RotvecMm | PoseConvention::RotvecM => {
                matrix_from_rotation_vector(&P3::new(v[0], v[1], v[2]))
            }
        })
    }

    /// One pose from its values (positions in the convention's unit, converted to metres).
    pub fn pose(self, v: &[f64]) -> Result<Pose, Error> {
        if v.len() != self.value_count() {
            return Err(Error::LengthMismatch {
                what: "pose values",
                expected: self.value_count(),
                got: v.len(),
            });
        }
        if let Some(index) = v.iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFinite {
                what: "pose values",
                index,
            });
        }
        Ok(Pose {
            rotation: self.rotation(&v[3..])?,
            translation: P3::new(v[0], v[1], v[2]) * self.metres_per_unit(),
        })
    }

    /// The values of a pose (translation in metres) in this convention: the inverse of
    /// [`PoseConvention::pose`]. ABB's quaternion has q1 ≥ 0; KUKA's and FANUC's angles
    /// follow [`euler_zyx_from_matrix`] (B or P in [−90°, 90°]).
    pub fn values(self, p: &Pose) -> Vec<f64> {
        let t = p.translation / self.metres_per_unit();
        let mut v = vec![t.x, t.y, t.z];
        match self {
            PoseConvention::Abb => {
                let q = core_math::rotation::quaternion(&p.rotation).into_inner();
                let q = if q.w < 0.0 { -q } else { q };
                v.extend([q.w, q.i, q.j, q.k]);
            }
            PoseConvention::Kuka | PoseConvention::Fanuc => {
                let e = euler_zyx_from_matrix(&p.rotation);
                let [a, b, c] = [e.yaw, e.pitch, e.roll].map(f64::to_degrees);
                if self == PoseConvention::Kuka {
                    v.extend([a, b, c]);
                } else {
                    v.extend([c, b, a]);
                }
            }
            PoseConvention::Ur | PoseConvention::RotvecMm | PoseConvention::RotvecM => {
                v.extend(rotation_vector(&p.rotation).iter());
            }
        }
        v
    }
}

/// Reads a pose list (see the module docs). Errors name the line: a field that is not a
/// finite number, a row with the wrong count, an ABB quaternion that is not normalised, an
/// empty list.
pub fn read_poses(text: &str, convention: PoseConvention) -> Result<Vec<Pose>, Error> {
    let k = convention.value_count();
    let mut poses = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let n = i + 1;
        let line = raw.trim_start_matches('\u{feff}').trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with("//") {
            continue;
        }
        let f = split_comma_or_space(line);
        let first_numeric = f.first().is_some_and(|s| is_number(s));
        // a header: nothing numeric (it names the columns)
        if poses.is_empty() && !f.iter().any(|s| is_number(s)) {
            continue;
        }
        let values = match (f.len(), first_numeric) {
            (m, true) if m == k => &f[..],
            (m, false) if m == k + 1 => &f[1..],
            _ => {
                return Err(format_error(
                    n,
                    line,
                    "has the wrong number of fields for this convention (a label may lead)",
                ));
            }
        };
        let v = values
            .iter()
            .map(|s| number(n, s))
            .collect::<Result<Vec<f64>, Error>>()?;
        let pose = convention.pose(&v).map_err(|e| match e {
            Error::InvalidParameter { reason, .. } => format_error(n, line, reason),
            other => other,
        })?;
        poses.push(pose);
    }
    if poses.is_empty() {
        return Err(format_error(0, "", "holds no poses"));
    }
    Ok(poses)
}

#[cfg(test)]
mod tests {
    use super::*;
    use core_math::rotation::geodesic_angle;

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    /// The URScript manual (SW 5.21 and 10.7, `rpy2rotvec` / `rotvec2rpy`) prints, for
    /// `Rrpy = Rz(yaw)·Ry(pitch)·Rx(roll)`: `rpy2rotvec([3.14, 1.57, 0]) = [2.22153, 0.00177,
    /// −2.21976]` and `rotvec2rpy([3.14, 1.57, 0]) = [−2.80856, −0.16202, 0.9]` (five
    /// decimals). KUKA's A-B-C and FANUC's W-P-R are the same product of axis rotations
    /// (yaw = A = R, pitch = B = P, roll = C = W), so the same numbers check those
    /// conversions, in degrees.
    #[test]
    #[allow(clippy::approx_constant)] // the manual's literal inputs 3.14 and 1.57, not π
    fn ur_manual_examples_through_every_euler_convention() {
        let (roll, pitch, yaw) = (3.14f64, 1.57f64, 0.0f64);
        let rotvec = [2.22153, 0.00177, -2.21976];
        let kuka = [
            0.0,
            0.0,
            0.0,
            yaw.to_degrees(),
            pitch.to_degrees(),
            roll.to_degrees(),
        ];
        let fanuc = [
            0.0,
            0.0,
            0.0,
            roll.to_degrees(),
            pitch.to_degrees(),
            yaw.to_degrees(),
        ];
        for (conv, v) in [(PoseConvention::Kuka, kuka), (PoseConvention::Fanuc, fanuc)] {
            let p = conv.pose(&v).unwrap();
            let ur = PoseConvention::Ur.values(&p);
            assert!(close(&ur[3..], &rotvec, 5e-6), "{conv:?}: {ur:?}");
        }
        // rotvec2rpy([3.14, 1.57, 0]) → roll, pitch, yaw
        let p = PoseConvention::Ur
            .pose(&[0.0, 0.0, 0.0, 3.14, 1.57, 0.0])
            .unwrap();
        let (r, pi, y) = (-2.80856f64, -0.16202f64, 0.9f64);
        let k = PoseConvention::Kuka.values(&p);
        assert!(
            close(
                &k[3..],
                &[y.to_degrees(), pi.to_degrees(), r.to_degrees()],
                5e-6f64.to_degrees()
            ),
            "{k:?}"
        );
        let f = PoseConvention::Fanuc.values(&p);
        assert!(
            close(
                &f[3..],
                &[r.to_degrees(), pi.to_degrees(), y.to_degrees()],
                5e-6f64.to_degrees()
            ),
            "{f:?}"
        );
    }

    /// ABB's RAPID reference manual, data type `orient`, example 1: a tool whose z′ axis
    /// points along the base's x axis with y′ = y (x′ = −z) has the orientation q1 = 0.707,
    /// q2 = 0, q3 = 0.707, q4 = 0; and `[1, 0, 0, 0]` is no rotation.
    #[test]
    #[allow(clippy::approx_constant)] // RAPID data's seven decimals of √½, as a controller writes them
    fn abb_rapid_orient_example() {
        let r = Matrix3::from_columns(&[
            P3::new(0.0, 0.0, -1.0),
            P3::new(0.0, 1.0, 0.0),
            P3::new(1.0, 0.0, 0.0),
        ]);
        let p = Pose {
            rotation: r,
            translation: P3::new(0.5, 0.0, 0.25),
        };
        let v = PoseConvention::Abb.values(&p);
        assert!(
            close(&v, &[500.0, 0.0, 250.0, 0.707, 0.0, 0.707, 0.0], 1.1e-4),
            "{v:?}"
        );
        let back = PoseConvention::Abb
            .pose(&[500.0, 0.0, 250.0, 0.7071068, 0.0, 0.7071068, 0.0])
            .unwrap();
        assert!(geodesic_angle(&back.rotation, &r) < 1e-6);
        assert!((back.translation - p.translation).norm() < 1e-12);
        let id = PoseConvention::Abb
            .pose(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
            .unwrap();
        assert_eq!(id.rotation, Matrix3::identity());
    }

    /// The Roboception pose-format pages' closed forms for KUKA A-B-C and FANUC W-P-R to a
    /// quaternion (x, y, z, w), an independent formula for the same convention.
    #[test]
    fn kuka_and_fanuc_match_the_documented_quaternion_formulas() {
        let doc_q = |a: f64, b: f64, c: f64| {
            let (a, b, c) = (
                a.to_radians() / 2.0,
                b.to_radians() / 2.0,
                c.to_radians() / 2.0,
            );
            let (ca, sa, cb, sb, cc, sc) = (a.cos(), a.sin(), b.cos(), b.sin(), c.cos(), c.sin());
            [
                ca * cb * cc + sa * sb * sc,
                ca * cb * sc - sa * sb * cc,
                ca * sb * cc + sa * cb * sc,
                sa * cb * cc - ca * sb * sc,
            ]
        };
        for (a, b, c) in [
            (30.0, -20.0, 170.0),
            (-120.0, 60.0, 5.0),
            (90.0, 0.0, -90.0),
        ] {
            let q = doc_q(a, b, c);
            let q = if q[0] < 0.0 { q.map(|v| -v) } else { q };
            let kuka = PoseConvention::Kuka
                .pose(&[0.0, 0.0, 0.0, a, b, c])
                .unwrap();
            let fanuc = PoseConvention::Fanuc
                .pose(&[0.0, 0.0, 0.0, c, b, a])
                .unwrap();
            for p in [kuka, fanuc] {
                let v = PoseConvention::Abb.values(&p);
                assert!(close(&v[3..], &q, 1e-12), "{a} {b} {c}: {v:?} vs {q:?}");
            }
        }
    }

    #[test]
    fn every_convention_round_trips() {
        let p = Pose {
            rotation: matrix_from_euler_zyx(0.7, -0.4, 2.9),
            translation: P3::new(0.812, -0.304, 1.2205),
        };
        for conv in [
            PoseConvention::Abb,
            PoseConvention::Kuka,
            PoseConvention::Fanuc,
            PoseConvention::Ur,
            PoseConvention::RotvecMm,
            PoseConvention::RotvecM,
        ] {
            let q = conv.pose(&conv.values(&p)).unwrap();
            assert!(geodesic_angle(&q.rotation, &p.rotation) < 1e-12, "{conv:?}");
            assert!((q.translation - p.translation).norm() < 1e-12, "{conv:?}");
        }
    }

    #[test]
    fn pose_lists_read_with_header_and_labels() {
        let text = "name,x,y,z,a,b,c\nP1,1000,0,500,90,0,180\nP2, 800, 100, 450, 0, 45, -180\n";
        let poses = read_poses(text, PoseConvention::Kuka).unwrap();
        assert_eq!(poses.len(), 2);
        assert!((poses[0].translation - P3::new(1.0, 0.0, 0.5)).norm() < 1e-15);
        let want = matrix_from_euler_zyx(0.0, 45f64.to_radians(), -std::f64::consts::PI);
        assert!(geodesic_angle(&poses[1].rotation, &want) < 1e-12);
        let ur = read_poses("0.1 0.2 0.3 0 0 1.5707963267948966\n", PoseConvention::Ur).unwrap();
        assert!((ur[0].rotation[(1, 0)] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn bad_pose_lists_name_the_line() {
        let e = read_poses("1,2,3,0.9,0,0,0\n", PoseConvention::Abb).unwrap_err();
        assert!(matches!(e, Error::Format { line: 1, .. }), "{e}");
        assert!(e.to_string().contains("normalised"), "{e}");
        let e = read_poses("x,y,z,a,b,c\n1,2,3,4,5\n", PoseConvention::Kuka).unwrap_err();
        assert!(matches!(e, Error::Format { line: 2, .. }), "{e}");
        let e = read_poses("1,2,3,4,5,nan\n", PoseConvention::Fanuc).unwrap_err();
        assert!(matches!(e, Error::Format { line: 1, .. }), "{e}");
        let e = read_poses("1,2,3,4,5,abc\n", PoseConvention::Fanuc).unwrap_err();
        assert!(e.to_string().contains("abc"), "{e}");
        assert!(read_poses("# nothing\n", PoseConvention::Ur).is_err());
    }

    #[test]
    fn csv_with_and_without_header() {
        let plain = "P1,0,0,0\nP2,150,0,0\nP3,0,120,0\n";
        let p = read_points(plain, PointFormat::Csv).unwrap();
        assert_eq!(p.len(), 3);
        assert_eq!(p[1].position, P3::new(150.0, 0.0, 0.0));
        assert_eq!(p[1].sigma, None);
        let headed = "\"Point Name\",Sigma [mm],Z (mm),Y (mm),X (mm),Comment\n\
                      \"A, left\",0.02,3,2,1,ok\nB,0.03,6,5,4,\n";
        let p = read_points(headed, PointFormat::Csv).unwrap();
        assert_eq!(p[0].name, "A, left");
        assert_eq!(p[0].position, P3::new(1.0, 2.0, 3.0));
        assert_eq!(p[1].sigma, Some(P3::repeat(0.03)));
        let three = "T1,1,2,3,0.01,0.02,0.03\n";
        let p = read_points(three, PointFormat::Csv).unwrap();
        assert_eq!(p[0].sigma, Some(P3::new(0.01, 0.02, 0.03)));
    }

    /// The layout SpatialAnalyzer's user manual describes for "Export ASCII Formatted Points":
    /// `//` comment lines, then `CollectionName GroupName TargetName x y z` (spaces or commas),
    /// coordinate uncertainties after the coordinates when exported.
    #[test]
    fn spatial_analyzer_exports() {
        let text = "// SA Version: 2023.1\n// Working Frame: A::World\n\
                    A Home T1 1500.125 -200.500 310.000\n\
                    A Home T2 1650.000 -200.500 310.000 0.010 0.012 0.015\n";
        let p = read_points(text, PointFormat::SpatialAnalyzer { name_fields: 3 }).unwrap();
        assert_eq!(p[0].name, "T1");
        assert_eq!(p[0].group.as_deref(), Some("A::Home"));
        assert_eq!(p[0].position, P3::new(1500.125, -200.5, 310.0));
        assert_eq!(p[1].sigma, Some(P3::new(0.010, 0.012, 0.015)));
        let commas = "T1,1,2,3\nT2,4,5,6,0.02\n";
        let p = read_points(commas, PointFormat::SpatialAnalyzer { name_fields: 1 }).unwrap();
        assert_eq!(p[1].sigma, Some(P3::repeat(0.02)));
        let e = read_points(
            "A Home T1 1 2\n",
            PointFormat::SpatialAnalyzer { name_fields: 3 },
        )
        .unwrap_err();
        assert!(matches!(e, Error::Format { line: 1, .. }), "{e}");
    }

    #[test]
    fn polyworks_tables_by_header() {
        let text = "# PolyWorks|Inspector export\n\
                    Name\tNom. X\tNom. Y\tNom. Z\tMeas. X\tMeas. Y\tMeas. Z\tDev 3D\n\
                    Target 1\t0\t0\t0\t0.01\t-0.02\t0.03\t0.04\n\
                    Target 2\t150\t0\t0\t150.02\t0.01\t0.00\t0.02\n";
        let p = read_points(text, PointFormat::PolyWorks).unwrap();
        assert_eq!(p[0].name, "Target 1");
        assert_eq!(p[1].position, P3::new(150.02, 0.01, 0.0));
        let e = read_points("Name\tX\tY\n", PointFormat::PolyWorks).unwrap_err();
        assert!(e.to_string().contains("x, y or z"), "{e}");
    }

    #[test]
    fn bad_point_files_are_typed_errors() {
        let dup = read_points("P1,0,0,0\nP1,1,0,0\n", PointFormat::Csv).unwrap_err();
        assert!(
            matches!(
                dup,
                Error::DuplicateName {
                    first: 0,
                    second: 1,
                    ..
                }
            ),
            "{dup}"
        );
        let nan = read_points("P1,0,NaN,0\n", PointFormat::Csv).unwrap_err();
        assert!(matches!(nan, Error::Format { line: 1, .. }), "{nan}");
        let short = read_points("P1,0,0,0\nP2,1,0\n", PointFormat::Csv).unwrap_err();
        assert!(matches!(short, Error::Format { line: 2, .. }), "{short}");
        let zero = read_points("P1,0,0,0,0\n", PointFormat::Csv).unwrap_err();
        assert!(zero.to_string().contains("sigma"), "{zero}");
        assert!(read_points("\n\n", PointFormat::Csv).is_err());
        let bad_fields = read_points("T 1 2 3\n", PointFormat::SpatialAnalyzer { name_fields: 4 });
        assert!(matches!(bad_fields, Err(Error::InvalidParameter { .. })));
    }

    #[test]
    fn pairing_is_by_name() {
        let b = read_points(
            "P1,0,0,0,0.01\nP2,1,0,0,0.01\nP3,0,1,0,0.01\n",
            PointFormat::Csv,
        )
        .unwrap();
        let a = read_points(
            "P3,5,1,0,0.02\nP1,5,0,0,0.02\nP2,6,0,0,0.02\n",
            PointFormat::Csv,
        )
        .unwrap();
        let pairs = pair_points(&b, &a).unwrap();
        assert_eq!(pairs.names, ["P1", "P2", "P3"]);
        assert_eq!(pairs.after[2], P3::new(5.0, 1.0, 0.0));
        assert_eq!(pairs.sigma.unwrap().1[0], P3::repeat(0.02));
        let a2 = read_points("P1,5,0,0\nP2,6,0,0\nP4,5,1,0\n", PointFormat::Csv).unwrap();
        let e = pair_points(&b, &a2).unwrap_err();
        assert!(e.to_string().contains("P4"), "{e}");
        let a3 = read_points("P1,5,0,0\nP2,6,0,0\n", PointFormat::Csv).unwrap();
        let e = pair_points(&b, &a3).unwrap_err();
        assert!(e.to_string().contains("P3"), "{e}");
        assert!(
            pair_points(&b, &a3[..0])
                .unwrap_err()
                .to_string()
                .contains("P1")
        );
    }
}
