"""Where the desired trajectory comes from.

- ``recorded``: ``RecordedReference``, rebuilt from a recorded drive as the paper does (``recorded_math``);
- ``planner``: ``SpeedPlanner``, the real-time reference from the track and the limits it hears;
- ``beacons``: ``Beacons``, the road-side speed-limit beacons of a track file;
- ``driver``: ``ReferenceDriver``, the driver that records the drives (``driver_math``);
- ``track``: track files (``load_track``) and the level-1 test track (pure geometry).
"""
