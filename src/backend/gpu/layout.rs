//! The data layout shared by the host and `shaders/step.wgsl`: the `#[repr(C)]` uniform
//! [`Dims`] (WGSL twin `struct Dims`), and [`Layout`], the offsets of every column, slot and
//! table, which the host writes into the shader as a header of `const` declarations so that
//! both sides read them from one place.
//!
//! Arrays are instance-fastest: entry `s` of instance `lane` lives at `s * stride + lane`
//! (field values at `(j * F + field) * stride + lane`), so a warp's accesses are coalesced.

use bytemuck::{Pod, Zeroable};

/// The uniform of every dispatch. Twin of `struct Dims` in `shaders/step.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Dims {
    /// Instance capacity of the buffers (the interleaving stride).
    pub stride: u32,
    /// Instances in this chunk (<= stride).
    pub count: u32,
    /// Global step of the dispatch's first step.
    pub first_step: u32,
    /// Steps in this dispatch.
    pub steps: u32,
    /// First step counted in the settled sups.
    pub settle_step: u32,
    /// First checked step t0 / dt (u32::MAX: no check).
    pub check_from: u32,
    /// 1 when some instance has an in-domain disturbance.
    pub has_f: u32,
    /// Columns per table row (signal columns + sigma points).
    pub row_width: u32,
    pub dt: f32,
    pub two_rh: f32,
    pub inv_2h: f32,
    /// Absolute tolerance of the check; < 0 for the default tol_h2 max(1, S(t)).
    pub tol: f32,
    /// CheckSpec::DEFAULT_TOL_H2 h^2.
    pub tol_h2: f32,
    pub bound_scale: f32,
    pub inv_l: f32,
    /// Start of the local descent on the sigma grid (its first point: the minimum at t0).
    pub sigma_start: u32,
    /// The random term's key (seed), hold steps, 1 when some instance has one.
    pub noise_key_lo: u32,
    pub noise_key_hi: u32,
    pub noise_hold: u32,
    pub has_noise: u32,
    /// Global id of the chunk's first instance (the noise counter).
    pub first_id_lo: u32,
    pub first_id_hi: u32,
    /// The step whose theorem bounds the check writes to the bound slots (the traces' sample
    /// steps; u32::MAX: none).
    pub bounds_step: u32,
    pub pad0: u32,
}

/// Sizes and offsets for one (N, M, waves, sigma points, signal columns).
#[derive(Clone, Debug)]
pub struct Layout {
    pub n: u32,
    pub m: u32,
    pub waves: u32,
    pub sigma_points: u32,
    /// Signal columns of a table row (= signal coefficients per instance).
    pub signal_cols: u32,
    /// Workgroup size (global variant).
    pub wg: u32,
    /// The kernel variant the source is generated for.
    pub kernel: Kernel,
    /// The accumulator slots (f32), the bound slots after them in the same buffer, and the
    /// state words (u32) of an instance, typed.
    pub acc: AccSlots,
    pub bounds: BoundSlots,
    pub state: StateSlots,
    consts: Vec<(&'static str, u32)>,
    by_name: std::collections::HashMap<&'static str, u32>,
}

/// A table of named consecutive slot ranges: the WGSL header's `const`s (the names) and a
/// typed struct of their offsets for the host (the fields), from one list.
macro_rules! slot_table {
    ($(#[$doc:meta])* $table:ident, |$n:ident| { $($field:ident = $name:literal : $len:expr,)* }) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub struct $table {
            $(#[doc = $name] pub $field: usize,)*
        }

        impl $table {
            fn push(c: &mut Cursor, $n: u32) -> $table {
                $table {
                    $($field: c.push($name, $len) as usize,)*
                }
            }
        }
    };
}

slot_table!(
    /// The f32 accumulators of an instance.
    AccSlots, |n| {
        // the current step's observations and inputs (the snapshot)
        a_track = "A_TRACK": n,
        a_est = "A_EST": n,
        a_closed_loop = "A_CLOSED_LOOP": n,
        a_norm_u = "A_NORM_U": n,
        a_norm_v = "A_NORM_V": n,
        a_norm_qh = "A_NORM_QH": n,
        a_norm_uref = "A_NORM_UREF": 1,
        a_sync = "A_SYNC": 1,
        a_j = "A_J": 1,
        a_in_r = "A_IN_R": 1,
        a_in_q = "A_IN_Q": n,
        a_in_f = "A_IN_F": n,
        a_in_d0 = "A_IN_D0": n,
        a_in_d1 = "A_IN_D1": n,
        // sups over [0, T] and over [t_settle, T]
        s_track = "S_TRACK": n,
        s_est = "S_EST": n,
        s_closed_loop = "S_CLOSED_LOOP": n,
        s_sync = "S_SYNC": 1,
        s_j = "S_J": 1,
        t_track = "T_TRACK": n,
        t_est = "T_EST": n,
        t_closed_loop = "T_CLOSED_LOOP": n,
        t_sync = "T_SYNC": 1,
        t_j = "T_J": 1,
        // input sups
        i_r = "I_R": 1,
        i_q = "I_Q": n,
        i_f = "I_F": n,
        i_d0 = "I_D0": n,
        i_d1 = "I_D1": n,
        i_f_spread = "I_F_SPREAD": 1,
        i_d0_spread = "I_D0_SPREAD": 1,
        i_d1_spread = "I_D1_SPREAD": 1,
        // the norms of the state at t0
        n_q_tilde = "N_Q_TILDE": n,
        n_track_max = "N_TRACK_MAX": 1,
        n_q_tilde_max = "N_Q_TILDE_MAX": 1,
        n_sync_max = "N_SYNC_MAX": 1,
        n_q_tilde_sync_max = "N_Q_TILDE_SYNC_MAX": 1,
        n_u_max = "N_U_MAX": 1,
        n_uref = "N_UREF": 1,
        n_v_max = "N_V_MAX": 1,
        n_qh_max = "N_QH_MAX": 1,
        // the theorems' worst ratios (without, with the tolerance)
        o_worst = "O_WORST": 4,
        o_worst_tol = "O_WORST_TOL": 4,
    }
);

slot_table!(
    /// The theorem bounds of `Dims::bounds_step` (the CPU's `theory::check::Bounds`), in the
    /// accumulator buffer after the `ACC_SLOTS`: written there directly, never kept on chip.
    BoundSlots, |n| {
        b_est = "B_EST": n,
        b_track = "B_TRACK": n,
        b_sync = "B_SYNC": 1,
        b_closed_loop = "B_CLOSED_LOOP": n,
        b_tol = "B_TOL": 1,
    }
);

slot_table!(
    /// The u32 state words of an instance.
    StateSlots, |n| {
        argmin = "U_ARGMIN": 2 * n + 2,
        worst_step = "U_WORST_STEP": 4,
        worst_step_tol = "U_WORST_STEP_TOL": 4,
        worst_agent = "U_WORST_AGENT": 4,
        violations = "U_VIOLATIONS": 4,
        bad_step = "U_BAD_STEP": 1,
        steps_done = "U_STEPS_DONE": 1,
        init_done = "U_INIT_DONE": 1,
    }
);

/// Named consecutive ranges: `push("A_TRACK", n)` returns the offset and advances.
struct Cursor<'a> {
    at: u32,
    out: &'a mut Vec<(&'static str, u32)>,
}

impl Cursor<'_> {
    fn push(&mut self, name: &'static str, len: u32) -> u32 {
        let at = self.at;
        self.out.push((name, at));
        self.at += len;
        at
    }
}

impl Layout {
    pub const WORKGROUP: u32 = 64;

    pub fn new(
        n: usize,
        m: usize,
        waves: usize,
        sigma_points: usize,
        signal_cols: usize,
    ) -> Layout {
        let (n, m, w, p) = (n as u32, m as u32, waves as u32, sigma_points.max(1) as u32);
        let k = signal_cols as u32;
        let nodes = m + 1;
        let mut consts = vec![
            ("N", n),
            ("M", m),
            ("F", 2 * n + 1),
            ("W", w),
            ("P", p),
            ("NOUT", 1 + 4 * n + 2 * w),
            ("NPAIRS", n * (n - 1)),
            // signal columns of a table row; the sigma points' decays follow
            ("K", k),
            ("WG", Self::WORKGROUP),
            ("NOISE_STREAM", crate::signals::noise::STREAM),
        ];
        // the signal outputs of a step, in the order of `SignalProgram` (signals.rs)
        let mut c = Cursor {
            at: 0,
            out: &mut consts,
        };
        for (name, len) in [
            ("O_R", 1),
            ("O_Q", n),
            ("O_D0", n),
            ("O_D1", n),
            ("O_F", n),
            ("O_FS", w),
            ("O_FC", w),
        ] {
            c.push(name, len);
        }
        let nout = c.at;
        debug_assert_eq!(nout, 1 + 4 * n + 2 * w);
        // per-instance coefficient columns
        let mut c = Cursor {
            at: 0,
            out: &mut consts,
        };
        c.push("C_SIGNALS", 0);
        c.at = k;
        c.push("C_GAIN", n);
        c.push("C_C_TILDE", n);
        c.push("C_PAIR_A", n * (n - 1));
        c.push("C_PAIR_B", n * (n - 1));
        // how many of the pairs are Theorem 3's non-dominated ones (the rest unused)
        c.push("C_PAIRS", 1);
        c.push("C_CHECK", 1);
        // amplitudes of the random term: d0, d1, f
        c.push("C_NOISE", 3);
        let cols = c.at;
        consts.push(("COEF_COLS", cols));
        // the shared buffer
        let mut c = Cursor {
            at: 0,
            out: &mut consts,
        };
        for name in [
            "SH_DR_M", "SH_DR_P", "SH_DR_S", "SH_NR_M", "SH_NR_P", "SH_NR_S", "SH_PHI", "SH_PSI",
        ] {
            c.push(name, nodes);
        }
        c.push("SH_SIN_KX", w * nodes);
        c.push("SH_COS_KX", w * nodes);
        c.push("SH_INIT", nodes * (3 * n + 1));
        c.push("SH_INV_GAP", p);
        let sh = c.at;
        consts.push(("SHARED_LEN", sh));
        // f32 accumulators, u32 state words (the typed tables below)
        let mut c = Cursor {
            at: 0,
            out: &mut consts,
        };
        let acc = AccSlots::push(&mut c, n);
        let acc_len = c.at;
        c.out.push(("ACC_SLOTS", acc_len));
        let bounds = BoundSlots::push(&mut c, n);
        let acc_words = c.at;
        consts.push(("ACC_WORDS", acc_words));
        let mut c = Cursor {
            at: 0,
            out: &mut consts,
        };
        let state = StateSlots::push(&mut c, n);
        let st = c.at;
        consts.push(("STATE_SLOTS", st));
        // the on-chip variant's workgroup memory, per instance (shaders/onchip.wgsl): the
        // Dirichlet-Robin fields and qh_i on the grid, the step's signal values, U0_i and U1_i,
        // the column invocations' norms (tracking, |u|, |v|, |qh|, f_max per agent, |u_ref|),
        // each invocation's partial sync and f-spread maxima, the instance's live flag
        let g = (2 * n + 1) + n;
        consts.push(("G", g));
        let mut c = Cursor {
            at: 0,
            out: &mut consts,
        };
        c.push("W_DR", nodes * (2 * n + 1));
        c.push("W_QH", nodes * n);
        c.push("W_SIG", 1 + 4 * n + 2 * w);
        c.push("W_CTL", 2 * n);
        c.push("W_OBS", 5 * n + 1);
        c.push("W_PART", 2 * g);
        c.push("W_ACT", 1);
        let onchip = c.at;
        consts.push(("ONCHIP_WORDS", onchip));
        Layout {
            n,
            m,
            waves: w,
            sigma_points: p,
            signal_cols: k,
            wg: Self::WORKGROUP,
            kernel: Kernel::Global,
            acc,
            bounds,
            state,
            by_name: consts.iter().copied().collect(),
            consts,
        }
    }

    /// This layout for the on-chip variant with `ipw` instances per workgroup (one invocation
    /// per field and instance: a workgroup of `ipw * G`).
    pub fn onchip(mut self, ipw: u32) -> Layout {
        let g = self.get("G");
        for (name, v) in [("IPW", ipw), ("WGO", ipw * g)] {
            self.consts.push((name, v));
            self.by_name.insert(name, v);
        }
        self.kernel = Kernel::OnChip;
        self
    }

    /// Instances per workgroup: the workgroup size (global variant) or IPW (on chip).
    pub fn group_instances(&self) -> u32 {
        match self.kernel {
            Kernel::Global => self.wg,
            Kernel::OnChip => self.get("IPW"),
        }
    }

    /// Bytes of workgroup memory one instance needs in the on-chip variant.
    pub fn onchip_bytes_per_instance(&self) -> u64 {
        4 * self.get("ONCHIP_WORDS") as u64
    }

    /// The value of a named constant of the header.
    pub fn get(&self, name: &str) -> u32 {
        *self
            .by_name
            .get(name)
            .unwrap_or_else(|| panic!("no layout constant {name}"))
    }

    pub fn nodes(&self) -> u32 {
        self.m + 1
    }
    pub fn fields(&self) -> u32 {
        2 * self.n + 1
    }
    pub fn outputs(&self) -> u32 {
        self.get("NOUT")
    }
    /// Columns of a table row.
    pub fn row_width(&self) -> u32 {
        self.signal_cols + self.sigma_points
    }

    /// 4-byte words per instance of each per-instance buffer: dr, qh, acc (with the bound
    /// slots), state, coef.
    pub fn words_per_instance(&self) -> [u64; 5] {
        let nodes = self.nodes() as u64;
        [
            nodes * self.fields() as u64,
            nodes * self.n as u64,
            self.get("ACC_WORDS") as u64,
            self.get("STATE_SLOTS") as u64,
            self.get("COEF_COLS") as u64,
        ]
    }

    /// An upper bound on the loop iterations of one step (every loop counted as if not
    /// unrolled), for adapters that cap the iterations of a shader invocation: llvmpipe ends an
    /// invocation after 65535 loop iterations, silently.
    pub fn loop_iterations_per_step(&self) -> u64 {
        let (n, m, f, w) = (
            self.n as u64,
            self.m as u64,
            self.fields() as u64,
            self.waves as u64,
        );
        let nout = self.outputs() as u64;
        let pairs = n * (n - 1);
        // signals, the theorem check
        let lead =
            nout * (1 + self.signal_cols as u64) + n * 12 + (2 * n + 2) * 4 * (2 + pairs) + 64;
        match self.kernel {
            // sweeps, observer, combine, sources, initial norms
            Kernel::Global => (m + 1) * (8 + 3 * f + 4 * n + n * w + n * n) + lead,
            Kernel::OnChip => {
                // the busiest invocation: the lead (its part, the gather, the initial norms,
                // its slots in and out) or a u_i column (sweeps with sources, combination,
                // its share of the rows, the column in and out)
                let g = self.get("G") as u64;
                let slots = (self.get("ACC_SLOTS")
                    + self.get("STATE_SLOTS")
                    + self.get("COEF_COLS")) as u64;
                let lead = lead + g + n + (m + 1) * (n + n * n) + 2 * slots;
                let column = (m + 1) * (5 + w + n * (1 + w));
                lead.max(column)
            }
        }
    }

    /// The WGSL `const` header.
    pub fn header(&self) -> String {
        let mut s = String::from("// generated by src/backend/gpu/layout.rs\n");
        for (name, v) in &self.consts {
            s.push_str(&format!("const {name}: u32 = {v}u;\n"));
        }
        s
    }

    /// The complete shader source for this layout: the header, the generator, the step's
    /// functions, then the variant's accessors and entry points.
    pub fn shader_source(&self) -> String {
        let variant = match self.kernel {
            Kernel::Global => GLOBAL,
            Kernel::OnChip => ONCHIP,
        };
        format!("{}\n{}\n{}\n{}", self.header(), PHILOX, SHADER, variant)
    }
}

/// The two kernel variants (see src/backend/gpu/kernel.rs for the choice between them).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// `shaders/global.wgsl`: one invocation per instance, the state in storage buffers.
    Global,
    /// `shaders/onchip.wgsl`: one invocation per field and instance, the state in workgroup
    /// memory for all the steps of a dispatch.
    OnChip,
}

impl Kernel {
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Global => "global",
            Kernel::OnChip => "onchip",
        }
    }
}

/// `shaders/global.wgsl`: the global-memory variant's accessors and entry points.
pub const GLOBAL: &str = include_str!("../../../shaders/global.wgsl");

/// `shaders/onchip.wgsl`: the on-chip variant's accessors and entry points.
pub const ONCHIP: &str = include_str!("../../../shaders/onchip.wgsl");

/// `shaders/philox.wgsl`, the generator's twin (prepended to the step shader).
pub const PHILOX: &str = include_str!("../../../shaders/philox.wgsl");

/// `shaders/step.wgsl`: the step's functions, reaching the state through the variants' accessors.
pub const SHADER: &str = include_str!("../../../shaders/step.wgsl");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_are_consecutive_and_disjoint() {
        let l = Layout::new(5, 100, 2, 64, 40);
        assert_eq!(l.get("C_GAIN"), 40);
        assert_eq!(l.get("COEF_COLS"), 40 + 5 + 5 + 20 + 20 + 1 + 1 + 3);
        assert_eq!(l.get("SH_DR_P"), 101);
        assert_eq!(l.get("SH_INIT"), 101 * 12);
        assert_eq!(l.get("SHARED_LEN"), 101 * (12 + 16) + 64);
        assert_eq!(l.get("S_TRACK"), 10 * 5 + 4);
        assert_eq!(l.get("STATE_SLOTS"), 12 + 16 + 3);
        assert_eq!(std::mem::size_of::<Dims>(), 96);
    }
}
