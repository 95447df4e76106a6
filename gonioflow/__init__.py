"""gonioflow: electrogoniometer recordings to safe, validated rehabilitation-robot references.

The stages are subpackages: ``gonioflow.ingest``, ``gonioflow.calibrate``,
``gonioflow.filters``, ``gonioflow.trajectories``, ``gonioflow.replay`` and ``gonioflow.sim``.
Shared data types live in :mod:`gonioflow.recording`; refusals are
:class:`gonioflow.errors.InputError`.
"""

__version__ = "0.1.0"
