"""The walking controller: a composer of stages and the record its observers read.

``walking`` schedules the stages, ``factory`` wires them for a scenario and a method, ``record``
holds the per-tick record.
"""
