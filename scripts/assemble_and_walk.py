"""The main command: build a Conro robot, settle it, and (as the pipeline grows) sense,
discover, identify and walk it. Usage: python scripts/assemble_and_walk.py quadruped
"""

import sys

from conro_mj.main import main

if __name__ == "__main__":
    sys.exit(main())
