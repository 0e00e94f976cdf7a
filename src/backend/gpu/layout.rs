//! The data layout shared by the host and `shaders/step/`: the `#[repr(C)]` uniform
//! [`Dims`] (WGSL twin `struct Dims`), and [`Layout`], the offsets of every column, slot and
//! table, which the host writes into the shader as a header of `const` declarations so that
//! both sides read them from one place.
//!
//! Arrays are instance-fastest: entry `s` of instance `lane` lives at `s * stride + lane`
//! (field values at `(j * F + field) * stride + lane`), so a warp's accesses are coalesced.

use bytemuck::{Pod, Zeroable};

/// The uniform of every dispatch. Twin of `struct Dims` in `shaders/step/`.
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

/// A buffer of the step shader (`shaders/step/`'s `@group(0)` bindings).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepBuffer {
    /// The uniform [`Dims`].
    Dims,
    /// [`SharedSlots`]: factors, profiles, initial data.
    Shared,
    /// The per-dispatch table of signal columns.
    Table,
    /// [`CoefCols`], per instance.
    Coef,
    /// The signal program's column ranges.
    Index,
    /// The Dirichlet-Robin fields on the grid.
    Dr,
    /// The observers' qh_i on the grid.
    Qh,
    /// [`AccSlots`] and [`BoundSlots`].
    Acc,
    /// [`StateSlots`].
    State,
}

/// How the shader may use a binding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    Uniform,
    Read,
    ReadWrite,
}

/// One binding of the step shader: its WGSL variable, the buffer bound there, its access.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Binding {
    pub wgsl_name: &'static str,
    pub buffer: StepBuffer,
    pub access: Access,
}

/// The step shader's bindings, binding k at index k: the one table that the bind-group layout
/// and the bind group (driver.rs) are built from and that tests/gpu.rs checks against the
/// shader by naga reflection.
pub const BINDINGS: [Binding; 9] = {
    const fn b(wgsl_name: &'static str, buffer: StepBuffer, access: Access) -> Binding {
        Binding {
            wgsl_name,
            buffer,
            access,
        }
    }
    use Access::*;
    [
        b("d", StepBuffer::Dims, Uniform),
        b("shared_data", StepBuffer::Shared, Read),
        b("table", StepBuffer::Table, Read),
        b("coef", StepBuffer::Coef, Read),
        b("index", StepBuffer::Index, Read),
        b("dr", StepBuffer::Dr, ReadWrite),
        b("qh", StepBuffer::Qh, ReadWrite),
        b("acc", StepBuffer::Acc, ReadWrite),
        b("state", StepBuffer::State, ReadWrite),
    ]
};

/// Sizes and offsets for one (N, M, waves, sigma points, signal columns): every column, slot
/// and table as a typed field, and the same values as the WGSL header's `const`s (`header`),
/// both from the tables below.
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
    /// The signal outputs of a step (`O_*`, in `SignalProgram`'s order), `NOUT` in all.
    pub nout: u32,
    /// The per-instance coefficient columns, `COEF_COLS` in all.
    pub coef: CoefCols,
    pub coef_cols: u32,
    /// The shared buffer's tables, `SHARED_LEN` words in all.
    pub shared: SharedSlots,
    pub shared_len: u32,
    /// The accumulator slots (f32, `ACC_SLOTS`), the bound slots after them in the same buffer
    /// (`ACC_WORDS` in all), and the state words (u32, `STATE_SLOTS`) of an instance.
    pub acc: AccSlots,
    pub acc_slots: u32,
    pub bounds: BoundSlots,
    pub acc_words: u32,
    pub state: StateSlots,
    pub state_slots: u32,
    /// Invocations per instance of the on-chip variant (`G`), its workgroup memory per instance
    /// (the `W_*` ranges, `ONCHIP_WORDS` words in all) and instances per workgroup (`IPW`; 0 in
    /// the global variant).
    pub g: u32,
    pub onchip_words: u32,
    ipw: u32,
    consts: Vec<(&'static str, u32)>,
}

/// What the tables' lengths depend on.
struct Sizes {
    n: u32,
    nodes: u32,
    w: u32,
    p: u32,
    k: u32,
}

/// A table of named consecutive slot ranges: the WGSL header's `const`s (the names) and a
/// typed struct of their offsets for the host (the fields), from one list.
macro_rules! slot_table {
    ($(#[$doc:meta])* $table:ident, |$s:ident| { $($field:ident = $name:literal : $len:expr,)* }) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub struct $table {
            $(#[doc = $name] pub $field: usize,)*
        }

        impl $table {
            #[allow(unused_variables)]
            fn push(c: &mut Cursor, $s: &Sizes) -> $table {
                $table {
                    $($field: c.push($name, $len) as usize,)*
                }
            }
        }
    };
}

slot_table!(
    /// The per-instance coefficient columns: the signal coefficients, then the gains and the
    /// theorem constants.
    CoefCols, |s| {
        c_signals = "C_SIGNALS": s.k,
        c_gain = "C_GAIN": s.n,
        c_c_tilde = "C_C_TILDE": s.n,
        c_pair_a = "C_PAIR_A": s.n * (s.n - 1),
        c_pair_b = "C_PAIR_B": s.n * (s.n - 1),
        // how many of the pairs are Theorem 3's non-dominated ones (the rest unused)
        c_pairs = "C_PAIRS": 1,
        c_check = "C_CHECK": 1,
        // amplitudes of the random term: d0, d1, f
        c_noise = "C_NOISE": 3,
    }
);

slot_table!(
    /// The shared buffer: the sweeps' factors, phi and psi, the wave profiles, the initial data
    /// (node-major: u_ref, u_i, w_i at each node, then qh_i), 1 / (lambda - sigma_k).
    SharedSlots, |s| {
        sh_dr_m = "SH_DR_M": s.nodes,
        sh_dr_p = "SH_DR_P": s.nodes,
        sh_dr_s = "SH_DR_S": s.nodes,
        sh_nr_m = "SH_NR_M": s.nodes,
        sh_nr_p = "SH_NR_P": s.nodes,
        sh_nr_s = "SH_NR_S": s.nodes,
        sh_phi = "SH_PHI": s.nodes,
        sh_psi = "SH_PSI": s.nodes,
        sh_sin_kx = "SH_SIN_KX": s.w * s.nodes,
        sh_cos_kx = "SH_COS_KX": s.w * s.nodes,
        sh_init = "SH_INIT": s.nodes * (3 * s.n + 1),
        sh_inv_gap = "SH_INV_GAP": s.p,
    }
);

slot_table!(
    /// The f32 accumulators of an instance.
    AccSlots, |s| {
        // the current step's observations and inputs (the snapshot)
        a_track = "A_TRACK": s.n,
        a_est = "A_EST": s.n,
        a_closed_loop = "A_CLOSED_LOOP": s.n,
        a_norm_u = "A_NORM_U": s.n,
        a_norm_v = "A_NORM_V": s.n,
        a_norm_qh = "A_NORM_QH": s.n,
        a_norm_uref = "A_NORM_UREF": 1,
        a_sync = "A_SYNC": 1,
        a_j = "A_J": 1,
        a_in_r = "A_IN_R": 1,
        a_in_q = "A_IN_Q": s.n,
        a_in_f = "A_IN_F": s.n,
        a_in_d0 = "A_IN_D0": s.n,
        a_in_d1 = "A_IN_D1": s.n,
        // sups over [0, T] and over [t_settle, T]
        s_track = "S_TRACK": s.n,
        s_est = "S_EST": s.n,
        s_closed_loop = "S_CLOSED_LOOP": s.n,
        s_sync = "S_SYNC": 1,
        s_j = "S_J": 1,
        t_track = "T_TRACK": s.n,
        t_est = "T_EST": s.n,
        t_closed_loop = "T_CLOSED_LOOP": s.n,
        t_sync = "T_SYNC": 1,
        t_j = "T_J": 1,
        // input sups
        i_r = "I_R": 1,
        i_q = "I_Q": s.n,
        i_f = "I_F": s.n,
        i_d0 = "I_D0": s.n,
        i_d1 = "I_D1": s.n,
        i_f_spread = "I_F_SPREAD": 1,
        i_d0_spread = "I_D0_SPREAD": 1,
        i_d1_spread = "I_D1_SPREAD": 1,
        // the norms of the state at t0
        n_q_tilde = "N_Q_TILDE": s.n,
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
    BoundSlots, |s| {
        b_est = "B_EST": s.n,
        b_track = "B_TRACK": s.n,
        b_sync = "B_SYNC": 1,
        b_closed_loop = "B_CLOSED_LOOP": s.n,
        b_tol = "B_TOL": 1,
    }
);

slot_table!(
    /// The u32 state words of an instance.
    StateSlots, |s| {
        argmin = "U_ARGMIN": 2 * s.n + 2,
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

impl<'a> Cursor<'a> {
    fn new(out: &'a mut Vec<(&'static str, u32)>) -> Cursor<'a> {
        Cursor { at: 0, out }
    }

    fn push(&mut self, name: &'static str, len: u32) -> u32 {
        let at = self.at;
        self.out.push((name, at));
        self.at += len;
        at
    }

    /// The end of the ranges so far, also a constant of the header.
    fn close(self, name: &'static str) -> u32 {
        self.out.push((name, self.at));
        self.at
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
        let s = Sizes {
            n,
            nodes: m + 1,
            w,
            p,
            k,
        };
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
        // the signal outputs of a step, in the order of `SignalProgram` (signals.rs): only the
        // shader indexes them
        let mut c = Cursor::new(&mut consts);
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
        let mut c = Cursor::new(&mut consts);
        let coef = CoefCols::push(&mut c, &s);
        let coef_cols = c.close("COEF_COLS");
        let mut c = Cursor::new(&mut consts);
        let shared = SharedSlots::push(&mut c, &s);
        let shared_len = c.close("SHARED_LEN");
        let mut c = Cursor::new(&mut consts);
        let acc = AccSlots::push(&mut c, &s);
        let acc_slots = c.at;
        c.out.push(("ACC_SLOTS", acc_slots));
        let bounds = BoundSlots::push(&mut c, &s);
        let acc_words = c.close("ACC_WORDS");
        let mut c = Cursor::new(&mut consts);
        let state = StateSlots::push(&mut c, &s);
        let state_slots = c.close("STATE_SLOTS");
        // the on-chip variant: the column invocations (one per field) and one per agent's qh_i
        let g = (2 * n + 1) + n;
        consts.push(("G", g));
        // the on-chip variant's workgroup memory, per instance (shaders/onchip.wgsl): the
        // Dirichlet-Robin fields and qh_i on the grid, the step's signal values, U0_i and U1_i,
        // the column invocations' norms (tracking, |u|, |v|, |qh|, f_max per agent, |u_ref|),
        // each invocation's partial sync and f-spread maxima, the instance's live flag
        let nodes = m + 1;
        let mut c = Cursor::new(&mut consts);
        for (name, len) in [
            ("W_DR", nodes * (2 * n + 1)),
            ("W_QH", nodes * n),
            ("W_SIG", 1 + 4 * n + 2 * w),
            ("W_CTL", 2 * n),
            ("W_OBS", 5 * n + 1),
            ("W_PART", 2 * g),
            ("W_ACT", 1),
        ] {
            c.push(name, len);
        }
        let onchip_words = c.close("ONCHIP_WORDS");
        Layout {
            n,
            m,
            waves: w,
            sigma_points: p,
            signal_cols: k,
            wg: Self::WORKGROUP,
            kernel: Kernel::Global,
            nout,
            coef,
            coef_cols,
            shared,
            shared_len,
            acc,
            acc_slots,
            bounds,
            acc_words,
            state,
            state_slots,
            g,
            onchip_words,
            ipw: 0,
            consts,
        }
    }

    /// This layout for the on-chip variant with `ipw` instances per workgroup (one invocation
    /// per field and instance: a workgroup of `ipw * G`).
    pub fn onchip(mut self, ipw: u32) -> Layout {
        self.consts.extend([("IPW", ipw), ("WGO", ipw * self.g)]);
        self.ipw = ipw;
        self.kernel = Kernel::OnChip;
        self
    }

    /// Instances per workgroup: the workgroup size (global variant) or IPW (on chip).
    pub fn group_instances(&self) -> u32 {
        match self.kernel {
            Kernel::Global => self.wg,
            Kernel::OnChip => self.ipw,
        }
    }

    /// Bytes of workgroup memory one instance needs in the on-chip variant.
    pub fn onchip_bytes_per_instance(&self) -> u64 {
        4 * self.onchip_words as u64
    }

    pub fn nodes(&self) -> u32 {
        self.m + 1
    }
    pub fn fields(&self) -> u32 {
        2 * self.n + 1
    }
    pub fn outputs(&self) -> u32 {
        self.nout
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
            self.acc_words as u64,
            self.state_slots as u64,
            self.coef_cols as u64,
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
                let g = self.g as u64;
                let slots = (self.acc_slots + self.state_slots + self.coef_cols) as u64;
                let lead = lead + g + n + (m + 1) * (n + n * n) + 2 * slots;
                let column = (m + 1) * (5 + w + n * (1 + w));
                lead.max(column)
            }
        }
    }

    /// The value of the header's constant `name` (tests: the typed fields against the header,
    /// and the offsets only the shader indexes).
    #[cfg(test)]
    pub(crate) fn constant(&self, name: &str) -> usize {
        let (_, v) = self
            .consts
            .iter()
            .find(|(n, _)| *n == name)
            .unwrap_or_else(|| panic!("no constant {name} in the header"));
        *v as usize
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

/// The two kernel variants (see src/backend/gpu/kernel.rs for the choice between them): the
/// variant a layout is compiled for. A command's request, which may be `auto`, is
/// `kernel::GpuKernel`, resolved into this once per batch against the adapter's limits
/// (`kernel::resolve`), as `BackendChoice` is resolved into an `Engine`: the layout, its shader
/// and its dispatch never see an unresolved choice.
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

/// `shaders/step/`: the step's functions, one file per stage in this order (the prelude's
/// comment says what each holds), reaching the state through the variants' accessors.
pub const SHADER: &str = concat!(
    include_str!("../../../shaders/step/prelude.wgsl"),
    include_str!("../../../shaders/step/signals.wgsl"),
    include_str!("../../../shaders/step/dirichlet_robin.wgsl"),
    include_str!("../../../shaders/step/observer.wgsl"),
    include_str!("../../../shaders/step/controls.wgsl"),
    include_str!("../../../shaders/step/combine.wgsl"),
    include_str!("../../../shaders/step/metrics.wgsl"),
    include_str!("../../../shaders/step/theorems.wgsl"),
    include_str!("../../../shaders/step/driver.wgsl"),
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_are_consecutive_and_disjoint() {
        let l = Layout::new(5, 100, 2, 64, 40);
        assert_eq!(l.coef.c_gain, 40);
        assert_eq!(l.coef_cols, 40 + 5 + 5 + 20 + 20 + 1 + 1 + 3);
        assert_eq!(l.shared.sh_dr_p, 101);
        assert_eq!(l.shared.sh_init, 101 * 12);
        assert_eq!(l.shared_len, 101 * (12 + 16) + 64);
        assert_eq!(l.acc.s_track, 10 * 5 + 4);
        assert_eq!(l.state_slots, 12 + 16 + 3);
        assert_eq!(std::mem::size_of::<Dims>(), 96);
    }

    /// The typed fields and the header's `const`s are one table: every field's value is the
    /// header's constant of its name, and the tables are consecutive.
    #[test]
    fn the_header_declares_the_typed_offsets() {
        let l = Layout::new(5, 100, 2, 64, 40).onchip(3);
        let header = l.header();
        for (name, v) in [
            ("NOUT", l.nout as usize),
            ("COEF_COLS", l.coef_cols as usize),
            ("SHARED_LEN", l.shared_len as usize),
            ("ACC_SLOTS", l.acc_slots as usize),
            ("ACC_WORDS", l.acc_words as usize),
            ("STATE_SLOTS", l.state_slots as usize),
            ("G", l.g as usize),
            ("ONCHIP_WORDS", l.onchip_words as usize),
            ("IPW", l.group_instances() as usize),
            ("WGO", 3 * l.g as usize),
            ("C_NOISE", l.coef.c_noise),
            ("SH_INV_GAP", l.shared.sh_inv_gap),
            ("O_WORST_TOL", l.acc.o_worst_tol),
            ("B_TOL", l.bounds.b_tol),
            ("U_INIT_DONE", l.state.init_done),
        ] {
            assert_eq!(l.constant(name), v, "{name}");
            assert!(
                header.contains(&format!("const {name}: u32 = {v}u;\n")),
                "{name}"
            );
        }
        assert_eq!(l.constant("O_FC") + l.waves as usize, l.nout as usize);
        assert_eq!(l.coef.c_noise + 3, l.coef_cols as usize);
        assert_eq!(
            l.shared.sh_inv_gap + l.sigma_points as usize,
            l.shared_len as usize
        );
        assert_eq!(l.bounds.b_est, l.acc_slots as usize);
        assert_eq!(l.constant("W_ACT") + 1, l.onchip_words as usize);
    }
}
