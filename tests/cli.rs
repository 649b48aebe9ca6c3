//! The `detect` example CLI on bad input. For each bad image or config among good
//! ones: exactly one line on stderr naming the file (and the key, for a config),
//! exit status 1, and the good images still processed, one JSON line each on
//! stdout in input order (README, "The CLI").

use std::ffi::{OsStr, OsString};
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use colormark::synth::SceneSpec;
use image::RgbImage;

/// The `detect` example binary, built for this test's target and profile.
///
/// Examples have no `CARGO_BIN_EXE_*`, so this asks cargo to build it into the
/// target directory this test runs from (a no-op after `cargo test`, which builds
/// the examples too, and a fresh build when only `--test cli` was built).
fn detect_bin() -> &'static Path {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| build_example("detect"))
}

/// The `stream` example binary, as [`detect_bin`].
fn stream_bin() -> &'static Path {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| build_example("stream"))
}

/// Builds example `name` for this test's target and profile: its path.
fn build_example(name: &str) -> PathBuf {
    // This test is <target-dir>[/<triple>]/<profile>/deps/cli-<hash>.
    let exe = std::env::current_exe().expect("test executable path");
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("test executable is in <profile>/deps");
    let above = profile_dir.parent().expect("a target directory");
    // A cross build's <triple> directory starts with this binary's architecture
    // and sits in a target directory (marked by cargo's CACHEDIR.TAG).
    let triple = above
        .file_name()
        .and_then(|s| s.to_str())
        .filter(|name| name.starts_with(&format!("{}-", std::env::consts::ARCH)))
        .filter(|_| {
            above
                .parent()
                .is_some_and(|t| t.join("CACHEDIR.TAG").is_file())
        });
    let target_dir = match triple {
        Some(_) => above.parent().unwrap_or(above),
        None => above,
    };
    let mut cargo = Command::new(env!("CARGO"));
    cargo
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["build", "--quiet", "--example", name, "--target-dir"])
        .arg(target_dir);
    match profile_dir.file_name().and_then(|s| s.to_str()) {
        Some("debug") => {}
        Some("release") => {
            cargo.arg("--release");
        }
        Some(other) => {
            cargo.args(["--profile", other]);
        }
        None => panic!("no profile directory above {}", exe.display()),
    }
    if let Some(triple) = triple {
        cargo.args(["--target", triple]);
    }
    let out = cargo.output().expect("run cargo");
    assert!(
        out.status.success(),
        "cargo build --example {name} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bin = profile_dir
        .join("examples")
        .join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    assert!(bin.is_file(), "{} was not built", bin.display());
    bin
}

/// The command to run a target binary: directly, or through the runner cargo was
/// given for this target (`CARGO_TARGET_<TRIPLE>_RUNNER`, e.g. qemu when the
/// tests are cross-compiled), since the test runs under that same runner.
fn command(bin: &Path) -> Command {
    let prefix = format!(
        "CARGO_TARGET_{}_",
        std::env::consts::ARCH.to_uppercase().replace('-', "_")
    );
    let runner = std::env::vars()
        .find(|(k, v)| k.starts_with(&prefix) && k.ends_with("_RUNNER") && !v.trim().is_empty())
        .map(|(_, v)| v);
    match runner {
        Some(r) => {
            let mut words = r.split_whitespace();
            let mut c = Command::new(words.next().unwrap_or_default());
            c.args(words).arg(bin);
            c
        }
        None => Command::new(bin),
    }
}

/// A scratch directory under the system temp dir, removed when dropped.
struct Scratch(PathBuf);

impl Scratch {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("colormark-cli-{}-{name}", std::process::id()));
        // A leftover of an earlier run with the same pid would mix in old files.
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).expect("create scratch dir");
        Self(dir)
    }

    fn path(&self, file: &str) -> PathBuf {
        self.0.join(file)
    }

    /// Copies a shipped fixture's image and sidecar config in as `as_name`.
    fn fixture(&self, fixture: &str, as_name: &str) -> PathBuf {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures");
        let png = self.path(&format!("{as_name}.png"));
        fs::copy(src.join(format!("{fixture}.png")), &png).expect("copy fixture image");
        fs::copy(
            src.join(format!("{fixture}.toml")),
            self.path(&format!("{as_name}.toml")),
        )
        .expect("copy fixture config");
        png
    }

    /// The `flight_14px` sidecar with `from` replaced by `to`, for image `name`.
    fn config_variant(&self, name: &str, from: &str, to: &str) -> PathBuf {
        let png = self.fixture("flight_14px", name);
        let toml = self.path(&format!("{name}.toml"));
        let text = fs::read_to_string(&toml).expect("read sidecar");
        assert!(text.contains(from), "fixture config has no `{from}`");
        fs::write(&toml, text.replacen(from, to, 1)).expect("write sidecar");
        png
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

struct Output {
    code: Option<i32>,
    stdout: Vec<String>,
    stderr: Vec<String>,
}

/// A program's output as text lines.
fn lines(b: &[u8]) -> Vec<String> {
    String::from_utf8_lossy(b)
        .lines()
        .map(str::to_string)
        .collect()
}

fn run_detect(images: &[&Path]) -> Output {
    let out = command(detect_bin())
        .args(images.iter().map(|p| OsString::from(p.as_os_str())))
        .output()
        .expect("run detect");
    Output {
        code: out.status.code(),
        stdout: lines(&out.stdout),
        stderr: lines(&out.stderr),
    }
}

/// Runs `detect` on good, bad, good and checks the contract: exit 1, one stderr
/// line that names `names_file` and contains each of `mentions`, and one JSON
/// line per good image, in order, the first found and the second not.
fn bad_between_good(scratch: &Scratch, bad: &Path, names_file: &Path, mentions: &[&str]) {
    let found = scratch.fixture("flight_14px", "good_found");
    let not_found = scratch.fixture("no_pattern", "good_not_found");
    let out = run_detect(&[&found, bad, &not_found]);
    assert_eq!(out.code, Some(1), "stderr: {:?}", out.stderr);
    assert_eq!(out.stderr.len(), 1, "want one line: {:?}", out.stderr);
    let line = &out.stderr[0];
    let file = names_file.display().to_string();
    assert!(line.contains(&file), "`{line}` does not name {file}");
    for m in mentions {
        assert!(line.contains(m), "`{line}` does not mention `{m}`");
    }
    assert_eq!(out.stdout.len(), 2, "want two JSON lines: {:?}", out.stdout);
    for (line, (image, was_found)) in out.stdout.iter().zip([(&found, true), (&not_found, false)]) {
        let v: serde_json::Value = serde_json::from_str(line).expect("a JSON line");
        assert_eq!(v["image"], image.display().to_string(), "{line}");
        assert_eq!(v["found"], was_found, "{line}");
    }
}

#[test]
fn good_images_exit_zero_with_one_json_line_each() {
    // The control for the tests below: the same two good images alone succeed.
    let s = Scratch::new("good");
    let a = s.fixture("flight_14px", "a");
    let b = s.fixture("no_pattern", "b");
    let out = run_detect(&[&a, &b]);
    assert_eq!(out.code, Some(0), "stderr: {:?}", out.stderr);
    assert!(out.stderr.is_empty(), "{:?}", out.stderr);
    assert_eq!(out.stdout.len(), 2, "{:?}", out.stdout);
}

/// An overlay directory that holds the image itself: the image is detected
/// (its JSON line written) but its overlay is refused with one line naming
/// it, exit 1, and the image left as it was; an image elsewhere still gets
/// its overlay there.
#[test]
fn an_overlay_never_overwrites_its_own_image() {
    let s = Scratch::new("overlay-self");
    let own = s.fixture("flight_14px", "own");
    let before = fs::read(&own).expect("read the image");
    let other = Scratch::new("overlay-other");
    let elsewhere = other.fixture("no_pattern", "elsewhere");
    let out = command(detect_bin())
        .arg("--overlay")
        .arg(s.path(""))
        .arg(&own)
        .arg(&elsewhere)
        .output()
        .expect("run detect");
    let stderr = lines(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {stderr:?}");
    assert_eq!(stderr.len(), 1, "want one line: {stderr:?}");
    assert!(
        stderr[0].contains("own.png") && stderr[0].contains("overwrite"),
        "{stderr:?}"
    );
    assert_eq!(
        fs::read(&own).expect("read the image"),
        before,
        "the image was overwritten"
    );
    assert_eq!(lines(&out.stdout).len(), 2, "one JSON line per image");
    assert!(
        s.path("elsewhere.png").is_file(),
        "the other image's overlay"
    );
}

#[test]
fn truncated_png() {
    let s = Scratch::new("truncated");
    let png = s.fixture("flight_14px", "truncated");
    let bytes = fs::read(&png).unwrap();
    fs::write(&png, &bytes[..bytes.len() / 2]).unwrap();
    bad_between_good(&s, &png, &png, &["image"]);
}

/// The `flight_14px` fixture re-encoded as JPEG (with its sidecar config), as
/// `name.jpg`: the whole file and where its end-of-image marker starts.
fn jpeg_fixture(scratch: &Scratch, name: &str) -> (PathBuf, Vec<u8>) {
    let png = scratch.fixture("flight_14px", name);
    let img = image::open(&png).expect("fixture decodes").to_rgb8();
    fs::remove_file(&png).unwrap();
    let mut bytes = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, 95)
        .encode_image(&img)
        .expect("encode JPEG");
    assert_eq!(bytes[bytes.len() - 2..], [0xFF, 0xD9], "JPEG ends in EOI");
    (scratch.path(&format!("{name}.jpg")), bytes)
}

#[test]
fn whole_jpeg_is_read() {
    // The control for the cut JPEGs below: the same file whole is found.
    let s = Scratch::new("jpeg_whole");
    let (jpg, bytes) = jpeg_fixture(&s, "whole");
    fs::write(&jpg, &bytes).unwrap();
    let out = run_detect(&[&jpg]);
    assert_eq!(out.code, Some(0), "stderr: {:?}", out.stderr);
    let v: serde_json::Value = serde_json::from_str(&out.stdout[0]).expect("a JSON line");
    assert_eq!(v["found"], true, "{}", out.stdout[0]);
}

#[test]
fn jpeg_cut_in_half() {
    // The JPEG decoder alone returns the rows it has and fills the rest: the frame
    // was searched and reported "not found" before truncation was an error.
    let s = Scratch::new("jpeg_half");
    let (jpg, bytes) = jpeg_fixture(&s, "half");
    fs::write(&jpg, &bytes[..bytes.len() / 2]).unwrap();
    bad_between_good(&s, &jpg, &jpg, &["image", "ends early", "end-of-image"]);
}

#[test]
fn jpeg_without_its_end_of_image_marker() {
    let s = Scratch::new("jpeg_no_eoi");
    let (jpg, bytes) = jpeg_fixture(&s, "no_eoi");
    fs::write(&jpg, &bytes[..bytes.len() - 2]).unwrap();
    bad_between_good(&s, &jpg, &jpg, &["image", "ends early", "end-of-image"]);
}

#[test]
fn png_without_iend() {
    // The IEND chunk is the last 12 bytes: length 0, type, CRC.
    let s = Scratch::new("png_no_iend");
    let png = s.fixture("flight_14px", "no_iend");
    let bytes = fs::read(&png).unwrap();
    assert_eq!(&bytes[bytes.len() - 8..bytes.len() - 4], b"IEND");
    fs::write(&png, &bytes[..bytes.len() - 12]).unwrap();
    bad_between_good(&s, &png, &png, &["image", "ends early", "IEND"]);
}

#[test]
fn zero_byte_image() {
    let s = Scratch::new("empty");
    let png = s.fixture("flight_14px", "empty");
    fs::write(&png, b"").unwrap();
    bad_between_good(&s, &png, &png, &["image"]);
}

#[test]
fn directory_given_as_an_image() {
    let s = Scratch::new("directory");
    let png = s.fixture("flight_14px", "folder");
    fs::remove_file(&png).unwrap();
    fs::create_dir(&png).unwrap();
    bad_between_good(&s, &png, &png, &["image", "directory"]);
}

#[test]
fn missing_image() {
    let s = Scratch::new("missing");
    let png = s.fixture("flight_14px", "gone");
    fs::remove_file(&png).unwrap();
    bad_between_good(&s, &png, &png, &["image"]);
}

/// The fixture's sidecar with `from` replaced by `to` is refused among good
/// images, naming the config file and `mentions`.
fn bad_config_variant(name: &str, from: &str, to: &str, mentions: &[&str]) {
    let s = Scratch::new(name);
    let png = s.config_variant(name, from, to);
    bad_between_good(&s, &png, &s.path(&format!("{name}.toml")), mentions);
}

#[test]
fn config_with_nan() {
    bad_config_variant("nan", "fx = 14492.753623188406", "fx = nan", &["fx"]);
}

#[test]
fn config_with_a_wrong_type() {
    bad_config_variant("type", "width = 1280", "width = \"wide\"", &["width"]);
}

#[test]
fn config_with_a_missing_section() {
    let s = Scratch::new("section");
    let png = s.config_variant("section", "[pose]", "# no pose section");
    // Its keys would now belong to [camera], so drop them too.
    let toml = s.path("section.toml");
    let text: String = fs::read_to_string(&toml)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with("rotation") && !l.starts_with("position"))
        .map(|l| format!("{l}\n"))
        .collect();
    fs::write(&toml, text).unwrap();
    bad_between_good(&s, &png, &toml, &["pose"]);
}

#[test]
fn config_with_an_unknown_key() {
    bad_config_variant("unknown", "cy = 359.5", "cy = 359.5\nzoom = 2.0", &["zoom"]);
}

#[test]
fn missing_sidecar_config() {
    let s = Scratch::new("nosidecar");
    let png = s.fixture("flight_14px", "lonely");
    let toml = s.path("lonely.toml");
    fs::remove_file(&toml).unwrap();
    bad_between_good(&s, &png, &toml, &[]);
}

/// The `flight_14px` scene posed by a `[nav]` section: the camera 1999 m
/// straight above the station, level and heading north, mounted looking down.
/// Image right is then east and image down south, so the fixture's markers,
/// (image right, image up) metres, become (north, east) = (up, right).
fn nav_sidecar(scratch: &Scratch, name: &str) -> PathBuf {
    let png = scratch.fixture("flight_14px", name);
    let toml = scratch.path(&format!("{name}.toml"));
    let text = fs::read_to_string(&toml).expect("read sidecar");
    let mut out = String::new();
    let mut in_pose = false;
    for line in text.lines() {
        if line.starts_with('[') {
            in_pose = line == "[pose]";
            if in_pose {
                out.push_str(
                    "[nav]\nstation = [35.6812, 139.7671, 40.0]\nuav_ned = [0.0, 0.0, -1999.0]\n\
                     attitude_deg = [0.0, 0.0, 0.0]\nmount_deg = [0.0, -90.0, 0.0]\n",
                );
                continue;
            }
        }
        if in_pose {
            continue;
        }
        if let Some(list) = line.strip_prefix("markers = ") {
            let markers: Vec<[f64; 3]> = serde_json::from_str(list).expect("markers");
            let swapped: Vec<[f64; 3]> = markers.iter().map(|m| [m[1], m[0], m[2]]).collect();
            out.push_str(&format!("markers = {swapped:?}\n"));
            continue;
        }
        out.push_str(line);
        out.push('\n');
    }
    fs::write(&toml, out).expect("write sidecar");
    png
}

/// The fixture's own truth: the RCM pixel and the matched markers.
fn flight_truth() -> toml::Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/flight_14px.truth.toml");
    toml::from_str(&fs::read_to_string(path).expect("truth")).expect("truth parses")
}

/// The fixtures' acceptance tolerance (examples/check_truth.rs).
const TRUTH_TOLERANCE_PX: f64 = 0.5;

#[test]
fn nav_section_in_a_sidecar() {
    let s = Scratch::new("nav");
    let png = nav_sidecar(&s, "nav");
    let out = run_detect(&[&png]);
    assert_eq!(out.code, Some(0), "stderr: {:?}", out.stderr);
    let v: serde_json::Value = serde_json::from_str(&out.stdout[0]).expect("a JSON line");
    assert_eq!(v["found"], true, "{}", out.stdout[0]);
    let truth = flight_truth();
    let t = truth["rcm_px"].as_array().unwrap();
    let (dx, dy) = (
        v["rcm_px"][0].as_f64().unwrap() - t[0].as_float().unwrap(),
        v["rcm_px"][1].as_f64().unwrap() - t[1].as_float().unwrap(),
    );
    assert!(dx.hypot(dy) <= TRUTH_TOLERANCE_PX, "{}", out.stdout[0]);
    assert_eq!(v["markers_matched"], 9, "{}", out.stdout[0]);
    // Straight above the RCM: predicted at the principal point, 1999 m away,
    // the ray to the detected RCM nearly straight down (NED z) and the
    // mount's pan the azimuth (they agree on the horizontal axis).
    let pred = &v["predicted_rcm_px"];
    assert!(
        (pred[0].as_f64().unwrap() - 639.5).abs() < PIXEL_ROUNDING_PX,
        "{pred}"
    );
    assert!(
        (pred[1].as_f64().unwrap() - 359.5).abs() < PIXEL_ROUNDING_PX,
        "{pred}"
    );
    assert!(
        (v["range_m"].as_f64().unwrap() - 1999.0).abs() < 1e-6,
        "{}",
        v["range_m"]
    );
    let down = v["ray_world"][2].as_f64().unwrap();
    assert!(down > 0.999_999, "ray_world {}", v["ray_world"]);
    let pan = v["pan_tilt_deg"][0].as_f64().unwrap();
    assert!(
        (pan - v["azimuth_deg"].as_f64().unwrap()).abs() < 1e-9,
        "{pan}"
    );

    // A [nav] error names the key.
    let bad = nav_sidecar(&s, "bad_nav");
    let toml = s.path("bad_nav.toml");
    let text = fs::read_to_string(&toml).unwrap();
    fs::write(&toml, text.replace("attitude_deg", "atitude_deg")).unwrap();
    bad_between_good(&s, &bad, &toml, &["atitude_deg"]);
}

/// Rounding of a pixel projected through a kilometre-scale pose.
const PIXEL_ROUNDING_PX: f64 = 1e-6;

#[test]
fn json_keys_in_contract_order() {
    let s = Scratch::new("keys");
    let found = s.fixture("flight_14px", "found");
    let not_found = s.fixture("no_pattern", "not_found");
    let out = run_detect(&[&found, &not_found]);
    assert_eq!(out.code, Some(0), "stderr: {:?}", out.stderr);
    let keys = |line: &str| -> Vec<String> {
        // serde_json's map keeps its keys sorted; the order is the text's.
        let v: serde_json::Map<String, serde_json::Value> =
            serde_json::from_str(line).expect("a JSON object");
        let mut k: Vec<(usize, String)> = v
            .keys()
            .map(|k| {
                (
                    line.find(&format!("\"{k}\":")).expect("key in text"),
                    k.clone(),
                )
            })
            .collect();
        k.sort();
        k.into_iter().map(|(_, k)| k).collect()
    };
    let want_found = [
        "image",
        "found",
        "rcm_px",
        "azimuth_deg",
        "elevation_deg",
        "markers_matched",
        "match_error_px",
        "elapsed_ms",
        "rcm_inferred",
        "residual_px",
        "ambiguity",
        "blur_merged",
        "hidden_row_resolved",
        "predicted_rcm_px",
        "ray_world",
        "pan_tilt_deg",
        "range_m",
    ];
    assert_eq!(keys(&out.stdout[0]), want_found, "{}", out.stdout[0]);
    assert_eq!(
        keys(&out.stdout[1]),
        ["image", "found", "reason", "predicted_rcm_px"],
        "{}",
        out.stdout[1]
    );
    // The fixture's pose is its truth: the prediction is the true RCM pixel,
    // whose difference to `rcm_px` is within the fixtures' tolerance.
    let v: serde_json::Value = serde_json::from_str(&out.stdout[0]).unwrap();
    let d = (0..2)
        .map(|i| v["predicted_rcm_px"][i].as_f64().unwrap() - v["rcm_px"][i].as_f64().unwrap())
        .fold(0.0f64, |a, x| a.hypot(x));
    assert!(d <= TRUTH_TOLERANCE_PX, "{}", out.stdout[0]);
    let ray: Vec<f64> = (0..3)
        .map(|i| v["ray_world"][i].as_f64().unwrap())
        .collect();
    let norm = ray.iter().map(|x| x * x).sum::<f64>().sqrt();
    assert!((norm - 1.0).abs() < 1e-12, "{ray:?}");
    let n: serde_json::Value = serde_json::from_str(&out.stdout[1]).unwrap();
    assert!(n["predicted_rcm_px"][0].is_f64(), "{}", out.stdout[1]);
}

#[path = "../examples/common/sequence.rs"]
mod sequence;

/// A few frames of the rendered flight sequence: their specs and RGB images.
fn flight_frames(n: usize) -> Vec<(SceneSpec, RgbImage)> {
    (0..n)
        .map(|i| {
            let spec = sequence::flight_spec(i);
            let img = sequence::render_rgb(&spec);
            (spec, img)
        })
        .collect()
}

/// A stream test's scene in `scratch`: the first `n` frames of the flight
/// sequence, and `flight.toml` holding the first frame's config.
fn stream_scene(scratch: &Scratch, n: usize) -> (Vec<(SceneSpec, RgbImage)>, PathBuf) {
    let frames = flight_frames(n);
    let cfg = scratch.path("flight.toml");
    fs::write(&cfg, sequence::config_toml(&frames[0].0)).unwrap();
    (frames, cfg)
}

/// `frames` as one I420 stream, back to back.
fn i420_stream(frames: &[(SceneSpec, RgbImage)]) -> Vec<u8> {
    frames
        .iter()
        .flat_map(|(_, img)| sequence::i420(img))
        .collect()
}

/// `stream`'s arguments: `--config cfg --format format`, then `rest`.
fn stream_args<'a>(cfg: &'a Path, format: &'a str, rest: &[&'a OsStr]) -> Vec<&'a OsStr> {
    let mut args = vec![
        OsStr::new("--config"),
        cfg.as_os_str(),
        OsStr::new("--format"),
        OsStr::new(format),
    ];
    args.extend_from_slice(rest);
    args
}

/// Runs `stream` with `args`, feeding `stdin` when given.
fn run_stream(args: &[&OsStr], stdin: Option<Vec<u8>>) -> Output {
    use std::io::Write as _;
    use std::process::Stdio;
    let mut cmd = command(stream_bin());
    cmd.args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .stdin(if stdin.is_some() {
            Stdio::piped()
        } else {
            Stdio::null()
        });
    let mut child = cmd.spawn().expect("run stream");
    let writer = stdin.map(|bytes| {
        let mut pipe = child.stdin.take().expect("stdin");
        std::thread::spawn(move || pipe.write_all(&bytes))
    });
    let out = child.wait_with_output().expect("stream output");
    if let Some(w) = writer {
        w.join().expect("writer").expect("write frames");
    }
    Output {
        code: out.status.code(),
        stdout: lines(&out.stdout),
        // The once-a-second figures are not errors.
        stderr: lines(&out.stderr)
            .into_iter()
            .filter(|l| !l.starts_with("stream:"))
            .collect(),
    }
}

/// Each line found its frame's RCM within the fixtures' tolerance of the truth,
/// with the detect CLI's keys after `frame` (and `t`).
fn check_found(lines: &[String], frames: &[(SceneSpec, RgbImage)]) {
    for (i, (line, (spec, _))) in lines.iter().zip(frames).enumerate() {
        let v: serde_json::Value = serde_json::from_str(line).expect("a JSON line");
        assert_eq!(v["frame"], i as u64, "{line}");
        assert_eq!(v["found"], true, "{line}");
        let truth = colormark::synth::render(spec).unwrap().truth.rcm_px;
        let e = (v["rcm_px"][0].as_f64().unwrap() - truth[0])
            .hypot(v["rcm_px"][1].as_f64().unwrap() - truth[1]);
        assert!(e <= TRUTH_TOLERANCE_PX, "frame {i}: {e} px off: {line}");
        for key in [
            "predicted_rcm_px",
            "ray_world",
            "pan_tilt_deg",
            "range_m",
            "elapsed_ms",
        ] {
            assert!(!v[key].is_null(), "no {key}: {line}");
        }
        assert!(v.get("image").is_none(), "{line}");
    }
}

#[test]
fn stream_i420_file_with_poses() {
    let s = Scratch::new("stream_i420");
    let (frames, cfg) = stream_scene(&s, 3);
    let f = s.path("flight.i420");
    fs::write(&f, i420_stream(&frames)).unwrap();
    let poses: String = frames
        .iter()
        .enumerate()
        .map(|(i, (spec, _))| sequence::pose_record(&spec.pose, Some(0.1 * i as f64)) + "\n")
        .collect();
    let p = s.path("poses.jsonl");
    fs::write(&p, poses).unwrap();
    let args = stream_args(
        &cfg,
        "i420",
        &["--poses".as_ref(), p.as_os_str(), f.as_os_str()],
    );
    let out = run_stream(&args, None);
    assert_eq!(out.code, Some(0), "stderr: {:?}", out.stderr);
    assert!(out.stderr.is_empty(), "{:?}", out.stderr);
    assert_eq!(out.stdout.len(), 3, "{:?}", out.stdout);
    check_found(&out.stdout, &frames);
    for (i, line) in out.stdout.iter().enumerate() {
        let want = format!(
            "{{\"frame\": {i}, \"t\": {}, \"found\": true, \"rcm_px\": [",
            0.1 * i as f64
        );
        assert!(line.starts_with(&want), "{line}");
    }
}

#[test]
fn stream_yuyv_stdin_with_the_config_pose() {
    let s = Scratch::new("stream_yuyv");
    let (frames, cfg) = stream_scene(&s, 1);
    // The same frame twice: the second is searched in the window first.
    let one = sequence::yuyv(&frames[0].1);
    let raw = [one.clone(), one].concat();
    let args = stream_args(&cfg, "yuyv", &["-".as_ref()]);
    let out = run_stream(&args, Some(raw));
    assert_eq!(out.code, Some(0), "stderr: {:?}", out.stderr);
    assert_eq!(out.stdout.len(), 2, "{:?}", out.stdout);
    check_found(&out.stdout, &[frames[0].clone(), frames[0].clone()]);
    assert!(
        out.stdout[0].starts_with("{\"frame\": 0, \"found\": true"),
        "{}",
        out.stdout[0]
    );
}

#[test]
fn stream_ending_inside_a_frame() {
    let s = Scratch::new("stream_cut");
    let (frames, cfg) = stream_scene(&s, 2);
    let mut raw = i420_stream(&frames);
    let half = sequence::i420(&frames[0].1);
    raw.extend_from_slice(&half[..half.len() / 2]);
    let args = stream_args(&cfg, "i420", &[]);
    let out = run_stream(&args, Some(raw));
    assert_eq!(out.code, Some(1), "stderr: {:?}", out.stderr);
    // Every complete frame answered (with the config's pose for both), then
    // one error naming the cut frame.
    assert_eq!(out.stdout.len(), 2, "{:?}", out.stdout);
    assert_eq!(out.stderr.len(), 1, "{:?}", out.stderr);
    assert!(
        out.stderr[0].contains("frame 2") && out.stderr[0].contains("ends inside"),
        "{:?}",
        out.stderr
    );
}

#[test]
fn poses_file_shorter_than_the_stream() {
    let s = Scratch::new("stream_short_poses");
    let (frames, cfg) = stream_scene(&s, 3);
    let raw = i420_stream(&frames);
    let poses: String = frames[..2]
        .iter()
        .map(|(spec, _)| sequence::pose_record(&spec.pose, None) + "\n")
        .collect();
    let p = s.path("poses.jsonl");
    fs::write(&p, poses).unwrap();
    let args = stream_args(&cfg, "i420", &["--poses".as_ref(), p.as_os_str()]);
    let out = run_stream(&args, Some(raw));
    assert_eq!(out.code, Some(1), "stderr: {:?}", out.stderr);
    assert_eq!(out.stdout.len(), 2, "{:?}", out.stdout);
    check_found(&out.stdout, &frames[..2]);
    assert_eq!(out.stderr.len(), 1, "{:?}", out.stderr);
    assert!(
        out.stderr[0].contains("frame 2") && out.stderr[0].contains("poses file"),
        "{:?}",
        out.stderr
    );
    // A bad record names its frame and key.
    fs::write(
        &p,
        sequence::pose_record(&frames[0].0.pose, None).replace("position", "positon") + "\n",
    )
    .unwrap();
    let out = run_stream(&args, Some(sequence::i420(&frames[0].1)));
    assert_eq!(out.code, Some(1), "stderr: {:?}", out.stderr);
    assert!(out.stdout.is_empty(), "{:?}", out.stdout);
    assert!(
        out.stderr[0].contains("frame 0") && out.stderr[0].contains("positon"),
        "{:?}",
        out.stderr
    );
}

/// A ROS `camera_info` calibration of the fixtures' 1280×720 flight camera,
/// with `width`/`height` and distortion coefficients `d` (five, plumb_bob).
fn ros_calibration(width: u32, height: u32, d: &str) -> String {
    format!(
        "image_width: {width}\nimage_height: {height}\ncamera_name: flight\n\
         camera_matrix:\n  rows: 3\n  cols: 3\n  data: [14492.753623188406, 0, 639.5, 0, 14492.753623188406, 359.5, 0, 0, 1]\n\
         distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [{d}]\n"
    )
}

/// The sidecar of `fixture` whose camera comes from `cal/cam.yaml` (written
/// with `calibration`), for image `name`; `[camera]` keeps only its size.
fn with_calibration_file(
    s: &Scratch,
    fixture: &str,
    name: &str,
    size: (u32, u32),
    calibration: &str,
) -> PathBuf {
    let png = s.fixture(fixture, name);
    let toml = s.path(&format!("{name}.toml"));
    let text = fs::read_to_string(&toml).expect("read sidecar");
    let camera = "width = 1280\nheight = 720\nfx = 14492.753623188406\nfy = 14492.753623188406\ncx = 639.5\ncy = 359.5";
    assert!(text.contains(camera), "{fixture} has another camera");
    let text = text.replacen(
        camera,
        &format!(
            "width = {}\nheight = {}\ncalibration = \"cal/cam.yaml\"",
            size.0, size.1
        ),
        1,
    );
    fs::write(&toml, text).expect("write sidecar");
    fs::create_dir_all(s.path("cal")).expect("create cal dir");
    fs::write(s.path("cal/cam.yaml"), calibration).expect("write calibration");
    png
}

fn json(line: &str) -> serde_json::Value {
    serde_json::from_str(line).expect("a JSON line")
}

#[test]
fn calibration_file_relative_to_the_config() {
    // The fixture's camera (its RCM 380 px off the axis, where a lens bends
    // most) from a calibration file beside it: without
    // distortion the same detection as the fixture's own config, bit for bit;
    // with a distortion the RCM's pixel stays and its angles move.
    let s = Scratch::new("calibration");
    let own = s.fixture("tilted_30deg", "own");
    let plain = with_calibration_file(
        &s,
        "tilted_30deg",
        "plain",
        (1280, 720),
        &ros_calibration(1280, 720, "0, 0, 0, 0, 0"),
    );
    let out = run_detect(&[&own, &plain]);
    assert_eq!(out.code, Some(0), "stderr: {:?}", out.stderr);
    let (a, b) = (json(&out.stdout[0]), json(&out.stdout[1]));
    for key in [
        "found",
        "rcm_px",
        "azimuth_deg",
        "elevation_deg",
        "markers_matched",
    ] {
        assert_eq!(a[key], b[key], "{key}");
    }
    let lens = with_calibration_file(
        &s,
        "tilted_30deg",
        "lens",
        (1280, 720),
        &ros_calibration(1280, 720, "20.0, 0, 0, 0, 0"),
    );
    let out = run_detect(&[&lens]);
    assert_eq!(out.code, Some(0), "stderr: {:?}", out.stderr);
    let c = json(&out.stdout[0]);
    assert_eq!(c["found"], true, "{c}");
    let f = |v: &serde_json::Value, k: &str, i: usize| v[k][i].as_f64().expect("number");
    // The refined centre does not depend on the lens model: the same blob.
    for i in 0..2 {
        assert!(
            (f(&a, "rcm_px", i) - f(&c, "rcm_px", i)).abs() < 0.01,
            "{a} vs {c}"
        );
    }
    // Eq. 7-8 on the undistorted pixel: for k1 alone the normalised point
    // (a, b) solves (x, y) = (a, b)·(1 + k1 (a² + b²)), a fixed point reached
    // here by plain iteration.
    let (fx, cx, cy, k1) = (14492.753623188406, 639.5, 359.5, 20.0);
    let (x, y) = (
        (f(&c, "rcm_px", 0) - cx) / fx,
        (f(&c, "rcm_px", 1) - cy) / fx,
    );
    let (mut u, mut v) = (x, y);
    for _ in 0..50 {
        let s = 1.0 + k1 * (u * u + v * v);
        (u, v) = (x / s, y / s);
    }
    let want = (u.atan().to_degrees(), (-v).atan().to_degrees());
    let got = (
        c["azimuth_deg"].as_f64().expect("number"),
        c["elevation_deg"].as_f64().expect("number"),
    );
    // Undistortion converges to 1e-10 normalised, 6e-9 degrees.
    const UNDISTORTED_DEG: f64 = 1e-7;
    assert!(
        (got.0 - want.0).abs() < UNDISTORTED_DEG && (got.1 - want.1).abs() < UNDISTORTED_DEG,
        "{got:?} vs {want:?}"
    );
    // And the lens moved the angle by far more than that.
    let plain_az = a["azimuth_deg"].as_f64().expect("number");
    assert!((got.0 - plain_az).abs() > 1e-3, "{got:?} vs {plain_az}");
}

#[test]
fn calibration_of_another_size() {
    let s = Scratch::new("calibration_size");
    let bad = with_calibration_file(
        &s,
        "flight_14px",
        "bad",
        (1280, 720),
        &ros_calibration(1920, 1080, "0.1, 0, 0, 0, 0"),
    );
    let cfg = s.path("bad.toml");
    bad_between_good(&s, &bad, &cfg, &["cam.yaml", "`image_width`"]);
}

#[test]
fn calibration_whose_size_disagrees_with_the_frames() {
    // Config and calibration agree on 640×480; the frame is 1280×720.
    let s = Scratch::new("calibration_frames");
    let bad = with_calibration_file(
        &s,
        "flight_14px",
        "bad",
        (640, 480),
        &ros_calibration(640, 480, "0.1, 0, 0, 0, 0"),
    );
    let cal = s.path("cal/cam.yaml");
    bad_between_good(&s, &bad, &cal, &["`image_width`", "bad.toml"]);
}

#[test]
fn calibration_with_an_unknown_model() {
    let s = Scratch::new("calibration_model");
    let text = ros_calibration(1280, 720, "0.1, 0, 0, 0, 0").replace("plumb_bob", "kannala_brandt");
    let bad = with_calibration_file(&s, "flight_14px", "bad", (1280, 720), &text);
    bad_between_good(
        &s,
        &bad,
        &s.path("bad.toml"),
        &["cam.yaml", "`distortion_model`"],
    );
}
