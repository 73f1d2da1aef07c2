"""Rerun visualisation of the twin: bag replay, blueprint and the live bridge.

``blueprint``  entity paths, reference speeds of the scenario, the Rerun blueprint
``replay``     bag -> Rerun recording (``sommer-twin replay``), :class:`TwinLogger`
``bridge``     :class:`RerunBridge`: the same views live from a running twin
"""
