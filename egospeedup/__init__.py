"""egospeedup: transfer phase-wise human manipulation tempo to robot demonstrations.

The method is EgoSpeedUp (Oh, Domae and Yagi). The pure equations live in
:mod:`egospeedup.tempo` and :mod:`egospeedup.retime`; file formats in
:mod:`egospeedup.episodes` and :mod:`egospeedup.phases`; the command line in
:mod:`egospeedup.cli`.
"""

__version__ = "0.1.0"
