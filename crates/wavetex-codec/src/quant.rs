//! Uniform dead-zone scalar quantiser.
//!
//! `q = sign(c) * floor(|c| / step + rounding)`; reconstruction `c' = sign(q) * (|q| + bias) * step`
//! for `q != 0`, else 0. With `rounding = 0.5, bias = 0` this is a plain mid-tread quantiser with
//! error at most `step / 2`; a smaller `rounding` widens the dead zone, and `bias` in `0..0.5` moves
//! reconstructions toward the centroid of Laplacian-distributed coefficients.

/// Quantiser parameters.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Quantizer {
    /// Step size (> 0, finite).
    pub step: f32,
    /// Rounding offset added before the floor (`0.5` = round to nearest).
    pub rounding: f32,
    /// Reconstruction offset in steps added to `|q|` (`0.0` = bin midpoint for `rounding = 0.5`).
    pub bias: f32,
}

impl Default for Quantizer {
    fn default() -> Self {
        Quantizer {
            step: 1.0,
            rounding: 0.5,
            bias: 0.0,
        }
    }
}

/// Largest magnitude a quantised index may take (keeps `|q| + 1` and Exp-Golomb codes in range).
pub const MAX_INDEX: i32 = (1 << 30) - 1;

impl Quantizer {
    /// A round-to-nearest quantiser with the given step.
    pub fn with_step(step: f32) -> Self {
        Quantizer {
            step,
            ..Default::default()
        }
    }

    /// A quantiser for coefficients kept by a magnitude threshold: `step = threshold / k`, so every
    /// kept coefficient (|c| >= threshold) quantises to |q| >= k - 0.5 and stays nonzero for k >= 1.
    /// A non-positive or non-finite threshold yields step 1 as a neutral fallback.
    pub fn from_threshold(threshold: f32, k: f32) -> Self {
        let step = if threshold.is_finite() && threshold > 0.0 && k > 0.0 {
            threshold / k
        } else {
            1.0
        };
        Self::with_step(step)
    }

    /// True when the parameters are usable (finite positive step, finite offsets).
    pub fn is_valid(&self) -> bool {
        self.step.is_finite()
            && self.step > 0.0
            && self.rounding.is_finite()
            && self.bias.is_finite()
    }

    /// Quantises one value; non-finite inputs map to 0, magnitudes clamp to [`MAX_INDEX`].
    #[inline]
    pub fn quantize(&self, c: f32) -> i32 {
        if !c.is_finite() {
            return 0;
        }
        let m = (c.abs() / self.step + self.rounding).floor();
        let m = if m >= MAX_INDEX as f32 {
            MAX_INDEX
        } else {
            m.max(0.0) as i32
        };
        if c < 0.0 {
            -m
        } else {
            m
        }
    }

    /// Reconstructs one value.
    #[inline]
    pub fn dequantize(&self, q: i32) -> f32 {
        if q == 0 {
            0.0
        } else {
            let m = (q.unsigned_abs() as f32 + self.bias) * self.step;
            if q < 0 {
                -m
            } else {
                m
            }
        }
    }

    /// Quantises a slice.
    pub fn quantize_all(&self, c: &[f32]) -> Vec<i32> {
        c.iter().map(|&v| self.quantize(v)).collect()
    }

    /// Reconstructs a slice.
    pub fn dequantize_all(&self, q: &[i32]) -> Vec<f32> {
        q.iter().map(|&v| self.dequantize(v)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn nearest_error_within_half_step(c in -1.0e4f32..1.0e4, step in 0.01f32..50.0) {
            let q = Quantizer::with_step(step);
            let r = q.dequantize(q.quantize(c));
            prop_assert!((r - c).abs() <= step * 0.5 * (1.0 + 1e-5) + 1e-6 * c.abs());
        }
    }

    #[test]
    fn threshold_keeps_kept_nonzero() {
        let q = Quantizer::from_threshold(0.3, 1.0);
        assert_eq!(q.quantize(0.3), 1);
        assert_eq!(q.quantize(-0.31), -1);
        assert_eq!(q.quantize(0.1), 0);
        assert_eq!(q.quantize(f32::NAN), 0);
        assert_eq!(q.quantize(f32::INFINITY), 0);
        assert_eq!(q.quantize(1e30), MAX_INDEX);
        let b = Quantizer {
            step: 2.0,
            rounding: 0.3,
            bias: 0.2,
        };
        assert_eq!(b.quantize(3.3), 1);
        assert!((b.dequantize(-1) + 2.4).abs() < 1e-6);
    }
}
