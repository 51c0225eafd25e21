//! The band's parts: which footprints a boundary follow traces as one
//! obstacle.

use crate::config::scenario::AvoidanceConfig;
use crate::geom::obstacles::ObstacleSpec;

/// How much narrower than twice the follow distance (m) a gap between two
/// footprints' bands may be and still be open: a doorway that leaves the
/// robot's centre exactly that much room (the Husky's half diagonal and the
/// default margin at a 3 m gap) is open, not closed by rounding.
const OPEN_GAP_TOLERANCE_M: f64 = 0.01;

impl AvoidanceConfig {
    /// The narrowest gap (m) between two footprints' bands that is open to
    /// a follow and a straight way: twice the follow distance (in a
    /// narrower gap the two footprints' contours at that distance overlap,
    /// and no follow passes between them), less [`OPEN_GAP_TOLERANCE_M`].
    pub(super) fn narrowest_open_gap(&self) -> f64 {
        2.0 * self.follow_distance_m - OPEN_GAP_TOLERANCE_M
    }
}

/// Per footprint, the index of its part of the band: footprints nearer
/// each other than `within` (m, by parry's exact distance of the two
/// shapes) are in one part, and so is every chain of such footprints. Also
/// those pairs.
pub(super) fn components(band: &[ObstacleSpec], within: f64) -> (Vec<usize>, Vec<(usize, usize)>) {
    let shapes: Vec<_> = band.iter().map(ObstacleSpec::shape).collect();
    let mut part: Vec<usize> = (0..band.len()).collect();
    let mut narrow = Vec::new();
    fn root(part: &mut [usize], mut k: usize) -> usize {
        while part[k] != k {
            part[k] = part[part[k]];
            k = part[k];
        }
        k
    }
    for i in 0..band.len() {
        for j in i + 1..band.len() {
            let near = match (&shapes[i], &shapes[j]) {
                (Some((a, pa)), Some((b, pb))) => {
                    parry3d::query::distance(pa, a.as_ref(), pb, b.as_ref())
                        .map(|d| f64::from(d.distance) < within)
                        .unwrap_or(true)
                }
                // A degenerate footprint joins everything (no jump past it).
                _ => true,
            };
            if near {
                narrow.push((i, j));
                let (ri, rj) = (root(&mut part, i), root(&mut part, j));
                part[ri.max(rj)] = ri.min(rj);
            }
        }
    }
    let component = (0..band.len()).map(|k| root(&mut part, k)).collect();
    (component, narrow)
}

/// The narrowest gap between each two parts of the band narrower than
/// `widest` (m): the nearest points of the two parts' footprints, one on
/// each, in the order of the parts. Where two parts leave more than one
/// gap between them (a box inside a U), only the narrowest is found.
pub(super) fn gaps_between(
    band: &[ObstacleSpec],
    component: &[usize],
    widest: f64,
) -> Vec<([f64; 2], [f64; 2])> {
    use parry3d::query::{closest_points, ClosestPoints};
    let shapes: Vec<_> = band.iter().map(ObstacleSpec::shape).collect();
    // Per pair of parts: the narrowest gap's width and its two points.
    let mut narrowest = std::collections::BTreeMap::new();
    for i in 0..band.len() {
        for j in i + 1..band.len() {
            let (ci, cj) = (component[i], component[j]);
            let (Some((a, pa)), Some((b, pb)), true) = (&shapes[i], &shapes[j], ci != cj) else {
                continue;
            };
            let Ok(ClosestPoints::WithinMargin(p, q)) =
                closest_points(pa, a.as_ref(), pb, b.as_ref(), widest as f32)
            else {
                continue;
            };
            let (p, q) = (
                [f64::from(p.x), f64::from(p.y)],
                [f64::from(q.x), f64::from(q.y)],
            );
            let width = (q[0] - p[0]).hypot(q[1] - p[1]);
            let key = (ci.min(cj), ci.max(cj));
            let (p, q) = if ci < cj { (p, q) } else { (q, p) };
            let entry = narrowest.entry(key).or_insert((width, p, q));
            if width < entry.0 {
                *entry = (width, p, q);
            }
        }
    }
    narrowest.into_values().map(|(_, p, q)| (p, q)).collect()
}
