//! `sin_cos`, `ln` and `exp` of the three joints at once: the sines and cosines of the joint
//! angles that the kinematics start from, and the signed powers of the sliding-mode laws
//! (`sig^a(x) = sign(x) · exp(a · ln|x|)`).
//!
//! These are fdlibm's algorithms (`e_rem_pio2.c` with `k_sin.c`/`k_cos.c`, `e_log.c`,
//! `e_exp.c`: a reduction by multiples of π/2, powers of two or ln 2, then a minimax polynomial;
//! error below one ulp), written lane by lane with no table, no call and no branch in the common
//! path, so that the compiler computes the lanes together. Three calls into libm cost about 350
//! instructions for `sin_cos` and 380 for `pow`; these are a fraction of that. Inputs outside
//! the polynomials' range (for `sin_cos`: |x| beyond 64 or not finite; for `ln`: zero,
//! negative, subnormal, ∞ or NaN; for `exp`: beyond ±708 or NaN) are handed to libm, which
//! gives the limits (`ln 0 = −∞`, `exp(−∞) = 0`) and propagates NaN.
//!
//! Plain IEEE arithmetic in a fixed order, no FMA contraction and no run-time CPU dispatch: the
//! same bits on every x86-64 machine, in the offline simulation and in the real-time controller.

// The constants are fdlibm's, digit for digit, so that they can be checked against its sources;
// each rounds to the double fdlibm uses.
#![allow(clippy::excessive_precision)]

const LANES: usize = 4;

/// 1.5 · 2⁵²: adding and subtracting it rounds a double below 2⁵¹ in magnitude to an integer
/// (to nearest, ties to even) without `round`, which is a libm call on baseline x86-64.
const ROUNDING_SHIFT: f64 = 6755399441055744.0;

/// 2⁵²: a small non-negative integer i is the low mantissa bits of 2⁵² + i.
const TWO_52: f64 = 4503599627370496.0;

// ln 2 split so that k · LN2_HI is exact for |k| < 2¹¹ (fdlibm).
const LN2_HI: f64 = 6.93147180369123816490e-01;
const LN2_LO: f64 = 1.90821492927058770002e-10;
const INV_LN2: f64 = std::f64::consts::LOG2_E;

// fdlibm e_log.c: ln(1 + f) = f − f²/2 + s (f²/2 + R(s²)), s = f / (2 + f).
const LG1: f64 = 6.666666666666735130e-01;
const LG2: f64 = 3.999999999940941908e-01;
const LG3: f64 = 2.857142874366239149e-01;
const LG4: f64 = 2.222219843214978396e-01;
const LG5: f64 = 1.818357216161805012e-01;
const LG6: f64 = 1.531383769920937332e-01;
const LG7: f64 = 1.479819860511658591e-01;

// fdlibm e_exp.c: exp(r) = 1 + r + r·c / (2 − c), c = r − r²·P(r²).
const P1: f64 = 1.66666666666666019037e-01;
const P2: f64 = -2.77777777770155933842e-03;
const P3: f64 = 6.61375632143793436117e-05;
const P4: f64 = -1.65339022054652515390e-06;
const P5: f64 = 4.13813679705723846039e-08;

/// Beyond this |y| the scaling by 2^k would leave the normal range: `f64::exp` decides.
const EXP_POLYNOMIAL_RANGE: f64 = 708.0;

// fdlibm e_rem_pio2.c: π/2 in parts of 33 bits and the tail after each, so that n times a part
// is exact for |n| < 2²⁰.
const PIO2_1: f64 = f64::from_bits(0x3FF9_21FB_5440_0000);
const PIO2_2: f64 = f64::from_bits(0x3DD0_B461_1A60_0000);
const PIO2_2T: f64 = f64::from_bits(0x3BA3_198A_2E03_7073);
const TWO_OVER_PI: f64 = f64::from_bits(0x3FE4_5F30_6DC9_C883);

/// Up to this |x| (about 40 quadrants, the joint angles many times over) two rounds of the
/// reduction are exact enough for sin and cos to one ulp; beyond it `f64::sin_cos` reduces.
const SIN_COS_POLYNOMIAL_RANGE: f64 = 64.0;

// fdlibm k_sin.c, k_cos.c: sin and cos on [−π/4, π/4].
const S1: f64 = f64::from_bits(0xBFC5_5555_5555_5549);
const S2: f64 = f64::from_bits(0x3F81_1111_1110_F8A6);
const S3: f64 = f64::from_bits(0xBF2A_01A0_19C1_61D5);
const S4: f64 = f64::from_bits(0x3EC7_1DE3_57B1_FE7D);
const S5: f64 = f64::from_bits(0xBE5A_E5E6_8A2B_9CEB);
const S6: f64 = f64::from_bits(0x3DE5_D93A_5ACF_D57C);
const C1: f64 = f64::from_bits(0x3FA5_5555_5555_554C);
const C2: f64 = f64::from_bits(0xBF56_C16C_16C1_5177);
const C3: f64 = f64::from_bits(0x3EFA_01A0_19CB_1590);
const C4: f64 = f64::from_bits(0xBE92_7E4F_809C_52AD);
const C5: f64 = f64::from_bits(0x3E21_EE9E_BDB4_B1C4);
const C6: f64 = f64::from_bits(0xBDA8_FAE9_BE88_38D4);

/// (sin, cos) of each of the three values.
#[inline]
pub fn sin_cos3(x: [f64; 3]) -> ([f64; 3], [f64; 3]) {
    let lanes = [x[0], x[1], x[2], 0.0];
    let in_range = lanes.map(|v| v.abs() <= SIN_COS_POLYNOMIAL_RANGE);
    let mut sin = [0.0; LANES];
    let mut cos = [0.0; LANES];
    for i in 0..LANES {
        let v = if in_range[i] { lanes[i] } else { 0.0 };
        // v = n π/2 + (y0 + y1), |y0| ≤ π/4 (to rounding), y1 the tail of y0: e_rem_pio2.c's
        // medium case to its second round, good to 118 bits, which leaves more than 53 after
        // the largest cancellation a double below SIN_COS_POLYNOMIAL_RANGE has with a multiple
        // of π/2 (fdlibm takes a third round only beyond 49 bits of cancellation).
        let n = (v * TWO_OVER_PI + ROUNDING_SHIFT) - ROUNDING_SHIFT;
        let r1 = v - n * PIO2_1;
        let w = n * PIO2_2;
        let r = r1 - w;
        let w = n * PIO2_2T - ((r1 - r) - w);
        let y0 = r - w;
        let y1 = (r - y0) - w;
        // k_sin.c with the tail.
        let z = y0 * y0;
        let cube = z * y0;
        let poly = S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)));
        let s = y0 - ((z * (0.5 * y1 - cube * poly) - y1) - cube * S1);
        // k_cos.c with the tail.
        let z2 = z * z;
        let rc = z * (C1 + z * (C2 + z * C3)) + z2 * z2 * (C4 + z * (C5 + z * C6));
        let half_z = 0.5 * z;
        let one_minus = 1.0 - half_z;
        let c = one_minus + (((1.0 - one_minus) - half_z) + (z * rc - y0 * y1));
        // The quadrant n mod 4, from the low bits of 2⁵² + n + 64 (n ≥ −41 here).
        let quadrant = (n + (TWO_52 + 64.0)).to_bits() & 3;
        let (odd, negative_sin, negative_cos) = (
            quadrant & 1 == 1,
            quadrant >= 2,
            quadrant == 1 || quadrant == 2,
        );
        let (s, c) = if odd { (c, s) } else { (s, c) };
        sin[i] = if negative_sin { -s } else { s };
        cos[i] = if negative_cos { -c } else { c };
    }
    let out = [(sin[0], cos[0]), (sin[1], cos[1]), (sin[2], cos[2])];
    let [a, b, c] = if in_range[..3].iter().all(|&fast| fast) {
        out
    } else {
        with_libm(out, in_range, |i| x[i].sin_cos())
    };
    ([a.0, b.0, c.0], [a.1, b.1, c.1])
}

/// ln of each of the three values.
#[inline]
pub fn ln3(x: [f64; 3]) -> [f64; 3] {
    let lanes = [x[0], x[1], x[2], 1.0];
    let in_range = lanes.map(|v| (f64::MIN_POSITIVE..f64::INFINITY).contains(&v));
    let mut out = [0.0; LANES];
    for i in 0..LANES {
        let v = if in_range[i] { lanes[i] } else { 1.0 };
        let bits = v.to_bits();
        // v = m · 2^k with m in [1, 2), then m in [√2/2, √2).
        let mut k = f64::from_bits((bits >> 52) | TWO_52.to_bits()) - (TWO_52 + 1023.0);
        let mut m = f64::from_bits((bits & 0x000f_ffff_ffff_ffff) | 0x3ff0_0000_0000_0000);
        let above = m > std::f64::consts::SQRT_2;
        m = if above { 0.5 * m } else { m };
        k += if above { 1.0 } else { 0.0 };
        let f = m - 1.0;
        let s = f / (2.0 + f);
        let z = s * s;
        let w = z * z;
        let t1 = w * (LG2 + w * (LG4 + w * LG6));
        let t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7)));
        let r = t2 + t1;
        let half_f_sq = 0.5 * f * f;
        out[i] = k * LN2_HI - ((half_f_sq - (s * (half_f_sq + r) + k * LN2_LO)) - f);
    }
    let out = [out[0], out[1], out[2]];
    if in_range[..3].iter().all(|&fast| fast) {
        out
    } else {
        with_libm(out, in_range, |i| x[i].ln())
    }
}

/// exp of each of the three values.
#[inline]
pub fn exp3(y: [f64; 3]) -> [f64; 3] {
    let lanes = [y[0], y[1], y[2], 0.0];
    let in_range = lanes.map(|v| v.abs() <= EXP_POLYNOMIAL_RANGE);
    let mut out = [0.0; LANES];
    for i in 0..LANES {
        let v = if in_range[i] { lanes[i] } else { 0.0 };
        // v = k ln 2 + r, |r| ≤ ln 2 / 2.
        let k = (v * INV_LN2 + ROUNDING_SHIFT) - ROUNDING_SHIFT;
        let hi = v - k * LN2_HI;
        let lo = k * LN2_LO;
        let r = hi - lo;
        let t = r * r;
        let c = r - t * (P1 + t * (P2 + t * (P3 + t * (P4 + t * P5))));
        let exp_r = 1.0 - ((lo - (r * c) / (2.0 - c)) - hi);
        // 2^k, k in [−1022, 1022]: k + 1023 in the low bits of 2⁵² + k + 1023, shifted into
        // the exponent field (the shift drops the 2⁵²).
        let scale = f64::from_bits((k + (TWO_52 + 1023.0)).to_bits() << 52);
        out[i] = exp_r * scale;
    }
    let out = [out[0], out[1], out[2]];
    if in_range[..3].iter().all(|&fast| fast) {
        out
    } else {
        with_libm(out, in_range, |i| y[i].exp())
    }
}

/// `fast` where the polynomial applies, `libm(i)` in the other lanes. Out of line and cold, so
/// that the compiler does not evaluate libm's function in every lane to avoid the branch.
#[cold]
#[inline(never)]
fn with_libm<T: Copy>(fast: [T; 3], in_range: [bool; LANES], libm: impl Fn(usize) -> T) -> [T; 3] {
    std::array::from_fn(|i| if in_range[i] { fast[i] } else { libm(i) })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(a: f64, b: f64) -> u64 {
        if a == b {
            return 0; // ±0
        }
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    /// Within one ulp of libm over the joint angles and far beyond, at the quadrant edges and
    /// near zero; libm's value where the reduction does not reach.
    #[test]
    fn sin_cos_is_libm_to_one_ulp() {
        let mut worst = 0;
        let mut check = |v: f64| {
            let (s, c) = sin_cos3([v, -v, 0.5 * v]);
            for (i, x) in [v, -v, 0.5 * v].into_iter().enumerate() {
                let (ls, lc) = x.sin_cos();
                worst = worst.max(ulps(s[i], ls)).max(ulps(c[i], lc));
            }
        };
        for i in 0..1_000_000 {
            check(i as f64 * 6.4e-5); // 0 to 64 rad
        }
        for k in 1..82 {
            let edge = k as f64 * std::f64::consts::FRAC_PI_4;
            for d in [-1e-9, -1e-15, 0.0, 1e-15, 1e-9] {
                check(edge + d);
            }
        }
        // The doubles nearest to multiples of π/2, where the reduction cancels most.
        for k in 1..41 {
            let nearest = k as f64 * std::f64::consts::FRAC_PI_2;
            let mut v = nearest;
            for _ in 0..50 {
                check(v);
                v = f64::from_bits(v.to_bits() + 1);
            }
            let mut v = nearest;
            for _ in 0..50 {
                check(v);
                v = f64::from_bits(v.to_bits() - 1);
            }
        }
        let mut v = 1e-300;
        while v < SIN_COS_POLYNOMIAL_RANGE {
            check(v);
            v *= 1.01;
        }
        assert!(worst <= 1, "{worst} ulps");
        for v in [64.5, 1e5, 1e300, f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
            let (s, c) = sin_cos3([v, 0.3, v]);
            let (ls, lc) = v.sin_cos();
            assert_eq!(
                (s[0].to_bits(), c[0].to_bits()),
                (ls.to_bits(), lc.to_bits()),
                "{v}"
            );
        }
    }

    /// Within one ulp of libm (both are within about half an ulp of the true value) over the
    /// whole normal range, and libm's value where the polynomial does not reach.
    #[test]
    fn ln_is_libm_to_one_ulp() {
        let mut x = f64::MIN_POSITIVE;
        let mut worst = 0;
        while x < f64::MAX / 1.01 {
            let got = ln3([x, 1.0 / x.min(1e300), x * 1.000_000_1]);
            for (v, g) in [x, 1.0 / x.min(1e300), x * 1.000_000_1].iter().zip(got) {
                worst = worst.max(ulps(g, v.ln()));
            }
            x *= 1.0 + 1.7e-3;
        }
        // Near 1, where ln is small and the reduction matters most.
        for i in -20_000..20_000 {
            let v = 1.0 + i as f64 * 3.3e-5;
            worst = worst.max(ulps(ln3([v, v, v])[0], v.ln()));
        }
        assert!(worst <= 1, "{worst} ulps");
        let edges = [0.0, -0.0, f64::MIN_POSITIVE / 8.0, f64::INFINITY];
        for v in edges {
            let got = ln3([v, 2.0, v])[0];
            assert_eq!(got.to_bits(), v.ln().to_bits(), "ln {v}");
        }
        assert!(ln3([f64::NAN, 1.0, 1.0])[0].is_nan());
        assert!(ln3([-1.0, 1.0, 1.0])[0].is_nan());
        assert_eq!(ln3([1.0, 1.0, 1.0]), [0.0; 3]);
    }

    #[test]
    fn exp_is_libm_to_one_ulp() {
        let mut worst = 0;
        for i in -1_000_000..=1_000_000 {
            let v = i as f64 * 7.08e-4;
            let got = exp3([v, -v, v * 1e-3]);
            for (v, g) in [v, -v, v * 1e-3].iter().zip(got) {
                worst = worst.max(ulps(g, v.exp()));
            }
        }
        assert!(worst <= 1, "{worst} ulps");
        for v in [
            709.5,
            -709.0,
            -745.5,
            1000.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            assert_eq!(exp3([v, 0.0, v])[0].to_bits(), v.exp().to_bits(), "exp {v}");
        }
        assert!(exp3([f64::NAN, 0.0, 0.0])[0].is_nan());
        assert_eq!(exp3([0.0; 3]), [1.0; 3]);
    }
}
