"""``python -m posture_gym.cli``: the same as the ``posture-gym`` command."""

import sys

from posture_gym.cli import main

if __name__ == "__main__":  # importing it (Sphinx, pkgutil) runs nothing
    sys.exit(main())
