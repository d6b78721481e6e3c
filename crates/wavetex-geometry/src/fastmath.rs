//! Exact `floor` and `ceil` of `f64` without a runtime call.
//!
//! The workspace compiles for baseline x86-64, which has no SSE4.1 `roundsd`, so `f64::floor`
//! and `f64::ceil` are calls into a software routine: 8% of a viewer frame (perf on spot-36,
//! 512 x 512, 2 x 2 samples: the splat's texel lookup, the scan's row spans, the shadow test).
//! These give the same bits as the standard functions for every input (signed zeros, NaN and
//! infinities included; tested against them).

/// Every `f64` of magnitude at least 2^52 is an integer.
const INTEGRAL: f64 = 4_503_599_627_370_496.0;

/// `x.floor()`, bit for bit.
#[inline]
pub(crate) fn floor(x: f64) -> f64 {
    if x.abs() < INTEGRAL {
        let t = x as i64 as f64;
        let r = if t > x { t - 1.0 } else { t };
        // floor keeps the sign of x (floor(-0.0) = -0.0, floor(0.3) = +0.0).
        r.copysign(x)
    } else {
        // NaN, infinities and large values are their own floor.
        x
    }
}

/// `x.ceil()`, bit for bit.
#[inline]
pub(crate) fn ceil(x: f64) -> f64 {
    -floor(-x)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn same(a: f64, b: f64) -> bool {
        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
    }

    #[test]
    fn floor_and_ceil_are_the_standard_ones_bit_for_bit() {
        let mut xs = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            0.999_999_999_999_999_9,
            -0.999_999_999_999_999_9,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            5e-324,
            -5e-324,
            INTEGRAL,
            -INTEGRAL,
            INTEGRAL - 0.5,
            -(INTEGRAL - 0.5),
            INTEGRAL * 2.0 + 2.0,
            f64::MAX,
            f64::MIN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            9.223_372_036_854_776e18,
            -9.223_372_036_854_776e18,
        ];
        // A deterministic sweep over magnitudes and fractions (xorshift, fixed seed).
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..200_000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let bits = s;
            xs.push(f64::from_bits(bits));
            let scale = 10f64.powi((bits % 40) as i32 - 20);
            xs.push((bits as f64 / u64::MAX as f64 - 0.5) * scale);
            xs.push(((bits % 2001) as f64 - 1000.0) / 8.0);
        }
        for x in xs {
            assert!(same(floor(x), x.floor()), "floor({x:e})");
            assert!(same(ceil(x), x.ceil()), "ceil({x:e})");
        }
    }
}
