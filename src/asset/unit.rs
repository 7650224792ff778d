//! The unit range: weights stored in [0, 1] with 0.5 the mean face, `u = 0.5 + w / (2 R)`, for
//! tools that clamp weights there (Blender's sliders, gltfpack's 8-bit weights). Every command
//! speaks sigmas; this is the one place that maps between the two.

/// Headroom of the unit range over the capture's largest weight, for edits that exaggerate.
pub const UNIT_HEADROOM: f64 = 1.5;

/// One blendshape's unit range: the sigmas `R` that `u = 0` and `u = 1` stand for (`-R`, `+R`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnitRange(pub f64);

impl UnitRange {
    /// The range that holds a curve whose largest magnitude is `peak` sigmas with
    /// [`UNIT_HEADROOM`], at least one sigma, rounded up to a quarter sigma so the ranges read
    /// well in a DCC tool.
    pub fn covering(peak: f64) -> UnitRange {
        UnitRange(((peak * UNIT_HEADROOM).max(1.0) * 4.0).ceil() / 4.0)
    }

    /// Sigmas to the stored unit value.
    pub fn encode(self, sigma: f64) -> f64 {
        0.5 + sigma / (2.0 * self.0)
    }

    /// The stored unit value back to sigmas.
    pub fn decode(self, unit: f64) -> f64 {
        (unit - 0.5) * 2.0 * self.0
    }

    /// A slope (a CUBICSPLINE tangent) in sigmas per second to unit values per second.
    pub fn encode_slope(self, sigma: f64) -> f64 {
        sigma / (2.0 * self.0)
    }

    /// A stored slope back to sigmas per second.
    pub fn decode_slope(self, unit: f64) -> f64 {
        unit * 2.0 * self.0
    }
}

#[cfg(test)]
mod tests {
    use super::UnitRange;

    #[test]
    fn the_unit_range_round_trips_and_covers_the_peak() {
        let r = UnitRange::covering(1.9);
        assert_eq!(r.0, 3.0);
        assert_eq!(UnitRange::covering(0.1).0, 1.0);
        assert_eq!(r.encode(0.0), 0.5);
        assert_eq!(r.encode(-3.0), 0.0);
        assert_eq!(r.encode(3.0), 1.0);
        for w in [-2.5, -0.3, 0.0, 1.7] {
            assert!((r.decode(r.encode(w)) - w).abs() < 1e-12);
            assert!((r.decode_slope(r.encode_slope(w)) - w).abs() < 1e-12);
        }
    }
}
