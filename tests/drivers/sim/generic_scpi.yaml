# pyvisa-sim definitions for the generic SCPI drivers: a two-channel source whose commands are not
# the B2900's (VSET<n>), with an error queue, and a DMM that answers MEAS:VOLT? without one.
spec: "1.1"
devices:
  source:
    eom:
      TCPIP SOCKET:
        q: "\n"
        r: "\n"
    error:
      error_queue:
        - q: "ERR?"
          default: "0,No error"
          command_error: "-100,Command error"
    dialogues:
      - q: "*IDN?"
        r: "ACME,VS-2,0001,1.0"
      - q: "REMOTE"
    channels:
      out:
        ids: [1, 2]
        can_select: True
        properties:
          volts:
            default: 0.0
            getter:
              q: "VSET{ch_id}?"
              r: "{:.4f}"
            setter:
              q: "VSET{ch_id} {:f}"
            specs:
              min: -10
              max: 10
              type: float
          output:
            default: 0
            getter:
              q: "OUT{ch_id}?"
              r: "{:d}"
            setter:
              q: "OUT{ch_id} {:d}"
            specs:
              valid: [0, 1]
              type: int
  dmm:
    eom:
      TCPIP SOCKET:
        q: "\n"
        r: "\n"
    dialogues:
      - q: "*IDN?"
        r: "ACME,DV-1,0002,1.0"
      - q: "FUNC DCV"
      - q: "RANGE 10"
      - q: "NPLC 1"
      - q: "MEAS:VOLT?"
        r: "0.5"
resources:
  TCPIP::192.168.10.31::5025::SOCKET:
    device: source
  TCPIP::192.168.10.32::5025::SOCKET:
    device: dmm
