#!/usr/bin/env python
"""The 'disturbance-model' study: `python studies/disturbance_model.py [--quick] [--workers N] [--scheduler ADDRESS] [--out DIR]`.

A thin script over `workbench study disturbance-model` (the study itself is `workbench.studies.disturbance_model`);
it writes the sweep table, summary.csv and the figures to <out>/disturbance-model[-quick]/.
"""

import sys

from workbench.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", "disturbance-model", *sys.argv[1:]]))
