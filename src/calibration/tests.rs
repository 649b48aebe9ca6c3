use super::*;

/// As `cv::FileStorage` writes a 5-term pinhole calibration (OpenCV's
/// calibration sample layout, numbers of a Pi camera V2 at 1280×720).
const OPENCV: &str = "%YAML:1.0
---
calibration_time: \"Tue 15 Dec 2026 10:00:00 UTC\"
image_width: 1280
image_height: 720
flags: 0
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1.0148e+03, 0., 6.3951e+02, 0., 1.0152e+03, 3.6024e+02, 0.,
       0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 1.6e-01, -3.9e-01, 1.1e-03, -4.0e-04, 2.4e-01 ]
avg_reprojection_error: 2.1e-01
";

/// As ROS's camera_calibration writes `camera_info` YAML.
const ROS: &str = "image_width: 1280
image_height: 720
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [1014.8, 0, 639.51, 0, 1015.2, 360.24, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.16, -0.39, 0.0011, -0.0004, 0.24]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [1014.8, 0, 639.51, 0, 0, 1015.2, 360.24, 0, 0, 0, 1, 0]
";

fn read(text: &str) -> Calibration {
    parse(text, "cam.yaml").unwrap_or_else(|e| panic!("{e}"))
}

fn key_of(text: &str) -> String {
    match parse(text, "cam.yaml") {
        Err(Error::Calibration { file, key, .. }) => {
            assert_eq!(file, "cam.yaml");
            key
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn opencv_and_ros_files_give_the_same_camera() {
    let a = read(OPENCV);
    let b = read(ROS);
    assert_eq!(a, b);
    assert_eq!((a.width, a.height), (1280, 720));
    assert_eq!(a.fx_fy_cx_cy, [1014.8, 1015.2, 639.51, 360.24]);
    let want = Distortion::radial_tangential(&[0.16, -0.39, 0.0011, -0.0004, 0.24])
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(a.distortion, want);
}

#[test]
fn models_by_name() {
    let fish = ROS.replace("plumb_bob", "equidistant").replace(
        "cols: 5\n  data: [0.16, -0.39, 0.0011, -0.0004, 0.24]",
        "cols: 4\n  data: [-0.013, 0.004, -0.0011, 0.0002]",
    );
    assert!(matches!(read(&fish).distortion, Distortion::Fisheye(_)));
    let rational = ROS.replace("plumb_bob", "rational_polynomial").replace(
        "cols: 5\n  data: [0.16, -0.39, 0.0011, -0.0004, 0.24]",
        "cols: 8\n  data: [0.16, -0.39, 0.0011, -0.0004, 0.24, 0.01, 0.02, 0.03]",
    );
    assert!(matches!(
        read(&rational).distortion,
        Distortion::RadialTangential(_)
    ));
    let none = ROS.replace("[0.16, -0.39, 0.0011, -0.0004, 0.24]", "[0, 0, 0, 0, 0]");
    assert!(read(&none).distortion.is_none());
}

#[test]
fn bad_files_name_the_key() {
    assert_eq!(
        key_of(&ROS.replace("plumb_bob", "kannala_brandt")),
        "distortion_model"
    );
    assert_eq!(
        key_of(&ROS.replace("image_width: 1280", "image_width: -3")),
        "image_width"
    );
    assert_eq!(
        key_of(&ROS.replace("image_height: 720\n", "")),
        "image_height"
    );
    assert_eq!(
        key_of(&ROS.replace("[1014.8, 0, 639.51, 0,", "[1014.8, 2, 639.51, 0,")),
        "camera_matrix"
    );
    assert_eq!(
        key_of(&ROS.replace("cols: 5\n  data: [0.16,", "cols: 6\n  data: [0.16,")),
        "distortion_coefficients"
    );
    assert_eq!(
        key_of(
            &ROS.replace(
                "[0.16, -0.39, 0.0011, -0.0004, 0.24]",
                "[0.16, -0.39, 0.0011]"
            )
            .replace("cols: 5", "cols: 3")
        ),
        "distortion_coefficients"
    );
    assert_eq!(key_of("image_width: [unclosed"), "");
}
