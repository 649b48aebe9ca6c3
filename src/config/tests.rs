use super::*;

const GOOD: &str = r#"
[camera]
width = 1280
height = 720
fx = 14492.75
fy = 14492.75
cx = 639.5
cy = 359.5

[pose]
rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
position = [0.0, 0.0, -2000.0]

[pattern]
marker_size = 2.0
markers = [[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [-4.0, 0.0, 0.0]]

[color]
preset = "red"
"#;

fn err(text: &str) -> String {
    match FileConfig::parse(text) {
        Err(Error::Config { message }) => message,
        other => panic!("expected a config error, got {other:?}"),
    }
}

#[test]
fn parses_the_documented_example() {
    let c = FileConfig::parse(GOOD).unwrap();
    assert_eq!(c.detector.pattern.len(), 3);
    assert_eq!(c.detector.gamut, Gamut::preset(Preset::Red));
    assert_eq!(c.pose.position().z, -2000.0);
}

#[test]
fn sensor_form() {
    let t = GOOD.replace(
        "fx = 14492.75\nfy = 14492.75\ncx = 639.5\ncy = 359.5",
        "focal_length_mm = 50.0\npixel_size_mm = 0.00345",
    );
    let c = FileConfig::parse(&t).unwrap();
    assert!((c.detector.intrinsics.fx() - 50.0 / 0.00345).abs() < 1e-9);
    assert_eq!(c.detector.intrinsics.cx(), 639.5);
}

#[test]
fn per_marker_colors() {
    let t = GOOD.replace(
            "[-4.0, 0.0, 0.0]]",
            "[-4.0, 0.0, 0.0]]\ncolors = [\"green\", \"red\", { hue_deg = [350.0, 10.0], saturation = [0.5, 1.0] }]",
        );
    let c = FileConfig::parse(&t).unwrap();
    let g = c.detector.marker_gamuts.unwrap();
    assert_eq!(g[0], Gamut::preset(Preset::Green));
    assert_eq!(g[2].hue_deg(), (350.0, 10.0));
    assert_eq!(g[2].saturation(), (0.5, 1.0));
    let short = GOOD.replace(
        "[-4.0, 0.0, 0.0]]",
        "[-4.0, 0.0, 0.0]]\ncolors = [\"green\"]",
    );
    assert!(err(&short).contains("colors"));
    let bad = GOOD.replace(
        "[-4.0, 0.0, 0.0]]",
        "[-4.0, 0.0, 0.0]]\ncolors = [\"green\", \"red\", \"teal\"]",
    );
    assert!(err(&bad).contains("colors[2]"));
}

#[test]
fn errors_name_the_key() {
    assert!(err(&GOOD.replace("cy = 359.5", "cy = 359.5\nzoom = 2")).contains("zoom"));
    assert!(err(&GOOD.replace("fx = 14492.75", "fx = nan")).contains("fx"));
    assert!(err(&GOOD.replace("width = 1280", "width = \"wide\"")).contains("width"));
    assert!(err(&GOOD.replace("[pattern]", "[patter]")).contains("patter"));
    let missing = GOOD.replace(
        "[camera]\nwidth = 1280\nheight = 720\n",
        "[camera]\nheight = 720\n",
    );
    assert!(err(&missing).contains("width"));
    assert!(err(&GOOD.replace("preset = \"red\"", "preset = \"teal\"")).contains("teal"));
    let no_pose = GOOD.replace("[pose]", "[posture]");
    assert!(err(&no_pose).contains("posture"));
    assert!(err(&GOOD.replace("marker_size = 2.0", "marker_size = -2.0")).contains("pattern"));
}

/// Both accepted by the parser, then refused by `Detector::new`: the `config`
/// fuzz target's property (what parses, the detector takes) caught the first.
#[test]
fn detector_limits_are_config_errors() {
    let six = GOOD.replace(
            "markers = [[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [-4.0, 0.0, 0.0]]",
            "markers = [[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [-4.0, 0.0, 0.0], [0.0, 4.0, 0.0], [0.0, -4.0, 0.0], [4.0, 4.0, 0.0]]\n\
             colors = [\"green\", \"red\", \"blue\", \"yellow\", \"magenta\", { hue_deg = [350.0, 10.0] }]",
        );
    let m = err(&six);
    assert!(m.contains("`colors`") && m.contains("distinct"), "{m}");
    let four = six.replace(
        "\"magenta\", { hue_deg = [350.0, 10.0] }",
        "\"red\", \"red\"",
    );
    let c = FileConfig::parse(&four).unwrap();
    crate::Detector::new(c.detector).unwrap();
    for bad in ["0", "65"] {
        let m = err(&format!("{GOOD}\n[detector]\nthreads = {bad}\n"));
        assert!(m.contains("`threads`"), "{m}");
    }
    let c = FileConfig::parse(&format!("{GOOD}\n[detector]\nthreads = {MAX_THREADS}\n")).unwrap();
    crate::Detector::new(c.detector).unwrap();
}

#[test]
fn the_method_key_selects_the_papers_rules() {
    let markers = FileConfig::parse(GOOD).unwrap().detector.pattern.len();
    let ours = FileConfig::parse(&format!("{GOOD}\n[detector]\nmethod = \"colormark\"\n")).unwrap();
    assert_eq!(ours.detector.matching, MatchParams::for_markers(markers));
    let paper = FileConfig::parse(&format!("{GOOD}\n[detector]\nmethod = \"paper\"\n")).unwrap();
    assert_eq!(paper.detector.matching, MatchParams::paper(markers));
    assert_eq!(paper.detector.matching.max_missing, 0);
    assert_eq!(paper.detector.matching.recovery_budget, 0);
    // `[matching]` keys still adjust the paper's rules.
    let adjusted = FileConfig::parse(&format!(
        "{GOOD}\n[detector]\nmethod = \"paper\"\n[matching]\ngate_fraction = 0.2\n"
    ))
    .unwrap();
    assert_eq!(adjusted.detector.matching.gate_fraction, 0.2);
    assert_eq!(adjusted.detector.matching.max_missing, 0);
    let m = err(&format!("{GOOD}\n[detector]\nmethod = \"aruco\"\n"));
    assert!(m.contains("`method`"), "{m}");
    // The paper's value floor is the equalised one as it falls; colormark's is
    // held in its default range unless the key says otherwise.
    assert_eq!(paper.detector.value_floor_range, (0, 255));
    assert_eq!(
        ours.detector.value_floor_range,
        crate::DEFAULT_VALUE_FLOOR_RANGE
    );
    assert_eq!(
        paper.detector,
        crate::DetectorConfig::new(paper.detector.intrinsics, paper.detector.pattern.clone())
            .with_paper_method()
    );
}

#[test]
fn the_pose_error_keys() {
    let c = FileConfig::parse(&format!(
        "{GOOD}\n[matching]\npose_error_deg = 2.5\npose_error_m = 10.0\nwhole_frame = true\n"
    ))
    .unwrap();
    let m = c.detector.matching;
    assert_eq!(
        (m.pose_error_deg, m.pose_error_m, m.whole_frame),
        (2.5, 10.0, true)
    );
    crate::Detector::new(c.detector).unwrap();
    let d = FileConfig::parse(GOOD).unwrap().detector.matching;
    assert_eq!(
        (d.pose_error_deg, d.pose_error_m, d.whole_frame),
        (0.75, 4.5, false)
    );
    // The paper's method searches the whole frame.
    let paper = FileConfig::parse(&format!("{GOOD}\n[detector]\nmethod = \"paper\"\n")).unwrap();
    assert!(paper.detector.matching.whole_frame);
    for (key, bad) in [
        ("pose_error_deg", "-0.1"),
        ("pose_error_deg", "45.5"),
        ("pose_error_deg", "nan"),
        ("pose_error_m", "-1.0"),
        ("pose_error_m", "inf"),
    ] {
        let c = FileConfig::parse(&format!("{GOOD}\n[matching]\n{key} = {bad}\n"));
        let m = match c {
            Err(e) => e.to_string(),
            Ok(c) => crate::Detector::new(c.detector)
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default(),
        };
        assert!(m.contains(key), "{key} = {bad}: {m}");
    }
}

#[test]
fn the_value_floor_range_key() {
    let c = FileConfig::parse(&format!(
        "{GOOD}\n[detector]\nvalue_floor_range = [10, 200]\n"
    ))
    .unwrap();
    assert_eq!(c.detector.value_floor_range, (10, 200));
    let m = err(&format!(
        "{GOOD}\n[detector]\nvalue_floor_range = [90, 20]\n"
    ));
    assert!(m.contains("`value_floor_range`"), "{m}");
    let m = err(&format!(
        "{GOOD}\n[detector]\nvalue_floor_range = [10, 300]\n"
    ));
    assert!(m.contains("value_floor_range"), "{m}");
    let bad = c.detector.with_value_floor_range(30, 20);
    assert!(crate::Detector::new(bad).is_err());
}

#[test]
fn out_of_range_values_name_the_key() {
    // (from, to, what the message must contain): one value past each range.
    let cases = [
        ("fy = 14492.75", "fy = 1e-300", "`fy`"),
        ("fx = 14492.75", "fx = 2e6", "`fx`"),
        ("cx = 639.5", "cx = 2561.0", "`cx`"),
        ("cy = 359.5", "cy = -721.0", "`cy`"),
        ("[0.0, 0.0, -2000.0]", "[0.0, 0.0, -2e7]", "`position`"),
        ("marker_size = 2.0", "marker_size = 0.0001", "`marker_size`"),
        ("[4.0, 0.0, 0.0]", "[4e7, 0.0, 0.0]", "`markers`"),
    ];
    for (from, to, key) in cases {
        let m = err(&GOOD.replace(from, to));
        assert!(m.contains(key) && m.contains("range"), "{to}: {m}");
    }
    let sensor = |f: &str, p: &str| {
        GOOD.replace(
            "fx = 14492.75\nfy = 14492.75",
            &format!("focal_length_mm = {f}\npixel_size_mm = {p}"),
        )
    };
    assert!(err(&sensor("0.01", "0.00345")).contains("`focal_length_mm`"));
    assert!(err(&sensor("50.0", "2.0")).contains("`pixel_size_mm`"));
    let euler = GOOD.replace(
        "rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]",
        "euler_deg = [0.0, 400.0, 0.0]",
    );
    let m = err(&euler);
    assert!(
        m.starts_with("[pose]: `euler_deg`") && m.contains("`theta`"),
        "{m}"
    );
}

/// GOOD with its `[pose]` replaced by `nav` (a `[nav]` section's body).
#[cfg(feature = "nav")]
fn with_nav(nav: &str) -> String {
    GOOD.replace(
            "[pose]\nrotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\nposition = [0.0, 0.0, -2000.0]",
            &format!("[nav]\n{nav}"),
        )
}

/// A camera 2000 m straight above the station looking down, from its keys.
#[cfg(feature = "nav")]
const DOWN: &str = "station = [35.6812, 139.7671, 40.0]\nuav_ned = [0.0, 0.0, -2000.0]\n\
                        attitude_deg = [0.0, 0.0, 0.0]\nmount_deg = [0.0, -90.0, 0.0]";

#[cfg(feature = "nav")]
#[test]
fn nav_section_gives_the_pose_from_navigation() {
    let c = FileConfig::parse(&with_nav(DOWN)).unwrap();
    let nav = c.nav.unwrap();
    assert_eq!(nav.mount_deg, [0.0, -90.0, 0.0]);
    assert_eq!(c.pose, Pose::from_nav(&nav).unwrap());
    // Looking down with the body level and heading north: the optical axis
    // is world down, image right east, image down south (the mount's down
    // after pitching forward to down).
    let r = c.pose.rotation();
    let axis = r.row(2);
    assert!((axis[2] - 1.0).abs() < 1e-12, "optical axis {axis}");
    assert!((r.row(0)[1] - 1.0).abs() < 1e-12 && (r.row(1)[0] + 1.0).abs() < 1e-12);
    assert!((c.pose.position().z + 2000.0).abs() < 1e-9);
    // The same pose from a quaternion: the identity is level, heading north.
    let quat = DOWN.replace(
        "attitude_deg = [0.0, 0.0, 0.0]",
        "attitude_quat = [1.0, 0.0, 0.0, 0.0]",
    );
    assert_eq!(FileConfig::parse(&with_nav(&quat)).unwrap().pose, c.pose);
    // `mount_deg` defaults to zero: a forward-looking camera.
    let fwd = DOWN.replace("\nmount_deg = [0.0, -90.0, 0.0]", "");
    let c = FileConfig::parse(&with_nav(&fwd)).unwrap();
    assert!(
        (c.pose.rotation().row(2)[0] - 1.0).abs() < 1e-12,
        "looks north"
    );
    // A geodetic UAV position: 2000 m above the station's point.
    let geo = DOWN.replace(
        "uav_ned = [0.0, 0.0, -2000.0]",
        "uav = [35.6812, 139.7671, 2040.0]",
    );
    let g = FileConfig::parse(&with_nav(&geo)).unwrap();
    assert!((g.pose.position().z + 2000.0).abs() < 1e-6);
}

#[cfg(feature = "nav")]
#[test]
fn nav_errors_name_the_key() {
    let both = format!("{}\n[nav]\n{DOWN}\n", GOOD);
    let m = err(&both);
    assert!(m.contains("[pose]") && m.contains("[nav]"), "{m}");
    let neither = GOOD.replace(
            "[pose]\nrotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\nposition = [0.0, 0.0, -2000.0]",
            "",
        );
    assert!(err(&neither).contains("[pose]"));
    // (replace, by, what the message must contain)
    let cases = [
        (
            "uav_ned = [0.0, 0.0, -2000.0]",
            "uav_ned = [0.0, 0.0, -2000.0]\nuav = [35.0, 139.0, 10.0]",
            "`uav_ned`",
        ),
        ("uav_ned = [0.0, 0.0, -2000.0]", "", "`uav`"),
        (
            "attitude_deg = [0.0, 0.0, 0.0]",
            "attitude_deg = [0.0, 0.0, 0.0]\nattitude_quat = [1.0, 0.0, 0.0, 0.0]",
            "`attitude_quat`",
        ),
        ("attitude_deg = [0.0, 0.0, 0.0]", "", "`attitude_deg`"),
        ("station = [35.6812, 139.7671, 40.0]", "", "station"),
        (
            "station = [35.6812, 139.7671, 40.0]",
            "station = [95.0, 139.7671, 40.0]",
            "nav.station",
        ),
        (
            "attitude_deg = [0.0, 0.0, 0.0]",
            "attitude_quat = [2.0, 0.0, 0.0, 0.0]",
            "nav.attitude_quat",
        ),
        (
            "mount_deg = [0.0, -90.0, 0.0]",
            "mount_deg = [0.0, nan, 0.0]",
            "nav.mount_deg",
        ),
        (
            "mount_deg = [0.0, -90.0, 0.0]",
            "mount = [0.0, 0.0, 0.0]",
            "mount",
        ),
        (
            "uav_ned = [0.0, 0.0, -2000.0]",
            "uav_ned = [0.0, 0.0]",
            "uav_ned",
        ),
    ];
    for (from, to, key) in cases {
        let m = err(&with_nav(&DOWN.replace(from, to)));
        assert!(m.contains(key), "{to}: {m}");
    }
}

#[cfg(feature = "nav")]
#[test]
fn pose_records_take_either_keys() {
    let pose_cfg = FileConfig::parse(GOOD).unwrap();
    let nav_cfg = FileConfig::parse(&with_nav(DOWN)).unwrap();
    let rec = serde_json::json!({
        "rotation": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        "position": [0.0, 0.0, -2000.0],
    });
    assert_eq!(pose_cfg.pose_from_record(&rec).unwrap(), pose_cfg.pose);
    // Station and mount from the config's [nav].
    let rec = serde_json::json!({"uav_ned": [0.0, 0.0, -2000.0], "attitude_deg": [0.0, 0.0, 0.0]});
    assert_eq!(nav_cfg.pose_from_record(&rec).unwrap(), nav_cfg.pose);
    let moved =
        serde_json::json!({"uav_ned": [10.0, 0.0, -2000.0], "attitude_deg": [0.0, 0.0, 0.0]});
    let p = nav_cfg.pose_from_record(&moved).unwrap();
    assert!((p.position().x - 10.0).abs() < 1e-12);
    // Without [nav], a nav record needs its station.
    let record_err = |c: &FileConfig, v: serde_json::Value| match c.pose_from_record(&v) {
        Err(Error::Config { message }) => message,
        other => panic!("expected a config error, got {other:?}"),
    };
    assert!(record_err(&pose_cfg, rec.clone()).contains("`station`"));
    let mixed = serde_json::json!({"position": [0.0, 0.0, -1.0], "uav_ned": [0.0, 0.0, -1.0]});
    assert!(record_err(&nav_cfg, mixed).contains("not both"));
    let unknown = serde_json::json!({"uav_ned": [0.0, 0.0, -1.0], "speed": 3.0});
    assert!(record_err(&nav_cfg, unknown).contains("speed"));
    let no_position = serde_json::json!({"euler_deg": [0.0, 0.0, 0.0]});
    assert!(record_err(&pose_cfg, no_position).contains("`position`"));
    assert!(record_err(&pose_cfg, serde_json::json!({})).contains("missing"));
}

fn camera_of(extra: &str) -> std::result::Result<Intrinsics, String> {
    FileConfig::parse(&GOOD.replace("cy = 359.5", &format!("cy = 359.5\n{extra}")))
        .map(|c| c.detector.intrinsics)
        .map_err(|e| e.to_string())
}

#[test]
fn distortion_keys() {
    let k = camera_of("distortion = [0.2, -0.5, 0.001, -0.002]").unwrap();
    assert_eq!(
        *k.distortion(),
        Distortion::RadialTangential([0.2, -0.5, 0.001, -0.002, 0.0, 0.0, 0.0, 0.0])
    );
    let k = camera_of("distortion = [0.2, -0.5, 0.0, 0.0, 0.3]").unwrap();
    assert_eq!(
        *k.distortion(),
        Distortion::RadialTangential([0.2, -0.5, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0])
    );
    let eight = camera_of("distortion = [1, 2, 0, 0, 3, 4, 5, 6]").unwrap();
    assert_eq!(
        *eight.distortion(),
        Distortion::RadialTangential([1.0, 2.0, 0.0, 0.0, 3.0, 4.0, 5.0, 6.0])
    );
    let f = camera_of("model = \"fisheye\"\ndistortion = [0.01, -0.02, 0.003, 0.0]").unwrap();
    assert_eq!(
        *f.distortion(),
        Distortion::Fisheye([0.01, -0.02, 0.003, 0.0])
    );
    // No key: no distortion, and the camera of today's files.
    assert!(camera_of("").unwrap().distortion().is_none());
    for (extra, key) in [
        ("distortion = [0.1, 0.2, 0.3]", "`distortion`"),
        (
            "model = \"fisheye\"\ndistortion = [0.1, 0.2, 0.0, 0.0, 0.3]",
            "`distortion`",
        ),
        ("distortion = [0.1, 0.2, 0.0, 1e9]", "`distortion`"),
        (
            "model = \"kannala\"\ndistortion = [0.1, 0.2, 0.0, 0.0]",
            "`model`",
        ),
        ("model = \"fisheye\"", "`model`"),
        ("distortion = \"none\"", "distortion"),
    ] {
        let m = camera_of(extra).unwrap_err();
        assert!(m.contains(key), "{extra}: {m}");
    }
}

/// A scratch directory for calibration files, removed when dropped.
struct Dir(std::path::PathBuf);
impl Dir {
    fn new(name: &str) -> Self {
        let d = std::env::temp_dir().join(format!("colormark-cal-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Self(d)
    }
}
impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

const ROS_CAL: &str = "image_width: 1280
image_height: 720
camera_matrix:
  rows: 3
  cols: 3
  data: [1014.8, 0, 639.51, 0, 1015.2, 360.24, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.16, -0.39, 0.0011, -0.0004, 0.24]
";

/// GOOD's [camera] without the focal length and principal point, naming `file`.
fn with_calibration(file: &str, keys: &str) -> String {
    GOOD.replace(
        "fx = 14492.75\nfy = 14492.75\ncx = 639.5\ncy = 359.5",
        &format!("calibration = \"{file}\"\n{keys}"),
    )
}

#[test]
fn calibration_file_relative_to_the_config() {
    let d = Dir::new("rel");
    std::fs::create_dir_all(d.0.join("cal")).unwrap();
    std::fs::write(d.0.join("cal/cam.yaml"), ROS_CAL).unwrap();
    let cfg = d.0.join("c.toml");
    std::fs::write(&cfg, with_calibration("cal/cam.yaml", "")).unwrap();
    let c = FileConfig::load(&cfg).unwrap();
    let k = c.detector.intrinsics;
    assert_eq!(
        (k.fx(), k.fy(), k.cx(), k.cy()),
        (1014.8, 1015.2, 639.51, 360.24)
    );
    assert_eq!(
        *k.distortion(),
        Distortion::RadialTangential([0.16, -0.39, 0.0011, -0.0004, 0.24, 0.0, 0.0, 0.0])
    );
    assert_eq!(c.calibration, Some(d.0.join("cal/cam.yaml")));
    // Keys in [camera] override the file's, one quantity each.
    std::fs::write(
        &cfg,
        with_calibration(
            "cal/cam.yaml",
            "fx = 1000.0\ncy = 359.5\ndistortion = [0.1, 0.0, 0.0, 0.0]",
        ),
    )
    .unwrap();
    let k = FileConfig::load(&cfg).unwrap().detector.intrinsics;
    assert_eq!(
        (k.fx(), k.fy(), k.cx(), k.cy()),
        (1000.0, 1015.2, 639.51, 359.5)
    );
    assert_eq!(
        *k.distortion(),
        Distortion::RadialTangential([0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    );
    // The same text parsed without a directory looks in the current one.
    assert!(matches!(
        FileConfig::parse(&with_calibration("cal/cam.yaml", "")),
        Err(Error::Config { .. })
    ));
}

#[test]
fn calibration_errors_name_file_and_key() {
    let d = Dir::new("bad");
    let cfg = d.0.join("c.toml");
    let cases = [
        (
            ROS_CAL.replace("image_width: 1280", "image_width: 1920"),
            "image_width",
        ),
        (
            ROS_CAL.replace("image_height: 720", "image_height: 1080"),
            "image_height",
        ),
        (
            ROS_CAL.replace("plumb_bob", "kannala_brandt"),
            "distortion_model",
        ),
        (
            ROS_CAL.replace("1014.8, 0, 639.51", "1014.8, 2, 639.51"),
            "camera_matrix",
        ),
    ];
    for (text, key) in cases {
        std::fs::write(d.0.join("cam.yaml"), &text).unwrap();
        std::fs::write(&cfg, with_calibration("cam.yaml", "")).unwrap();
        match FileConfig::load(&cfg) {
            Err(Error::Calibration { file, key: k, .. }) => {
                assert_eq!(k, key);
                assert_eq!(std::path::PathBuf::from(file), d.0.join("cam.yaml"));
            }
            other => panic!("{key}: {other:?}"),
        }
    }
    std::fs::write(&cfg, with_calibration("missing.yaml", "")).unwrap();
    let m = FileConfig::load(&cfg).unwrap_err().to_string();
    assert!(
        m.contains("`calibration`") && m.contains("missing.yaml"),
        "{m}"
    );
}
