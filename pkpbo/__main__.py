import sys

from pkpbo.cli import main

sys.exit(main())
