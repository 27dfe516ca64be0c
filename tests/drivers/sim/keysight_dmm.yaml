# pyvisa-sim definition of a Keysight 34465A for the command exchange of the keysight_dmm preset:
# identity, error queue, DC volts configuration, NPLC, READ?. A second one reads an overloaded input.
spec: "1.1"
devices:
  34465A:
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
        r: "Keysight Technologies,34465A,MY00000002,A.02.14-02.40-02.14-00.49-03-01"
      - q: "*CLS"
      - q: "CONF:VOLT:DC 10"
      - q: "CONF:VOLT:DC AUTO"
      - q: "READ?"
        r: "+1.23400000E+00"
    properties:
      nplc:
        default: "10"
        getter:
          q: "VOLT:DC:NPLC?"
          r: "{:s}"
        setter:
          q: "VOLT:DC:NPLC {:s}"
        specs:
          valid: ["0.02", "0.06", "0.2", "1", "10", "100"]
          type: str
  34465A overloaded:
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
        r: "Keysight Technologies,34465A,MY00000003,A.02.14-02.40-02.14-00.49-03-01"
      - q: "*CLS"
      - q: "CONF:VOLT:DC 10"
      - q: "VOLT:DC:NPLC 1"
      - q: "READ?"
        r: "-9.90000000E+37"
  34461A:
    eom:
      TCPIP SOCKET:
        q: "\n"
        r: "\n"
    dialogues:
      - q: "*IDN?"
        r: "Keysight Technologies,34461A,MY00000004,A.02.16-02.40-02.16-00.52-03-01"
resources:
  TCPIP::192.168.10.23::5025::SOCKET:
    device: 34465A
  TCPIP::192.168.10.24::5025::SOCKET:
    device: 34465A overloaded
  TCPIP::192.168.10.25::5025::SOCKET:
    device: 34461A
