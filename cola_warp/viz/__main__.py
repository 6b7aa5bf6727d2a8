"""`python -m cola_warp.viz`: stream (or save) a rollout of the carry env to Rerun."""

import sys

from cola_warp.viz.cli import main

if __name__ == "__main__":
    sys.exit(main())
