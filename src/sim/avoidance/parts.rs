//! The band's parts: which footprints a boundary follow traces as one
//! obstacle.

use crate::geom::obstacles::ObstacleSpec;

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
