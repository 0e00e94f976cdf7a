//! The step shader against the host: naga validates every generated source, and reflection
//! checks the bindings (`layout::BINDINGS`), the workgroup sizes, the on-chip workgroup memory
//! and `Dims` against what the host sizes and writes. No adapter needed.

use super::layout::{Access, BINDINGS, Dims, Kernel, Layout};

fn parse(src: &str) -> naga::Module {
    naga::front::wgsl::parse_str(src).unwrap_or_else(|e| panic!("{}", e.emit_to_string(src)))
}

#[test]
fn naga_validates_the_shader_for_every_layout_shape() {
    // agents, nodes, waves, sigma points, signal columns: the paper's shape, the smallest
    // cases, many agents
    for (n, m, w, p, k) in [
        (5, 100, 0, 64, 41),
        (5, 100, 2, 64, 49),
        (2, 2, 0, 1, 0),
        (2, 8, 1, 3, 7),
        (17, 40, 3, 16, 80),
    ] {
        for layout in [
            Layout::new(n, m, w, p, k),
            Layout::new(n, m, w, p, k).onchip(1),
            Layout::new(n, m, w, p, k).onchip(3),
        ] {
            let src = layout.shader_source();
            let module = parse(&src);
            naga::valid::Validator::new(
                naga::valid::ValidationFlags::all(),
                naga::valid::Capabilities::empty(),
            )
            .validate(&module)
            .unwrap_or_else(|e| {
                panic!(
                    "N = {n}, M = {m}, {:?}: {}",
                    layout.kernel,
                    e.emit_to_string(&src)
                )
            });
            let entries: Vec<(&str, [u32; 3])> = module
                .entry_points
                .iter()
                .map(|e| (e.name.as_str(), e.workgroup_size))
                .collect();
            // the workgroup the host dispatches for: 64 instances, or IPW instances of G
            // invocations each
            let wg = match layout.kernel {
                Kernel::Global => 64,
                Kernel::OnChip => layout.group_instances() * (3 * n as u32 + 1),
            };
            if layout.kernel == Kernel::OnChip {
                assert_eq!(wg as usize, layout.constant("WGO"));
            }
            assert_eq!(entries, [("init", [wg, 1, 1]), ("advance", [wg, 1, 1])]);
            reflect_bindings_and_workgroup_memory(&module, &layout);
        }
    }
}

/// The storage the shader declares is what the host binds (`layout::BINDINGS`, from which
/// driver.rs builds the bind-group layout and the bind group: binding, address space, access)
/// and, on chip, the workgroup memory the host sized the workgroup by
/// (`Layout::onchip_bytes_per_instance` times IPW).
fn reflect_bindings_and_workgroup_memory(module: &naga::Module, layout: &Layout) {
    use naga::{AddressSpace, StorageAccess};
    let want: Vec<(String, u32, Option<bool>)> = BINDINGS
        .iter()
        .enumerate()
        .map(|(k, b)| {
            let write = match b.access {
                Access::Uniform => None,
                Access::Read => Some(false),
                Access::ReadWrite => Some(true),
            };
            (b.wgsl_name.to_string(), k as u32, write)
        })
        .collect();
    let mut bound = Vec::new();
    let mut workgroup_bytes = 0;
    for (_, v) in module.global_variables.iter() {
        match (v.space, &v.binding) {
            (AddressSpace::Uniform, Some(b)) => {
                bound.push((v.name.clone().unwrap(), b.binding, None))
            }
            (AddressSpace::Storage { access }, Some(b)) => bound.push((
                v.name.clone().unwrap(),
                b.binding,
                Some(access.contains(StorageAccess::STORE)),
            )),
            (AddressSpace::WorkGroup, _) => {
                workgroup_bytes += module.types[v.ty].inner.size(module.to_ctx());
            }
            _ => {}
        }
    }
    assert_eq!(bound, want);
    match layout.kernel {
        Kernel::Global => assert_eq!(workgroup_bytes, 0),
        Kernel::OnChip => assert_eq!(
            workgroup_bytes as u64,
            layout.onchip_bytes_per_instance() * layout.group_instances() as u64
        ),
    }
}

#[test]
fn dims_has_the_size_and_offsets_of_its_wgsl_twin() {
    let module = parse(&Layout::new(5, 100, 0, 64, 41).shader_source());
    let (members, span) = module
        .types
        .iter()
        .find_map(|(_, t)| match (&t.name, &t.inner) {
            (Some(name), naga::TypeInner::Struct { members, span }) if name == "Dims" => {
                Some((members.clone(), *span))
            }
            _ => None,
        })
        .expect("struct Dims in the shader");
    assert_eq!(span as usize, std::mem::size_of::<Dims>());
    let rust: [(&str, usize); 24] = [
        ("stride", std::mem::offset_of!(Dims, stride)),
        ("count", std::mem::offset_of!(Dims, count)),
        ("first_step", std::mem::offset_of!(Dims, first_step)),
        ("steps", std::mem::offset_of!(Dims, steps)),
        ("settle_step", std::mem::offset_of!(Dims, settle_step)),
        ("check_from", std::mem::offset_of!(Dims, check_from)),
        ("has_f", std::mem::offset_of!(Dims, has_f)),
        ("row_width", std::mem::offset_of!(Dims, row_width)),
        ("dt", std::mem::offset_of!(Dims, dt)),
        ("two_rh", std::mem::offset_of!(Dims, two_rh)),
        ("inv_2h", std::mem::offset_of!(Dims, inv_2h)),
        ("tol", std::mem::offset_of!(Dims, tol)),
        ("tol_h2", std::mem::offset_of!(Dims, tol_h2)),
        ("bound_scale", std::mem::offset_of!(Dims, bound_scale)),
        ("inv_l", std::mem::offset_of!(Dims, inv_l)),
        ("sigma_start", std::mem::offset_of!(Dims, sigma_start)),
        ("noise_key_lo", std::mem::offset_of!(Dims, noise_key_lo)),
        ("noise_key_hi", std::mem::offset_of!(Dims, noise_key_hi)),
        ("noise_hold", std::mem::offset_of!(Dims, noise_hold)),
        ("has_noise", std::mem::offset_of!(Dims, has_noise)),
        ("first_id_lo", std::mem::offset_of!(Dims, first_id_lo)),
        ("first_id_hi", std::mem::offset_of!(Dims, first_id_hi)),
        ("bounds_step", std::mem::offset_of!(Dims, bounds_step)),
        ("pad0", std::mem::offset_of!(Dims, pad0)),
    ];
    assert_eq!(members.len(), rust.len());
    for (m, (name, offset)) in members.iter().zip(rust) {
        assert_eq!(m.name.as_deref(), Some(name));
        assert_eq!(m.offset as usize, offset, "offset of {name}");
    }
}
