//! Signals on the GPU as dot products: every signal value of an instance at a step is
//! `sum_k coef[k] * column_k(t)`, with the columns (the x-independent base of a signal,
//! sin(omega t), cos(omega t)) computed once per step for the whole batch, on the host in f64,
//! and the coefficients (amplitude times cos/sin of the phase) once per instance. This is the
//! angle-addition expansion of the CPU's `lane_signals`, rearranged so that the shader needs no
//! transcendental functions and no f32 time: sin(omega t) in f32 would lose ~1e-5 at t = 10.
//!
//! Outputs, in the order the shader reads them: r, q_i, d0_i, d1_i, the x-independent part of
//! f_i, then for each travelling wave of f its sin(kappa x) and its cos(kappa x) coefficient.

use crate::backend::shared::Shared;
use crate::model::Instance;
use crate::signals::{Signal, Term};

#[derive(Clone, Debug, PartialEq)]
enum Column {
    /// constant + slope t + sum amp e^{-rate t}
    Base {
        constant: f64,
        slope: f64,
        exps: Vec<(f64, f64)>,
    },
    Sin(f64),
    Cos(f64),
    /// A tabulated input: its value at each step (`crate::signals::table`).
    Table(Vec<f64>),
}

impl Column {
    fn at(&self, step: usize, t: f64) -> f64 {
        match self {
            Column::Table(v) => v[step],
            Column::Base {
                constant,
                slope,
                exps,
            } => {
                constant
                    + slope * t
                    + exps
                        .iter()
                        .map(|&(a, rate)| a * (-rate * t).exp())
                        .sum::<f64>()
            }
            Column::Sin(w) => (w * t).sin(),
            Column::Cos(w) => (w * t).cos(),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Family {
    R,
    Q,
    D0,
    D1,
    F,
}

impl Family {
    fn scale_and_shift(self, inst: &Instance) -> (f64, f64) {
        let (a, p) = (&inst.amplitudes, &inst.phases);
        match self {
            Family::R => (a.D0, p.r),
            Family::Q => (a.D1, p.q),
            Family::D0 => (a.A0, p.d0),
            Family::D1 => (a.A1, p.d1),
            Family::F => (a.A, p.f),
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
enum Output {
    /// scale * (base + sum amp sin(omega t + phase + shift)): columns base, then (sin, cos) per sine.
    Signal {
        family: Family,
        sines: Vec<(f64, f64)>,
        empty: bool,
        /// A tabulated input added to it: one last column, coefficient 1 for every instance.
        tabulated: bool,
    },
    /// A amp cos(theta) with theta = omega t + phase + shift: columns (cos wt, sin wt).
    WaveSin { amp: f64, phase: f64 },
    /// A amp sin(theta): columns (sin wt, cos wt).
    WaveCos { amp: f64, phase: f64 },
}

/// The columns, the output ranges and the coefficient rule of a batch's signals.
#[derive(Clone, Debug)]
pub struct SignalProgram {
    columns: Vec<Column>,
    outputs: Vec<Output>,
    /// (start, len) of each output's columns.
    pub ranges: Vec<(u32, u32)>,
    /// Each agent's waves (start, end) among the wave outputs.
    pub wave_range: Vec<(u32, u32)>,
}

impl SignalProgram {
    pub(crate) fn new<R>(sh: &Shared<R>, batch: &crate::batch::Batch) -> SignalProgram {
        let sig = &batch.scenario.signals;
        let mut p = SignalProgram {
            columns: Vec::new(),
            outputs: Vec::new(),
            ranges: Vec::new(),
            wave_range: sh
                .wave_range
                .iter()
                .map(|&(a, b)| (a as u32, b as u32))
                .collect(),
        };
        // tabulated d0_i, d1_i, f_i (uniform) as one more column of their signal, per step
        let n = sh.n;
        let tab = batch.inputs.as_deref();
        let column = |values: Option<&Vec<f64>>, i: usize| -> Option<Column> {
            let (t, v) = (tab?, values?);
            Some(Column::Table(
                t.row_of_step
                    .iter()
                    .map(|&row| v[row as usize * n + i])
                    .collect(),
            ))
        };
        p.signal(&sig.r, Family::R, None);
        for s in sig.q.iter() {
            p.signal(s, Family::Q, None);
        }
        for (i, s) in sig.d0.iter().enumerate() {
            p.signal(s, Family::D0, column(tab.and_then(|t| t.d0.as_ref()), i));
        }
        for (i, s) in sig.d1.iter().enumerate() {
            p.signal(s, Family::D1, column(tab.and_then(|t| t.d1.as_ref()), i));
        }
        for (i, s) in sh.f_time.iter().enumerate() {
            p.signal(s, Family::F, column(tab.and_then(|t| t.f.as_ref()), i));
        }
        for w in &sh.waves {
            p.push(
                Output::WaveSin {
                    amp: w.amp,
                    phase: w.phase,
                },
                vec![Column::Cos(w.omega), Column::Sin(w.omega)],
            );
        }
        for w in &sh.waves {
            p.push(
                Output::WaveCos {
                    amp: w.amp,
                    phase: w.phase,
                },
                vec![Column::Sin(w.omega), Column::Cos(w.omega)],
            );
        }
        p
    }

    fn push(&mut self, out: Output, cols: Vec<Column>) {
        self.ranges
            .push((self.columns.len() as u32, cols.len() as u32));
        self.columns.extend(cols);
        self.outputs.push(out);
    }

    /// One x-independent signal (its wave terms, if any, are ignored: f's waves are separate),
    /// plus a tabulated column.
    fn signal(&mut self, s: &Signal, family: Family, table: Option<Column>) {
        let (mut constant, mut slope, mut exps, mut sines) = (0.0, 0.0, Vec::new(), Vec::new());
        let mut cols = Vec::new();
        for term in &s.terms {
            match *term {
                Term::Const { value } => constant += value,
                Term::Ramp { slope: a } => slope += a,
                Term::Exp { amp, rate } => exps.push((amp, rate)),
                Term::Sin {
                    amp,
                    kappa: 0.0,
                    omega,
                    phase,
                } => {
                    sines.push((amp, phase));
                    cols.push(Column::Sin(omega));
                    cols.push(Column::Cos(omega));
                }
                Term::Sin { .. } => {}
            }
        }
        let empty = s.terms.is_empty();
        if empty {
            cols.clear();
        } else {
            cols.insert(
                0,
                Column::Base {
                    constant,
                    slope,
                    exps,
                },
            );
        }
        let tabulated = table.is_some();
        cols.extend(table);
        self.push(
            Output::Signal {
                family,
                sines,
                empty,
                tabulated,
            },
            cols,
        );
    }

    /// Signal columns per row (= coefficients per instance).
    pub fn width(&self) -> usize {
        self.columns.len()
    }

    pub fn waves(&self) -> usize {
        self.wave_range.last().map_or(0, |r| r.1 as usize)
    }

    /// The columns of step `step` (time t), in f64.
    pub fn row(&self, step: usize, t: f64, out: &mut [f64]) {
        for (o, c) in out.iter_mut().zip(&self.columns) {
            *o = c.at(step, t);
        }
    }

    /// An instance's coefficients, in f64, in column order.
    pub fn coefficients(&self, inst: &Instance, out: &mut Vec<f64>) {
        out.clear();
        for o in &self.outputs {
            match o {
                Output::Signal {
                    family,
                    sines,
                    empty,
                    tabulated,
                } => {
                    if !*empty {
                        let (scale, shift) = family.scale_and_shift(inst);
                        out.push(scale);
                        for &(amp, phase) in sines {
                            let (s, c) = (phase + shift).sin_cos();
                            out.push(scale * amp * c);
                            out.push(scale * amp * s);
                        }
                    }
                    if *tabulated {
                        // the instance's factor of the tabulated inputs (issue 29)
                        out.push(inst.inputs_scale);
                    }
                }
                Output::WaveSin { amp, phase } | Output::WaveCos { amp, phase } => {
                    let (scale, shift) = Family::F.scale_and_shift(inst);
                    let a = scale * amp;
                    let (s, c) = (phase + shift).sin_cos();
                    match o {
                        Output::WaveSin { .. } => {
                            out.push(a * c);
                            out.push(-a * s);
                        }
                        _ => {
                            out.push(a * c);
                            out.push(a * s);
                        }
                    }
                }
            }
        }
    }

    /// The value of output `o` from a row and an instance's coefficients (the shader's
    /// `eval_signals`, in f64; used by the tests).
    pub fn output(&self, o: usize, row: &[f64], coef: &[f64]) -> f64 {
        let (start, len) = self.ranges[o];
        let r = start as usize..(start + len) as usize;
        row[r.clone()]
            .iter()
            .zip(&coef[r])
            .map(|(a, b)| a * b)
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::Batch;
    use crate::discretisation::Grid;
    use crate::model::{Amplitudes, PhaseShifts, Scenario};

    #[test]
    fn dot_products_reproduce_every_signal() {
        let sc = Scenario::paper(5).unwrap();
        let mut inst = Instance {
            gains: sc.gains.clone(),
            amplitudes: Amplitudes {
                D0: 1.5,
                D1: 2.0,
                A: 3.0,
                A0: 0.7,
                A1: 1.1,
            },
            phases: PhaseShifts {
                r: 0.3,
                q: 1.1,
                f: -0.4,
                d0: 2.0,
                d1: 0.9,
            },
            noise: Default::default(),
            inputs_scale: 1.0,
        };
        inst.gains[0] = 0.15;
        let grid = Grid::new(20, 1e-2, 0.1).unwrap();
        let batch = Batch::new(sc.clone(), grid.clone(), vec![inst.clone()]).unwrap();
        let sh = Shared::<f64>::new(&batch);
        let p = SignalProgram::new(&sh, &batch);
        let n = 5;
        assert_eq!(p.ranges.len(), 1 + 4 * n + 2 * p.waves());
        // the outputs sit where the shader's header says (O_* of layout.rs)
        let l = super::super::layout::Layout::new(n, 20, p.waves(), 1, p.width());
        assert_eq!(l.outputs() as usize, p.outputs.len());
        let family = |o: usize| match p.outputs[o] {
            Output::Signal { family, .. } => Some(family),
            _ => None,
        };
        assert_eq!(family(l.constant("O_R")), Some(Family::R));
        for i in 0..n {
            for (name, fam) in [
                ("O_Q", Family::Q),
                ("O_D0", Family::D0),
                ("O_D1", Family::D1),
                ("O_F", Family::F),
            ] {
                assert_eq!(family(l.constant(name) + i), Some(fam), "{name} + {i}");
            }
        }
        for w in 0..p.waves() {
            let at = |name: &str| &p.outputs[l.constant(name) + w];
            assert!(matches!(at("O_FS"), Output::WaveSin { .. }), "wave {w}");
            assert!(matches!(at("O_FC"), Output::WaveCos { .. }), "wave {w}");
        }
        let mut row = vec![0.0; p.width()];
        let mut coef = Vec::new();
        p.coefficients(&inst, &mut coef);
        assert_eq!(coef.len(), p.width());
        let s = &sc.signals;
        let (a, ph) = (&inst.amplitudes, &inst.phases);
        for &t in &[0.0, 0.37, 4.2, 9.99] {
            p.row(0, t, &mut row);
            let close = |o: usize, want: f64| {
                let got = p.output(o, &row, &coef);
                assert!(
                    (got - want).abs() < 1e-12,
                    "output {o} at t {t}: {got} vs {want}"
                );
            };
            close(0, a.D0 * s.r.at(t, ph.r));
            for i in 0..n {
                close(1 + i, a.D1 * s.q[i].at(t, ph.q));
                close(1 + n + i, a.A0 * s.d0[i].at(t, ph.d0));
                close(1 + 2 * n + i, a.A1 * s.d1[i].at(t, ph.d1));
            }
            // f_i(x, t) rebuilt from its x-independent part and its waves
            for i in 0..n {
                for j in [0, 7, 20] {
                    let x = grid.x(j);
                    let mut f = p.output(1 + 3 * n + i, &row, &coef);
                    let (ws, we) = p.wave_range[i];
                    for w in ws as usize..we as usize {
                        let o = 1 + 4 * n;
                        f += p.output(o + w, &row, &coef) * sh.waves[w].sin_kx[j]
                            + p.output(o + p.waves() + w, &row, &coef) * sh.waves[w].cos_kx[j];
                    }
                    let want = a.A * s.f[i].eval(x, t, ph.f);
                    assert!((f - want).abs() < 1e-12, "f_{i}({x}, {t}): {f} vs {want}");
                }
            }
        }
    }
}
