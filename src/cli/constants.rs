//! `pdesync constants`: the theorem constants for given gains.

use crate::error::Result;
use crate::model::GainRange;
use crate::theory::{Constants, LogDet};
use clap::Args;

#[derive(Args, Debug)]
pub struct ConstantsArgs {
    /// Coupling gains k1,k2,...,kN.
    #[arg(
        long,
        value_delimiter = ',',
        required = true,
        allow_negative_numbers = true
    )]
    pub gains: Vec<f64>,
    /// Robin coefficient l.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub l: f64,
    /// Diffusion coefficient alpha (enters only the well-posedness determinant).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub alpha: f64,
    /// Allow gains outside (0, l).
    #[arg(long)]
    pub allow_unproven: bool,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// The human-readable table (also guarded by a snapshot test).
pub fn table(c: &Constants, gains: &[f64], l: f64, det: &LogDet) -> String {
    let mut s = String::new();
    let list: Vec<String> = gains.iter().map(|k| k.to_string()).collect();
    s += &format!(
        "theorem constants for N = {}, l = {l}, gains {}\n",
        gains.len(),
        list.join(", ")
    );
    s += &format!("  calN = prod k_i / l^N = {:.6e}\n", c.cal_n);
    s += &format!(
        "  det(M) = {} (well-posed: {})\n",
        det.display(),
        if det.positive() { "yes" } else { "no" }
    );
    s += &format!(
        "  {:>3} {:>10} {:>12} {:>12} {:>12}\n",
        "i", "k_i", "M_i", "C_i", "C~_i"
    );
    for i in 0..gains.len() {
        s += &format!(
            "  {:>3} {:>10.6} {:>12.6} {:>12.6} {:>12.6}\n",
            i + 1,
            gains[i],
            c.m[i],
            c.c[i],
            c.c_tilde[i]
        );
    }
    s += "  H~_ij (row i, column j):\n";
    let mut out = s.into_bytes();
    out.reserve(c.h_tilde.len() * (11 * c.h_tilde.len() + 3));
    for row in &c.h_tilde {
        out.extend_from_slice(b"  ");
        for (j, &v) in row.iter().enumerate() {
            if j > 0 {
                out.push(b' ');
            }
            push_fixed6(&mut out, v, 10);
        }
        out.push(b'\n');
    }
    String::from_utf8(out).expect("the table is UTF-8")
}

/// Appends `format!("{x:>width$.6}")`. The N^2 cells of H~ dominate the table at large N, so the
/// common case 0 <= x < 1000 skips the exact float formatter: X = x 10^6 is then below 10^9,
/// y = fl(X) is within 2^-53 X < 1.2e-7 of it, and where y is more than 1e-6 from a half integer
/// X rounds to the same integer as y. Near halves (and exact ties) the formatter decides.
fn push_fixed6(out: &mut Vec<u8>, x: f64, width: usize) {
    use std::io::Write;
    if x.is_sign_positive() && x < 1e3 {
        let y = x * 1e6;
        let whole = y as u64;
        let frac = y - whole as f64;
        if (frac - 0.5).abs() > 1e-6 {
            // the digits of r = round(X) < 10^9, right to left, with the point after 6 of them
            let mut r = whole + (frac > 0.5) as u64;
            let mut buf = [b'0'; 16];
            let mut at = buf.len();
            for k in 0.. {
                if k == 6 {
                    at -= 1;
                    buf[at] = b'.';
                }
                at -= 1;
                buf[at] = b'0' + (r % 10) as u8;
                r /= 10;
                if r == 0 && k >= 6 {
                    break;
                }
            }
            for _ in buf.len() - at..width {
                out.push(b' ');
            }
            out.extend_from_slice(&buf[at..]);
            return;
        }
    }
    write!(out, "{x:>width$.6}").expect("writing to memory");
}

#[cfg(test)]
mod tests {
    use super::push_fixed6;

    #[test]
    fn fixed6_cells_equal_the_float_formatter() {
        let mut seed = 11u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut values = vec![
            0.0,
            -0.0,
            1.0 / 128.0,
            0.5e-6,
            1.5e-6,
            2.5e-6,
            999.9999995,
            999.9999994,
            1e3,
            0.0000004999999,
            f64::NAN,
            f64::INFINITY,
            -f64::INFINITY,
            -1e-9,
            -0.183620,
            1e300,
            5e-324,
        ];
        for _ in 0..200_000 {
            let u = next();
            values.push(u);
            values.push(u * 2.0);
            values.push(u * 1e3);
            values.push(u * 1e-4);
            // next to a half of the last digit
            let half = ((u * 1e6).floor() + 0.5) / 1e6;
            values.extend([
                half,
                f64::from_bits(half.to_bits() + 1),
                f64::from_bits(half.to_bits() - 1),
            ]);
            // ties that are exact in binary: k / 2^7 = 7812.5 k / 10^6
            values.push((u * 1e5).floor() / 128.0);
        }
        for x in values {
            for width in [0, 10, 12] {
                let mut s = Vec::new();
                push_fixed6(&mut s, x, width);
                assert_eq!(
                    String::from_utf8(s).unwrap(),
                    format!("{x:>width$.6}"),
                    "{x:e} width {width}"
                );
            }
        }
    }
}

pub fn constants(a: &ConstantsArgs) -> Result<()> {
    if a.json {
        let v = crate::theory::constants_report(
            &a.gains,
            a.l,
            a.alpha,
            GainRange::allowing_unproven(a.allow_unproven),
        )?;
        println!("{v}");
    } else {
        crate::model::positive("alpha", a.alpha)?;
        let c = Constants::new(
            &a.gains,
            a.l,
            GainRange::allowing_unproven(a.allow_unproven),
        )?;
        let det = LogDet::new(&a.gains, a.l, a.alpha);
        print!("{}", table(&c, &a.gains, a.l, &det));
    }
    Ok(())
}
