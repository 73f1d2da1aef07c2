# The rig's names as the capture detector and the supervisor need them (launch/machine.launch.py
# remaps:=...): the twin's name on the left, the rig's on the right -- the same direction as
# `sommer-twin fit --remap` and `sommer-twin detect --remap`.  These are the names of the rig that
# recorded bags/rig_second_kind.
topics:
  motor/state: /rig/drive/joint_states       # joints armature (effort: terminal voltage V; velocity: current A), shaft
  rotor/state: /rig/rotor/joint_states       # the spin joints (velocity rad/s)
  rotor/whirl: /rig/rotor/proximity          # the whirl coordinates (position m or rad)
  motor/voltage_cmd: /rig/drive/voltage_cmd  # the drive's command topic (std_msgs/Float64, V)
joints: {}                                   # e.g. armature: drive_winding, spin: rotor_encoder
