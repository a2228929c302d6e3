import sys

from mpeg4face.pipeline.cli import main

sys.exit(main())
