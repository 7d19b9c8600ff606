"""The MAVLink side of `flocking`: room/vehicle frames, simulated ArduCopter-compatible
vehicles and the ground station's link.

pymavlink (the ``mavlink`` extra) is imported only inside this package, through
:mod:`flocking.gcs.mav`, which selects MAVLink 2 before the first import.
"""
