"""The `rotorjax` command line: `_main` (the parser, `main` and the solve commands),
`_structure` (continuation and basins), `_options` (what they share)."""

from ._main import build_parser as build_parser
from ._main import main as main
from ._main import run as run
