"""The Aldebaran Nao: the signal-based walk of seed 000 (``walk``), its beacon behaviour (``behaviour``) and the
``nao.beacon_walk`` task (``task``)."""
