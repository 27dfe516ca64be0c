# The virtual lab: the preset instruments emulated on 127.0.0.1, coupled to the simulated junction.
#
# Start it by hand with the ports of this file:
#     python -m drivers.virtual_lab --port 5025
# It serves the instruments below on consecutive ports in the order they are listed (piezo_xy 5025,
# piezo_z 5026, dmm 5027) and the SR570 on the next one (5028), and prints the addresses. With
# another --port (or --port 0, free ports), use the addresses it prints, or in Python
# `VirtualLab(load_station(path)).start().station`, which is this station at the lab's actual ports.
#
# The limits are those of the simulated microscope; the slew is faster than at a real microscope so
# that a whole lift takes seconds.
visa_backend: "@py"

instruments:
  piezo_xy:
    driver: keysight_b2900
    address: "TCPIP::127.0.0.1::5025::SOCKET"
    expected_idn: "B2962A"
    timeout_ms: 1000
  piezo_z:
    driver: keysight_b2900
    address: "TCPIP::127.0.0.1::5026::SOCKET"
    expected_idn: "B2961A"
    timeout_ms: 1000
  dmm:
    driver: keysight_dmm
    address: "TCPIP::127.0.0.1::5027::SOCKET"
    expected_idn: "34465A"
    timeout_ms: 1000

axes:
  x: {instrument: piezo_xy, channel: 1, angstrom_per_volt: 20.0, min_volts: -2.0, max_volts: 2.0,
      max_step_volts: 0.01, max_slew_volts_per_s: 10.0, settle_s: 0.0}
  y: {instrument: piezo_xy, channel: 2, angstrom_per_volt: 20.0, min_volts: -2.0, max_volts: 2.0,
      max_step_volts: 0.01, max_slew_volts_per_s: 10.0, settle_s: 0.0}
  z: {instrument: piezo_z, channel: 1, angstrom_per_volt: 5.0, min_volts: -0.5, max_volts: 4.0,
      max_step_volts: 0.01, max_slew_volts_per_s: 10.0, settle_s: 0.0}

current_readout:
  dmm: dmm
  nplc: 1
  range_volts: 10
  amplifier:
    driver: sr570
    port: "socket://127.0.0.1:5028"
    sensitivity: 1 nA/V
