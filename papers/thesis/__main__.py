"""``python -m papers.thesis FIG --output DIR [--quick] [--jobs N] [--scheduler ADDRESS]``."""

import sys

from ._runner import main

if __name__ == "__main__":
    sys.exit(main())
