"""`python -m anglestate.bench [--quick] [--output FILE.json] [--only GROUPS]`."""

import sys

from .suite import main

sys.exit(main())
