//! What a run uploads once (the shared buffer, the signal program's index) or once per chunk
//! (the coefficient columns), and what each dispatch uploads (the table rows, the dims).

use super::super::layout::{Dims, Layout};
use super::super::signals::SignalProgram;
use crate::backend::shared::Shared;
use crate::batch::Batch;
use crate::model::GainRange;
use crate::theory::Constants;
use crate::theory::check::CheckSpec;

/// Everything uploaded once per run.
pub(super) struct Plan<'a> {
    pub(super) batch: &'a Batch,
    pub(super) sh: Shared<f32>,
    pub(super) program: SignalProgram,
    pub(super) layout: Layout,
    pub(super) spec: Option<&'a CheckSpec>,
    pub(super) check_from: u32,
    pub(super) sigma_points: usize,
}

impl<'a> Plan<'a> {
    pub(super) fn new(batch: &'a Batch) -> Plan<'a> {
        let sh = Shared::<f32>::new(batch);
        let program = SignalProgram::new(&sh, batch);
        let spec = batch.theorems.as_ref();
        let sigma_points = spec.map_or(1, |s| s.sigma.sigma.len());
        let layout = Layout::new(sh.n, sh.m, program.waves(), sigma_points, program.width());
        let check_from = batch.check_start_step().map_or(u32::MAX, |s| s as u32);
        Plan {
            batch,
            sh,
            program,
            layout,
            spec,
            check_from,
            sigma_points,
        }
    }

    /// The shared buffer (`SharedSlots`): factors, phi/psi, wave profiles, initial data,
    /// 1 / (lambda - sigma_k), each table written at its offset.
    pub(super) fn shared_data(&self) -> Vec<f32> {
        let sh = &self.sh;
        let (n, m) = (sh.n, sh.m);
        let nodes = m + 1;
        let at = &self.layout.shared;
        let mut v = vec![0.0f32; self.layout.shared_len as usize];
        let mut put = |offset: usize, values: &[f32]| {
            v[offset..offset + values.len()].copy_from_slice(values);
        };
        for (offset, f) in [
            (at.sh_dr_m, &sh.dr_m),
            (at.sh_dr_p, &sh.dr_p),
            (at.sh_dr_s, &sh.dr_s),
            (at.sh_nr_m, &sh.nr_m),
            (at.sh_nr_p, &sh.nr_p),
            (at.sh_nr_s, &sh.nr_s),
            (at.sh_phi, &sh.phi),
            (at.sh_psi, &sh.psi),
        ] {
            put(offset, f);
        }
        for (w, wave) in sh.waves.iter().enumerate() {
            put(at.sh_sin_kx + w * nodes, &wave.sin_kx);
            put(at.sh_cos_kx + w * nodes, &wave.cos_kx);
        }
        // node-major: u_ref, u_1..u_N, w_1..w_N at each node, then qh_1..qh_N at each node
        let row = 2 * n + 1;
        for j in 0..=m {
            let mut init = Vec::with_capacity(row);
            init.push(sh.init_uref[j] as f32);
            init.extend((0..n).map(|i| sh.init_u[i][j] as f32));
            init.extend((0..n).map(|i| sh.init_w[i][j] as f32));
            put(at.sh_init + j * row, &init);
            let qh: Vec<f32> = (0..n).map(|i| sh.init_qh[i][j] as f32).collect();
            put(at.sh_init + nodes * row + j * n, &qh);
        }
        if let Some(s) = self.spec {
            let gaps: Vec<f32> = s.sigma.inv_gap.iter().map(|&g| g as f32).collect();
            put(at.sh_inv_gap, &gaps);
        }
        v
    }

    pub(super) fn index_data(&self) -> Vec<u32> {
        let mut v = Vec::new();
        for &(s, l) in &self.program.ranges {
            v.extend([s, l]);
        }
        for &(s, e) in &self.program.wave_range {
            v.extend([s, e]);
        }
        v
    }

    /// The theorem constants of one instance (None where the check does not apply).
    pub(super) fn constants(&self, b: usize) -> Option<Constants> {
        self.spec?;
        Constants::new(
            &self.batch.instances[b].gains,
            self.sh.l,
            GainRange::Unproven,
        )
        .ok()
    }

    /// Coefficient columns of instances first..first+count, interleaved with `stride`.
    pub(super) fn coefficients(
        &self,
        first: usize,
        count: usize,
        stride: usize,
        constants: &[Option<Constants>],
    ) -> Vec<f32> {
        use rayon::prelude::*;
        let l = &self.layout;
        let n = self.sh.n;
        let cols = l.coef_cols as usize;
        let c = &l.coef;
        let (cg, cct, cpa, cpb, cnp, cc, cn) = (
            c.c_gain,
            c.c_c_tilde,
            c.c_pair_a,
            c.c_pair_b,
            c.c_pairs,
            c.c_check,
            c.c_noise,
        );
        // each instance's columns, in parallel (lane-major), then interleaved column by column
        let mut by_lane = vec![0.0f32; cols * count];
        by_lane
            .par_chunks_mut(cols.max(1))
            .enumerate()
            .for_each(|(lane, row)| {
                let inst = &self.batch.instances[first + lane];
                let mut c = Vec::new();
                self.program.coefficients(inst, &mut c);
                for (k, &x) in c.iter().enumerate() {
                    row[k] = x as f32;
                }
                for i in 0..n {
                    row[cg + i] = inst.gains[i] as f32;
                }
                let z = &inst.noise;
                for (c, a) in [z.d0, z.d1, z.f].into_iter().enumerate() {
                    row[cn + c] = a as f32;
                }
                if let Some(k) = &constants[lane] {
                    for i in 0..n {
                        row[cct + i] = k.c_tilde[i] as f32;
                    }
                    // Theorem 3's pairs (C~_j, H~_ij C~_i) that no other pair dominates, as the
                    // CPU keeps them (rounding to f32 is monotone, so the max over these is the
                    // max over all N(N - 1) pairs in f32 too); the shader loops over C_PAIRS
                    let pairs = crate::theory::check::dominant_pairs(k);
                    for (p, (ca, cb)) in pairs.iter().enumerate() {
                        row[cpa + p] = *ca as f32;
                        row[cpb + p] = *cb as f32;
                    }
                    row[cnp] = pairs.len() as f32;
                    row[cc] = 1.0;
                }
            });
        let mut out = vec![0.0f32; cols * stride];
        out.par_chunks_mut(stride.max(1))
            .enumerate()
            .for_each(|(col, column)| {
                for (lane, v) in column[..count].iter_mut().enumerate() {
                    *v = by_lane[lane * cols + col];
                }
            });
        out
    }

    /// Table rows of steps first..first+rows: the signal columns, then exp(-sigma_k (t - t0)).
    pub(super) fn table(&self, first: usize, rows: usize, out: &mut Vec<f32>) {
        let width = self.layout.row_width() as usize;
        let k = self.program.width();
        out.clear();
        out.resize(rows * width, 0.0);
        let mut row = vec![0.0; k];
        let dt = self.sh.t0_dt;
        let t0 = self.check_from as f64 * dt;
        for r in 0..rows {
            let t = (first + r) as f64 * dt;
            self.program.row(first + r, t, &mut row);
            let o = &mut out[r * width..(r + 1) * width];
            for (a, &b) in o.iter_mut().zip(&row) {
                *a = b as f32;
            }
            if let Some(s) = self.spec {
                for (a, &sigma) in o[k..].iter_mut().zip(&s.sigma.sigma) {
                    *a = (-sigma * (t - t0)).exp() as f32;
                }
            }
        }
    }

    pub(super) fn dims(&self, stride: usize, first: usize, count: usize) -> Dims {
        let sh = &self.sh;
        let b = self.batch;
        let f_terms = !sh.waves.is_empty() || sh.f_time.iter().any(|s| !s.terms.is_empty());
        let in_chunk = || b.instances[first..first + count].iter();
        let has_f = (f_terms && in_chunk().any(|i| i.amplitudes.A != 0.0))
            || in_chunk().any(|i| i.noise.f != 0.0)
            || b.inputs.as_ref().is_some_and(|t| t.has_f());
        let has_noise = in_chunk().any(|i| !i.noise.is_zero());
        let first_id = b.first_id + first as u64;
        Dims {
            stride: stride as u32,
            count: count as u32,
            first_step: 0,
            steps: 0,
            settle_step: b.settle_step.min(u32::MAX as usize) as u32,
            check_from: self.check_from,
            has_f: has_f as u32,
            row_width: self.layout.row_width(),
            dt: sh.dt,
            two_rh: sh.two_rh,
            inv_2h: sh.inv_2h,
            tol: self.spec.and_then(|s| s.tol).map_or(-1.0, |t| t as f32),
            tol_h2: (CheckSpec::DEFAULT_TOL_H2 * sh.h * sh.h) as f32,
            bound_scale: self.spec.map_or(1.0, |s| s.bound_scale as f32),
            inv_l: (1.0 / sh.l) as f32,
            // the grid's first point, as the CPU check (`TheoremCheck::new`)
            sigma_start: 0,
            noise_key_lo: b.noise.seed as u32,
            noise_key_hi: (b.noise.seed >> 32) as u32,
            noise_hold: b.noise.hold_steps.max(1),
            has_noise: has_noise as u32,
            first_id_lo: first_id as u32,
            first_id_hi: (first_id >> 32) as u32,
            bounds_step: u32::MAX,
            pad0: 0,
        }
    }
}
