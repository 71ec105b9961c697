import sys

from surfanim.cli import main

sys.exit(main())
