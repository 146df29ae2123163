import sys

from mpic.cli import main

sys.exit(main())
