import sys

from artimo.cli import main

sys.exit(main())
