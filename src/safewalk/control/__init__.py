"""The walking controller: a composer of stages (``walking``), their wiring (``factory``) and the
per-tick record its observers read (``record``)."""
