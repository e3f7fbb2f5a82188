//! Vehicle footprints: whether two oriented rectangles overlap. The conflict zones are
//! measured with it ([`crate::conflict::pair_geometry`]) and the collision check of recorded
//! trajectories uses it ([`crate::metrics`]), so both agree on what a touch is.

/// Whether two vehicle footprints (rectangles `length` x `width` centred at the
/// positions, along the headings in rad) overlap: separating-axis test.
pub fn footprints_overlap(
    pa: [f64; 2],
    ha: f64,
    pb: [f64; 2],
    hb: f64,
    length: f64,
    width: f64,
) -> bool {
    let corners = |p: [f64; 2], h: f64| {
        let (c, s) = (h.cos(), h.sin());
        [(1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0)].map(|(u, v): (f64, f64)| {
            let (dx, dy) = (u * length / 2.0, v * width / 2.0);
            [p[0] + dx * c - dy * s, p[1] + dx * s + dy * c]
        })
    };
    let (ca, cb) = (corners(pa, ha), corners(pb, hb));
    for h in [
        ha,
        ha + std::f64::consts::FRAC_PI_2,
        hb,
        hb + std::f64::consts::FRAC_PI_2,
    ] {
        let axis = [h.cos(), h.sin()];
        let proj = |cs: &[[f64; 2]; 4]| {
            cs.iter()
                .map(|p| p[0] * axis[0] + p[1] * axis[1])
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                    (lo.min(x), hi.max(x))
                })
        };
        let ((a0, a1), (b0, b1)) = (proj(&ca), proj(&cb));
        if a1 < b0 || b1 < a0 {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlap_by_separating_axes() {
        assert!(footprints_overlap(
            [0.0, 0.0],
            0.0,
            [4.0, 0.0],
            0.0,
            5.0,
            2.0
        ));
        assert!(!footprints_overlap(
            [0.0, 0.0],
            0.0,
            [5.5, 0.0],
            0.0,
            5.0,
            2.0
        ));
        assert!(!footprints_overlap(
            [0.0, 0.0],
            0.0,
            [0.0, 3.6],
            std::f64::consts::FRAC_PI_2,
            5.0,
            2.0
        ));
        assert!(footprints_overlap(
            [0.0, 0.0],
            0.0,
            [0.0, 3.4],
            std::f64::consts::FRAC_PI_2,
            5.0,
            2.0
        ));
    }
}
