use super::*;
use nalgebra::Vector3;

/// Rotations built from sines and cosines of round angles agree with the
/// hand-worked matrices to rounding; 1e-12 leaves room for a few dozen
/// operations' worth of f64 error.
const EXACT: f64 = 1e-12;
/// Between two points a few kilometres apart the verticals differ by about
/// 1e-4 rad; cases that ignore that angle on purpose allow this much.
const NEAR_VERTICAL: f64 = 1e-3;

fn tokyo() -> Geodetic {
    Geodetic::new(35.6812, 139.7671, 40.0)
}

fn pose(uav: UavPosition, attitude: Attitude, mount: [f64; 3]) -> Pose {
    let nav = Nav::new(tokyo(), uav, attitude).with_mount_deg(mount);
    match Pose::from_nav(&nav) {
        Ok(p) => p,
        Err(e) => panic!("pose from {nav:?}: {e}"),
    }
}

/// The camera's axes (x right, y down, z forward) written in the world frame.
fn axes(p: &Pose) -> [Vector3<f64>; 3] {
    let r = p.rotation().transpose();
    [
        r.column(0).into_owned(),
        r.column(1).into_owned(),
        r.column(2).into_owned(),
    ]
}

fn close(a: &Vector3<f64>, b: [f64; 3], tol: f64) {
    let d = (a - Vector3::from(b)).amax();
    assert!(d <= tol, "{a:?} vs {b:?}: {d:e} > {tol:e}");
}

#[test]
fn level_camera_on_the_nose_looks_north() {
    // At the station itself the two NED frames coincide: the hand-worked axes
    // hold to rounding. Forward = north, right = east, down = down.
    let p = pose(
        UavPosition::Ned([0.0; 3]),
        Attitude::EulerDeg([0.0; 3]),
        [0.0; 3],
    );
    let [x, y, z] = axes(&p);
    close(&x, [0.0, 1.0, 0.0], EXACT);
    close(&y, [0.0, 0.0, 1.0], EXACT);
    close(&z, [1.0, 0.0, 0.0], EXACT);
}

#[test]
fn yaw_turns_about_down() {
    // Yaw 90°: the nose points east, the right wing south.
    let p = pose(
        UavPosition::Ned([0.0; 3]),
        Attitude::EulerDeg([0.0, 0.0, 90.0]),
        [0.0; 3],
    );
    let [x, y, z] = axes(&p);
    close(&z, [0.0, 1.0, 0.0], EXACT);
    close(&x, [-1.0, 0.0, 0.0], EXACT);
    close(&y, [0.0, 0.0, 1.0], EXACT);
}

#[test]
fn camera_pitched_down_90_looks_straight_down() {
    // Mount pitch −90°: the optical axis is the body's down, image up is the
    // nose (north at yaw 0), image right stays the right wing (east). A station
    // right below the UAV falls on the optical axis.
    let p = pose(
        UavPosition::Ned([0.0, 0.0, -500.0]),
        Attitude::EulerDeg([0.0; 3]),
        [0.0, -90.0, 0.0],
    );
    let [x, y, z] = axes(&p);
    close(&z, [0.0, 0.0, 1.0], NEAR_VERTICAL);
    close(&x, [0.0, 1.0, 0.0], NEAR_VERTICAL);
    close(&y, [-1.0, 0.0, 0.0], NEAR_VERTICAL);
    let station = p.to_camera(&Vector3::zeros());
    assert!(station.z > 499.0 && station.x.abs() < 1e-6 && station.y.abs() < 1e-6);
}

#[test]
fn bank_dips_the_right_wing() {
    // Roll 30° right: forward stays north; the right wing (image right) dips
    // down by 30°, so image down leans west.
    let p = pose(
        UavPosition::Ned([0.0; 3]),
        Attitude::EulerDeg([30.0, 0.0, 0.0]),
        [0.0; 3],
    );
    let [x, y, z] = axes(&p);
    let (s, c) = 30f64.to_radians().sin_cos();
    close(&z, [1.0, 0.0, 0.0], EXACT);
    close(&x, [0.0, c, s], EXACT);
    close(&y, [0.0, -s, c], EXACT);
}

#[test]
fn pitch_up_raises_the_nose() {
    let p = pose(
        UavPosition::Ned([0.0; 3]),
        Attitude::EulerDeg([0.0, 10.0, 0.0]),
        [0.0; 3],
    );
    let [_, _, z] = axes(&p);
    let (s, c) = 10f64.to_radians().sin_cos();
    close(&z, [c, 0.0, -s], EXACT);
}

#[test]
fn quaternion_matches_euler() {
    // The Hamilton quaternion of yaw 90° is [cos 45°, 0, 0, sin 45°]; a general
    // attitude's quaternion, written out by nalgebra, gives the same pose.
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let a = pose(
        UavPosition::Ned([10.0, -20.0, -300.0]),
        Attitude::Quaternion([h, 0.0, 0.0, h]),
        [0.0; 3],
    );
    let b = pose(
        UavPosition::Ned([10.0, -20.0, -300.0]),
        Attitude::EulerDeg([0.0, 0.0, 90.0]),
        [0.0; 3],
    );
    assert!((a.rotation() - b.rotation()).amax() <= EXACT);

    let (roll, pitch, yaw) = (12.0f64, -7.0f64, 211.0f64);
    let q =
        UnitQuaternion::from_euler_angles(roll.to_radians(), pitch.to_radians(), yaw.to_radians());
    let a = pose(
        UavPosition::Ned([0.0; 3]),
        Attitude::Quaternion([q.w, q.i, q.j, q.k]),
        [1.0, 2.0, 3.0],
    );
    let b = pose(
        UavPosition::Ned([0.0; 3]),
        Attitude::EulerDeg([roll, pitch, yaw]),
        [1.0, 2.0, 3.0],
    );
    assert!((a.rotation() - b.rotation()).amax() <= EXACT);
}

#[test]
fn verticals_of_station_and_uav_differ() {
    // A level camera 2 km north of a station on the equator: its forward axis
    // follows the UAV's horizon, tilted down in the station's frame by the
    // angle between the verticals, 2000 m over the meridian radius of
    // curvature at the equator, a(1 − e²) = 6335439 m: 0.018087°.
    let station = Geodetic::new(0.0, 0.0, 0.0);
    let lat = (2000.0f64 / 6_335_439.0).to_degrees();
    let nav = Nav::new(
        station,
        UavPosition::Geodetic(Geodetic::new(lat, 0.0, 0.0)),
        Attitude::EulerDeg([0.0; 3]),
    );
    let p = Pose::from_nav(&nav).unwrap_or_else(|e| panic!("{e}"));
    let [_, _, z] = axes(&p);
    let tilt_deg = z.z.atan2(z.x).to_degrees();
    // 1e-6° is far below the 0.0003° one flight-camera pixel subtends and far
    // above the meridian-radius approximation's error over 2 km.
    assert!(
        (tilt_deg - lat).abs() < 1e-6 && (lat - 0.018087).abs() < 1e-6,
        "tilt {tilt_deg}°"
    );
    // The verticals' angle is the difference of geodetic latitudes. The camera
    // centre is 2 km north and, the surface curving away below the station's
    // tangent plane, 2000²/(2·6335439) = 0.3157 m below it.
    let t = p.position();
    assert!((t.x - 2000.0).abs() < 1e-3 && t.y.abs() < 1e-6, "{t:?}");
    assert!((t.z - 0.3157).abs() < 2e-3, "down {}", t.z);
}

#[test]
fn geodetic_and_ned_positions_agree() {
    // The UAV given as WGS84 and as the station-NED offset of the same point
    // gives the same pose (round trip geodetic -> NED -> geodetic).
    let uav = Geodetic::new(35.6950, 139.7600, 640.0);
    let a = pose(
        UavPosition::Geodetic(uav),
        Attitude::EulerDeg([5.0, -3.0, 120.0]),
        [0.0, -30.0, 90.0],
    );
    let ned = *a.position();
    let b = pose(
        UavPosition::Ned([ned.x, ned.y, ned.z]),
        Attitude::EulerDeg([5.0, -3.0, 120.0]),
        [0.0, -30.0, 90.0],
    );
    // Positions are equal by construction; rotations differ only by the
    // geodetic round trip's rounding (the ellipsoid solution is iterative).
    assert!((a.position() - b.position()).amax() <= EXACT);
    assert!((a.rotation() - b.rotation()).amax() <= 1e-9);
    // About 1.5 km north and 640 m west: the fix in the example.
    assert!(ned.x > 1500.0 && ned.x < 1560.0 && ned.y < -600.0 && ned.y > -680.0);
}

#[test]
fn antimeridian_is_continuous() {
    // The same two points 0.001° of longitude apart, once across the
    // antimeridian and once across Greenwich, give the same offset and attitude.
    let at = |lon0: f64, lon1: f64| {
        let nav = Nav::new(
            Geodetic::new(-17.0, lon0, 10.0),
            UavPosition::Geodetic(Geodetic::new(-17.0, lon1, 310.0)),
            Attitude::EulerDeg([0.0, -20.0, 270.0]),
        );
        Pose::from_nav(&nav).unwrap_or_else(|e| panic!("{e}"))
    };
    let a = at(179.9995, -179.9995);
    let b = at(-0.0005, 0.0005);
    assert!((a.position() - b.position()).amax() < 1e-6, "{a:?} {b:?}");
    assert!((a.rotation() - b.rotation()).amax() < 1e-9);
    let east = a.position().y;
    assert!(east > 100.0 && east < 110.0, "east {east}");
}

#[test]
fn bad_navigation_is_an_error_naming_the_key() {
    let bad_lat = Nav::new(
        Geodetic::new(91.0, 0.0, 0.0),
        UavPosition::Ned([0.0; 3]),
        Attitude::EulerDeg([0.0; 3]),
    );
    match Pose::from_nav(&bad_lat) {
        Err(Error::NavOutOfRange { field, .. }) => assert_eq!(field, "nav.station"),
        other => panic!("{other:?}"),
    }
    let bad_q = Nav::new(
        tokyo(),
        UavPosition::Ned([0.0; 3]),
        Attitude::Quaternion([2.0, 0.0, 0.0, 0.0]),
    );
    match Pose::from_nav(&bad_q) {
        Err(Error::NavOutOfRange { field, .. }) => assert_eq!(field, "nav.attitude_quat"),
        other => panic!("{other:?}"),
    }
    let nan = Nav::new(
        tokyo(),
        UavPosition::Ned([0.0, f64::NAN, 0.0]),
        Attitude::EulerDeg([0.0; 3]),
    );
    assert!(matches!(
        Pose::from_nav(&nan),
        Err(Error::NonFinite {
            field: "nav.uav_ned",
            ..
        })
    ));
    let far = Nav::new(
        tokyo(),
        UavPosition::Ned([2.0e6, 0.0, 0.0]),
        Attitude::EulerDeg([0.0; 3]),
    );
    assert!(matches!(
        Pose::from_nav(&far),
        Err(Error::NavOutOfRange {
            field: "nav.uav",
            ..
        })
    ));
}
