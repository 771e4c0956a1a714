#!/usr/bin/env python
"""The 'conservatism' study: `python studies/conservatism.py [--quick] [--workers N] [--scheduler ADDRESS] [--out DIR]`.

A thin script over `workbench study conservatism` (the study itself is `workbench.studies.conservatism`);
it writes the sweep table, summary.csv and the figures to <out>/conservatism[-quick]/.
"""

import sys

from workbench.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "conservatism", *sys.argv[1:]]))
