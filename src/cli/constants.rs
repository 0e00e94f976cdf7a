//! `pdesync constants`: the theorem constants for given gains.

use crate::error::Result;
use crate::theory::{Constants, well_posedness_det};
use clap::Args;
use serde_json::json;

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
pub fn table(c: &Constants, gains: &[f64], l: f64, det: f64) -> String {
    let mut s = String::new();
    let list: Vec<String> = gains.iter().map(|k| k.to_string()).collect();
    s += &format!(
        "theorem constants for N = {}, l = {l}, gains {}\n",
        gains.len(),
        list.join(", ")
    );
    s += &format!("  calN = prod k_i / l^N = {:.6e}\n", c.cal_n);
    s += &format!(
        "  det(M) = {det:.6e} (well-posed: {})\n",
        if det > 0.0 { "yes" } else { "no" }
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
    for row in &c.h_tilde {
        let cells: Vec<String> = row.iter().map(|v| format!("{v:>10.6}")).collect();
        s += &format!("  {}\n", cells.join(" "));
    }
    s
}

pub fn constants(a: &ConstantsArgs) -> Result<()> {
    crate::model::positive("alpha", a.alpha)?;
    let c = Constants::new(&a.gains, a.l, a.allow_unproven)?;
    let det = well_posedness_det(&a.gains, a.l, a.alpha);
    if a.json {
        let mut v = serde_json::to_value(&c).expect("plain numbers serialise");
        v["gains"] = json!(a.gains);
        v["l"] = json!(a.l);
        v["alpha"] = json!(a.alpha);
        v["det_M"] = json!(det);
        println!("{v}");
    } else {
        print!("{}", table(&c, &a.gains, a.l, det));
    }
    Ok(())
}
