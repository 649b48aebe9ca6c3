//! Checks the `detect` example's JSON lines against the fixtures' truth files.
//!
//! ```text
//! cargo run --release --example detect -- fixtures/*.png > out.jsonl
//! cargo run --release --example check_truth -- out.jsonl
//! ```
//! For each line, the truth is `<image without extension>.truth.toml`: a scene with
//! `found = true` must be found with its RCM within [`TOLERANCE_PX`] of `rcm_px`; a
//! scene with `found = false` must not be found. Exits non-zero on any failure.

use std::path::Path;
use std::process::ExitCode;

/// The core crate's acceptance tolerance for fixtures: half a pixel.
const TOLERANCE_PX: f64 = 0.5;

fn check(line: &str) -> Result<String, String> {
    let v: serde_json::Value =
        serde_json::from_str(line).map_err(|e| format!("bad JSON line: {e}: {line}"))?;
    let image = v["image"].as_str().ok_or("line without \"image\"")?;
    let truth_path = Path::new(image).with_extension("truth.toml");
    let text = std::fs::read_to_string(&truth_path)
        .map_err(|e| format!("{}: {e}", truth_path.display()))?;
    let truth: toml::Value =
        toml::from_str(&text).map_err(|e| format!("{}: {e}", truth_path.display()))?;
    let want = truth
        .get("found")
        .and_then(toml::Value::as_bool)
        .ok_or("truth without `found`")?;
    let got = v["found"].as_bool().ok_or("line without \"found\"")?;
    match (want, got) {
        (false, false) => Ok(format!("{image}: not found, as expected ({})", v["reason"])),
        (false, true) => Err(format!("{image}: found a pattern where there is none")),
        (true, false) => Err(format!("{image}: not found ({})", v["reason"])),
        (true, true) => {
            let t = truth
                .get("rcm_px")
                .and_then(toml::Value::as_array)
                .ok_or("truth without rcm_px")?;
            let tx = t
                .first()
                .and_then(toml::Value::as_float)
                .ok_or("bad truth rcm_px")?;
            let ty = t
                .get(1)
                .and_then(toml::Value::as_float)
                .ok_or("bad truth rcm_px")?;
            let x = v["rcm_px"][0].as_f64().ok_or("bad rcm_px")?;
            let y = v["rcm_px"][1].as_f64().ok_or("bad rcm_px")?;
            let err = ((x - tx).powi(2) + (y - ty).powi(2)).sqrt();
            if err <= TOLERANCE_PX {
                Ok(format!("{image}: RCM {err:.3} px from truth"))
            } else {
                Err(format!(
                    "{image}: RCM ({x:.2}, {y:.2}) is {err:.3} px from truth ({tx:.2}, {ty:.2})"
                ))
            }
        }
    }
}

/// The one argument: the `detect` output to check.
fn results_path() -> Result<String, lexopt::Error> {
    use lexopt::ValueExt as _;
    let mut parser = lexopt::Parser::from_env();
    let mut path = None;
    while let Some(arg) = parser.next()? {
        match arg {
            lexopt::Arg::Value(v) if path.is_none() => path = Some(v.string()?),
            _ => return Err(arg.unexpected()),
        }
    }
    path.ok_or(lexopt::Error::MissingValue { option: None })
}

fn main() -> ExitCode {
    let path = match results_path() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("{e}\nusage: check_truth RESULTS.jsonl");
            return ExitCode::from(2);
        }
    };
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{path}: {e}");
            return ExitCode::from(2);
        }
    };
    let (mut passed, mut failed) = (0, 0);
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        match check(line) {
            Ok(msg) => {
                println!("ok   {msg}");
                passed += 1;
            }
            Err(msg) => {
                println!("FAIL {msg}");
                failed += 1;
            }
        }
    }
    println!("fixtures: {passed} passed, {failed} failed");
    if failed == 0 && passed > 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
