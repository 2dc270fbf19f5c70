import sys

from robopercept.cli.main import main

sys.exit(main())
