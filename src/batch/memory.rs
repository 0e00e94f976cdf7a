//! Memory declared before running (faer's workspace queries are the pattern): what a batch, its
//! chunks in flight and its traces will allocate, against what the process may still allocate,
//! so that a run too large for the machine is refused with one line instead of aborting inside
//! the allocator.

use crate::error::{Error, Result};

/// A footprint: named parts in bytes.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Footprint {
    pub parts: Vec<(String, u64)>,
}

impl Footprint {
    pub fn add(&mut self, name: impl Into<String>, bytes: u64) {
        self.parts.push((name.into(), bytes));
    }

    pub fn total(&self) -> u64 {
        self.parts.iter().fold(0u64, |a, p| a.saturating_add(p.1))
    }

    /// The parts, largest first, as one line ("chunk state 1.2 GB, traces 3 MB").
    pub fn describe(&self) -> String {
        let mut parts = self.parts.clone();
        parts.sort_by(|a, b| b.1.cmp(&a.1));
        parts
            .iter()
            .filter(|p| p.1 > 0)
            .map(|(name, b)| format!("{name} {}", bytes(*b)))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Refuses when the footprint exceeds what the process may allocate; `lower` names the
    /// flags that shrink it.
    pub fn check(&self, what: &str, lower: &str) -> Result<()> {
        let need = self.total();
        if let Some(limit) = available()
            && need > limit.bytes
        {
            let need_text = if need == u64::MAX {
                bytes(need)
            } else {
                format!("about {}", bytes(need))
            };
            return Err(Error::input(format!(
                "{what} needs {need_text} of memory ({}) but {} are available ({}); lower {lower}",
                self.describe(),
                bytes(limit.bytes),
                limit.source
            )));
        }
        Ok(())
    }
}

/// Bytes as a short human-readable size (powers of 1000, as `free -h` does not, but as disks
/// and the error messages of allocators do).
pub fn bytes(b: u64) -> String {
    if b == u64::MAX {
        // a saturated count: beyond anything a machine has
        return "more than 18 EB".into();
    }
    let b = b as f64;
    match b {
        b if b >= 1e12 => format!("{:.1} TB", b / 1e12),
        b if b >= 1e9 => format!("{:.1} GB", b / 1e9),
        b if b >= 1e6 => format!("{:.1} MB", b / 1e6),
        b if b >= 1e3 => format!("{:.1} kB", b / 1e3),
        b => format!("{b:.0} B"),
    }
}

/// How much more this process may allocate, and which limit says so.
#[derive(Clone, Debug, PartialEq)]
pub struct Limit {
    pub bytes: u64,
    pub source: &'static str,
}

/// The tightest of: the memory the system has available (`MemAvailable`), the cgroup's limit
/// less its usage (containers, Slurm), and the address-space limit (`ulimit -v`) less the
/// address space in use. `None` where none can be read (not Linux).
pub fn available() -> Option<Limit> {
    let mut best: Option<Limit> = None;
    let mut offer = |bytes: Option<u64>, source: &'static str| {
        if let Some(b) = bytes
            && best.as_ref().is_none_or(|l| b < l.bytes)
        {
            best = Some(Limit { bytes: b, source });
        }
    };
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok();
    offer(
        meminfo
            .as_deref()
            .and_then(|m| kib_field(m, "MemAvailable:")),
        "MemAvailable",
    );
    let read_u64 = |p: &str| {
        std::fs::read_to_string(p)
            .ok()
            .and_then(|s| s.trim().parse::<u64>().ok())
    };
    if let (Some(max), Some(cur)) = (
        read_u64("/sys/fs/cgroup/memory.max"),
        read_u64("/sys/fs/cgroup/memory.current"),
    ) {
        offer(Some(max.saturating_sub(cur)), "cgroup memory.max");
    }
    let limits = std::fs::read_to_string("/proc/self/limits").ok();
    let status = std::fs::read_to_string("/proc/self/status").ok();
    if let Some(soft) = limits.as_deref().and_then(address_space_limit) {
        let used = status
            .as_deref()
            .and_then(|s| kib_field(s, "VmSize:"))
            .unwrap_or(0);
        offer(
            Some(soft.saturating_sub(used)),
            "address-space limit, ulimit -v",
        );
    }
    best
}

/// A "Name:   123 kB" field of /proc/meminfo or /proc/self/status, in bytes.
fn kib_field(text: &str, name: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with(name))?;
    let kib: u64 = line[name.len()..].split_whitespace().next()?.parse().ok()?;
    Some(kib * 1024)
}

/// The soft "Max address space" of /proc/self/limits, None when unlimited.
fn address_space_limit(limits: &str) -> Option<u64> {
    let line = limits
        .lines()
        .find(|l| l.starts_with("Max address space"))?;
    let soft = line["Max address space".len()..]
        .split_whitespace()
        .next()?;
    soft.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn proc_fields_are_read_in_bytes() {
        let meminfo = "MemTotal:       24000000 kB\nMemAvailable:   2000000 kB\n";
        assert_eq!(kib_field(meminfo, "MemAvailable:"), Some(2_048_000_000));
        let limits = "Limit                     Soft Limit           Hard Limit           Units\nMax address space         6000000000           unlimited            bytes\n";
        assert_eq!(address_space_limit(limits), Some(6_000_000_000));
        let unlimited =
            "Max address space         unlimited            unlimited            bytes\n";
        assert_eq!(address_space_limit(unlimited), None);
    }

    #[test]
    fn a_footprint_names_its_largest_part_first() {
        let mut f = Footprint::default();
        f.add("traces", 3_000_000);
        f.add("chunk state", 1_200_000_000);
        assert_eq!(f.total(), 1_203_000_000);
        assert_eq!(f.describe(), "chunk state 1.2 GB, traces 3.0 MB");
        assert_eq!(bytes(999), "999 B");
        // nothing has an exabyte
        let mut huge = Footprint::default();
        huge.add("state", u64::MAX / 2);
        huge.add("more", u64::MAX / 2);
        let e = huge.check("this run", "--grid").unwrap_err().to_string();
        assert!(
            e.contains("needs about") && e.contains("lower --grid"),
            "{e}"
        );
    }
}

/// The sizes a footprint depends on.
#[derive(Clone, Copy, Debug)]
pub struct Shape {
    pub agents: usize,
    /// Grid intervals M.
    pub grid: usize,
    pub instances: usize,
    /// Travelling-wave terms of f (each keeps two profiles on the grid).
    pub waves: usize,
    /// Bytes per value of the kernel's precision (4 or 8).
    pub value_bytes: usize,
    /// Instances per chunk (SIMD lanes on the CPU).
    pub lanes: usize,
    /// Chunks in flight at once (worker threads on the CPU; 0 where the state lives on a device).
    pub in_flight: usize,
    pub theorems: bool,
    /// Traced instances and samples per trace, and whether the traces keep profiles.
    pub traced: usize,
    pub samples: usize,
    pub profiles: bool,
    /// Values of tabulated inputs (rows x channels, resolved).
    pub tabulated: usize,
}

/// What a batch of this shape allocates (within a few tens of per cent: every array the run
/// holds is counted, the small per-agent ones per agent).
pub fn footprint(s: &Shape) -> Footprint {
    // saturating throughout: a shape too large to count is too large to run
    let mul = |xs: &[u64]| xs.iter().fold(1u64, |a, &x| a.saturating_mul(x));
    let (n, nodes, r) = (
        s.agents as u64,
        (s.grid as u64).saturating_add(1),
        s.value_bytes as u64,
    );
    let lanes = s.lanes as u64;
    let chunks = (s.instances as u64).div_ceil(lanes.max(1));
    let in_flight = chunks.min(s.in_flight as u64);
    let fields = mul(&[3, n]).saturating_add(1);
    let mut f = Footprint::default();
    // each chunk: the 3N + 1 fields on the grid for its lanes, the CPU's padding of each node's
    // two rows (at most a 64-byte line each, `node_stride`), plus per-agent scratch (f is formed
    // node by node inside the sweep, never held on the grid)
    f.add(
        "chunk state",
        mul(&[in_flight, fields, nodes, lanes, r])
            .saturating_add(mul(&[in_flight, nodes, 2, 64]))
            .saturating_add(mul(&[in_flight, 64, n, lanes, r])),
    );
    if s.theorems {
        // per instance in flight: H and H~ (N^2 each), the dominant pairs (<= N^2), vectors
        let per = mul(&[n, n, 32]).saturating_add(mul(&[64, n, 8]));
        f.add("theorem check", mul(&[in_flight, lanes, per]));
    }
    // the factored operators and phi, psi in f64 and in the kernel's precision, the initial data
    // on the grid (and its v = u - w), the waves' spatial parts
    f.add(
        "operators and initial data",
        mul(&[nodes, 64 + 8 * r])
            .saturating_add(mul(&[mul(&[4, n]).saturating_add(1), nodes, 16]))
            .saturating_add(mul(&[s.waves as u64, 2, nodes, r])),
    );
    // per instance: sups, settled sups, inputs, the last snapshot and the theorem report, about
    // 80 N + 100 values in small vectors, held twice while the chunks' outputs are gathered
    // (measured: 512 MB peak for 65 536 instances of N = 5, i.e. 7.8 kB each)
    f.add(
        "metrics",
        mul(&[s.instances as u64, 2, mul(&[80, n]).saturating_add(100), 8]),
    );
    let profile = if s.profiles {
        mul(&[fields, nodes, 8])
    } else {
        0
    };
    let per_sample = mul(&[mul(&[11, n]).saturating_add(8), 8]).saturating_add(profile);
    f.add(
        "traces",
        mul(&[s.traced as u64, s.samples as u64, per_sample]),
    );
    if s.tabulated > 0 {
        f.add("tabulated inputs", mul(&[s.tabulated as u64, 8]));
    }
    f
}
