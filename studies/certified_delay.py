#!/usr/bin/env python
"""The 'certified-delay' study: `python studies/certified_delay.py [--quick] [--workers N] [--scheduler ADDRESS] [--out DIR]`.

A thin script over `workbench study certified-delay` (the study itself is `workbench.studies.certified_delay`);
it writes the sweep table, summary.csv and the figures to <out>/certified-delay[-quick]/.
"""

import sys

from workbench.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "certified-delay", *sys.argv[1:]]))
