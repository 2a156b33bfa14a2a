import sys

from avtl.cli import main

sys.exit(main())
