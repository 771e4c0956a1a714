#!/usr/bin/env python
"""The 'monte-carlo' study: `python studies/monte_carlo.py [--quick] [--workers N] [--scheduler ADDRESS] [--out DIR]`.

A thin script over `workbench study monte-carlo` (the study itself is `workbench.studies.monte_carlo`);
it writes the sweep table, summary.csv and the figures to <out>/monte-carlo[-quick]/.
"""

import sys

from workbench.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "monte-carlo", *sys.argv[1:]]))
