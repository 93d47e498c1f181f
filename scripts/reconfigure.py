"""Run a scenario in which the robot changes shape: latches, power loss, re-discovery and a
gait switch on one clock. Same options as `conro-mj reconfigure`.

    python scripts/reconfigure.py quadruped-drops-leg [--json] [--record PATH | --no-record]
"""

import sys

from conro_mj import cli

if __name__ == "__main__":
    sys.exit(cli.main(["reconfigure", *sys.argv[1:]]))
