//! The recovery step's work budget (`MatchParams::recovery_budget`): it gates the
//! retries, what they spend stays within it, and the config file sets it.

use colormark::image_io::open_rgb8;
use colormark::{Detector, FileConfig, Frame, NotFound, DEFAULT_RECOVERY_BUDGET};
use std::path::Path;

/// The shipped real-photograph fixture whose pattern lies on ground of its own
/// hue: the first match fails there and a retry finds it.
const SIMILAR_HUE: &str = "fixtures/photo_similar_hue";
/// The clutter-only fixture: red objects and no pattern, so every retry fails.
const CLUTTER_ONLY: &str = "fixtures/photo_clutter_only";

fn load(stem: &str) -> (image::RgbImage, FileConfig) {
    let img = open_rgb8(Path::new(&format!("{stem}.png"))).unwrap();
    let cfg = FileConfig::load(Path::new(&format!("{stem}.toml"))).unwrap();
    (img, cfg)
}

fn detect(stem: &str, budget: u64) -> colormark::Outcome {
    let (img, cfg) = load(stem);
    let mut dc = cfg.detector.with_threads(1);
    dc.matching.recovery_budget = budget;
    let mut det = Detector::new(dc).unwrap();
    let frame = Frame::from_rgb_image(&img).unwrap();
    det.detect(&frame, &cfg.pose).unwrap()
}

#[test]
fn the_default_budget_finds_what_the_retries_find_and_none_finds_nothing() {
    let unlimited = detect(SIMILAR_HUE, u64::MAX).expect("found with every retry");
    let default = detect(SIMILAR_HUE, DEFAULT_RECOVERY_BUDGET).expect("found by default");
    // The budget only decides whether the retries run, not what they find.
    assert_eq!(unlimited.rcm_px, default.rcm_px);
    // Without budget no retry runs: the first match alone does not find it.
    match detect(SIMILAR_HUE, 0) {
        Err(NotFound::RecoveryBudget { spent_px: 0, .. }) => {}
        other => panic!("expected RecoveryBudget with nothing spent, got {other:?}"),
    }
}

#[test]
fn the_retries_spend_no_more_than_the_budget() {
    // A frame without the pattern runs every retry it is allowed; each budget
    // below what they need in all stops them within it.
    let unlimited = match detect(CLUTTER_ONLY, u64::MAX) {
        Err(NotFound::RecoveryBudget { .. }) => panic!("an unlimited budget ran out"),
        Err(reason) => reason,
        Ok(d) => panic!("clutter-only photograph found at {:?}", d.rcm_px),
    };
    let mut stopped = 0;
    for budget in [1, 100, 1_000, 5_000, 20_000, 100_000] {
        match detect(CLUTTER_ONLY, budget) {
            Err(NotFound::RecoveryBudget {
                spent_px,
                first_miss,
                ..
            }) => {
                assert!(spent_px <= budget, "spent {spent_px} of {budget}");
                // The first match's reason is kept: the one the retries, all
                // run and finding nothing, leave.
                assert_eq!(first_miss, unlimited.kind(), "budget {budget}");
                stopped += 1;
            }
            Err(_) => {}
            Ok(d) => panic!("clutter-only photograph found at {:?}", d.rcm_px),
        }
    }
    // At least the smallest budgets must have cut the retries short, or the
    // check above checked nothing.
    assert!(stopped >= 2, "only {stopped} budgets stopped the retries");
}

#[test]
fn a_first_match_does_not_depend_on_the_budget() {
    // The fixtures the first match finds (no retry runs): the same detection
    // with no budget as with no limit.
    let mut checked = 0;
    for stem in [
        "fixtures/flight_14px",
        "fixtures/clutter",
        "fixtures/rolled_40deg",
        "fixtures/tilted_30deg",
        "fixtures/small_10px",
        "fixtures/photo_pale",
    ] {
        let none = detect(stem, 0);
        let all = detect(stem, u64::MAX);
        if let Ok(d) = none {
            assert_eq!(Ok(d), all, "{stem}");
            checked += 1;
        }
    }
    // At least most of them must be first-match finds, or this checked little.
    assert!(
        checked >= 4,
        "only {checked} fixtures found without retries"
    );
}

#[test]
fn the_config_file_sets_the_budget() {
    let text = std::fs::read_to_string(format!("{SIMILAR_HUE}.toml")).unwrap();
    let default = FileConfig::parse(&text).unwrap();
    assert_eq!(
        default.detector.matching.recovery_budget,
        DEFAULT_RECOVERY_BUDGET
    );
    let set = FileConfig::parse(&format!("{text}\n[matching]\nrecovery_budget = 1234\n")).unwrap();
    assert_eq!(set.detector.matching.recovery_budget, 1234);
    // A count of visits: a negative or fractional value is a config error.
    for bad in ["-1", "0.5"] {
        let r = FileConfig::parse(&format!("{text}\n[matching]\nrecovery_budget = {bad}\n"));
        assert!(r.is_err(), "recovery_budget = {bad} accepted");
    }
}
