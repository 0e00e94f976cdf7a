//! The kernel's reference paths, for its tests only: the same stages written the plain way
//! (node by node, through a table of f on the grid), which the production stages are tested
//! against bit for bit (`tests`). They read and write a `Chunk`'s state as the stages do, but
//! are free functions here, so that the production `Chunk` carries none of them.

use super::combine::errors_and_closed_loop;
use super::*;

/// f_i at node j for every agent and lane into `src`; folds |f_i| into `f_max` and the
/// spread into `f_spread` (node by node: the reference `source_table` is tested against).
pub(super) fn source_at<R: Real, const L: usize>(c: &mut Chunk<'_, R, L>, j: usize, src: &mut [R]) {
    let tab = c.sh.inputs.as_deref();
    let f_node = tab.and_then(|t| t.f_node.as_deref().map(|v| (v, t.nodes)));
    for i in 0..c.sh.n {
        let mut acc: [R; L] = c.f_const[i * L..(i + 1) * L].try_into().expect("one pack");
        let (start, end) = c.sh.wave_range[i];
        for w in start..end {
            let wave = &c.sh.waves[w];
            let (s, co) = (wave.sin_kx[j], wave.cos_kx[j]);
            let fs: [R; L] = c.f_sin[w * L..(w + 1) * L].try_into().expect("one pack");
            let fc: [R; L] = c.f_cos[w * L..(w + 1) * L].try_into().expect("one pack");
            for lane in 0..L {
                acc[lane] += fs[lane] * s + fc[lane] * co;
            }
        }
        if let Some((v, nodes)) = f_node {
            let x = R::of(v[(c.tab_row * c.sh.n + i) * nodes + j]);
            for lane in 0..L {
                acc[lane] += x * c.tab_scale[lane];
            }
        }
        src[i * L..(i + 1) * L].copy_from_slice(&acc);
    }
    fold_abs(&mut c.f_max, src);
    let sp = spread::<R, L>(src);
    fold_max(&mut c.f_spread, &sp);
}

/// f_i on the whole grid (node-major as the state: index `j * N * L + i * L + lane`), with
/// max_j |f_i| in `f_max` and max_j of the spread max_i f_i - min_i f_i in `f_spread`, lane
/// block by lane block (64 bytes): for one agent and block the walk along x keeps the time
/// factors and the running |f_i| in registers. The steps used it until the sweep formed f
/// itself (`sources`); it stays as the reference that `sources` is tested against (and is
/// tested against `source_at`). The same operations on the same values: f_const +
/// (fs sin + fc cos) per wave in order, then the tabulated value; maxima in another order,
/// which is exact.
pub(super) fn source_table<R: Real, const L: usize>(c: &mut Chunk<'_, R, L>) -> Vec<R> {
    if size_of::<R>() == 4 && L.is_multiple_of(16) {
        source_table_blocks::<R, L, 16>(c)
    } else {
        source_table_blocks::<R, L, 8>(c)
    }
}

fn source_table_blocks<R: Real, const L: usize, const V: usize>(c: &mut Chunk<'_, R, L>) -> Vec<R> {
    assert!(L.is_multiple_of(V), "lane blocks tile the chunk");
    let sh = c.sh;
    let (n, m) = (sh.n, sh.m);
    let nl = n * L;
    let tab = sh.inputs.as_deref();
    let f_node = tab.and_then(|t| t.f_node.as_deref().map(|v| (v, t.nodes)));
    let mut table = vec![R::ZERO; (m + 1) * nl];
    let pack = |v: &[R], at: usize| -> [R; V] { v[at..at + V].try_into().expect("one block") };
    for i in 0..n {
        let (start, end) = sh.wave_range[i];
        let tabulated = f_node.map(|(v, nodes)| {
            let at = (c.tab_row * n + i) * nodes;
            &v[at..at + m + 1]
        });
        for lb in (0..L).step_by(V) {
            let k = i * L + lb;
            let f0 = pack(&c.f_const, k);
            if start == end {
                for node in table.chunks_exact_mut(nl) {
                    node[k..k + V].copy_from_slice(&f0);
                }
            }
            for w in start..end {
                let wave = &sh.waves[w];
                let (fs, fc) = (pack(&c.f_sin, w * L + lb), pack(&c.f_cos, w * L + lb));
                let kx = wave.sin_kx[..=m].iter().zip(&wave.cos_kx[..=m]);
                for (node, (&s, &co)) in table.chunks_exact_mut(nl).zip(kx) {
                    let slot: &mut [R; V] = (&mut node[k..][..V]).try_into().expect("one block");
                    let mut f = if w == start { f0 } else { *slot };
                    for v in 0..V {
                        f[v] += fs[v] * s + fc[v] * co;
                    }
                    *slot = f;
                }
            }
            let mut f_max = [R::ZERO; V];
            for (j, node) in table.chunks_exact_mut(nl).enumerate() {
                let slot: &mut [R; V] = (&mut node[k..][..V]).try_into().expect("one block");
                if let Some(x) = tabulated {
                    let x = R::of(x[j]);
                    let scale = pack(&c.tab_scale, lb);
                    for v in 0..V {
                        slot[v] += x * scale[v];
                    }
                }
                for v in 0..V {
                    f_max[v] = raise(f_max[v], slot[v].abs());
                }
            }
            c.f_max[k..k + V].copy_from_slice(&f_max);
        }
    }
    for lb in (0..L).step_by(V) {
        let mut f_spread = [R::ZERO; V];
        for node in table.chunks_exact(nl) {
            let mut hi = pack(node, lb);
            let mut lo = hi;
            for i in 1..n {
                let f = pack(node, i * L + lb);
                for v in 0..V {
                    hi[v] = raise(hi[v], f[v]);
                    lo[v] = lower(lo[v], f[v]);
                }
            }
            for v in 0..V {
                f_spread[v] = raise(f_spread[v], hi[v] - lo[v]);
            }
        }
        c.f_spread[lb..lb + V].copy_from_slice(&f_spread);
    }
    table
}

/// Forward step of u_i and w_i with the source: `cu = (cu + dt src) + m pu`, the same for w,
/// as `fma(m, pu, fma(dt, src, cu))` (`source::forward_step`'s expression, row by row).
fn forward_with_source<R: Real>(
    cu: &mut [R],
    cw: &mut [R],
    pu: &[R],
    pw: &[R],
    src: &[R],
    dt: R,
    m: R,
) {
    for ((((cu, cw), &pu), &pw), &f) in cu.iter_mut().zip(cw.iter_mut()).zip(pu).zip(pw).zip(src) {
        *cu = m.mul_add(pu, dt.mul_add(f, *cu));
        *cw = m.mul_add(pw, dt.mul_add(f, *cw));
    }
}

/// `forward_dirichlet_robin` through the table of f on the grid (`source_table`, then the
/// sweep reads it): the reference the sweeps that form f as they go (`forward_walks`,
/// `sources`) are tested against.
pub(super) fn forward_dirichlet_robin_table<R: Real, const L: usize>(c: &mut Chunk<'_, R, L>) {
    let (n, m) = (c.sh.n, c.sh.m);
    let (row, stride) = ((2 * n + 1) * L, c.dr_row);
    let nl = n * L;
    c.start_forward();
    let source = if c.has_f { source_table(c) } else { Vec::new() };
    let dt = c.sh.dt;
    for j in 1..=m {
        let mj = c.sh.dr_m[j];
        let (before, after) = c.dr.split_at_mut(j * stride);
        let prev = &before[(j - 1) * stride..][..row];
        let cur = &mut after[..row];
        if c.has_f {
            add_scaled(&mut cur[..L], &prev[..L], mj);
            let (cu, cw) = cur[L..].split_at_mut(nl);
            let (pu, pw) = prev[L..].split_at(nl);
            let src = &source[j * nl..(j + 1) * nl];
            forward_with_source(cu, cw, pu, pw, src, dt, mj);
        } else {
            add_scaled(cur, prev, mj);
        }
    }
}

/// `u += U0 phi_j + U1 psi_j`.
fn apply_controls<R: Real>(u: &mut [R], u0: &[R], u1: &[R], phi: R, psi: R) {
    for ((u, &a), &b) in u.iter_mut().zip(u0).zip(u1) {
        *u = a.mul_add(phi, b.mul_add(psi, *u));
    }
}

/// Running norms of u_i, v_i = u_i - w_i and qh_i at one node.
fn fold_norms<R: Real>(nu: &mut [R], nv: &mut [R], nq: &mut [R], u: &[R], w: &[R], qh: &[R]) {
    for (((((nu, nv), nq), &u), &w), &q) in nu
        .iter_mut()
        .zip(nv.iter_mut())
        .zip(nq.iter_mut())
        .zip(u)
        .zip(w)
        .zip(qh)
    {
        *nu = max(*nu, u.abs());
        *nv = max(*nv, (u - w).abs());
        *nq = max(*nq, q.abs());
    }
}

/// Tracking errors and the spread max_i u_i - min_i u_i at one node; updates sync and the
/// reference norm.
fn fold_track_sync<R: Real, const L: usize>(
    track: &mut [R],
    sync: &mut [R],
    norm_uref: &mut [R],
    u: &[R],
    uref: &[R],
) {
    let uref: &[R; L] = uref.try_into().expect("one pack");
    let mut umax: [R; L] = u[..L].try_into().expect("one pack");
    let mut umin = umax;
    for (tr, ui) in track.chunks_exact_mut(L).zip(u.chunks_exact(L)) {
        let tr: &mut [R; L] = tr.try_into().expect("one pack");
        let ui: &[R; L] = ui.try_into().expect("one pack");
        for lane in 0..L {
            tr[lane] = max(tr[lane], (ui[lane] - uref[lane]).abs());
            umax[lane] = max(umax[lane], ui[lane]);
            umin[lane] = min(umin[lane], ui[lane]);
        }
    }
    for lane in 0..L {
        norm_uref[lane] = max(norm_uref[lane], uref[lane].abs());
        sync[lane] = max(sync[lane], umax[lane] - umin[lane]);
    }
}

/// `combine_and_observe` node by node, over whole rows (the reference the lane blocks are
/// tested against).
pub(super) fn combine_and_observe_nodes<R: Real, const L: usize>(
    c: &mut Chunk<'_, R, L>,
    apply: bool,
) {
    let (n, m) = (c.sh.n, c.sh.m);
    let (row, stride) = ((2 * n + 1) * L, c.dr_row);
    let nl = n * L;
    let o = &mut c.obs;
    for v in [
        &mut o.track,
        &mut o.norm_u,
        &mut o.norm_v,
        &mut o.norm_qh,
        &mut o.norm_uref,
        &mut o.sync,
    ] {
        v.fill(R::ZERO);
    }
    for j in 0..=m {
        let (phi, psi) = (c.sh.phi[j], c.sh.psi[j]);
        let (uref, rest) = c.dr[j * stride..][..row].split_at_mut(L);
        let (u, w) = rest.split_at_mut(nl);
        if apply {
            apply_controls(u, &c.u0, &c.u1, phi, psi);
        }
        let qh = &c.qh[j * c.qh_row..][..nl];
        fold_norms(&mut o.norm_u, &mut o.norm_v, &mut o.norm_qh, u, w, qh);
        fold_track_sync::<R, L>(&mut o.track, &mut o.sync, &mut o.norm_uref, u, uref);
    }
    errors_and_closed_loop::<R, L>(o, &c.q, &c.qh[..nl]);
}

/// The norms of one lane's current state, as initial data of the theorems' bounds, from its
/// profiles (the reference `initial_norms_lanes` is tested against).
pub(super) fn initial_norms<R: Real, const L: usize>(
    c: &Chunk<'_, R, L>,
    lane: usize,
) -> InitialNorms {
    let (n, m) = (c.sh.n, c.sh.m);
    let f = c.field_sample(lane, 0.0).fields;
    let field = |k: usize| f[k * (m + 1)..(k + 1) * (m + 1)].to_vec();
    let u: Vec<Vec<f64>> = (0..n).map(|i| field(1 + i)).collect();
    let v: Vec<Vec<f64>> = (0..n).map(|i| field(1 + n + i)).collect();
    let qh: Vec<Vec<f64>> = (0..n).map(|i| field(1 + 2 * n + i)).collect();
    InitialNorms::new(&u, &v, &qh, &field(0))
}
