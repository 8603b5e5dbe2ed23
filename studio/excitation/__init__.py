"""Excitations: recorded ground motions, their scaling, and synthetic table motions.

The package :mod:`studio.excitation` holds what shakes the structure: a recorded or synthetic
table (ground) acceleration, the transformations a shaking-table test applies to it, and the
check that a shaker can play it. Everything is SI: time in s, acceleration in m/s^2, velocity
in m/s, displacement in m. Records are stored in g in PEER NGA ``.AT2`` files and converted with
:data:`G_ACC` on reading.

Every public name is importable from the package itself (``from studio.excitation import
load_record``); the modules below say where each one lives.

Modules
-------
motion
    :class:`GroundMotion`, the constant :data:`G_ACC` (and its alias :data:`G`).
at2
    :func:`read_at2`, the PEER NGA ``.AT2`` reader.
records
    :func:`load_record`, :func:`packaged_records`: the records shipped as package data.
synthetic
    :func:`chirp`, :func:`kanai_tajimi`, :func:`suite`: generated table motions.
shaker
    :class:`ShakerLimits`, :class:`ShakerCheck`, :func:`check_shaker`.

Contents
--------
GroundMotion
    An immutable, uniformly sampled table (ground) acceleration with scaling, time scaling,
    resampling, padding and the table velocity/displacement a shaker would have to play.
G_ACC, G
    The acceleration of gravity [m/s^2 per g], 9.81 as in the paper.
read_at2, load_record, packaged_records
    The PEER NGA ``.AT2`` reader and the two records shipped as package data.
chirp
    A linear frequency sweep with varying amplitude, for identification tests.
kanai_tajimi, suite
    Clough-Penzien filtered white noise with a time envelope, seeded and reproducible.
ShakerLimits, ShakerCheck, check_shaker
    Whether a shaking table can play a motion (stroke, velocity and acceleration limits).
"""

from studio.excitation.at2 import read_at2
from studio.excitation.motion import G, G_ACC, GroundMotion
from studio.excitation.records import load_record, packaged_records
from studio.excitation.shaker import ShakerCheck, ShakerLimits, check_shaker
from studio.excitation.synthetic import chirp, kanai_tajimi, suite

__all__ = [
    "G",
    "G_ACC",
    "GroundMotion",
    "ShakerCheck",
    "ShakerLimits",
    "check_shaker",
    "chirp",
    "kanai_tajimi",
    "load_record",
    "packaged_records",
    "read_at2",
    "suite",
]
