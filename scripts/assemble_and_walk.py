"""The main command: build a Conro robot, settle it, sense its IR links, discover and identify
its configuration, and walk it with the catalog gait. Same options as `conro-mj walk`.

    python scripts/assemble_and_walk.py quadruped [--seconds 20] [--json]
"""

import sys

from conro_mj import cli

if __name__ == "__main__":
    sys.exit(cli.main(["walk", *sys.argv[1:]]))
