"""The `wdopt` command: one module per verb, argument parsing in :mod:`._parser`.

Parsing imports nothing heavy; each verb imports JAX, OpenCV or numpy inside its handler, so
``wdopt --help`` answers at once. Every sub-command validates its input at the edge: a bad rig
file or argument prints one clear ``wdopt: error: ...`` line naming what was wrong and exits with
status 2; nothing half-written is left.
"""

from ._main import main as main
from ._parser import build_parser as build_parser
