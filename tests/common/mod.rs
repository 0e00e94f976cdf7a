//! Problems shared by the integration tests.
#![allow(dead_code)]

pub mod svg;
pub mod sweeps;

use pdesync::model::PhaseShifts;
use pdesync::{Amplitudes, Batch, Grid, Instance, Scenario};

/// The paper's scenario as one instance, traced every `sample_every`.
pub fn paper_batch(amps: Amplitudes, m: usize, dt: f64, t_end: f64, sample_every: f64) -> Batch {
    let sc = Scenario::paper(5).unwrap();
    let inst = Instance {
        gains: sc.gains.clone(),
        amplitudes: amps,
        phases: PhaseShifts::default(),
        noise: Default::default(),
        inputs_scale: 1.0,
    };
    Batch::new(sc, Grid::new(m, dt, t_end).unwrap(), vec![inst])
        .unwrap()
        .with_trace(vec![0], sample_every, false)
        .unwrap()
}

/// The observables of instance 0 at time t (which must be a sample time).
pub fn at<'a>(res: &'a pdesync::BatchResult, t: f64) -> &'a pdesync::metrics::Snapshot {
    res.traces[0]
        .samples
        .iter()
        .find(|s| (s.t - t).abs() < 1e-9)
        .expect("sample at t")
}

use pdesync::model::{InitialData, SignalSet, SystemParams};
use pdesync::signals::{Profile, Signal, Term};

/// A scenario with every input identically zero and the given initial profiles (the same for
/// every agent): u_i = u0, v_i = v0, qh_i = qh0, u_ref = uref0.
pub fn zero_input_scenario(
    n: usize,
    (alpha, lambda, l): (f64, f64, f64),
    u0: Profile,
    v0: Profile,
    qh0: Profile,
    uref0: Profile,
) -> Scenario {
    Scenario {
        name: "zero-input".into(),
        system: SystemParams {
            n_agents: n,
            alpha,
            lambda,
            l,
        },
        signals: SignalSet {
            r: Signal::zero(),
            q: vec![Signal::zero(); n],
            f: vec![Signal::zero(); n],
            d0: vec![Signal::zero(); n],
            d1: vec![Signal::zero(); n],
        },
        initial: InitialData {
            u: vec![u0; n],
            v: vec![v0; n],
            qh: vec![qh0; n],
            u_ref: uref0,
        },
        gains: (0..n)
            .map(|i| 0.1 + 0.8 * l * i as f64 / n as f64)
            .collect(),
    }
}

/// One instance with the scenario's gains and unit amplitudes.
pub fn unit_instance(sc: &Scenario) -> Instance {
    Instance {
        gains: sc.gains.clone(),
        amplitudes: Amplitudes {
            D0: 1.0,
            D1: 1.0,
            A: 1.0,
            A0: 1.0,
            A1: 1.0,
        },
        phases: PhaseShifts::default(),
        noise: Default::default(),
        inputs_scale: 1.0,
    }
}

/// The profile a sin(kappa x + phase).
pub fn sine(a: f64, kappa: f64, phase: f64) -> Profile {
    Signal::new(vec![Term::wave(a, kappa, 0.0, phase)])
}

/// Newton's method for a root of g near x0.
pub fn newton(g: impl Fn(f64) -> f64, dg: impl Fn(f64) -> f64, mut x: f64) -> f64 {
    for _ in 0..50 {
        x -= g(x) / dg(x);
    }
    x
}

/// A deterministic pseudo-random stream in [0, 1) for test inputs (SplitMix64).
pub struct TestRng(pub u64);

impl TestRng {
    pub fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// Random instances of the paper's scenario: gains in (0, l), amplitudes in the paper's
/// ranges, random phases.
pub fn random_batch(b: usize, seed: u64, m: usize, t_end: f64) -> Batch {
    let sc = Scenario::paper(5).unwrap();
    let mut rng = TestRng(seed);
    let instances = (0..b)
        .map(|_| Instance {
            gains: (0..5).map(|_| rng.range(0.01, 0.99)).collect(),
            amplitudes: Amplitudes {
                D0: rng.range(0.0, 5.0),
                D1: rng.range(0.0, 5.0),
                A: rng.range(0.0, 4.0),
                A0: rng.range(0.0, 5.0),
                A1: rng.range(0.0, 5.0),
            },
            phases: PhaseShifts {
                r: rng.range(0.0, 6.3),
                q: rng.range(0.0, 6.3),
                f: rng.range(0.0, 6.3),
                d0: rng.range(0.0, 6.3),
                d1: rng.range(0.0, 6.3),
            },
            noise: Default::default(),
            inputs_scale: 1.0,
        })
        .collect();
    Batch::new(sc, pdesync::Grid::new(m, 1e-3, t_end).unwrap(), instances).unwrap()
}

use pdesync::metrics::{InstanceMetrics, Snapshot};

/// Every number of an instance's metrics, in a fixed order.
pub fn numbers(m: &InstanceMetrics) -> Vec<f64> {
    let snap = |s: &Snapshot| {
        let mut v = vec![s.sync, s.j, s.norm_uref];
        for x in [
            &s.track,
            &s.est,
            &s.closed_loop,
            &s.norm_u,
            &s.norm_v,
            &s.norm_qh,
        ] {
            v.extend(x);
        }
        v
    };
    let mut v = snap(&m.last);
    for s in [&m.sup, &m.settled] {
        v.extend([s.sync, s.j]);
        for x in [&s.track, &s.est, &s.closed_loop] {
            v.extend(x);
        }
    }
    v.push(m.inputs.r);
    for x in [&m.inputs.q, &m.inputs.f, &m.inputs.d0, &m.inputs.d1] {
        v.extend(x);
    }
    v
}

/// `batch` with random noise amplitudes (d0, d1 in [0, 3], f in [0, 2]) drawn with key
/// `seed`, held for `hold`, instance 0 being generator instance `first_id`.
pub fn with_random_noise(mut batch: Batch, seed: u64, hold: f64, first_id: u64) -> Batch {
    let mut rng = TestRng(seed ^ 0x5eed);
    for inst in &mut batch.instances {
        inst.noise = pdesync::NoiseAmplitudes {
            d0: rng.range(0.0, 3.0),
            d1: rng.range(0.0, 3.0),
            f: rng.range(0.0, 2.0),
        };
    }
    batch.with_noise(seed, hold, first_id).unwrap()
}
