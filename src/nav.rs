//! Camera poses from an autopilot's WGS84 positions and NED attitudes (see [`Nav`]).

// Floating-point matrix and vector arithmetic (nalgebra): nothing here
// overflows or wraps, non-finite results are checked where they matter.
#![cfg_attr(not(test), allow(clippy::arithmetic_side_effects))]
use map_3d::Ellipsoid;
use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};

use crate::camera::Pose;
use crate::error::{Error, Result};

/// How far a quaternion's norm may be from 1 before it is taken as a wrong
/// input rather than rounding: autopilots send single-precision quaternions,
/// normalised to about 1e-7, and a norm off by more than this is a unit or
/// field-order mistake, not noise.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// The largest height above the ellipsoid accepted, metres. Far above any
/// aircraft's; it keeps the ECEF arithmetic well inside its exact range.
pub const MAX_HEIGHT_M: f64 = 1.0e6;

/// The lowest height accepted, metres: below the deepest point of the geoid's
/// undulation plus any real terrain.
pub const MIN_HEIGHT_M: f64 = -1.0e4;

/// The largest distance from the station to the UAV accepted, metres. A radio
/// relay sees its station from a few kilometres; this keeps positions and the
/// projection well conditioned.
pub const MAX_RANGE_M: f64 = 1.0e6;

/// A WGS84 position: latitude and longitude in degrees, height above the
/// ellipsoid in metres (what a GNSS receiver reports, not height above sea level).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    /// Latitude, degrees, −90 to 90, positive north.
    pub lat_deg: f64,
    /// Longitude, degrees, −180 to 180 (any finite value is wrapped), positive east.
    pub lon_deg: f64,
    /// Height above the WGS84 ellipsoid, metres.
    pub height_m: f64,
}

impl Geodetic {
    /// A WGS84 position from `[lat_deg, lon_deg, height_m]`.
    pub fn new(lat_deg: f64, lon_deg: f64, height_m: f64) -> Self {
        Self {
            lat_deg,
            lon_deg,
            height_m,
        }
    }

    fn check(&self, field: &'static str) -> Result<()> {
        let bad = |value: f64, range: &'static str| Error::NavOutOfRange {
            field,
            value,
            range,
        };
        if !(self.lat_deg.is_finite() && self.lat_deg.abs() <= 90.0) {
            return Err(bad(self.lat_deg, "latitude within [-90, 90] degrees"));
        }
        if !self.lon_deg.is_finite() {
            return Err(bad(self.lon_deg, "a finite longitude in degrees"));
        }
        if !(self.height_m.is_finite() && (MIN_HEIGHT_M..=MAX_HEIGHT_M).contains(&self.height_m)) {
            return Err(bad(
                self.height_m,
                "height within [-1e4, 1e6] m of the ellipsoid",
            ));
        }
        Ok(())
    }

    fn radians(&self) -> (f64, f64) {
        (self.lat_deg.to_radians(), self.lon_deg.to_radians())
    }
}

/// Where the camera centre is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UavPosition {
    /// A WGS84 position of the camera centre.
    Geodetic(Geodetic),
    /// Metres north, east and down of the station, in the station's NED frame.
    /// The UAV's own NED frame (the attitude's reference) is still the one at
    /// the geodetic point this offset reaches.
    Ned([f64; 3]),
}

/// The body's attitude relative to the local NED frame at the UAV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Attitude {
    /// `[roll, pitch, yaw]` in degrees, aerospace z-y-x order (see the module docs).
    EulerDeg([f64; 3]),
    /// The Hamilton quaternion `[w, x, y, z]` taking body vectors into NED.
    Quaternion([f64; 4]),
}

/// Everything that makes a pose from navigation.
///
/// Camera poses from what an autopilot reports: WGS84 positions, the body's
/// attitude in the local north-east-down (NED) frame, and the camera's mount on
/// the body.
///
/// The detector's world frame is then the local NED frame at the station (the
/// pattern's origin): x north, y east, z down, in metres, so a `[pattern]`'s
/// markers are metres north, east and down of the station.
///
/// Frames, all right-handed:
/// - **station NED** (the world): tangent to the WGS84 ellipsoid at the station;
/// - **UAV NED**: tangent at the UAV. Its axes differ from the station's by the
///   angle between the two verticals (about 0.018° per 2 km of ground distance),
///   which on the flight camera is several pixels, so attitude is carried from
///   the UAV's NED through ECEF into the station's, never taken as if the two
///   frames were parallel;
/// - **body**: forward, right, down. The attitude (roll φ, pitch θ, yaw ψ) turns
///   the UAV's NED into the body by ψ about down, then θ about the new right, then
///   φ about the newest forward: the aerospace z-y-x order of PX4 and ArduPilot,
///   so the body→NED matrix is `Rz(ψ)·Ry(θ)·Rx(φ)` with active rotations. A
///   quaternion is the Hamilton quaternion taking body vectors into NED;
/// - **mount**: the camera's own forward, right, down, given relative to the
///   body in the same order and sense. At zero the optical axis is the body's
///   forward axis; a camera looking straight down has pitch −90°;
/// - **camera**: x right, y down, z along the optical axis (the crate's
///   convention), i.e. mount right, mount down, mount forward.
///
/// Geodesy (geodetic ↔ ECEF ↔ local NED on WGS84) comes from the `map_3d`
/// crate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nav {
    /// The pattern's origin.
    pub station: Geodetic,
    /// The camera centre.
    pub uav: UavPosition,
    /// The body's attitude in the UAV's NED frame.
    pub attitude: Attitude,
    /// The camera relative to the body, `[roll, pitch, yaw]` degrees, same order.
    pub mount_deg: [f64; 3],
}

impl Nav {
    /// A navigation solution with the camera on the body's axes (mount all zero).
    pub fn new(station: Geodetic, uav: UavPosition, attitude: Attitude) -> Self {
        Self {
            station,
            uav,
            attitude,
            mount_deg: [0.0; 3],
        }
    }

    /// The same with the camera mounted at `[roll, pitch, yaw]` degrees on the body.
    #[must_use]
    pub fn with_mount_deg(mut self, mount_deg: [f64; 3]) -> Self {
        self.mount_deg = mount_deg;
        self
    }

    /// The world→camera pose, the world being the station's NED frame.
    ///
    /// # Errors
    /// A latitude outside ±90°, a height or range beyond the limits above,
    /// non-finite numbers, or a quaternion whose norm is not 1 within
    /// [`QUATERNION_NORM_TOLERANCE`].
    pub fn pose(&self) -> Result<Pose> {
        self.station.check("nav.station")?;
        let (lat0, lon0) = self.station.radians();
        let h0 = self.station.height_m;
        // The camera centre in the station's NED frame, and the UAV's own
        // latitude and longitude, whose NED frame the attitude is given in.
        let (position, lat, lon) = match self.uav {
            UavPosition::Ned(ned) => {
                check_finite3("nav.uav_ned", ned)?;
                let [n, e, d] = ned;
                let (lat, lon, _) = map_3d::ned2geodetic(n, e, d, lat0, lon0, h0, Ellipsoid::WGS84);
                (Vector3::from(ned), lat, lon)
            }
            UavPosition::Geodetic(uav) => {
                uav.check("nav.uav")?;
                let (lat, lon) = uav.radians();
                let (n, e, d) =
                    map_3d::geodetic2ned(lat, lon, uav.height_m, lat0, lon0, h0, Ellipsoid::WGS84);
                (Vector3::new(n, e, d), lat, lon)
            }
        };
        let range = position.norm();
        if !(range.is_finite() && range <= MAX_RANGE_M) {
            return Err(Error::NavOutOfRange {
                field: "nav.uav",
                value: range,
                range: "within 1e6 m of the station",
            });
        }
        let body_to_ned = match self.attitude {
            Attitude::EulerDeg(a) => {
                check_finite3("nav.attitude_deg", a)?;
                aerospace_deg(a)
            }
            Attitude::Quaternion(q) => quaternion(q)?,
        };
        check_finite3("nav.mount_deg", self.mount_deg)?;
        let mount_to_body = aerospace_deg(self.mount_deg);
        // UAV NED -> ECEF -> station NED: the two verticals' angle is kept.
        let uav_ned_to_station = ecef_to_ned(lat0, lon0) * ecef_to_ned(lat, lon).transpose();
        let camera_to_world = uav_ned_to_station * body_to_ned * mount_to_body * camera_to_mount();
        Pose::new(camera_to_world.transpose(), position)
    }
}

impl Pose {
    /// The world→camera pose from navigation; see [`Nav::pose`] and the
    /// [`Nav`] for the frames.
    ///
    /// # Errors
    /// As [`Nav::pose`].
    pub fn from_nav(nav: &Nav) -> Result<Self> {
        nav.pose()
    }
}

/// Body→NED (or mount→body) for `[roll, pitch, yaw]` degrees:
/// `Rz(yaw)·Ry(pitch)·Rx(roll)`, active, which nalgebra's Euler constructor is.
fn aerospace_deg(a: [f64; 3]) -> Matrix3<f64> {
    let [roll, pitch, yaw] = a;
    Rotation3::from_euler_angles(roll.to_radians(), pitch.to_radians(), yaw.to_radians())
        .into_inner()
}

fn quaternion(q: [f64; 4]) -> Result<Matrix3<f64>> {
    let [w, x, y, z] = q;
    let quat = Quaternion::new(w, x, y, z);
    let norm = quat.norm();
    if !(norm.is_finite() && (norm - 1.0).abs() <= QUATERNION_NORM_TOLERANCE) {
        return Err(Error::NavOutOfRange {
            field: "nav.attitude_quat",
            value: norm,
            range: "a unit quaternion [w, x, y, z] (norm 1 within 1e-3)",
        });
    }
    Ok(UnitQuaternion::from_quaternion(quat)
        .to_rotation_matrix()
        .into_inner())
}

/// Camera (right, down, forward) → mount (forward, right, down): the columns are
/// the camera's axes written in the mount's.
fn camera_to_mount() -> Matrix3<f64> {
    Matrix3::new(0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0)
}

/// The rotation taking ECEF vectors into the NED frame at (`lat`, `lon`) radians,
/// built from `map_3d`'s vector rotation (ECEF → ENU) applied to the ECEF axes.
fn ecef_to_ned(lat: f64, lon: f64) -> Matrix3<f64> {
    let mut m = Matrix3::zeros();
    for (j, axis) in [Vector3::x(), Vector3::y(), Vector3::z()]
        .iter()
        .enumerate()
    {
        let (e, n, u) = map_3d::uvw2enu(axis.x, axis.y, axis.z, lat, lon);
        m.set_column(j, &Vector3::new(n, e, -u));
    }
    m
}

fn check_finite3(field: &'static str, v: [f64; 3]) -> Result<()> {
    match v.iter().find(|x| !x.is_finite()) {
        Some(&value) => Err(Error::NonFinite { field, value }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests;
