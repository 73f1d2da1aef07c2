"""rclpy plumbing shared by every node and tool (derived from :mod:`sommer_twin.interface`).

``topics``       rclpy QoS profiles, message classes, publishers and subscriptions of the specs
``params``       declaring parameters; the scenario as node parameters (rclpy or a params file)
``session``      an rclpy context with SIGINT/SIGTERM handling, and ``node_main`` for executables
``diagnostics``  diagnostic_msgs/DiagnosticArray builder
"""
