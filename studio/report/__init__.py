"""Presentation below the paper: names for controllers and metrics, the intensity measures and
response spectra of ground motions, matplotlib figures an engineer reads, a self-contained HTML
page, and the one progress display of long commands.

Nothing here knows the paper: :mod:`studio.paper` and :mod:`studio.study` build their reports
from these parts.
"""
