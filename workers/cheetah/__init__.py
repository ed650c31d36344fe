"""The EPFL Cheetah quadruped of seed report 001: its model loader, the Hopf CPG and the ``cheetah.run`` task."""
