"""``python -m crl_sb3`` runs the ``crl-sb3`` command line."""

import sys

from crl_sb3.cli import main

sys.exit(main())
