# The virtual Nanonis controller: its TCP programming interface on 127.0.0.1, coupled to the simulated junction.
#
# Start it by hand on the port of this file:
#     python -m drivers.virtual_nanonis --port 6501
# (--port 0 takes a free port and prints it; in Python, `VirtualNanonis().start()` and
# `load_station(path).with_controller(port=controller.port)`).
#
# The limits are those of the simulated microscope, in metres from the origin; the slew is faster than
# at a real microscope so that a whole lift takes seconds.
controller:
  driver: nanonis
  host: 127.0.0.1
  port: 6501
  timeout_ms: 1000

axes:
  x: {min_metres: -5.0e-9, max_metres: 5.0e-9, max_step_metres: 3.0e-11, max_slew_metres_per_s: 1.0e-7}
  y: {min_metres: -5.0e-9, max_metres: 5.0e-9, max_step_metres: 3.0e-11, max_slew_metres_per_s: 1.0e-7}
  z: {min_metres: -2.5e-10, max_metres: 2.0e-9, max_step_metres: 1.0e-11, max_slew_metres_per_s: 1.0e-7}
