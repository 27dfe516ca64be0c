# nanofab station file: a microscope run by a Nanonis SPM controller (SPECS), through its TCP programming interface.
#
# `nanofab lift --station station.yaml --tip D` and `nanofab calibrate --station station.yaml` read it.
# Every field is checked before anything is sent; a problem is reported as `FILE: FIELD: reason`, one line
# each, all of them at once.
#
# The controller is the whole station: it moves the tip (Follow Me for X and Y, the Z position with the Z
# controller off) and reads the tunnelling current (Current.Get). No voltage source, DMM or amplifier.
#
# Before a run, on the controller: enable the TCP Programming Interface (the controller software's
# settings; ports 6501-6504 by default), bond the molecule to the tip, and switch the Z controller off
# with the tip there. nanofab reads X, Y and Z at start: that is the origin, and every limit below is
# relative to it. It refuses to start while the Z controller is on, and never switches it on or off.

controller:
  driver: nanonis
  host: 192.168.10.5            # the computer running the Nanonis software
  port: 6501                    # optional, default 6501: a port of its TCP Programming Interface
  timeout_ms: 2000              # optional, default 2000 (1 to 60000): a reply later than this is an error

axes:
  # Per axis, in metres from the origin (the field names follow the controller's unit, drivers/units.py).
  # The safety envelope enforces them on every move:
  #   min_metres, max_metres   no position outside [min, max] from the origin is ever sent (must include 0)
  #   max_step_metres          the largest change one command may make; longer moves are made in steps ...
  #   max_slew_metres_per_s    ... at no more than this speed, within a move and across moves. The Follow Me
  #                            speed is set to the lower of x's and y's at connect, and set back at the end.
  #                            One step at this speed must take less than half of timeout_ms, and a move
  #                            across the whole range at most 120 s
  #   settle_s                 optional, default 0, at most 10: wait after a move before reading the current
  # An action of the agent is 0.1 Å up in z, with or without 0.3 Å in x or y: steps of 0.3 Å and 0.1 Å
  # make each action one command per axis.
  x:
    min_metres: -5.0e-9         # +-50 Å: more than an episode's 140 lateral steps can reach
    max_metres: 5.0e-9
    max_step_metres: 3.0e-11    # 0.3 Å
    max_slew_metres_per_s: 2.0e-9   # 20 Å/s
  y:
    min_metres: -5.0e-9
    max_metres: 5.0e-9
    max_step_metres: 3.0e-11
    max_slew_metres_per_s: 2.0e-9
  z:
    min_metres: -2.5e-10        # the tip may barely approach below the bonding height ...
    max_metres: 2.0e-9          # ... and retract 20 Å
    max_step_metres: 1.0e-11    # 0.1 Å
    max_slew_metres_per_s: 5.0e-10  # 5 Å/s
