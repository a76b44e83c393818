"""``python -m posture_gym``: the same as the ``posture-gym`` command."""

import sys

from posture_gym.cli import main

sys.exit(main())
