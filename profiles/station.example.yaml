# nanofab station file: the real instruments of one microscope.
#
# `nanofab lift --station station.yaml --tip D` and `nanofab calibrate --station station.yaml` read it.
# Every field is checked before any instrument is touched; a problem is reported as
# `FILE: FIELD: reason`, one line each, all of them at once.
#
# The piezo offsets: a voltage source's outputs are added to the SPM's x, y and z piezo voltages
# (a summing input on the HV amplifier, or the controller's external-offset inputs). The tunnelling
# current: a transimpedance amplifier whose output voltage a DMM reads; current = volts / gain.

# The VISA backend. "@py" (the default) is pyvisa-py: no vendor VISA library needed. Name another
# to use it, e.g. "@ivi" for an installed IVI/NI-VISA, or "/path/to/visa.yaml@sim" for pyvisa-sim.
visa_backend: "@py"

instruments:
  # name -> one instrument. driver is one of:
  #   keysight_b2900       Keysight B2900 family (B2901/2, B2911/2, B2961/2; A or B) as offset source
  #   keysight_dmm         Keysight 34461A / 34465A / 34470A as the current readout's voltmeter
  #   generic_scpi_source  any SCPI source, with the command templates given under `commands`
  #   generic_scpi_dmm     any SCPI DMM, with the command templates given under `commands`
  piezo_xy:
    driver: keysight_b2900
    address: "TCPIP::192.168.10.21::5025::SOCKET"   # any VISA resource string (LAN socket, USB, GPIB)
    expected_idn: "B2962A"          # *IDN? at connect must contain this (case-insensitive)
    timeout_ms: 2000                # optional, default 2000 (1 to 60000): a reply later than this is an error
    # read_termination: "\n"        # optional, default "\n"
    # write_termination: "\n"       # optional, default "\n"
  piezo_z:
    driver: keysight_b2900
    address: "TCPIP::192.168.10.22::5025::SOCKET"
    expected_idn: "B2961A"
  dmm:
    driver: keysight_dmm
    address: "TCPIP::192.168.10.23::5025::SOCKET"
    expected_idn: "34465A"

  # A generic source, for an instrument without a preset. Fields: {channel} and {volts} (a float:
  # give it a format, e.g. {volts:.6f}). setup is sent once at connect; output_on per channel after
  # its level is read; error_query (optional) is read after setup and after every write, until it
  # answers code 0. The text set_volts sends must read back, as an instrument reads it, as the level
  # the envelope checked, within the channel's resolution: 1/1000 of its max_step_volts (1e-5 V for
  # 0.01 V steps). So {volts} needs digits enough ({volts:.6f}, not {volts:.1f}), and no text next to
  # it may change the number (an exponent such as E3 after it, a digit before it, a suffix such as
  # mV). It is checked at load over each channel's whole range, and again before every write.
  # aux_source:
  #   driver: generic_scpi_source
  #   address: "GPIB0::5::INSTR"
  #   expected_idn: "MODEL 1234"
  #   commands:
  #     setup: ["*CLS"]
  #     set_volts: "SOUR{channel}:VOLT {volts:.6f}"
  #     get_volts: "SOUR{channel}:VOLT?"
  #     output_on: "OUTP{channel} ON"
  #     error_query: "SYST:ERR?"
  # A generic DMM. Fields in setup: {nplc} and {range} (from current_readout; range may be AUTO).
  # aux_dmm:
  #   driver: generic_scpi_dmm
  #   address: "USB0::0x1234::0x5678::SN0001::INSTR"
  #   expected_idn: "DMM"
  #   commands:
  #     setup: ["*CLS", "CONF:VOLT:DC {range}", "VOLT:DC:NPLC {nplc}"]
  #     read_volts: "READ?"
  #     error_query: "SYST:ERR?"

axes:
  # Per axis: the instrument and channel carrying its offset, the piezo calibration, and the
  # channel's limits, in the unit of the instrument (volts for every driver above; the field names
  # follow the unit, see drivers/units.py). The safety envelope enforces them on every write:
  #   min_volts, max_volts   no voltage outside [min, max] is ever written (must include 0 V, the origin)
  #   max_step_volts         the largest change one write may make; longer moves are ramped ...
  #   max_slew_volts_per_s   ... at no more than this rate, within a move and across moves: before
  #                          each write the envelope waits until the change since that channel's
  #                          last write is within it. A move across the whole range (min to max) may
  #                          take at most 120 s at this rate and at most 50000 writes, so that every
  #                          return to zero ends soon
  #   settle_s               optional, default 0, at most 10: wait after a move before reading the current
  # If an instrument stops answering (or garbles its replies) on the way back to zero, its channels
  # are still ramped to 0 V, in the same steps and pacing, by writes alone; the error then names
  # them as sent to 0 V but not confirmed: check that they read 0 V before touching the tip.
  # One B2900 channel is 1 or 2 (B29x1 models have only channel 1). A voltage here moves the tip by
  # angstrom_per_volt * volts (negative if the offset moves the tip the other way).
  x:
    instrument: piezo_xy
    channel: 1
    angstrom_per_volt: 20.0
    min_volts: -2.0
    max_volts: 2.0
    max_step_volts: 0.01
    max_slew_volts_per_s: 1.0
    settle_s: 0.002
  y:
    instrument: piezo_xy
    channel: 2
    angstrom_per_volt: 20.0
    min_volts: -2.0
    max_volts: 2.0
    max_step_volts: 0.01
    max_slew_volts_per_s: 1.0
    settle_s: 0.002
  z:
    instrument: piezo_z
    channel: 1
    angstrom_per_volt: 5.0
    min_volts: -0.5                 # the tip may barely approach below the bonding height ...
    max_volts: 4.0                  # ... and retract 20 Å
    max_step_volts: 0.01
    max_slew_volts_per_s: 1.0
    settle_s: 0.002

current_readout:
  dmm: dmm                          # an instrument above with a DMM driver
  nplc: 1                           # integration time in power-line cycles; 34461A: 0.02 0.2 1 10 100,
                                    # 34465A/34470A also 0.06
  range_volts: 10                   # DC range: 0.1, 1, 10, 100 or 1000 V, or AUTO (slower: ranging)
  amplifier:
    # Either a fixed gain, set by hand on the amplifier (negative for an inverting amplifier):
    #   gain_volts_per_amp: 1.0e9
    # or an SR570 whose sensitivity nanofab sets over its listen-only RS-232 port and records in the
    # audit log (9600 baud, 8N2). Its filters and offsets stay as set on the front panel.
    driver: sr570
    port: /dev/ttyUSB0              # a serial device (COM3 on Windows) or a pyserial URL (socket://host:port)
    sensitivity: 1 nA/V             # 1 pA/V ... 500 uA/V in 1-2-5 steps, or 1 mA/V; gain = 1/sensitivity
    invert: false                   # set so that the tunnelling current reads positive
