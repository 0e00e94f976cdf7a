"""The C peer with pdesync's per-instance source f (kernel_lane_f.h), beside the C peer itself.

The C peer (../shared/peers/c_peer/) reads the in-domain source from one table shared by the
whole batch. pdesync gives every instance its own amplitude and phase, so it forms f per node,
agent and lane and measures each lane's max_j |f_i| and spread over agents. This is that same
work put into the C peer, everything else unchanged, to tell how much of pdesync's distance to
the C peer is the per-instance source (docs/benchmarks-log.md, 2026-12-22).

    PY c_lane_f.py check            # uniform lanes against the C peer: same sups within rounding
    PY c_lane_f.py bench [--rounds 6] [--pdesync BIN]
                                    # interleaved: C peer, this with uniform lanes, with random
                                    # phases [, pdesync check on, pdesync --random-phases]
Set-up: PEERS (default ../shared/peers beside the repository) holds c_peer.py and its
libcpeer.so (CPEER_LIB), CLANEF_LIB this folder's libclanef.so (./build.sh). Threads:
OMP_NUM_THREADS (the bench sets it to --threads, 2).
"""
import argparse, ctypes, json, os, subprocess, sys, time
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(os.path.dirname(HERE)))
PEERS = os.environ.get('PEERS') or os.path.join(os.path.dirname(REPO), 'shared', 'peers')
sys.path.insert(0, os.path.join(PEERS, 'c_peer'))
sys.path.insert(0, PEERS)
import c_peer  # noqa: E402
from _common import node_updates, paper_scenario  # noqa: E402

LIB = os.environ.get('CLANEF_LIB') or os.path.join(HERE, 'libclanef.so')
# the paper's f_i = A (c_i + sin(kappa_i x + 10 t + p_i)) (scenario.py)
F_C = np.array([-1.0, 1.2, 0.8, -1.0, 1.0])
F_KAPPA = np.array([1.0, 1.0, 1.0, 2.0, 2.0])
F_PHASE = np.array([0.0, np.pi / 2, 0.0, 0.0, np.pi / 2])
F_OMEGA = 10.0
_lib = None


def lib():
    global _lib
    if _lib is None:
        L = ctypes.CDLL(LIB)
        P, I = ctypes.c_void_p, ctypes.c_int
        for d, real in (('f32', ctypes.c_float), ('f64', ctypes.c_double)):
            for w in (32, 64):
                fn = getattr(L, f'sim_lane_f_{d}_w{w}')
                fn.restype = I
                fn.argtypes = [I, I, I, I] + [P] * 16 + [real] + [P] * 9 + [I, I, P, P, P, P, P, P]
        _lib = L
    return _lib


def simulate(sc, M=100, dt=1e-3, steps=200, B=64, dtype=np.float32, W=64, A=2.0, amp=None, ph=None):
    """The per-lane-f kernel: (sups dict, per-lane f input sups (B, N), spread (B,), wall s).
    sc: paper_scenario(A=A, ...) (its f is replaced by the per-lane one); amp, ph: per-instance
    amplitude and phase shift of f (default: A and 0 for every instance)."""
    dtype = np.dtype(dtype)
    fn = getattr(lib(), f"sim_lane_f_{'f32' if dtype == np.float32 else 'f64'}_w{W}")
    P, state, consts, cst = c_peer._prepare(sc, M, dt, B, dtype, None, W)
    N, C = P['N'], state[0].shape[0]
    amp = np.full(B, A) if amp is None else np.asarray(amp, float)
    ph = np.zeros(B) if ph is None else np.asarray(ph, float)
    pad = lambda a: np.concatenate([a, np.repeat(a[-1:], C * W - B)]) if C * W > B else a
    cast = lambda a: c_peer.aligned_copy(np.asarray(a, np.float64).astype(dtype), dtype)
    x = P['x']
    famp, fcph, fsph = (cast(pad(a).reshape(C, W)) for a in (amp, np.cos(ph), np.sin(ph)))
    Fc = cast(F_C[:N]); Sx = cast(np.sin(F_KAPPA[:N, None] * x[None, :]))
    Cx = cast(np.cos(F_KAPPA[:N, None] * x[None, :]))
    settle = c_peer.settle_step(dt, steps)
    t0 = time.perf_counter()
    t = np.arange(1, steps + 1) * dt
    R = np.ascontiguousarray(np.broadcast_to(sc['r'](t), (steps,)).astype(dtype))
    Q = np.ascontiguousarray(np.asarray(sc['q'](t)).T.astype(dtype))
    D0 = np.ascontiguousarray(np.asarray(sc['d0'](t)).T.astype(dtype))
    D1 = np.ascontiguousarray(np.asarray(sc['d1'](t)).T.astype(dtype))
    th = F_OMEGA * t[:, None] + F_PHASE[None, :N]
    CS = np.ascontiguousarray(np.stack([np.cos(th), np.sin(th)], -1).astype(dtype))
    sup = c_peer.aligned_zeros((C, 3 * N + 1, W), dtype); sett = c_peer.aligned_zeros((C, 3 * N + 1, W), dtype)
    inp = np.zeros((C, 4 * N + 1), dtype)
    finp = c_peer.aligned_zeros((C, N, W), dtype); fspr = c_peer.aligned_zeros((C, W), dtype)
    Q0 = np.ascontiguousarray(np.asarray(sc['q'](0.0), np.float64).astype(dtype))
    p = lambda a: c_peer._ptr(a, dtype)
    rc = fn(C, N, M, steps, *(p(a) for a in state), *(p(a) for a in (R, Q, D0, D1, CS, Fc, Sx, Cx,
            famp, fcph, fsph)), dtype.type(dt), *(p(a) for a in consts), p(cst), settle, 1, p(Q0),
            p(sup), p(sett), p(inp), p(finp), p(fspr))
    if rc != 0:
        raise MemoryError('c_lane_f: a thread could not allocate its scratch')
    lanes = lambda a: a.astype(np.float64).transpose(0, 2, 1).reshape(C * W, -1)[:B]
    sups = dict(track=lanes(sup[:, :N]), est=lanes(sup[:, N:2 * N]),
                closed_loop=lanes(sup[:, 2 * N:3 * N]),
                sync=sup[:, 3 * N].astype(np.float64).reshape(-1)[:B])
    f_sup = lanes(finp); f_spread = fspr.astype(np.float64).reshape(-1)[:B]
    wall = time.perf_counter() - t0
    return sups, f_sup, f_spread, wall


def check():
    """Uniform lanes: the same sups as the C peer (its shared table) within rounding, and the
    per-lane f sups equal to max_j |f_i| on the grid over the run (computed here in f64)."""
    sc = paper_scenario(A=2, A0=3, A1=3)
    M, dt, steps, B = 100, 1e-3, 400, 128
    ok = True
    for dtype, tol in ((np.float64, 1e-12), (np.float32, 2e-5)):
        mine, f_sup, f_spread, _ = simulate(sc, M, dt, steps, B, dtype)
        ref = c_peer.metrics(sc, M, dt, steps * dt, B, dtype, observe_t0=True)
        x = np.linspace(0, 1, M + 1)
        F = np.stack([sc['f'](x, (n + 1) * dt) for n in range(steps)])       # (S, N, M+1)
        want_f = np.abs(F).max(axis=(0, 2)); want_spread = (F.max(1) - F.min(1)).max()
        for k in ('track', 'est', 'closed_loop', 'sync'):
            rel = np.max(np.abs(mine[k] - ref[k]) / np.maximum(np.abs(ref[k]), 1e-30))
            print(f"{np.dtype(dtype).name} {k:12s} max rel diff {rel:.2e} (tolerance {tol:g})")
            ok &= rel <= tol
        rf = np.max(np.abs(f_sup - want_f[None, :]) / want_f[None, :])
        rs = np.max(np.abs(f_spread - want_spread) / want_spread)
        print(f"{np.dtype(dtype).name} f sup rel diff {rf:.2e}, spread rel diff {rs:.2e}")
        ok &= rf <= 10 * tol and rs <= 10 * tol
    print('ok' if ok else 'FAILED')
    return ok


def best_rate(f, B, steps, reps=3):
    f()  # warm-up
    return node_updates(B, 5, 100, steps) / min(f() for _ in range(reps))


def bench(rounds, B, threads, pdesync):
    os.environ['OMP_NUM_THREADS'] = str(threads)
    sc = paper_scenario(A=2, A0=3, A1=3)
    steps, rng = 200, np.random.default_rng(0)
    phases = rng.uniform(0, 2 * np.pi, B)
    out = []
    for r in range(rounds):
        for name in ('f32', 'f64'):
            dtype = np.float32 if name == 'f32' else np.float64
            slots = [('c_peer', lambda: c_peer.simulate(sc, 100, 1e-3, steps, B, dtype)[2]),
                     ('c_lane_f', lambda: simulate(sc, 100, 1e-3, steps, B, dtype)[3]),
                     ('c_lane_f_random_phases',
                      lambda: simulate(sc, 100, 1e-3, steps, B, dtype, ph=phases)[3])]
            if pdesync:
                for extra, label in (([], 'pdesync'), (['--random-phases'], 'pdesync_random_phases')):
                    cmd = [pdesync, 'bench', '--backend', 'cpu', '--precision', name, '--batch', str(B),
                           '--t-end', '0.2', '--repeat', '3', '--A', '2', '--A0', '3', '--A1', '3',
                           '--threads', str(threads), '--json'] + extra
                    slots.append((label, cmd))
            if r % 2:
                slots.reverse()
            for label, what in slots:
                if isinstance(what, list):
                    d = json.loads(subprocess.run(what, capture_output=True, text=True, check=True).stdout)
                    rate = d['node_updates_per_s']
                else:
                    rate = best_rate(what, B, steps)
                out.append(dict(round=r, precision=name, peer=label, node_updates_per_s=rate))
                print(f"round {r} {name} {label:24s} {rate / 1e9:.3f}e9", flush=True)
    return out


if __name__ == '__main__':
    ap = argparse.ArgumentParser()
    ap.add_argument('what', choices=('check', 'bench'))
    ap.add_argument('--rounds', type=int, default=6)
    ap.add_argument('--B', type=int, default=4096)
    ap.add_argument('--threads', type=int, default=2)
    ap.add_argument('--pdesync', default=None)
    ap.add_argument('--out', default=None)
    a = ap.parse_args()
    if a.what == 'check':
        sys.exit(0 if check() else 1)
    res = bench(a.rounds, a.B, a.threads, a.pdesync)
    if a.out:
        json.dump(dict(date=time.strftime('%Y-%m-%d %H:%M'), B=a.B, threads=a.threads,
                       cpu=open('/proc/cpuinfo').read().split('model name')[1].split('\n')[0].strip(': '),
                       results=res), open(a.out, 'w'), indent=1)
