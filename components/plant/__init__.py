"""Vehicle plants with the same ports: ``Command`` in, ``VehicleState`` (ground truth) out.

- ``vehicle``: ``Vehicle10DoF``, the paper's 10-DoF car (level 1); its equations in ``vehicle_math``;
- ``multibody``: ``VehicleMB``, the CommonRoad multi-body car (level 2); ``multibody_math``.
"""
