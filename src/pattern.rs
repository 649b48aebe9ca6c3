//! The marker pattern: 3-D marker positions, which one is the RCM, the graph that
//! matching walks (Section 3.1.3, Fig. 4), and its prediction in the image (Eq. 4-5).

// Bounds: Marker indices are below `MAX_MARKERS` (32) and every index used comes from a
// loop over the same vector's length.
#![cfg_attr(
    not(test),
    allow(clippy::arithmetic_side_effects, clippy::indexing_slicing)
)]

use nalgebra::{Point2, Vector3};

use crate::camera::{check_position, in_range, Intrinsics, Pose, MIN_DEPTH_M};
use crate::error::{Error, Result};

/// Fewest markers matching can use: an RCM and two neighbours fix position, scale
/// and rotation of the pattern in the image.
pub const MIN_MARKERS: usize = 3;
/// Most markers a pattern may have; keeps per-frame work and fixed-size results bounded.
pub const MAX_MARKERS: usize = 32;
/// Markers closer than this (metres) are the same marker.
pub const DUPLICATE_DISTANCE_M: f64 = 1e-6;
/// Smallest accepted marker size, metres: a millimetre marker is a laboratory
/// target, and below it the size is surely in the wrong unit.
pub const MIN_MARKER_SIZE_M: f64 = 1e-3;
/// Largest accepted marker size, metres: a kilometre-wide painted square is already
/// beyond any ground station.
pub const MAX_MARKER_SIZE_M: f64 = 1e3;
/// Smallest accepted [`Pattern::grid3x3`] pitch, metres (the smallest marker size).
pub const MIN_PITCH_M: f64 = MIN_MARKER_SIZE_M;
/// Largest accepted [`Pattern::grid3x3`] pitch, metres: a grid 20 km across is no
/// longer one site's pattern.
pub const MAX_PITCH_M: f64 = 1e4;

/// A pattern of markers on the ground. Marker 0 is the RCM.
///
/// The detector does not depend on the order of the other markers: internally they
/// are sorted by position, and results are reported in the order given.
#[derive(Debug, Clone, PartialEq)]
pub struct Pattern {
    /// Marker positions in the order given (world, metres).
    markers: Vec<Vector3<f64>>,
    marker_size_m: f64,
    /// Internal (canonical) order: `order[k]` is the index given of canonical marker k.
    /// `order[0] == 0`.
    order: Vec<usize>,
    /// Spanning trees over canonical indices, one rooted at each marker, in walk
    /// order: `(child, parent)`. Tree 0 (rooted at the RCM) is the paper's walk;
    /// the others let the RCM be inferred when it is hidden.
    trees: Vec<Vec<(usize, usize)>>,
}

impl Pattern {
    /// A pattern from marker positions (the first is the RCM) and the marker size
    /// (side of a square or diameter of a disc, metres).
    ///
    /// Accepted ranges: marker coordinates within ±[`crate::camera::MAX_POSITION_M`],
    /// marker size in [[`MIN_MARKER_SIZE_M`], [`MAX_MARKER_SIZE_M`]].
    ///
    /// # Errors
    /// Fewer than [`MIN_MARKERS`] or more than [`MAX_MARKERS`] markers; a
    /// coordinate that is not finite or out of range (naming `markers`);
    /// two markers at one place; a marker size that is not finite and positive
    /// ([`Error::InvalidMarkerSize`]) or out of range ([`Error::OutOfRange`] naming
    /// `marker_size`).
    pub fn new(markers: &[[f64; 3]], marker_size_m: f64) -> Result<Self> {
        if markers.len() < MIN_MARKERS {
            return Err(Error::TooFewMarkers {
                count: markers.len(),
                min: MIN_MARKERS,
            });
        }
        if markers.len() > MAX_MARKERS {
            return Err(Error::TooManyMarkers {
                count: markers.len(),
                max: MAX_MARKERS,
            });
        }
        if !(marker_size_m.is_finite() && marker_size_m > 0.0) {
            return Err(Error::InvalidMarkerSize {
                value: marker_size_m,
            });
        }
        in_range(
            "marker_size",
            marker_size_m,
            MIN_MARKER_SIZE_M,
            MAX_MARKER_SIZE_M,
        )?;
        for m in markers {
            check_position("markers", m)?;
        }
        let pts: Vec<Vector3<f64>> = markers.iter().map(|m| Vector3::from(*m)).collect();
        for (i, a) in pts.iter().enumerate() {
            for (j, b) in pts.iter().enumerate().skip(i + 1) {
                if (a - b).norm() < DUPLICATE_DISTANCE_M {
                    return Err(Error::DuplicateMarker {
                        first: i,
                        second: j,
                    });
                }
            }
        }
        // Canonical order: RCM first, the rest by position (lexicographic x, y, z), so
        // that every float sum the detector forms is the same whatever order was given.
        let mut order: Vec<usize> = (1..pts.len()).collect();
        order.sort_by(|&a, &b| {
            let (pa, pb) = (&pts[a], &pts[b]);
            pa.x.total_cmp(&pb.x)
                .then(pa.y.total_cmp(&pb.y))
                .then(pa.z.total_cmp(&pb.z))
        });
        order.insert(0, 0);
        let canon: Vec<Vector3<f64>> = order.iter().map(|&i| pts[i]).collect();
        let trees = (0..canon.len())
            .map(|root| spanning_tree(&canon, root))
            .collect();
        Ok(Self {
            markers: pts,
            marker_size_m,
            order,
            trees,
        })
    }

    /// The 3×3 grid of the paper's Fig. 4 in the world z = 0 plane: RCM at the
    /// origin, neighbours at `pitch_m` along x and y.
    ///
    /// Accepted ranges: `pitch_m` in [[`MIN_PITCH_M`], [`MAX_PITCH_M`]], the marker
    /// size as for [`Pattern::new`].
    ///
    /// # Errors
    /// A pitch that is not finite ([`Error::NonFinite`]) or out of range
    /// ([`Error::OutOfRange`]), both naming `pitch`; otherwise as [`Pattern::new`].
    pub fn grid3x3(marker_size_m: f64, pitch_m: f64) -> Result<Self> {
        in_range("pitch", pitch_m, MIN_PITCH_M, MAX_PITCH_M)?;
        let mut m = vec![[0.0, 0.0, 0.0]];
        for j in -1i32..=1 {
            for i in -1i32..=1 {
                if i != 0 || j != 0 {
                    m.push([f64::from(i) * pitch_m, f64::from(j) * pitch_m, 0.0]);
                }
            }
        }
        Self::new(&m, marker_size_m)
    }

    /// Number of markers.
    pub fn len(&self) -> usize {
        self.markers.len()
    }
    /// Always false: a pattern has at least [`MIN_MARKERS`].
    pub fn is_empty(&self) -> bool {
        self.markers.is_empty()
    }
    /// Marker positions in the order given; index 0 is the RCM.
    pub fn markers(&self) -> &[Vector3<f64>] {
        &self.markers
    }
    /// Marker size in metres.
    pub fn marker_size_m(&self) -> f64 {
        self.marker_size_m
    }
    /// Canonical order: element k is the index given of the k-th marker walked.
    pub(crate) fn order(&self) -> &[usize] {
        &self.order
    }
    /// Spanning tree `(child, parent)` over canonical indices rooted at canonical
    /// marker `root`, parents first (empty for an out-of-range root).
    pub(crate) fn tree(&self, root: usize) -> &[(usize, usize)] {
        self.trees.get(root).map_or(&[], Vec::as_slice)
    }

    /// Eq. (4)-(5) for every marker: predicted pixels in canonical order and the
    /// RCM's depth.
    ///
    /// # Errors
    /// [`Error::RcmBehindCamera`] or [`Error::MarkerBehindCamera`].
    pub(crate) fn predict_into(
        &self,
        intrinsics: &Intrinsics,
        pose: &Pose,
        out: &mut Vec<Point2<f64>>,
    ) -> Result<f64> {
        out.clear();
        let mut rcm_depth = 0.0;
        for (k, &i) in self.order.iter().enumerate() {
            let Some(m) = self.markers.get(i) else {
                continue;
            };
            let c = pose.to_camera(m);
            // Finite but enormous positions overflow in R·(M − T): say so, rather
            // than call the marker "behind the camera".
            if let Some(&bad) = c.iter().find(|v| !v.is_finite()) {
                return Err(Error::NonFinite {
                    field: "marker position in the camera frame",
                    value: bad,
                });
            }
            let px = intrinsics.project(&c);
            match px {
                Some(p) => out.push(p),
                None if k == 0 => return Err(Error::RcmBehindCamera { depth_m: c.z }),
                None => {
                    return Err(Error::MarkerBehindCamera {
                        index: i,
                        depth_m: c.z,
                    })
                }
            }
            if k == 0 {
                rcm_depth = c.z;
            }
        }
        debug_assert!(rcm_depth > MIN_DEPTH_M);
        Ok(rcm_depth)
    }

    /// Predicted marker pixels in the order given (for overlays and tests).
    ///
    /// # Errors
    /// As for a detection: a marker behind the camera.
    pub fn predict(&self, intrinsics: &Intrinsics, pose: &Pose) -> Result<Vec<Point2<f64>>> {
        let mut canon = Vec::with_capacity(self.len());
        self.predict_into(intrinsics, pose, &mut canon)?;
        let mut out = vec![Point2::origin(); self.len()];
        for (k, &i) in self.order.iter().enumerate() {
            if let (Some(o), Some(p)) = (out.get_mut(i), canon.get(k)) {
                *o = *p;
            }
        }
        Ok(out)
    }
}

/// Prim's minimum spanning tree from `root` over world distances, ties broken by
/// canonical index. For the 3×3 grid it uses only the 12 grid edges of Fig. 4.
fn spanning_tree(pts: &[Vector3<f64>], root: usize) -> Vec<(usize, usize)> {
    let n = pts.len();
    let mut in_tree = vec![false; n];
    let mut best: Vec<(f64, usize)> = vec![(f64::INFINITY, root); n];
    let mut tree = Vec::with_capacity(n.saturating_sub(1));
    if root >= n {
        return tree;
    }
    in_tree[root] = true;
    for (j, b) in best.iter_mut().enumerate() {
        *b = ((pts[j] - pts[root]).norm(), root);
    }
    for _ in 1..n {
        let mut pick = None;
        let mut pick_d = f64::INFINITY;
        for j in 0..n {
            if !in_tree[j] && (pick.is_none() || best[j].0 < pick_d) {
                pick = Some(j);
                pick_d = best[j].0;
            }
        }
        let Some(j) = pick else { break };
        in_tree[j] = true;
        tree.push((j, best[j].1));
        for k in 0..n {
            if !in_tree[k] {
                let d = (pts[k] - pts[j]).norm();
                if d < best[k].0 {
                    best[k] = (d, j);
                }
            }
        }
    }
    tree
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_tree_uses_grid_edges() {
        let p = Pattern::grid3x3(2.0, 4.0).unwrap();
        let canon: Vec<_> = p.order().iter().map(|&i| p.markers()[i]).collect();
        for root in 0..9 {
            let t = p.tree(root);
            assert_eq!(t.len(), 8);
            let mut seen = [false; 9];
            seen[root] = true;
            for &(c, par) in t {
                assert!(seen[par] && !seen[c], "parents come first");
                seen[c] = true;
                let d = (canon[c] - canon[par]).norm();
                assert!((d - 4.0).abs() < 1e-12, "edge of length {d}");
            }
        }
    }

    #[test]
    fn rejects_bad_patterns() {
        assert!(matches!(
            Pattern::new(&[[0.0; 3], [1.0, 0.0, 0.0]], 1.0),
            Err(Error::TooFewMarkers { count: 2, .. })
        ));
        assert!(matches!(
            Pattern::new(&[[0.0; 3], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]], 1.0),
            Err(Error::DuplicateMarker {
                first: 1,
                second: 2
            })
        ));
        assert!(matches!(
            Pattern::new(&[[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]], 0.0),
            Err(Error::InvalidMarkerSize { .. })
        ));
        assert!(matches!(
            Pattern::new(&[[0.0; 3], [f64::NAN, 0.0, 0.0], [2.0, 0.0, 0.0]], 1.0),
            Err(Error::NonFinite { .. })
        ));
    }
}
