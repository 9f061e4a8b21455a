#!/usr/bin/env python3
"""The board's reaction time, in instructions, from an instruction trace.

Run the paper's case with C1 on the board, one trace line per instruction:

    rule-station sim examples/rule_city/task.re --qemu C1 --qemu-arg=-singlestep \
        --qemu-arg=-d --qemu-arg=exec,nochain --qemu-arg=-D --qemu-arg=exec.log
    python3 firmware/reaction.py exec.log firmware/target/thumbv7em-none-eabihf/release/rule-board

It counts the instructions between the firmware's markers (main.rs:
mark_sensed, a pass begins with a sensor interrupt queued; mark_drive, the
executor commands the drive; mark_uart, the pass's frames start down the
UART) over every pass in which a sensor interrupt led to a drive command.
"""
import sys, re, subprocess, statistics
elf = sys.argv[2]
syms = {}
for l in subprocess.run(["nm", "-C", elf], capture_output=True, text=True).stdout.splitlines():
    p = l.split(maxsplit=2)
    if len(p) == 3 and "mark_" in p[2]:
        syms[p[2].split("::")[-1]] = int(p[0], 16) & ~1
sensed, drive, uart = syms["mark_sensed"], syms["mark_drive"], syms["mark_uart"]
n = 0; t_s = None; t_d = None; react = []; link = []; whole = []
for line in open(sys.argv[1], errors="replace"):
    if not line.startswith("Trace"):
        continue
    pc = int(line.split("[", 1)[1].split("/")[1], 16)
    n += 1
    if pc == sensed:
        t_s, t_d = n, None
    elif pc == drive and t_s is not None and t_d is None:
        t_d = n
        react.append(n - t_s)
    elif pc == uart and t_s is not None:
        if t_d is not None:
            link.append(n - t_d)
            whole.append(n - t_s)
        t_s = None
print("instructions traced:", n)
for name, xs in (("sensor pass start -> drive command", react), ("drive command -> first UART byte", link), ("sensor pass start -> first UART byte", whole)):
    xs.sort()
    print(f"{name}: {len(xs)} reactions, min {xs[0]}, median {statistics.median(xs)}, max {xs[-1]}")
