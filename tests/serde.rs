//! A `Detection` written as JSON reads back the same, its markers included; a
//! record written before `hidden_row_resolved` was reported still reads; and a
//! record with more markers than a pattern may have is refused.
#![cfg(feature = "serde")]

use colormark::Detection;

#[test]
fn detection_round_trips_through_json() {
    let markers = [Some([10.5, 20.25]), None, Some([30.0, 40.0])];
    let mut d = Detection::new([10.5, 20.25], 1.5, -2.0, &markers).unwrap();
    d.residual_px = 0.125;
    d.hidden_row_resolved = true;
    assert_eq!(d.markers_matched, 2);
    assert!(!d.rcm_inferred);
    let text = serde_json::to_string(&d).unwrap();
    let back: Detection = serde_json::from_str(&text).unwrap();
    assert_eq!(back, d);
    assert_eq!(back.markers_px(), &markers);
}

#[test]
fn a_record_without_the_hidden_row_key_reads() {
    let d = Detection::new([1.0, 2.0], 0.5, 0.25, &[Some([1.0, 2.0]), None]).unwrap();
    let mut v = serde_json::to_value(d).unwrap();
    let map = v.as_object_mut().unwrap();
    assert!(map.remove("hidden_row_resolved").is_some());
    let back: Detection = serde_json::from_value(v).unwrap();
    assert_eq!(back, d);
    assert!(!back.hidden_row_resolved);
}

#[test]
fn too_many_markers_are_refused() {
    let d = Detection::new([0.0, 0.0], 0.0, 0.0, &[None; 3]).unwrap();
    assert!(d.rcm_inferred);
    let mut v = serde_json::to_value(d).unwrap();
    v["markers_px"] = serde_json::Value::Array(vec![serde_json::Value::Null; 33]);
    assert!(serde_json::from_value::<Detection>(v).is_err());
    assert!(Detection::new([0.0, 0.0], 0.0, 0.0, &[None; 33]).is_err());
}
