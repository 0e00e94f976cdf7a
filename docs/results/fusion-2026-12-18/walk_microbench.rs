// Stand-alone loop of the fused combination + forward walk (docs/benchmarks-log.md, section "the
// combination of step n fused with the forward sweep of step n + 1, tried and not kept").
// Build: `cargo new walk && cp walk_microbench.rs walk/src/main.rs`, edition 2024, no
// dependencies, `[profile.release] codegen-units = 1`; run `cargo run --release` on an AVX-512
// x86-64 processor (`HUGE=1` asks for huge pages). Prints ns per instance-step of each variant
// and whether the variants that must agree give the same bits.
// micro-benchmark of the fused combine + forward walk layouts (f32, L = 64, N = 5, M = 100)
use std::time::Instant;
const L: usize = 64;
const N: usize = 5;
const M: usize = 100;
const ROW: usize = (2 * N + 1) * L;
const NL: usize = N * L;

#[derive(Clone)]
struct S {
    dr: Vec<f32>,
    qh: Vec<f32>,
    u0: Vec<f32>,
    u1: Vec<f32>,
    q: Vec<f32>,
    f0: Vec<f32>,
    fs: Vec<f32>,
    fc: Vec<f32>,
    sin: Vec<Vec<f32>>,
    cos: Vec<Vec<f32>>,
    phi: Vec<f32>,
    psi: Vec<f32>,
    m: Vec<f32>,
    // outputs
    nu: Vec<f32>,
    nv: Vec<f32>,
    nq: Vec<f32>,
    tr: Vec<f32>,
    fm: Vec<f32>,
    sync: Vec<f32>,
    fsp: Vec<f32>,
    ext: Vec<f32>,
    st: Vec<f32>,
}

#[inline(always)]
fn raise(a: f32, x: f32) -> f32 { if x > a { x } else { a } }
#[inline(always)]
fn lower(a: f32, x: f32) -> f32 { if x < a { x } else { a } }
#[inline(always)]
fn ld<const V: usize>(v: &[f32], at: usize) -> [f32; V] { v[at..at + V].try_into().unwrap() }
#[inline(always)]
fn rabs<const V: usize>(acc: &mut [f32; V], x: [f32; V]) { for v in 0..V { acc[v] = raise(acc[v], x[v].abs()); } }

unsafe extern "C" { fn madvise(addr: *mut u8, len: usize, advice: i32) -> i32; }
fn huge(v: Vec<f32>) -> Vec<f32> {
    if std::env::var("HUGE").is_err() { return v; }
    let len = v.len();
    let bytes = (len * 4).div_ceil(2 << 20) * (2 << 20);
    unsafe {
        let p = std::alloc::alloc(std::alloc::Layout::from_size_align(bytes, 2 << 20).unwrap());
        assert_eq!(madvise(p, bytes, 14), 0);
        let mut out = Vec::from_raw_parts(p as *mut f32, 0, bytes / 4);
        out.extend_from_slice(&v);
        out
    }
}
fn mk() -> S {
    let mut seed = 1u32;
    let mut rnd = || { seed = seed.wrapping_mul(1664525).wrapping_add(1013904223); (seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5 };
    let mut v = |k: usize| (0..k).map(|_| rnd()).collect::<Vec<f32>>();
    let dr = huge(v((M + 1) * ROW)); let qh = huge(v((M + 1) * NL));
    let u0 = v(NL); let u1 = v(NL); let q = v(NL); let f0 = v(NL); let fs = v(NL); let fc = v(NL);
    let sin = (0..N).map(|i| (0..=M).map(|j| ((i + 1) as f32 * j as f32 * 0.01).sin()).collect()).collect();
    let cos = (0..N).map(|i| (0..=M).map(|j| ((i + 1) as f32 * j as f32 * 0.01).cos()).collect()).collect();
    let phi = (0..=M).map(|j| 1.0 - j as f32 / M as f32).collect();
    let psi = (0..=M).map(|j| j as f32 / M as f32).collect();
    let m = (0..=M).map(|_| 0.3).collect();
    S { dr, qh, u0, u1, q, f0, fs, fc, sin, cos, phi, psi, m,
        nu: vec![0.0; NL], nv: vec![0.0; NL], nq: vec![0.0; NL], tr: vec![0.0; NL], fm: vec![0.0; NL],
        sync: vec![0.0; L], fsp: vec![0.0; L], ext: huge(vec![0.0; (M + 1) * 4 * 64]), st: vec![0.0; N * 8 * 64] }
}

const DT: f32 = 1e-3;

// B: fused, agent-outer, V lanes, extremes in rows
#[inline(always)]
fn fused_agent<const V: usize, const EXT: bool, const FWD: bool>(s: &mut S) {
    for lb in (0..L).step_by(V) {
        let (mut su, mut sf) = ([0.0f32; V], [0.0f32; V]);
        for i in 0..N {
            let k = i * L + lb;
            let (at_u, at_w) = (L + k, L + NL + k);
            let (u0, u1): ([f32; V], [f32; V]) = (ld(&s.u0, k), ld(&s.u1, k));
            let (f0, fs, fc): ([f32; V], [f32; V], [f32; V]) = (ld(&s.f0, k), ld(&s.fs, k), ld(&s.fc, k));
            let (mut nu, mut nv, mut nq, mut tr, mut nf) = ([0.0f32; V], [0.0f32; V], [0.0f32; V], [0.0f32; V], [0.0f32; V]);
            let mut pu: [f32; V] = ld(&s.q, k);
            let mut pw = pu;
            let (sin, cos) = (&s.sin[i][..=M], &s.cos[i][..=M]);
            for j in 0..=M {
                let node = &mut s.dr[j * ROW..(j + 1) * ROW];
                let uref: [f32; V] = ld(node, lb);
                let w: [f32; V] = ld(node, at_w);
                let qv: [f32; V] = ld(&s.qh[j * NL..], k);
                let mut u: [f32; V] = ld(node, at_u);
                let (phi, psi, mj) = (s.phi[j], s.psi[j], s.m[j]);
                let (mut vi, mut ei) = ([0.0f32; V], [0.0f32; V]);
                for v in 0..V { u[v] = u0[v].mul_add(phi, u1[v].mul_add(psi, u[v])); vi[v] = u[v] - w[v]; ei[v] = u[v] - uref[v]; }
                rabs(&mut nu, u); rabs(&mut nv, vi); rabs(&mut nq, qv); rabs(&mut tr, ei);
                let mut f = f0;
                for v in 0..V { f[v] += fs[v] * sin[j] + fc[v] * cos[j]; }
                rabs(&mut nf, f);
                let e = &mut s.ext[j * 4 * V..(j + 1) * 4 * V];
                if EXT { for v in 0..V {
                    if i == 0 { e[v] = u[v]; e[V + v] = u[v]; e[2 * V + v] = f[v]; e[3 * V + v] = f[v]; }
                    else {
                        let (a, b) = (raise(e[v], u[v]), lower(e[V + v], u[v]));
                        let (c, d) = (raise(e[2 * V + v], f[v]), lower(e[3 * V + v], f[v]));
                        if i == N - 1 { su[v] = raise(su[v], a - b); sf[v] = raise(sf[v], c - d); }
                        else { e[v] = a; e[V + v] = b; e[2 * V + v] = c; e[3 * V + v] = d; }
                    }
                } }
                if FWD && j > 0 {
                    for v in 0..V { pu[v] = mj.mul_add(pu[v], DT.mul_add(f[v], u[v])); pw[v] = mj.mul_add(pw[v], DT.mul_add(f[v], w[v])); }
                }
                node[at_u..at_u + V].copy_from_slice(&pu);
                node[at_w..at_w + V].copy_from_slice(&pw);
            }
            s.nu[k..k + V].copy_from_slice(&nu); s.nv[k..k + V].copy_from_slice(&nv);
            s.nq[k..k + V].copy_from_slice(&nq); s.tr[k..k + V].copy_from_slice(&tr); s.fm[k..k + V].copy_from_slice(&nf);
        }
        s.sync[lb..lb + V].copy_from_slice(&su); s.fsp[lb..lb + V].copy_from_slice(&sf);
    }
}

// C: fused, node-major within a lane block of V lanes, agent state in a small L1 array
#[inline(always)]
fn fused_nodes<const V: usize>(s: &mut S) {
    for lb in (0..L).step_by(V) {
        let (mut su, mut sf) = ([0.0f32; V], [0.0f32; V]);
        // per agent: pu, pw, nu, nv, nq, tr, nf
        let st = &mut s.st[..N * 7 * V];
        for i in 0..N {
            let k = i * L + lb;
            let q: [f32; V] = ld(&s.q, k);
            st[i * 7 * V..i * 7 * V + V].copy_from_slice(&q);
            st[i * 7 * V + V..i * 7 * V + 2 * V].copy_from_slice(&q);
            st[i * 7 * V + 2 * V..(i + 1) * 7 * V].fill(0.0);
        }
        for j in 0..=M {
            let node = &mut s.dr[j * ROW..(j + 1) * ROW];
            let qn = &s.qh[j * NL..(j + 1) * NL];
            let uref: [f32; V] = ld(node, lb);
            let (phi, psi, mj) = (s.phi[j], s.psi[j], s.m[j]);
            let (mut uh, mut ul, mut fh, mut fl) = ([0.0f32; V], [0.0f32; V], [0.0f32; V], [0.0f32; V]);
            for i in 0..N {
                let k = i * L + lb;
                let (at_u, at_w) = (L + k, L + NL + k);
                let (u0, u1): ([f32; V], [f32; V]) = (ld(&s.u0, k), ld(&s.u1, k));
                let (f0, fs, fc): ([f32; V], [f32; V], [f32; V]) = (ld(&s.f0, k), ld(&s.fs, k), ld(&s.fc, k));
                let a = &mut st[i * 7 * V..(i + 1) * 7 * V];
                let w: [f32; V] = ld(node, at_w);
                let qv: [f32; V] = ld(qn, k);
                let mut u: [f32; V] = ld(node, at_u);
                let (mut vi, mut ei) = ([0.0f32; V], [0.0f32; V]);
                for v in 0..V { u[v] = u0[v].mul_add(phi, u1[v].mul_add(psi, u[v])); vi[v] = u[v] - w[v]; ei[v] = u[v] - uref[v]; }
                let (sn, cs) = (s.sin[i][j], s.cos[i][j]);
                let mut f = f0;
                for v in 0..V { f[v] += fs[v] * sn + fc[v] * cs; }
                for v in 0..V {
                    a[2 * V + v] = raise(a[2 * V + v], u[v].abs());
                    a[3 * V + v] = raise(a[3 * V + v], vi[v].abs());
                    a[4 * V + v] = raise(a[4 * V + v], qv[v].abs());
                    a[5 * V + v] = raise(a[5 * V + v], ei[v].abs());
                    a[6 * V + v] = raise(a[6 * V + v], f[v].abs());
                }
                if i == 0 { uh = u; ul = u; fh = f; fl = f; } else {
                    for v in 0..V { uh[v] = raise(uh[v], u[v]); ul[v] = lower(ul[v], u[v]); fh[v] = raise(fh[v], f[v]); fl[v] = lower(fl[v], f[v]); }
                }
                let (mut pu, mut pw): ([f32; V], [f32; V]) = (ld(a, 0), ld(a, V));
                if j > 0 {
                    for v in 0..V { pu[v] = mj.mul_add(pu[v], DT.mul_add(f[v], u[v])); pw[v] = mj.mul_add(pw[v], DT.mul_add(f[v], w[v])); }
                }
                a[..V].copy_from_slice(&pu); a[V..2 * V].copy_from_slice(&pw);
                node[at_u..at_u + V].copy_from_slice(&pu);
                node[at_w..at_w + V].copy_from_slice(&pw);
            }
            for v in 0..V { su[v] = raise(su[v], uh[v] - ul[v]); sf[v] = raise(sf[v], fh[v] - fl[v]); }
        }
        for i in 0..N {
            let k = i * L + lb;
            let a = &st[i * 7 * V..(i + 1) * 7 * V];
            s.nu[k..k + V].copy_from_slice(&a[2 * V..3 * V]); s.nv[k..k + V].copy_from_slice(&a[3 * V..4 * V]);
            s.nq[k..k + V].copy_from_slice(&a[4 * V..5 * V]); s.tr[k..k + V].copy_from_slice(&a[5 * V..6 * V]);
            s.fm[k..k + V].copy_from_slice(&a[6 * V..7 * V]);
        }
        s.sync[lb..lb + V].copy_from_slice(&su); s.fsp[lb..lb + V].copy_from_slice(&sf);
    }
}

#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma")]
fn b16(s: &mut S) { fused_agent::<16, true, true>(s) }
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma")]
fn b16noext(s: &mut S) { fused_agent::<16, false, true>(s) }
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma")]
fn b16nofwd(s: &mut S) { fused_agent::<16, true, false>(s) }
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma")]
fn b32(s: &mut S) { fused_agent::<32, true, true>(s) }
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma")]
fn b64(s: &mut S) { fused_agent::<64, true, true>(s) }
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma")]
fn c16(s: &mut S) { fused_nodes::<16>(s) }
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma")]
fn c32(s: &mut S) { fused_nodes::<32>(s) }
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma")]
fn c64(s: &mut S) { fused_nodes::<64>(s) }

fn main() {
    let base = mk();
    let kernels: [(&str, unsafe fn(&mut S)); 8] = [("agent16", b16), ("agent16noext", b16noext), ("agent16nofwd", b16nofwd), ("agent32", b32), ("agent64", b64), ("nodes16", c16), ("nodes32", c32), ("nodes64", c64)];
    let mut outs = vec![];
    for (name, k) in kernels {
        let mut best = f64::INFINITY;
        let mut s = mk();
        for _ in 0..300 {
            s.dr.copy_from_slice(&base.dr);
            let t = Instant::now();
            unsafe { k(&mut s) };
            best = best.min(t.elapsed().as_nanos() as f64 / L as f64);
        }
        println!("{name}: {best:.1} ns per instance-step");
        outs.push(s);
    }
    let same = |a: &S, b: &S| a.dr == b.dr && a.nu == b.nu && a.nv == b.nv && a.nq == b.nq && a.tr == b.tr && a.fm == b.fm && a.sync == b.sync && a.fsp == b.fsp;
    for o in &outs[1..] { println!("same as agent16: {}", same(&outs[0], o)); }
}
