"""``python -m workbench`` runs the command-line interface of the checkout it is started from."""

import sys

from .cli import main

sys.exit(main())
