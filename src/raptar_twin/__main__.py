import sys

from raptar_twin.cli import main

sys.exit(main())
