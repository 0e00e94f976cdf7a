#!/usr/bin/env python3
"""Instructions of the CPU kernel's hot function, by source line through the inlining.

callgrind counts instructions exactly (no timer noise), but the kernel and the theorem check are
inlined into one `chunk_avx2`, so its own per-function report says little. This reads a
callgrind file written with --dump-instr=yes, maps every instruction address of `chunk_avx2`
through addr2line -i (all inlined frames), and sums the theorem check's instructions by the
outermost `lane_check/mod.rs` line they come from (the input sups' fill is inlined under its call) (`LaneCheck::observe`'s statements); with
WANT, the instructions under that line by their innermost frames.

    valgrind --tool=callgrind --dump-instr=yes --callgrind-out-file=cg.out \\
        target/release/pdesync bench --backend cpu --precision f32 --batch 512 --t-end 0.2 \\
        --repeat 1 --A 2 --A0 3 --A1 3 --threads 1 --random-phases --json > /dev/null
    python3 scripts/profile/callgrind_lines.py cg.out target/release/pdesync [WANT]

WANT: a frame such as backend/cpu/lane_check/mod.rs:585. Valgrind runs the binary unrelocated
(its addresses are the ELF's), which this assumes. docs/benchmarks-log.md, 2026-12-22.
"""
import collections
import subprocess
import sys


def costs(path):
    """Instruction counts per address (self cost; a call's inclusive cost line is skipped)."""
    cost = collections.Counter()
    addr = line = 0
    after_calls = False
    for raw in open(path):
        l = raw.rstrip('\n')
        if not l or l[0] == '#':
            continue
        if l[0].isalpha():
            after_calls = l.startswith('calls=')
            continue
        p = l.split()

        def pos(tok, cur):
            if tok == '*':
                return cur
            if tok[0] in '+-':
                return cur + int(tok, 0)
            return int(tok, 0)

        addr = pos(p[0], addr)
        if len(p) > 2:
            line = pos(p[1], line)
        if after_calls:
            after_calls = False
            continue
        cost[addr] += int(p[2]) if len(p) > 2 else 0
    return cost


def kernel_frames(cost, binary, functions=False):
    """(address, its addr2line -i lines: innermost frame first) for every instruction address of
    `chunk_avx2` in `cost`; with `functions`, each frame is a function name line and then its
    file:line (addr2line -f), else its file:line only."""
    syms = []
    for l in subprocess.run(['nm', '-n', binary], capture_output=True, text=True).stdout.split('\n'):
        x = l.split()
        if len(x) == 3 and x[1] in 'tT':
            syms.append((int(x[0], 16), x[2]))
    ranges = [(a, syms[k + 1][0]) for k, (a, name) in enumerate(syms[:-1]) if 'chunk_avx2' in name]
    addrs = [a for a in cost if any(lo <= a < hi for lo, hi in ranges)]
    flags = ['-i', '-f', '-a'] if functions else ['-i', '-a']
    out = subprocess.run(['addr2line', *flags, '-e', binary], input='\n'.join(map(hex, addrs)),
                         capture_output=True, text=True).stdout
    for block in out.split('\n0x'):
        lines = block.strip().split('\n')
        yield int(lines[0].replace('0x', ''), 16), lines[1:]


def main():
    path, binary = sys.argv[1], sys.argv[2]
    want = sys.argv[3] if len(sys.argv) > 3 else None
    cost = costs(path)
    total = sum(cost.values())
    by_line, under = collections.Counter(), collections.Counter()
    check = 0
    for a, lines in kernel_frames(cost, binary):
        frames = [x.split('/src/')[-1].split(' ')[0] for x in lines]
        ours = [f for f in frames if 'lane_check' in f]
        if not ours:
            continue
        check += cost[a]
        outer = [f for f in frames if 'lane_check/mod.rs' in f]
        by_line[outer[-1] if outer else ours[0]] += cost[a]
        if want and want in frames:
            under[' < '.join(frames[:frames.index(want)])[:150]] += cost[a]
    print(f'all {total} instructions; the theorem check {check} ({check / total * 100:.2f} %)')
    for k, v in by_line.most_common(25):
        print(f'{v / total * 100:6.2f} % {v:>12} {k}')
    if want:
        print(f'== under {want}')
        for k, v in under.most_common(25):
            print(f'{v:>12} {k}')


if __name__ == '__main__':
    main()
