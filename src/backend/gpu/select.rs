//! Which adapter a process opens: `--adapter auto|INDEX|BUS_ID|UUID|NAME`, and under `auto`
//! the card a scheduler gave the process.
//!
//! Vulkan ignores `CUDA_VISIBLE_DEVICES`, so on a node with several identical cards every
//! task of a Slurm array would otherwise open the first one. Under `auto` the first of
//! `CUDA_VISIBLE_DEVICES`, `SLURM_STEP_GPUS`, `GPU_DEVICE_ORDINAL` that is set names the card:
//! - a UUID (`GPU-…`, as nvidia-smi prints it) or a PCI bus id is matched against what the
//!   driver reports;
//! - an index counts among the hardware adapters in PCI bus order (the order of nvidia-smi and
//!   of Slurm's gres indices), NVIDIA's only for `CUDA_VISIBLE_DEVICES` (CUDA counts no other
//!   vendor's cards), discrete ones for the other two where a node has any;
//! - where the scheduler hides the cards it did not give (Slurm's `ConstrainDevices`: the
//!   process sees as many cards as the list names, but the list keeps the node's indices), the
//!   list's first card is the first one seen.
//!
//! A process uses one card: the list's first. Everything here is a pure function of the
//! adapter list and the variables, so that recorded lists test it (`tests` below).

use super::AdapterSummary;
use crate::error::{Error, Result};

/// What `--adapter` (or `WGPU_ADAPTER_NAME`) asks for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Request {
    /// The scheduler's card where one was given, else the best adapter.
    Auto,
    /// Position in `pdesync adapters`' list.
    Index(usize),
    /// A PCI bus id, `[domain:]bus:device.function` in hex.
    BusId(String),
    /// A device UUID, with or without nvidia-smi's `GPU-` prefix.
    Uuid(String),
    /// A case-insensitive substring of the adapter's name.
    Name(String),
}

impl Request {
    /// `auto` (or empty), a decimal index, a PCI bus id, a UUID, else a name substring.
    pub fn parse(s: &str) -> Request {
        let s = s.trim();
        if s.is_empty() || s.eq_ignore_ascii_case("auto") {
            Request::Auto
        } else if let Ok(k) = s.parse::<usize>() {
            Request::Index(k)
        } else if let Some(b) = normalise_bus_id(s) {
            Request::BusId(b)
        } else if let Some(u) = normalise_uuid(s) {
            Request::Uuid(u)
        } else {
            Request::Name(s.to_string())
        }
    }

    /// `--adapter` where given and not `auto`, else a non-empty `WGPU_ADAPTER_NAME` (a name),
    /// else `auto`.
    pub fn from_flag(flag: Option<&str>, env: &dyn Fn(&str) -> Option<String>) -> Request {
        match flag.map(Request::parse) {
            Some(r) if r != Request::Auto => r,
            _ => match env("WGPU_ADAPTER_NAME").filter(|s| !s.trim().is_empty()) {
                Some(name) => Request::Name(name.trim().to_string()),
                None => Request::Auto,
            },
        }
    }
}

/// The scheduler variables read under `auto`, in the order they are consulted.
pub const SCHEDULER_VARS: [&str; 3] = [
    "CUDA_VISIBLE_DEVICES",
    "SLURM_STEP_GPUS",
    "GPU_DEVICE_ORDINAL",
];

const NVIDIA: u32 = 0x10de;

/// The adapter to open and how it was chosen (the manifest's `adapter_selection`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Choice {
    /// Position in the adapter list.
    pub index: usize,
    /// How: "best adapter", "--adapter 2", "CUDA_VISIBLE_DEVICES=GPU-…: its UUID", ….
    pub by: String,
    /// Something the user should read (an ambiguous name, a variable that could not be used).
    pub notice: Option<String>,
}

/// What the selection found.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Outcome {
    Open(Choice),
    /// No adapter qualifies (none at all, or only software ones where those are not wanted).
    None {
        notice: Option<String>,
    },
    /// The scheduler gave this process no card (`CUDA_VISIBLE_DEVICES=""`, `NoDevFiles`, `-1`).
    NotGiven {
        why: String,
    },
}

/// The adapter `request` names in `all` (best first, as `pdesync adapters` lists them), under
/// `auto` the one the scheduler variables (`env`) give; `software`: under `auto` without a
/// scheduler's card, accept a software adapter when no hardware one is present.
pub fn choose(
    all: &[AdapterSummary],
    request: &Request,
    env: &dyn Fn(&str) -> Option<String>,
    software: bool,
) -> Result<Outcome> {
    match request {
        Request::Auto => auto(all, env, software),
        explicit => explicit_choice(all, explicit).map(Outcome::Open),
    }
}

fn listing(all: &[AdapterSummary]) -> String {
    if all.is_empty() {
        return "wgpu finds none".into();
    }
    all.iter()
        .enumerate()
        .map(|(k, a)| {
            let bus = a.pci_bus_id.as_deref().unwrap_or("no bus id");
            format!("{k}: {} ({bus})", a.name)
        })
        .collect::<Vec<_>>()
        .join("; ")
}

fn explicit_choice(all: &[AdapterSummary], request: &Request) -> Result<Choice> {
    let not_found = |what: String| {
        Error::Gpu(format!(
            "{what} (adapters: {}; `pdesync adapters` lists them)",
            listing(all)
        ))
    };
    match request {
        Request::Index(k) => match all.get(*k) {
            Some(_) => Ok(Choice {
                index: *k,
                by: format!("--adapter {k}"),
                notice: None,
            }),
            None => Err(not_found(format!(
                "--adapter {k}: wgpu sees {} adapter{}",
                all.len(),
                if all.len() == 1 { "" } else { "s" }
            ))),
        },
        Request::BusId(b) => all
            .iter()
            .position(|a| {
                a.pci_bus_id
                    .as_deref()
                    .and_then(normalise_bus_id)
                    .as_deref()
                    == Some(b)
            })
            .map(|index| Choice {
                index,
                by: format!("--adapter {b}: its PCI bus id"),
                notice: None,
            })
            .ok_or_else(|| not_found(format!("no adapter has PCI bus id {b}"))),
        Request::Uuid(u) => all
            .iter()
            .position(|a| a.uuid.as_deref() == Some(u))
            .map(|index| Choice {
                index,
                by: format!("--adapter {u}: its UUID"),
                notice: None,
            })
            .ok_or_else(|| not_found(format!("no adapter has UUID {u}"))),
        Request::Name(name) => {
            let want = name.to_lowercase();
            let hits: Vec<usize> = (0..all.len())
                .filter(|&k| all[k].name.to_lowercase().contains(&want))
                .collect();
            match hits.first() {
                None => Err(not_found(format!("no adapter matches '{name}'"))),
                Some(&index) => Ok(Choice {
                    index,
                    by: format!("name contains '{name}'"),
                    notice: (hits.len() > 1).then(|| {
                        format!(
                            "'{name}' matches {} adapters ({}): opening {index}; pass \
                             --adapter INDEX or a PCI bus id to choose another",
                            hits.len(),
                            hits.iter()
                                .map(|k| k.to_string())
                                .collect::<Vec<_>>()
                                .join(", ")
                        )
                    }),
                }),
            }
        }
        Request::Auto => unreachable!("auto is resolved by `auto`"),
    }
}

/// One entry of a scheduler's list.
#[derive(Clone, Debug, PartialEq, Eq)]
enum Entry {
    Index(usize),
    Uuid(String),
    BusId(String),
    /// A MIG instance (`MIG-…`): Vulkan does not see MIG instances.
    Mig(String),
    Other(String),
}

fn entry(s: &str) -> Entry {
    let s = s.trim();
    if let Ok(k) = s.parse::<usize>() {
        Entry::Index(k)
    } else if s.len() >= 4 && s[..4].eq_ignore_ascii_case("mig-") {
        Entry::Mig(s.to_string())
    } else if let Some(b) = normalise_bus_id(s) {
        Entry::BusId(b)
    } else if let Some(u) = normalise_uuid(s) {
        Entry::Uuid(u)
    } else {
        Entry::Other(s.to_string())
    }
}

fn auto(
    all: &[AdapterSummary],
    env: &dyn Fn(&str) -> Option<String>,
    software: bool,
) -> Result<Outcome> {
    let best = || match all.first() {
        Some(a) if software || a.is_hardware() => Outcome::Open(Choice {
            index: 0,
            by: "best adapter".into(),
            notice: None,
        }),
        _ => Outcome::None { notice: None },
    };
    let Some((var, value)) = SCHEDULER_VARS
        .iter()
        .find_map(|&v| env(v).map(|value| (v, value)))
    else {
        return Ok(best());
    };
    let given = format!("{var}={value}");
    let entries: Vec<Entry> = value
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(entry)
        .collect();
    // the cards an index counts: NVIDIA's for CUDA's variable, discrete ones where a node has
    // them for the others; in PCI bus order (enumeration order where a bus id is missing)
    let hardware: Vec<usize> = (0..all.len()).filter(|&k| all[k].is_hardware()).collect();
    let mut counted: Vec<usize> = if var == "CUDA_VISIBLE_DEVICES" {
        hardware
            .iter()
            .copied()
            .filter(|&k| all[k].vendor == NVIDIA)
            .collect()
    } else {
        let discrete: Vec<usize> = hardware
            .iter()
            .copied()
            .filter(|&k| all[k].device_type == "discrete")
            .collect();
        if discrete.is_empty() {
            hardware.clone()
        } else {
            discrete
        }
    };
    counted.sort_by_key(|&k| all[k].pci_bus_id.as_deref().and_then(normalise_bus_id));
    if counted.is_empty() {
        let out = best();
        let which = if var == "CUDA_VISIBLE_DEVICES" {
            "NVIDIA hardware adapter"
        } else {
            "hardware adapter"
        };
        let notice = format!(
            "{given}, but wgpu sees no {which} to match it with ({}): {}",
            listing(all),
            match &out {
                Outcome::Open(_) => "opening the best adapter",
                _ => "no GPU opened",
            }
        );
        return Ok(match out {
            Outcome::Open(c) => Outcome::Open(Choice {
                notice: Some(notice),
                ..c
            }),
            _ => Outcome::None {
                notice: Some(notice),
            },
        });
    }
    if entries.is_empty()
        || matches!(&entries[..], [Entry::Other(s)] if s.eq_ignore_ascii_case("NoDevFiles"))
        || value.trim() == "-1"
    {
        return Ok(Outcome::NotGiven {
            why: format!("{given} gives this process no GPU"),
        });
    }
    let first = &entries[0];
    let fail = |what: String| {
        Error::Gpu(format!(
            "{given}: {what} (adapters: {}); pass --adapter INDEX, a PCI bus id or a UUID to \
             choose by hand",
            listing(all)
        ))
    };
    let choice = |index: usize, how: String| {
        Outcome::Open(Choice {
            index,
            by: format!("{given}: {how}"),
            notice: (entries.len() > 1).then(|| {
                format!(
                    "{given} gives {} cards; pdesync uses one, the first",
                    entries.len()
                )
            }),
        })
    };
    match first {
        Entry::Uuid(u) => match (0..all.len()).find(|&k| all[k].uuid.as_deref() == Some(u)) {
            Some(k) => Ok(choice(k, "its UUID".into())),
            None if counted.len() == entries.len()
                && counted.iter().any(|&k| all[k].uuid.is_none()) =>
            {
                // the driver reports no UUID; the scheduler hides the other cards
                Ok(choice(counted[0], "the first card seen (the driver reports no UUID; as many cards seen as the list names)".into()))
            }
            None => Err(fail(format!("no adapter has UUID {u}"))),
        },
        Entry::BusId(b) => match (0..all.len()).find(|&k| {
            all[k]
                .pci_bus_id
                .as_deref()
                .and_then(normalise_bus_id)
                .as_deref()
                == Some(b)
        }) {
            Some(k) => Ok(choice(k, "its PCI bus id".into())),
            None => Err(fail(format!("no adapter has PCI bus id {b}"))),
        },
        Entry::Index(_) => {
            let indices: Vec<usize> = entries
                .iter()
                .filter_map(|e| match e {
                    Entry::Index(k) => Some(*k),
                    _ => None,
                })
                .collect();
            let k = indices[0];
            if indices.iter().all(|&i| i < counted.len()) {
                Ok(choice(
                    counted[k],
                    format!("card {k} of {} in PCI bus order", counted.len()),
                ))
            } else if entries.len() == counted.len() {
                Ok(choice(
                    counted[0],
                    format!(
                        "the first of the {} cards seen (the scheduler hides the others)",
                        counted.len()
                    ),
                ))
            } else {
                Err(fail(format!(
                    "card {k} is named, {} are seen",
                    counted.len()
                )))
            }
        }
        Entry::Mig(m) => Err(fail(format!(
            "{m} is a MIG instance, which Vulkan does not see; give this task a whole card"
        ))),
        Entry::Other(s) => Err(fail(format!(
            "'{s}' is not an index, a UUID or a PCI bus id"
        ))),
    }
}

/// `[domain:]bus:device.function` (hex) as `dddd:bb:dd.f`, lower case; None if `s` is not one.
pub fn normalise_bus_id(s: &str) -> Option<String> {
    let s = s.trim().to_ascii_lowercase();
    let (rest, function) = s.rsplit_once('.')?;
    let parts: Vec<&str> = rest.split(':').collect();
    let (domain, bus, device) = match parts[..] {
        [d, b, v] => (d, b, v),
        [b, v] => ("0", b, v),
        _ => return None,
    };
    let hex = |p: &str, max: usize| {
        (!p.is_empty() && p.len() <= max && p.chars().all(|c| c.is_ascii_hexdigit()))
            .then(|| u32::from_str_radix(p, 16).ok())
            .flatten()
    };
    let (d, b, v, f) = (
        hex(domain, 8)?,
        hex(bus, 2)?,
        hex(device, 2)?,
        hex(function, 1)?,
    );
    Some(format!("{d:04x}:{b:02x}:{v:02x}.{f:x}"))
}

/// A UUID (8-4-4-4-12 hex digits, optionally after `GPU-`) in lower case without the prefix.
pub fn normalise_uuid(s: &str) -> Option<String> {
    let s = s.trim();
    let s = if s.len() > 4 && s[..4].eq_ignore_ascii_case("gpu-") {
        &s[4..]
    } else {
        s
    };
    let groups: Vec<&str> = s.split('-').collect();
    let lens: Vec<usize> = groups.iter().map(|g| g.len()).collect();
    (lens == [8, 4, 4, 4, 12]
        && groups
            .iter()
            .all(|g| g.chars().all(|c| c.is_ascii_hexdigit())))
    .then(|| s.to_ascii_lowercase())
}

/// 16 bytes as an 8-4-4-4-12 UUID.
pub fn format_uuid(b: &[u8; 16]) -> String {
    let h: String = b.iter().map(|x| format!("{x:02x}")).collect();
    format!(
        "{}-{}-{}-{}-{}",
        &h[..8],
        &h[8..12],
        &h[12..16],
        &h[16..20],
        &h[20..]
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn card(
        name: &str,
        kind: &str,
        vendor: u32,
        bus: Option<&str>,
        uuid: Option<&str>,
    ) -> AdapterSummary {
        AdapterSummary {
            name: name.into(),
            device_type: kind.into(),
            vendor,
            pci_bus_id: bus.map(str::to_string),
            uuid: uuid.map(str::to_string),
            ..AdapterSummary::default()
        }
    }

    const UUIDS: [&str; 4] = [
        "1f3b0c1e-7a2d-4c55-9e0a-000000000001",
        "1f3b0c1e-7a2d-4c55-9e0a-000000000002",
        "1f3b0c1e-7a2d-4c55-9e0a-000000000003",
        "1f3b0c1e-7a2d-4c55-9e0a-000000000004",
    ];

    /// A node with four identical H100s, listed (as wgpu may) out of bus order, and llvmpipe.
    fn four_h100() -> Vec<AdapterSummary> {
        let h = |bus: &str, u: usize| {
            card(
                "NVIDIA H100 80GB HBM3",
                "discrete",
                NVIDIA,
                Some(bus),
                Some(UUIDS[u]),
            )
        };
        vec![
            h("0000:c3:00.0", 3),
            h("0000:1b:00.0", 0),
            h("0000:9d:00.0", 2),
            h("0000:3a:00.0", 1),
            card(
                "llvmpipe (LLVM 19.1.7, 256 bits)",
                "cpu",
                0x10005,
                None,
                None,
            ),
        ]
    }

    fn env(vars: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> = vars
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k: &str| m.get(k).cloned()
    }

    fn opened(all: &[AdapterSummary], request: &Request, vars: &[(&str, &str)]) -> usize {
        match choose(all, request, &env(vars), false).unwrap() {
            Outcome::Open(c) => c.index,
            other => panic!("expected an adapter, got {other:?}"),
        }
    }

    #[test]
    fn requests_parse_by_form() {
        assert_eq!(Request::parse("auto"), Request::Auto);
        assert_eq!(Request::parse(" "), Request::Auto);
        assert_eq!(Request::parse("2"), Request::Index(2));
        assert_eq!(
            Request::parse("00000000:1B:00.0"),
            Request::BusId("0000:1b:00.0".into())
        );
        assert_eq!(
            Request::parse("1b:00.0"),
            Request::BusId("0000:1b:00.0".into())
        );
        assert_eq!(
            Request::parse("GPU-1F3B0C1E-7A2D-4C55-9E0A-000000000003"),
            Request::Uuid(UUIDS[2].into())
        );
        assert_eq!(Request::parse("h100"), Request::Name("h100".into()));
        // a name with dots and colons that is no bus id stays a name
        assert_eq!(
            Request::parse("llvmpipe (LLVM 19.1.7)"),
            Request::Name("llvmpipe (LLVM 19.1.7)".into())
        );
        let none = env(&[]);
        assert_eq!(Request::from_flag(None, &none), Request::Auto);
        let named = env(&[("WGPU_ADAPTER_NAME", "H100")]);
        assert_eq!(
            Request::from_flag(None, &named),
            Request::Name("H100".into())
        );
        assert_eq!(
            Request::from_flag(Some("auto"), &named),
            Request::Name("H100".into())
        );
        assert_eq!(Request::from_flag(Some("3"), &named), Request::Index(3));
    }

    #[test]
    fn explicit_requests_pick_index_bus_uuid_or_name() {
        let all = four_h100();
        assert_eq!(opened(&all, &Request::Index(2), &[]), 2);
        assert_eq!(opened(&all, &Request::parse("3a:00.0"), &[]), 3);
        assert_eq!(
            opened(&all, &Request::parse(&format!("GPU-{}", UUIDS[0])), &[]),
            1
        );
        assert_eq!(opened(&all, &Request::parse("llvmpipe"), &[]), 4);
        // an explicit request wins over the scheduler's variables
        assert_eq!(
            opened(&all, &Request::Index(0), &[("CUDA_VISIBLE_DEVICES", "2")]),
            0
        );
        let Outcome::Open(c) = choose(&all, &Request::parse("H100"), &env(&[]), false).unwrap()
        else {
            panic!()
        };
        assert_eq!(c.index, 0);
        assert!(
            c.notice
                .unwrap()
                .contains("matches 4 adapters (0, 1, 2, 3)")
        );
        for bad in [
            "7",
            "0000:02:00.0",
            "GPU-00000000-0000-0000-0000-000000000000",
            "A100",
        ] {
            let e = choose(&all, &Request::parse(bad), &env(&[]), false)
                .unwrap_err()
                .to_string();
            assert!(e.contains("adapters: 0: NVIDIA H100"), "{bad}: {e}");
        }
    }

    #[test]
    fn indices_count_cards_in_bus_order_and_tasks_get_distinct_cards() {
        let all = four_h100();
        // bus order: 1b (list 1), 3a (3), 9d (2), c3 (0)
        let by_bus = [1, 3, 2, 0];
        for var in SCHEDULER_VARS {
            let mut seen = Vec::new();
            for (k, &want) in by_bus.iter().enumerate() {
                let got = opened(&all, &Request::Auto, &[(var, &k.to_string())]);
                assert_eq!(got, want, "{var}={k}");
                seen.push(got);
            }
            seen.sort();
            seen.dedup();
            assert_eq!(seen.len(), 4, "{var}: four tasks, four cards");
        }
        // the first variable set is the one read; a list gives its first card
        assert_eq!(
            opened(
                &all,
                &Request::Auto,
                &[("CUDA_VISIBLE_DEVICES", "2,3"), ("SLURM_STEP_GPUS", "0")]
            ),
            2
        );
        let Outcome::Open(c) = choose(
            &all,
            &Request::Auto,
            &env(&[("SLURM_STEP_GPUS", "2,3")]),
            false,
        )
        .unwrap() else {
            panic!()
        };
        assert_eq!(c.index, 2);
        assert!(
            c.by.starts_with("SLURM_STEP_GPUS=2,3: card 2 of 4"),
            "{}",
            c.by
        );
        assert!(c.notice.unwrap().contains("gives 2 cards"));
        // no variable: the best adapter
        assert_eq!(opened(&all, &Request::Auto, &[]), 0);
    }

    #[test]
    fn uuids_and_bus_ids_in_the_variables_are_matched() {
        let all = four_h100();
        for (k, u) in UUIDS.iter().enumerate() {
            let v = format!("GPU-{}", u.to_uppercase());
            let got = opened(&all, &Request::Auto, &[("CUDA_VISIBLE_DEVICES", &v)]);
            assert_eq!(all[got].uuid.as_deref(), Some(*u), "uuid {k}");
        }
        assert_eq!(
            opened(
                &all,
                &Request::Auto,
                &[("SLURM_STEP_GPUS", "00000000:9D:00.0")]
            ),
            2
        );
        let e = choose(
            &all,
            &Request::Auto,
            &env(&[(
                "CUDA_VISIBLE_DEVICES",
                "GPU-00000000-0000-0000-0000-000000000000",
            )]),
            false,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("no adapter has UUID"), "{e}");
        let e = choose(
            &all,
            &Request::Auto,
            &env(&[(
                "CUDA_VISIBLE_DEVICES",
                "MIG-5b0c3c6e-0000-0000-0000-000000000000",
            )]),
            false,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("MIG instance"), "{e}");
    }

    #[test]
    fn a_scheduler_that_hides_cards_keeps_node_indices() {
        // Slurm with ConstrainDevices: the task sees only its card, SLURM_STEP_GPUS keeps the
        // node's index 3, CUDA_VISIBLE_DEVICES is renumbered to 0
        let all = vec![
            card(
                "NVIDIA H100 80GB HBM3",
                "discrete",
                NVIDIA,
                Some("0000:c3:00.0"),
                None,
            ),
            card("llvmpipe", "cpu", 0x10005, None, None),
        ];
        assert_eq!(opened(&all, &Request::Auto, &[("SLURM_STEP_GPUS", "3")]), 0);
        assert_eq!(
            opened(
                &all,
                &Request::Auto,
                &[("CUDA_VISIBLE_DEVICES", "0"), ("SLURM_STEP_GPUS", "3")]
            ),
            0
        );
        // a UUID the driver does not report, one card seen for one named
        assert_eq!(
            opened(
                &all,
                &Request::Auto,
                &[("CUDA_VISIBLE_DEVICES", &format!("GPU-{}", UUIDS[3]))]
            ),
            0
        );
        // two cards seen, a list naming three with one beyond them: an error, not a guess
        let two = vec![
            all[0].clone(),
            card(
                "NVIDIA H100 80GB HBM3",
                "discrete",
                NVIDIA,
                Some("0000:1b:00.0"),
                None,
            ),
        ];
        let e = choose(
            &two,
            &Request::Auto,
            &env(&[("SLURM_STEP_GPUS", "1,4,5")]),
            false,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("card 1 is named, 2 are seen"), "{e}");
    }

    #[test]
    fn mixed_vendors_count_the_variables_own_cards() {
        // an integrated Intel GPU listed after two NVIDIA cards, an AMD card, llvmpipe
        let all = vec![
            card(
                "NVIDIA A100",
                "discrete",
                NVIDIA,
                Some("0000:41:00.0"),
                None,
            ),
            card(
                "NVIDIA A100",
                "discrete",
                NVIDIA,
                Some("0000:01:00.0"),
                None,
            ),
            card(
                "AMD Instinct MI210",
                "discrete",
                0x1002,
                Some("0000:21:00.0"),
                None,
            ),
            card(
                "Intel(R) UHD Graphics",
                "integrated",
                0x8086,
                Some("0000:00:02.0"),
                None,
            ),
            card("llvmpipe", "cpu", 0x10005, None, None),
        ];
        // CUDA counts NVIDIA's cards only: 0 = bus 01, 1 = bus 41
        assert_eq!(
            opened(&all, &Request::Auto, &[("CUDA_VISIBLE_DEVICES", "0")]),
            1
        );
        assert_eq!(
            opened(&all, &Request::Auto, &[("CUDA_VISIBLE_DEVICES", "1")]),
            0
        );
        // the other variables count discrete cards: 01, 21, 41
        assert_eq!(
            opened(&all, &Request::Auto, &[("GPU_DEVICE_ORDINAL", "1")]),
            2
        );
        assert_eq!(opened(&all, &Request::Auto, &[("SLURM_STEP_GPUS", "2")]), 0);
    }

    #[test]
    fn software_only_and_no_card_given() {
        let soft = vec![card("llvmpipe", "cpu", 0x10005, None, None)];
        // no hardware adapter: the variables cannot apply; auto finds none, --backend gpu
        // (software accepted) opens llvmpipe, both with a notice
        match choose(
            &soft,
            &Request::Auto,
            &env(&[("CUDA_VISIBLE_DEVICES", "1")]),
            false,
        )
        .unwrap()
        {
            Outcome::None { notice } => {
                assert!(notice.unwrap().contains("no NVIDIA hardware adapter"))
            }
            other => panic!("{other:?}"),
        }
        match choose(
            &soft,
            &Request::Auto,
            &env(&[("SLURM_STEP_GPUS", "1")]),
            true,
        )
        .unwrap()
        {
            Outcome::Open(c) => {
                assert_eq!(c.index, 0);
                assert!(c.notice.unwrap().contains("no hardware adapter"));
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(
            choose(&soft, &Request::Auto, &env(&[]), false).unwrap(),
            Outcome::None { notice: None }
        );
        for given in ["", "NoDevFiles", "-1"] {
            match choose(
                &four_h100(),
                &Request::Auto,
                &env(&[("CUDA_VISIBLE_DEVICES", given)]),
                false,
            )
            .unwrap()
            {
                Outcome::NotGiven { why } => assert!(why.contains("gives this process no GPU")),
                other => panic!("{given:?}: {other:?}"),
            }
        }
    }

    #[test]
    fn uuids_format_and_bus_ids_normalise() {
        let b: [u8; 16] = std::array::from_fn(|k| k as u8 * 17);
        let u = format_uuid(&b);
        assert_eq!(u, "00112233-4455-6677-8899-aabbccddeeff");
        assert_eq!(normalise_uuid(&u).as_deref(), Some(u.as_str()));
        assert_eq!(
            normalise_bus_id("0000:01:00.0").as_deref(),
            Some("0000:01:00.0")
        );
        assert_eq!(
            normalise_bus_id("00000000:01:00.0").as_deref(),
            Some("0000:01:00.0")
        );
        assert_eq!(normalise_bus_id("1:0.0"), Some("0000:01:00.0".into()));
        assert_eq!(normalise_bus_id("19.1.7"), None);
        assert_eq!(normalise_bus_id("zz:00.0"), None);
    }
}
