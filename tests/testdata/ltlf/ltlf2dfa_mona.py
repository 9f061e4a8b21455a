#!/usr/bin/env python3
"""Translates each formula of a file (one per line, `#` comments) with the
ltlf2dfa package (over MONA) and prints MONA's DFA for it, the blocks
separated by a line `=== <line number>`. The test tests/tests/ltlf_mona.rs
reads the output; nothing of the project is imported here."""
import sys

from ltlf2dfa.parser.ltlf import LTLfParser

parser = LTLfParser()
with open(sys.argv[1], encoding="utf-8") as f:
    for number, line in enumerate(f, 1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        print(f"=== {number}")
        print(parser(text).to_dfa(mona_dfa_out=True))
