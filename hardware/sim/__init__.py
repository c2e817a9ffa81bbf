"""The kinematic simulator: a wheeled snake on a virtual floor (DESIGN §7).

* :mod:`.simulator` — :class:`SimBackend`, the :class:`hardware.backend.Backend` of the sim.
* :mod:`.field` — field files (``load_field("A")``), :mod:`.fields` holds the shipped ones.
* :mod:`.geometry` — obstacles, motion, :class:`World` / :class:`Snapshot` and distances.
* :mod:`.raycast` — vectorised ray casting (link sensors, laser fan) and its loop baseline.
* :mod:`.sensors` — simulated link range sensors and head laser.
* :mod:`.truth` — ground truth (clearance, collisions) for analysis only.
* :mod:`.autopilot` — pure pursuit of the field's path.
"""
