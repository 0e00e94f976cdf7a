#!/usr/bin/env python3
"""The hottest loops of a callgrind run, with what in them is not arithmetic.

Every instruction of a loop body runs the same number of times, so the addresses that share
an execution count are taken as one loop (a heuristic: two loops with the same trip count
merge). For each of the TOP largest (count x instructions), this prints its share of all
instructions, its trip count and length, and in its body: conditional jumps to far addresses
(bounds checks' and expects' panic paths), loads of constants relative to %rip (a constant
reloaded each iteration: every register taken) and stack accesses (spills), with the source
lines of its first instruction (addr2line -i).

    valgrind --tool=callgrind --dump-instr=yes --callgrind-out-file=cg.out \\
        target/release/pdesync bench --backend cpu --precision f32 --batch 512 --t-end 0.2 \\
        --repeat 1 --A 2 --A0 3 --A1 3 --threads 1 --json > /dev/null
    python3 scripts/profile/callgrind_loops.py cg.out target/release/pdesync [TOP]

Then `objdump -d --start-address=...` on a loop's first address shows it. docs/benchmarks-log.md,
2026-12-22 ("bounds checks").
"""
import collections
import os
import re
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from callgrind_lines import costs  # noqa: E402


def main():
    path, binary = sys.argv[1], sys.argv[2]
    top = int(sys.argv[3]) if len(sys.argv) > 3 else 12
    cost = costs(path)
    total = sum(cost.values())
    by_count = collections.defaultdict(list)
    for a, c in cost.items():
        if c > 0:
            by_count[c].append(a)
    loops = sorted(((c * len(v), c, sorted(v)) for c, v in by_count.items()), reverse=True)[:top]
    jump = re.compile(r'\tj(a|ae|b|be)\s+([0-9a-f]+)')
    for size, count, addrs in loops:
        lo, hi = addrs[0], addrs[-1]
        body = set(addrs)
        dis = subprocess.run(['objdump', '-d', '--no-show-raw-insn', f'--start-address={lo}',
                              f'--stop-address={hi + 16}', binary],
                             capture_output=True, text=True).stdout
        ins = [l for l in dis.split('\n') if re.match(r'\s+[0-9a-f]+:\t', l)]
        ins = [l for l in ins if int(l.split(':')[0], 16) in body]
        far = sum(1 for l in ins if (m := jump.search(l)) and abs(int(m.group(2), 16) - lo) > 0x8000)
        rip = sum(1 for l in ins if '(%rip)' in l)
        stack = sum(1 for l in ins if '(%rsp)' in l)
        src = subprocess.run(['addr2line', '-i', '-e', binary, hex(lo)],
                             capture_output=True, text=True).stdout.split('\n')
        src = [s.split('/src/')[-1] for s in src if 'backend' in s][:2]
        print(f'{size / total * 100:5.1f} % {count:>9} x {len(addrs):>3} at {lo:#x}: '
              f'far jumps {far}, rip loads {rip}, stack {stack}  {" < ".join(src)}')


if __name__ == '__main__':
    main()
