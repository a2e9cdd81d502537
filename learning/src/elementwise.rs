//! The scalar functions of the fast path's elementwise loops (the tanh-Gaussian, EBE-AC's
//! bonus), written so that a loop over a slice vectorizes: no calls into libm, no branches
//! (selects instead), only arithmetic, `floor` and bit casts. glibc's `expf` and `logf`
//! are calls the compiler cannot vectorize; they were a tenth of an EBE-AC step.
//! Accuracy: about 1 ulp in the ranges the tests below cover.

use common::Rng;
use std::f32::consts::{LN_2, LOG2_E};

/// e^x (Cephes' `expf`): 2^n e^r with n = round(x / ln 2) and |r| <= ln(2) / 2, e^r by its
/// degree-7 polynomial. Inputs are clamped to [-87, 88] (outside that e^x is beyond f32's
/// normal range).
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    let x = x.clamp(-87.0, 88.0);
    let n = (x * LOG2_E + 0.5).floor();
    // ln 2 in two parts, so that n ln 2 is exact enough.
    let r = x - n * 0.693_359_4 + n * 2.121_944_4e-4;
    let p = ((((1.987_569_1e-4 * r + 1.398_2e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2) * r
        + 0.166_666_65)
        * r
        + 0.5;
    let e_r = p * r * r + r + 1.0;
    e_r * f32::from_bits(((n as i32 + 127) as u32) << 23)
}

/// ln x for positive normal x (Cephes' `logf`): x = 2^e m with m in [sqrt(1/2), sqrt(2)),
/// ln m by its polynomial in m - 1.
#[inline(always)]
pub fn ln(x: f32) -> f32 {
    let bits = x.to_bits();
    let e = ((bits >> 23) & 0xff) as i32 - 126;
    // m in [1/2, 1); below sqrt(1/2), use 2m and e - 1.
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f00_0000);
    let small = m < std::f32::consts::FRAC_1_SQRT_2;
    let e = (e - small as i32) as f32;
    let m = if small { m + m - 1.0 } else { m - 1.0 };
    let z = m * m;
    let mut y = 7.037_683_6e-2;
    for c in [
        -1.151_461e-1,
        1.167_699_9e-1,
        -1.242_014_1e-1,
        1.424_932_3e-1,
        -1.666_805_8e-1,
        2.000_071_4e-1,
        -2.499_999_4e-1,
        3.333_333e-1,
    ] {
        y = y * m + c;
    }
    let y = y * m * z + e * -2.121_944_4e-4 - 0.5 * z;
    m + y + e * 0.693_359_4
}

/// tanh through one exp; absolute error below 2e-7 (f32 resolves 6e-8 near 1).
#[inline(always)]
pub fn tanh(u: f32) -> f32 {
    let e = exp(2.0 * u.clamp(-15.0, 15.0));
    (e - 1.0) / (e + 1.0)
}

/// log(1 - tanh(u)^2) given a = tanh(u): directly where 1 - a^2 is well resolved in f32
/// (|u| < 2, 1 - a^2 > 0.07), else the stable 2 (ln 2 - |u| - log1p(e^(-2|u|))) with
/// log1p by its series (e^(-2|u|) < 0.02: error < 1e-7). Both are computed, one is kept.
#[inline(always)]
pub fn log_one_minus_tanh_squared(u: f32, a: f32) -> f32 {
    let m = u.abs();
    let direct = ln(((1.0 - a) * (1.0 + a)).max(f32::MIN_POSITIVE));
    let t = exp(-2.0 * m);
    let stable = 2.0 * (LN_2 - m - t * (1.0 - t * (0.5 - t / 3.0)));
    if m < 2.0 {
        direct
    } else {
        stable
    }
}

/// `n` standard normal draws from `rng`: Marsaglia's polar method in f32, the sequential
/// part (uniform pairs in the unit disc, by rejection) first, then the vectorizable one
/// (`sqrt(-2 ln r^2 / r^2)` per pair). The policies' sampling noise in both backends.
pub fn standard_normals(rng: &mut Rng, n: usize) -> Vec<f32> {
    let pairs = n.div_ceil(2);
    let mut out = Vec::with_capacity(2 * pairs);
    let mut r2 = Vec::with_capacity(pairs);
    // 24 random bits per coordinate, as a float in [-1, 1).
    let coordinate = |bits: u64| (bits >> 40) as f32 * (2.0 / (1u64 << 24) as f32) - 1.0;
    while r2.len() < pairs {
        let (x, y) = (coordinate(rng.next_u64()), coordinate(rng.next_u64()));
        let r = x * x + y * y;
        if r > 0.0 && r < 1.0 {
            out.extend([x, y]);
            r2.push(r);
        }
    }
    for (xy, r) in out.chunks_exact_mut(2).zip(&r2) {
        let f = (-2.0 * ln(*r) / r).sqrt();
        xy[0] *= f;
        xy[1] *= f;
    }
    out.truncate(n);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(got: f32, want: f64) -> f64 {
        (got as f64 - want).abs() / (want.abs() * f32::EPSILON as f64).max(f32::MIN_POSITIVE as f64)
    }

    #[test]
    fn exp_is_within_two_ulps() {
        for k in -8700..=8800 {
            let x = k as f32 * 0.01;
            let u = ulps(exp(x), (x as f64).exp());
            assert!(u < 2.0, "exp({x}): {u} ulps");
        }
        assert_eq!(exp(0.0), 1.0);
    }

    #[test]
    fn ln_is_within_two_ulps() {
        for k in -300..=300 {
            for f in [1.0f32, 1.1, 1.37, 1.5, 1.9] {
                let x = f * 2f32.powf(k as f32 * 0.4);
                if x.is_normal() {
                    let u = ulps(ln(x), (x as f64).ln());
                    let abs = (ln(x) as f64 - (x as f64).ln()).abs();
                    assert!(u < 2.0 || abs < 1e-7, "ln({x}): {u} ulps");
                }
            }
        }
        assert_eq!(ln(1.0), 0.0);
    }

    #[test]
    fn log_one_minus_tanh_squared_is_accurate_everywhere() {
        for k in -400..=400 {
            let u = k as f32 * 0.05;
            let m = (u as f64).abs();
            let exact = 2.0 * (std::f64::consts::LN_2 - m - (-2.0 * m).exp().ln_1p());
            let ours = log_one_minus_tanh_squared(u, tanh(u)) as f64;
            assert!(
                (tanh(u) as f64 - (u as f64).tanh()).abs() < 2e-7,
                "tanh({u})"
            );
            assert!(
                (ours - exact).abs() < 2e-6 * (1.0 + exact.abs()),
                "u {u}: {ours} vs {exact}"
            );
        }
    }

    #[test]
    fn standard_normals_have_the_moments_of_n01_and_repeat_from_a_seed() {
        let v = standard_normals(&mut Rng::new(4), 200_001);
        assert_eq!(v.len(), 200_001);
        let n = v.len() as f64;
        let mean = v.iter().map(|&x| x as f64).sum::<f64>() / n;
        let var = v.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / n;
        let kurt = v.iter().map(|&x| (x as f64 - mean).powi(4)).sum::<f64>() / n / var.powi(2);
        let beyond2 = v.iter().filter(|x| x.abs() > 2.0).count() as f64 / n;
        assert!(
            mean.abs() < 0.01 && (var - 1.0).abs() < 0.01,
            "{mean} {var}"
        );
        assert!((kurt - 3.0).abs() < 0.05, "kurtosis {kurt}");
        assert!((beyond2 - 0.0455).abs() < 0.002, "P(|x| > 2) {beyond2}");
        assert_eq!(v[..10], standard_normals(&mut Rng::new(4), 10)[..]);
    }
}
