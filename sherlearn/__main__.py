import sys

from sherlearn.cli import main

sys.exit(main())
