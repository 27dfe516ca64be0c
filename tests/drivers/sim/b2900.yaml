# pyvisa-sim definition of a Keysight B2962A (two channels), for the command exchange of the
# keysight_b2900 preset: identity, error queue, function mode, fixed range, level, output.
spec: "1.1"
devices:
  B2962A:
    eom:
      TCPIP SOCKET:
        q: "\n"
        r: "\n"
    error:
      error_queue:
        - q: ":SYST:ERR?"
          default: '+0,"No error"'
          command_error: '-113,"Undefined header"'
    dialogues:
      - q: "*IDN?"
        r: "Keysight Technologies,B2962A,MY00000001,3.4.2011.5100"
      - q: "*CLS"
    channels:
      source:
        ids: [1, 2]
        can_select: True
        properties:
          mode:
            default: VOLT
            getter:
              q: ":SOUR{ch_id}:FUNC:MODE?"
              r: "{:s}"
            setter:
              q: ":SOUR{ch_id}:FUNC:MODE {:s}"
            specs:
              valid: ["VOLT", "CURR"]
              type: str
          auto_range:
            default: "ON"
            getter:
              q: ":SOUR{ch_id}:VOLT:RANG:AUTO?"
              r: "{:s}"
            setter:
              q: ":SOUR{ch_id}:VOLT:RANG:AUTO {:s}"
            specs:
              valid: ["ON", "OFF"]
              type: str
          range:
            default: "2"
            getter:
              q: ":SOUR{ch_id}:VOLT:RANG?"
              r: "{:s}"
            setter:
              q: ":SOUR{ch_id}:VOLT:RANG {:s}"
            specs:
              valid: ["0.2", "2", "20", "200"]
              type: str
          volts:
            default: 0.0
            getter:
              q: ":SOUR{ch_id}:VOLT?"
              r: "{:+.6E}"
            setter:
              q: ":SOUR{ch_id}:VOLT {:E}"
            specs:
              min: -210
              max: 210
              type: float
          output:
            default: "OFF"
            getter:
              q: ":OUTP{ch_id}?"
              r: "{:s}"
            setter:
              q: ":OUTP{ch_id} {:s}"
            specs:
              valid: ["ON", "OFF"]
              type: str
resources:
  TCPIP::192.168.10.21::5025::SOCKET:
    device: B2962A
