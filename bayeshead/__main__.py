import sys

from bayeshead.cli import main

sys.exit(main())
