"""Capture detection and supervisory escape control, without ROS.

``reference``   the vibration-free twin of the drive (what the speed would be)
``detector``    :class:`CaptureDetector`: state, kind, zone and evidence, per control period
``plant``       the monolithic kernel stepped a control period at a time (ROS-free runs)
"""
