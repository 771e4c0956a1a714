#!/usr/bin/env python
"""The 'delay-bound' study: `python studies/delay_bound.py [--quick] [--workers N] [--scheduler ADDRESS] [--out DIR]`.

A thin script over `workbench study delay-bound` (the study itself is `workbench.studies.delay_bound`);
it writes the sweep table, summary.csv and the figures to <out>/delay-bound[-quick]/.
"""

import sys

from workbench.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "delay-bound", *sys.argv[1:]]))
