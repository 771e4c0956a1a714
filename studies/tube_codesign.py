#!/usr/bin/env python
"""The 'tube-codesign' study: `python studies/tube_codesign.py [--quick] [--workers N] [--scheduler ADDRESS] [--out DIR]`.

A thin script over `workbench study tube-codesign` (the study itself is `workbench.studies.tube_codesign`);
it writes the sweep table, summary.csv and the figures to <out>/tube-codesign[-quick]/.
"""

import sys

from workbench.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "tube-codesign", *sys.argv[1:]]))
