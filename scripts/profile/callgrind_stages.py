#!/usr/bin/env python3
"""Instructions of the CPU kernel by stage of the step, exactly, from a callgrind run.

The step's stages are inlined into one `chunk_avx2`, so callgrind's per-function report cannot
tell them apart, and the stage probe (`cargo bench --features probes --bench stages`) gives
their times but not their instructions. This maps every instruction address of `chunk_avx2`
through `addr2line -i -f` (all inlined frames, with their functions) and charges it to the
stage it is inlined under: the frame just inside `Chunk::step` (forward_dirichlet_robin,
backward_dirichlet_robin, observer, controls, combine_and_observe, eval_signals), else the one
just inside `run_chunk` (the theorem check's `observe`, `absorb`, `non_finite_lane`, step 0's
stages, the set-up). Given the lane-steps the run computed, it prints instructions per
lane-step and per node-update; divided by the stage probe's ns (and the clock), those give each
stage's instructions per cycle.

    valgrind --tool=callgrind --dump-instr=yes --callgrind-out-file=cg.out \\
        target/release/pdesync bench --backend cpu --precision f32 --batch 512 --t-end 0.2 \\
        --repeat 1 --A 2 --A0 3 --A1 3 --threads 1 --json > /dev/null
    python3 scripts/profile/callgrind_stages.py cg.out target/release/pdesync [LANE_STEPS [NODE_UPDATES]]

LANE_STEPS: the lane-steps the run computed, padding lanes included (for the run above: the
warm-up's one chunk of 64 lanes and the batch's eight, 200 steps each: 9 * 64 * 200 = 115200).
NODE_UPDATES: per lane-step, (3N + 1) M (default 1600: N = 5, M = 100).
docs/benchmarks-log.md, 2026-12-22, "where each stage stands against this machine's limits".
"""
import collections
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from callgrind_lines import costs, kernel_frames  # noqa: E402

LENGTH = re.compile(r'\d+')


def short(symbol):
    """The last identifier of a legacy-mangled Rust symbol (`_ZN..4step17h..E` -> step; its
    path is a sequence of length-prefixed identifiers, the last one the hash)."""
    if not symbol.startswith('_ZN'):
        return symbol[:40]
    parts, at = [], 3
    while at < len(symbol) and symbol[at] != 'E':
        m = LENGTH.match(symbol, at)
        if not m:
            break
        n = int(m.group())
        parts.append(symbol[m.end():m.end() + n])
        at = m.end() + n
    names = [x for x in parts if not re.fullmatch(r'h[0-9a-f]{16}', x)]
    return names[-1] if names else symbol[:40]


def main():
    path, binary = sys.argv[1], sys.argv[2]
    lane_steps = int(sys.argv[3]) if len(sys.argv) > 3 else None
    node_updates = int(sys.argv[4]) if len(sys.argv) > 4 else 1600
    cost = costs(path)
    total = sum(cost.values())
    stage = collections.Counter()
    for a, lines in kernel_frames(cost, binary, functions=True):
        functions = [short(f) for f in lines[0::2]]  # innermost first
        tag = 'chunk_avx2'
        for outer in ('step', 'run_chunk'):
            if outer in functions:
                at = functions.index(outer)
                tag = (outer + ' > ' + functions[at - 1]) if at > 0 else outer
                break
        stage[tag] += cost[a]
    inside = sum(stage.values())
    print(f'all {total} instructions; chunk_avx2 {inside} ({inside / total * 100:.1f} %)')
    for k, v in stage.most_common(20):
        per = (f'  {v / lane_steps:8.0f} per lane-step'
               f'  {v / lane_steps / node_updates:5.2f} per node-update') if lane_steps else ''
        print(f'{v / total * 100:6.2f} % {v:>12} {k}{per}')


if __name__ == '__main__':
    main()
