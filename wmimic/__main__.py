import sys

from wmimic.cli import main

sys.exit(main())
